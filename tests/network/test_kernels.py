"""The compiled radio (backend "numba", the default) against the numpy reference (backend "numpy").

Same seed -> the same receptions (``last_rx``, buffers: exact), the same metrics (integer
histograms exact, error sums within 1e-12) and the same estimates (within 1e-12 relative, NaN in
the same places), over multi-step runs of random fleets with inactive rows, NaN / inf truth,
standing and braking vehicles, re-insertions, both loss models and sub-stepped batches.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import simpy
from hypothesis import given, settings
from hypothesis import strategies as st

from cosim.network import Radio, RadioParams, extrapolate
from cosim.network import _kernels as K


class RandomFleet:
    """Vehicles wandering in a box: random speeds (some 0), accelerations, headings, turns."""

    def __init__(self, n: int, seed: int, box: float = 1500.0, churn: bool = True):
        self.churn = churn
        self.r = np.random.default_rng(seed)
        self.n = n
        self.x = self.r.uniform(0, box, n)
        self.y = self.r.uniform(0, box / 3, n)
        self.h = self.r.uniform(-np.pi, np.pi, n)
        self.on = np.ones(n, dtype=bool)

    def truth(self, dt: float):
        r, n = self.r, self.n
        v = r.uniform(0, 30, n) * (r.random(n) > 0.1)
        a = r.uniform(-8, 3, n)
        w = r.uniform(-0.1, 0.1, n) * v
        self.x += v * dt * np.cos(self.h)
        self.y += v * dt * np.sin(self.h)
        self.h += w * dt
        flip = r.random(n) < (0.03 if self.churn else 0.0)
        self.on ^= flip
        x = self.x.copy()
        bad = r.random(n) < (0.02 if self.churn else 0.0)
        x[bad] = r.choice([np.nan, np.inf, -np.inf], bad.sum())
        return x, self.y.copy(), v, a, self.h.copy(), w, self.on.copy()


def assert_same_estimate(e1, e2):
    assert np.array_equal(e1.valid, e2.valid)
    for f in e1._fields[:-1]:
        a, b = getattr(e1, f), getattr(e2, f)
        assert np.array_equal(np.isnan(a), np.isnan(b)), f
        assert np.array_equal(np.isinf(a), np.isinf(b)), f
        ok = np.isfinite(a)
        np.testing.assert_allclose(a[ok], b[ok], rtol=1e-12, atol=1e-9, err_msg=f)


def assert_same_radio(a: Radio, b: Radio):
    assert np.array_equal(a.last_rx, b.last_rx)
    assert np.array_equal(a.buf_slot, b.buf_slot)
    assert np.array_equal(a.buf, b.buf)
    assert np.array_equal(a.buf_tref, b.buf_tref)
    assert np.array_equal(a.active, b.active)
    assert np.array_equal(a.truth, b.truth)
    sa, sb = a.stats, b.stats
    assert np.array_equal(sa.counts, sb.counts)
    assert np.array_equal(sa.dist_hist, sb.dist_hist)
    assert np.array_equal(sa.gap_hist, sb.gap_hist)
    assert np.array_equal(sa.err_count, sb.err_count)
    np.testing.assert_allclose(sa.err_f, sb.err_f, rtol=1e-12, atol=1e-12)


CASES = [
    # n, dt, params
    (12, 0.1, RadioParams(metrics_every=1)),  # dense reference search
    (60, 0.1, RadioParams(metrics_every=3)),  # k-d tree reference search
    (60, 0.05, RadioParams(per=0.5, metrics_every=1)),  # sub-batches, ties with frac 0
    (45, 0.2, RadioParams(per=0.1, comm_range=250.0)),  # two batches per step
    (50, 0.1, RadioParams(loss_model="nakagami", fading_range=200.0, metrics_every=1)),
    (40, 0.1, RadioParams(estimator="constant_speed", track_timeout=0.5, metrics_every=2)),
    (30, 0.1, RadioParams(per=0.0, comm_range=2000.0)),
]


@pytest.mark.parametrize("reception", ["lazy", "eager"])
@pytest.mark.parametrize(("n", "dt", "params"), CASES)
def test_numba_equals_numpy_over_a_run(n, dt, params, reception):
    params = dataclasses.replace(params, reception=reception)
    radios = []
    envs = []
    for backend in ("numpy", "numba"):
        env = simpy.Environment()
        length = np.random.default_rng(2).uniform(3, 12, n)
        radios.append(Radio(env, params, n, np.random.default_rng(5), length, 1.8, step=dt,
                            backend=backend))
        envs.append(env)
    fleet = RandomFleet(n, 9)
    q = np.random.default_rng(4)
    for k in range(60):
        t = k * dt
        truth = fleet.truth(dt)
        for radio, env in zip(radios, envs):
            radio.set_truth(t, *truth)
            env.run(until=(k + 1) * dt)
        tq = (k + 1) * dt
        hosts = q.integers(0, n, 3 * n)
        targets = q.integers(-1, n, 3 * n)
        e1, e2 = (r.estimate(hosts, targets, tq) for r in radios)
        assert_same_estimate(e1, e2)
        if k % 5 == 0:
            tx, ty = q.normal(0, 1e3, (2, 3 * n))
            ts = q.uniform(0, 30, 3 * n)
            radios[0].record_tracking_error(tq, hosts, targets, tx, ty, ts, est=e1)
            radios[1].record_tracking_error(tq, hosts, targets, tx, ty, ts)  # recomputes
        if k % 17 == 16:
            rows = q.integers(0, n, 2)
            for r in radios:
                r.reset_rows(rows)
        assert_same_radio(*radios)
    a, b = radios
    assert a.stats.delivered > 0
    assert a.metrics() == b.metrics() or _close_metrics(a.metrics(), b.metrics())


def _close_metrics(m1, m2) -> bool:
    te1, te2 = m1.pop("tracking_error"), m2.pop("tracking_error")
    m1.pop("neighbour_rebuilds")
    m2.pop("neighbour_rebuilds")
    assert m1 == m2
    for key in te1:
        for u, v in zip(te1[key], te2[key]):
            assert (u is None) == (v is None)
            if u is not None:
                assert u == pytest.approx(v, rel=1e-12, abs=1e-12)
    return True


def test_receptions_do_not_depend_on_neighbour_search_or_skin():
    """Canonical link order: dense, k-d tree and cell list, any skin, draw the same losses
    (eager reception: the lazy one has no Verlet list; its draws are keyed by the link)."""
    params = RadioParams(per=0.3, reception="eager")
    runs = []
    for kw in ({"backend": "numpy", "neighbour_search": "dense"},
               {"backend": "numpy", "neighbour_search": "kdtree", "skin": 5.0},
               {"backend": "numba"},
               {"backend": "numba", "skin": 200.0}):
        env = simpy.Environment()
        radio = Radio(env, params, 40, np.random.default_rng(1), **kw)
        fleet = RandomFleet(40, 3, churn=False)
        for k in range(30):
            radio.set_truth(k * 0.1, *fleet.truth(0.1))
            env.run(until=(k + 1) * 0.1)
        runs.append(radio)
    for r in runs[1:]:
        assert np.array_equal(runs[0].last_rx, r.last_rx)
    assert runs[2].rebuilds > runs[3].rebuilds >= 1


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 80), st.integers(0, 2**32 - 1), st.floats(1.0, 500.0),
       st.sampled_from([10.0, 300.0, 3000.0]))
def test_cell_list_equals_brute_force(n, seed, reach, box):
    r = np.random.default_rng(seed)
    x = r.uniform(-box, box, n)
    y = r.uniform(-box, box, n) * r.choice([0.0, 1.0])  # also all on one line
    if n > 3:
        x[1], y[1] = x[0], y[0]  # duplicates
    active = r.random(n) < 0.8
    pa, pb = K.build_pairs(x, y, active, reach)
    d2 = (x[:, None] - x[None, :]) ** 2 + (y[:, None] - y[None, :]) ** 2
    want = np.argwhere(np.triu(d2 <= reach * reach, 1) & active[:, None] & active[None, :])
    assert pa.dtype == np.int64
    assert np.array_equal(np.column_stack((pa, pb)).reshape(-1, 2), want)


state = st.tuples(st.floats(0.0, 40.0), st.floats(-9.0, 4.0), st.floats(-np.pi, np.pi),
                  st.floats(-0.3, 0.3), st.floats(-2.0, 3.0), st.booleans())


@settings(max_examples=300, deadline=None)
@given(state)
def test_scalar_extrapolation_equals_numpy(s):
    v, a, h, c, dt, cs = s
    w = c * v
    ref = extrapolate(np.full(1, 3.0), np.full(1, -2.0), np.full(1, v), np.full(1, a),
                      np.full(1, h), np.full(1, w), dt, constant_speed=cs, max_curvature=0.2)
    out = K._extrapolate1(3.0, -2.0, v, a, h, w, dt, cs, 0.2)
    np.testing.assert_allclose(out, np.array(ref)[:, 0], rtol=1e-12, atol=1e-12)


def test_estimate_rejects_rows_out_of_range(ring_truth):
    env = simpy.Environment()
    radio = Radio(env, RadioParams(), 5, np.random.default_rng(0))
    radio.set_truth(0.0, *ring_truth(5, 600.0, 0.0))
    env.run(until=0.2)
    with pytest.raises(IndexError, match="out of range"):
        radio.estimate(np.array([0, 5]), np.array([1, 2]), 0.2)
    with pytest.raises(IndexError, match="out of range"):
        radio.estimate(np.array([0]), np.array([7]), 0.2)
    assert radio.estimate([0], [1], 0.2).valid.dtype == bool


def test_scalar_and_list_truth_accepted(ring_truth):
    """set_truth broadcasts scalars and converts lists, as the reference's copyto does."""
    out = []
    for backend in ("numpy", "numba"):
        env = simpy.Environment()
        radio = Radio(env, RadioParams(per=0.0), 4, np.random.default_rng(0), backend=backend)
        x, y, *_ = ring_truth(4, 400.0, 0.0)
        radio.set_truth(0.0, list(x), y, 10, 0.0, 0.0, 0.0, True)
        env.run(until=0.1)
        out.append(radio.truth.copy())
        assert radio.active.all()
    assert np.array_equal(*out)


def test_backend_validated():
    with pytest.raises(ValueError, match="backend"):
        Radio(simpy.Environment(), RadioParams(), 3, np.random.default_rng(0), backend="cuda")
