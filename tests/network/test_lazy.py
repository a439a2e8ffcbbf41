"""Lazy reception (RadioParams.reception = "lazy", the default) against eager: the same law.

Lazy decides a packet's loss on a link only when someone asks, from a draw keyed by (slot,
sender, host); eager draws every link at its batch. The random streams differ, so the tests
compare distributions (chi-square at fixed seeds, p > 1e-3), plus exact constructions (range,
activity, reset, PER 0) and reproducibility.
"""

from __future__ import annotations

import numpy as np
import pytest
import simpy
from scipy import stats

from cosim.config import ConfigError, from_dict
from cosim.network import Radio, RadioParams


def line_truth(xs, active=None):
    n = len(xs)
    return (np.asarray(xs, dtype=float), np.zeros(n), np.full(n, 10.0), np.zeros(n),
            np.zeros(n), np.zeros(n), np.ones(n, bool) if active is None else active)


def ring_truth(n, circ, t, v=15.0):
    r = circ / (2 * np.pi)
    th = np.arange(n) * 2 * np.pi / n + v * t / r
    return (r * np.cos(th), r * np.sin(th), np.full(n, v), np.zeros(n), th + np.pi / 2,
            np.full(n, v / r), np.ones(n, bool))


def tracked_run(params, n, circ, steps, hosts, targets, seed, dt=0.1, every=1):
    """Ring run; the (hosts, targets) pairs are estimated every step; returns the radio, the
    ages seen every ``every`` steps (inf when stale) and each pair's sequence of received
    slots."""
    env = simpy.Environment()
    radio = Radio(env, params, n, np.random.default_rng(seed), step=dt)
    ages, slots = [], [[] for _ in hosts]
    for k in range(steps):
        radio.set_truth(k * dt, *ring_truth(n, circ, k * dt))
        env.run(until=(k + 1) * dt)
        est = radio.estimate(hosts, targets, (k + 1) * dt)
        if k % every == 0:
            ages.append(np.where(est.valid, est.age, np.inf))
        rx = radio.reception.rx[hosts, targets]
        for i, g in enumerate(rx.tolist()):
            if g >= 0 and (not slots[i] or slots[i][-1] != g):
                slots[i].append(g)
    return radio, np.concatenate(ages), slots


def binned(ages, period, nbins=6):
    b = np.where(np.isfinite(ages), np.minimum(np.floor(ages / period + 1e-9), nbins), nbins + 1)
    return np.bincount(b.astype(int), minlength=nbins + 2)


def same_law(c1, c2, p_min=1e-3):
    """Chi-square test of homogeneity of two count vectors (empty cells dropped)."""
    keep = (c1 + c2) > 0
    table = np.vstack((c1[keep], c2[keep]))
    return stats.chi2_contingency(table)[1] > p_min


def test_reception_validated():
    with pytest.raises(ConfigError, match="radio.reception"):
        from_dict(RadioParams, {"reception": "sometimes"}, "radio")
    assert RadioParams().reception == "lazy"


@pytest.mark.parametrize("reception", ["lazy", "eager"])
@pytest.mark.parametrize(("per", "dt"), [(0.3, 0.1), (0.8, 0.05), (0.05, 0.1)])
def test_tracked_pair_delivered_fraction_within_binomial_bounds(reception, per, dt):
    """One host tracks one sender over ~1,500 slots: receptions ~ Binomial(slots, 1 - PER)."""
    params = RadioParams(per=per, reception=reception, track_timeout=5.0)
    env = simpy.Environment()
    radio = Radio(env, params, 3, np.random.default_rng(21), step=dt)
    got = set()
    steps = int(round(150.0 / dt))
    for k in range(steps):
        radio.set_truth(k * dt, *line_truth([0.0, 80.0, 160.0]))
        env.run(until=(k + 1) * dt)
        radio.estimate(np.array([1]), np.array([0]), (k + 1) * dt)
        got.add(int(radio.reception.rx[1, 0]))
    got.discard(-1)
    n_slots = int(radio.buf_slot[:, 0].max()) + 1  # slots 0 .. last sent
    assert n_slots == int(round(150.0 / 0.1))
    lo, hi = stats.binom.interval(0.999, n_slots, 1.0 - per)
    assert lo <= len(got) <= hi


CASES = [
    (RadioParams(per=0.3, comm_range=5000.0), 1, 0.1),
    (RadioParams(per=0.3, comm_range=5000.0), 1, 0.05),
    (RadioParams(per=0.1, loss_model="nakagami", fading_range=200.0), 4, 0.1),
]


@pytest.mark.parametrize(("params", "ahead", "dt"), CASES)
def test_track_age_and_gap_distributions_agree(params, ahead, dt):
    """Age of each host's track of the vehicle ``ahead`` rows on (50 m per row: 200 m for the
    distance-dependent model) at the query times, and the gaps between its receptions."""
    n, circ = 40, 2000.0
    hosts = np.arange(n)
    targets = (hosts + ahead) % n
    steps = int(round(240.0 / dt)) // 4 * 4
    every = int(round(0.5 / dt))  # ages 0.5 s apart: nearly independent observations
    out = {}
    for rec, seed in (("eager", 3), ("lazy", 4)):
        p = RadioParams(**{**params.__dict__, "reception": rec})
        radio, ages, slots = tracked_run(p, n, circ, steps, hosts, targets, seed, dt, every)
        gaps = np.concatenate([np.diff(s) for s in slots])
        out[rec] = (binned(ages, params.period), np.bincount(np.minimum(gaps, 8), minlength=9),
                    radio)
    (a_e, g_e, r_e), (a_l, g_l, r_l) = out["eager"], out["lazy"]
    assert a_e.sum() == a_l.sum() > 15000
    assert same_law(a_e, a_l), (a_e, a_l)
    assert same_law(g_e, g_l), (g_e, g_l)
    # the distributions are not degenerate: the test has something to compare
    assert a_l[1] > 0.02 * a_l.sum() and g_l[2] > 0.02 * g_l.sum()
    if params.loss_model == "constant":
        # expected law: P(age bin k) = (1 - PER) PER^k (all links alike in range)
        pk = (1 - params.per) * params.per ** np.arange(6)
        np.testing.assert_allclose(a_l[:6] / a_l.sum(), pk, atol=0.01)
        # the gap metric (lazy: these tracked pairs; eager: sampled batches of all links)
        he = r_e.stats.gap_hist[1:8]
        hl = r_l.stats.gap_hist[1:8]
        assert hl.sum() == g_l[1:8].sum()  # lazy counts exactly the tracked pairs' gaps
        assert same_law(he, hl), (he, hl)


@pytest.mark.parametrize("reception", ["lazy", "eager"])
@pytest.mark.parametrize("dt", [0.1, 0.05])
def test_out_of_range_batches_give_no_reception(reception, dt):
    """Sender 0 is 100 m from host 1 in slots 0-4, 400 m away (range 300 m) in slots 5-9, and
    host 2 is inactive in slots 3-9; asked only at the end (all within the K = 12 slots)."""
    last = []
    for seed in range(30):
        params = RadioParams(per=0.0 if seed == 0 else 0.5, reception=reception)
        env = simpy.Environment()
        radio = Radio(env, params, 3, np.random.default_rng(seed), step=dt)
        spb = int(round(0.1 / dt))
        for k in range(10 * spb):
            slot = k // spb
            xs = [100.0 if slot < 5 else 400.0, 0.0, 50.0]
            radio.set_truth(k * dt, *line_truth(xs, np.array([True, True, slot < 3])))
            env.run(until=(k + 1) * dt)
        est = radio.estimate(np.array([1, 2]), np.array([0, 0]), 1.0)
        rx = radio.reception.rx[[1, 2], [0, 0]]
        if seed == 0:  # PER 0: the last slot in range / while active
            assert rx.tolist() == [4, 2]
            assert est.valid.all()
            assert est.age[0] == pytest.approx(1.0 - (radio.phase[0] + 0.4))
        last.append(rx)
    last = np.array(last)
    assert (last[:, 0] <= 4).all() and (last[:, 1] <= 2).all()
    assert len(set(last[:, 0].tolist())) > 2  # losses happened


def test_reset_rows_lazy_forgets_and_restarts():
    n = 10
    env = simpy.Environment()
    radio = Radio(env, RadioParams(per=0.0), n, np.random.default_rng(0))
    for k in range(5):
        radio.set_truth(k * 0.1, *ring_truth(n, 500.0, k * 0.1))
        env.run(until=(k + 1) * 0.1)
    radio.reset_rows([3])  # nothing was asked yet: the receptions before the reset are void
    est = radio.estimate(np.array([3, 0, 0]), np.array([0, 3, 1]), 0.5)
    assert est.valid.tolist() == [False, False, True]
    assert np.isinf(est.age[:2]).all()
    gaps0 = radio.stats.gap_hist.sum()
    for k in range(5, 7):
        radio.set_truth(k * 0.1, *ring_truth(n, 500.0, k * 0.1))
        env.run(until=(k + 1) * 0.1)
        est = radio.estimate(np.array([3, 0]), np.array([0, 3]), (k + 1) * 0.1)
        assert est.valid.all()
        assert radio.reception.rx[3, 0] == radio.reception.rx[0, 3] == k
    # the first reception after the reset has no predecessor: one gap per pair, not two
    assert radio.stats.gap_hist.sum() - gaps0 == 2  # (3, 0) and (0, 3), at slot 6


def test_same_seed_same_results_whatever_the_query_order():
    n, circ = 30, 1500.0
    hosts = np.arange(n)
    targets = (hosts + 1) % n

    def run(seed, ask_every_step):
        env = simpy.Environment()
        radio = Radio(env, RadioParams(), n, np.random.default_rng(seed))
        for k in range(40):
            radio.set_truth(k * 0.1, *ring_truth(n, circ, k * 0.1))
            env.run(until=(k + 1) * 0.1)
            if ask_every_step:
                radio.estimate(hosts[::-1], targets[::-1], (k + 1) * 0.1)
        return radio, radio.estimate(hosts, targets, 4.0)

    (a, ea), (b, eb), (c, _) = run(5, True), run(5, False), run(6, True)
    assert np.array_equal(ea.valid, eb.valid)
    np.testing.assert_array_equal(ea.x, eb.x)
    assert np.array_equal(a.reception.rx[hosts, targets], b.reception.rx[hosts, targets])
    assert not np.array_equal(a.reception.rx[hosts, targets], c.reception.rx[hosts, targets])
    assert a.metrics()["delivery_by_distance"] == b.metrics()["delivery_by_distance"]
    a2, _ = run(5, True)
    assert a.metrics() == a2.metrics()


def test_gap_metric_counts_only_pairs_someone_tracks():
    env = simpy.Environment()
    radio = Radio(env, RadioParams(comm_range=5000.0), 20, np.random.default_rng(1))
    for k in range(30):
        radio.set_truth(k * 0.1, *ring_truth(20, 1000.0, k * 0.1))
        env.run(until=(k + 1) * 0.1)
    m = radio.metrics()
    assert m["inter_reception_gap"]["total"] == 0  # nobody asked
    assert sum(m["delivery_by_distance"]["attempted"]) == 20 * 19 * 3  # batches 10, 20, 30
    # asked once at the end: only the last K slots are decided, gaps within them counted
    radio.estimate(np.array([0]), np.array([1]), 3.0)
    g = radio.stats.gap_hist.sum()
    assert 0 < g <= radio.K - 1


@pytest.mark.parametrize("reception", ["lazy", "eager"])
@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_set_truth_curvature_is_set_truth_with_speed_times_curvature(reception, backend):
    n = 40
    x, y, v, a, h, _, on = ring_truth(n, 2000.0, 3.0)
    rng = np.random.default_rng(5)
    curv = rng.normal(0.0, 0.01, n)
    on = on.copy()
    on[::7] = False
    v = v.copy()
    v[3] = np.nan  # a non-finite row is inactive
    radios = []
    for how in ("curvature", "yaw"):
        radio = Radio(simpy.Environment(), RadioParams(reception=reception), n,
                      np.random.default_rng(1), step=0.1, backend=backend)
        if how == "curvature":
            radio.set_truth_curvature(2.5, x, y, v, a, h, curv, on)
        else:
            radio.set_truth(2.5, x, y, v, a, h, v * curv, on)
        radios.append(radio)
    r1, r2 = radios
    np.testing.assert_array_equal(r1.truth, r2.truth)
    np.testing.assert_array_equal(r1.active, r2.active)
    assert not r1.active[3] and r1.t_truth == r2.t_truth == 2.5
