from __future__ import annotations

import json

import numpy as np
import pytest
import simpy
from scipy import stats

from cosim.network import Radio, RadioParams


def run_ring(ring_truth, params, n=40, circ=2000.0, steps=50, seed=1, dt=0.1, check=None,
             **kw):
    env = simpy.Environment()
    radio = Radio(env, params, n, np.random.default_rng(seed), 4.5, 1.8, step=dt, **kw)
    for k in range(steps):
        t = k * dt
        radio.set_truth(t, *ring_truth(n, circ, t))
        env.run(until=(k + 1) * dt)
        if check is not None:
            check(radio, (k + 1) * dt)
    return radio


def all_pairs(n):
    h, g = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    m = h != g
    return h[m], g[m]


@pytest.mark.parametrize("reception", ["lazy", "eager"])
@pytest.mark.parametrize("dt", [0.1, 0.05, 0.2])
def test_per0_estimate_equals_truth_at_each_reception(ring_truth, dt, reception):
    n, circ, v = 30, 1200.0, 15.0
    r_c = circ / (2 * np.pi)
    hosts, targets = all_pairs(n)
    seen = []

    def check(radio, t):
        if t < radio.params.period - 1e-9:  # not everyone has sent yet
            return
        rec, ok = radio.last_bsm(hosts, targets)
        est = radio.estimate(hosts, targets, t)
        inr = est.valid
        assert ok[inr].all()
        # with PER 0 and everyone in range, every pair heard within the last period
        assert inr.all()
        assert (est.age > 0).all()
        assert (est.age <= radio.params.period + 1e-9).all()
        # the message = the sender's true state at its send time
        th = targets * 2 * np.pi / n + v * rec["time"] / r_c
        assert np.allclose(rec["x"], r_c * np.cos(th), atol=1e-8)
        assert np.allclose(rec["y"], r_c * np.sin(th), atol=1e-8)
        assert np.allclose(rec["speed"], v)
        # the estimate at the reception time is that state; extrapolated: still the truth
        at_rx = radio.estimate(hosts, targets, 0.0 + rec["time"][0])
        i0 = targets == targets[0]
        assert np.allclose(at_rx.x[i0], rec["x"][i0], atol=1e-8)
        xt, yt, *_ = ring_truth(n, circ, t)
        assert np.allclose(est.x, xt[targets], atol=1e-7)
        assert np.allclose(est.y, yt[targets], atol=1e-7)
        seen.append(rec["msg_cnt"].max())

    params = RadioParams(per=0.0, comm_range=1000.0, reception=reception)
    radio = run_ring(ring_truth, params, n=n, circ=circ, steps=int(round(15.0 / dt)), dt=dt,
                     check=check)
    m = radio.metrics()
    assert m["totals"]["delivered"] == m["totals"]["attempted"] > 0
    # every gap is exactly one period
    assert m["inter_reception_gap"]["counts"][0] == m["inter_reception_gap"]["total"] > 0
    # msgCnt wrapped (150 slots > 128) and stayed in 0..127
    assert max(seen) == 127


@pytest.mark.parametrize("reception", ["lazy", "eager"])
@pytest.mark.parametrize("per", [0.3, 0.05, 0.8])
def test_delivered_fraction_within_binomial_bounds(ring_truth, per, reception):
    params = RadioParams(per=per, comm_range=5000.0, reception=reception)
    radio = run_ring(ring_truth, params, n=40, steps=100, seed=7)
    tot = radio.metrics()["totals"]
    n_att, n_del = tot["attempted"], tot["delivered"]
    # eager: every link of every batch; lazy: the links of the sampled batches (1 in 10)
    assert n_att == 40 * 39 * (100 if reception == "eager" else 10)
    lo, hi = stats.binom.interval(0.999, n_att, 1.0 - per)
    assert lo <= n_del <= hi


def test_losses_independent_across_receivers_and_time(ring_truth):
    """Reception indicator of consecutive messages on a link and of two receivers of one message
    are uncorrelated (a test of the per-link draws, not only of the mean)."""
    n, steps, per = 12, 400, 0.3
    hosts, targets = all_pairs(n)
    got = []

    def check(radio, t):
        est = radio.estimate(hosts, targets, t)
        got.append(est.age <= radio.params.period + 1e-9)  # received this period

    run_ring(ring_truth, RadioParams(per=per, comm_range=5000.0), n=n, steps=steps, check=check)
    a = np.array(got, dtype=float)  # (steps, pairs)
    assert abs(a.mean() - (1 - per)) < 0.01
    lag = np.corrcoef(a[1:].ravel(), a[:-1].ravel())[0, 1]
    same_sender = np.corrcoef(a[:, 0], a[:, 1])[0, 1]  # hosts 0 hears 1 and 2; separate links
    assert abs(lag) < 0.03
    assert abs(same_sender) < 0.15


def test_range_bounds_who_hears_whom(ring_truth):
    n, circ = 40, 2000.0
    params = RadioParams(per=0.0, comm_range=300.0)
    radio = run_ring(ring_truth, params, n=n, circ=circ, steps=5)
    hosts, targets = all_pairs(n)
    x, y, *_ = ring_truth(n, circ, 0.4)
    d = np.hypot(x[hosts] - x[targets], y[hosts] - y[targets])
    est = radio.estimate(hosts, targets, 0.5)
    assert est.valid[d < 290].all()
    assert not est.valid[d > 310].any()


def test_dense_and_kdtree_neighbour_search_agree(ring_truth):
    params = RadioParams(per=0.0, comm_range=300.0)
    a = run_ring(ring_truth, params, n=60, steps=30, neighbour_search="dense")
    b = run_ring(ring_truth, params, n=60, steps=30, neighbour_search="kdtree")
    assert np.array_equal(a.last_rx, b.last_rx)
    assert a.rebuilds >= 1


def test_same_seed_same_receptions(ring_truth):
    a = run_ring(ring_truth, RadioParams(), n=30, steps=30, seed=3)
    b = run_ring(ring_truth, RadioParams(), n=30, steps=30, seed=3)
    c = run_ring(ring_truth, RadioParams(), n=30, steps=30, seed=4)
    assert np.array_equal(a.last_rx, b.last_rx)
    assert not np.array_equal(a.last_rx, c.last_rx)


@pytest.mark.parametrize("reception", ["lazy", "eager"])
def test_braking_leader_constant_acceleration_beats_constant_speed(braking_pair, reception):
    errs = {}
    for est_name in ("constant_acceleration", "constant_speed"):
        env = simpy.Environment()
        params = RadioParams(per=0.5, estimator=est_name, track_timeout=2.0,
                             reception=reception)
        radio = Radio(env, params, 2, np.random.default_rng(11), 4.5, 1.8)
        e = []
        for k in range(60):
            t = k * 0.1
            truth = braking_pair(t)
            radio.set_truth(t, *truth)
            env.run(until=(k + 1) * 0.1)
            tq = (k + 1) * 0.1
            est = radio.estimate(np.array([1]), np.array([0]), tq)
            xt, _, vt, *_ = braking_pair(tq)
            if 1.5 <= tq <= 5.5 and est.valid[0]:
                e.append(abs(est.x[0] - xt[0]))
            radio.record_tracking_error(tq, np.array([1]), np.array([0]), xt[:1], np.zeros(1),
                                        vt[:1], est=est)
        errs[est_name] = np.array(e)
        assert radio.metrics()["tracking_error"]["count"][0] > 0
    assert errs["constant_acceleration"].size > 20
    # constant acceleration reproduces a constant-deceleration leader exactly
    assert errs["constant_acceleration"].max() < 1e-6
    assert errs["constant_speed"].mean() > 0.05


def test_stale_tracks_dropped_and_age(ring_truth):
    n = 5
    env = simpy.Environment()
    params = RadioParams(per=0.0, track_timeout=0.5)
    radio = Radio(env, params, n, np.random.default_rng(0))
    active = np.ones(n, dtype=bool)
    for k in range(20):
        t = k * 0.1
        truth = list(ring_truth(n, 600.0, t))
        if k >= 5:
            active[0] = False  # vehicle 0 removed: stops sending and receiving
        truth[6] = active.copy()
        radio.set_truth(t, *truth)
        env.run(until=(k + 1) * 0.1)
        est = radio.estimate(np.array([1, 0]), np.array([0, 1]), (k + 1) * 0.1)
        if k >= 5:
            last_tx = radio.t0 + radio.phase[0] + 4 * 0.1
            assert np.isclose(est.age[0], (k + 1) * 0.1 - last_tx)
            assert est.valid[0] == (est.age[0] <= 0.5)
            assert np.isnan(est.x[0]) == (not est.valid[0])
    assert not est.valid.any()
    hosts_map, _ = radio.local_map(1, 2.0)
    assert 0 not in hosts_map
    assert set(hosts_map) == {2, 3, 4}


def test_reset_rows_forgets_both_directions(ring_truth):
    radio = run_ring(ring_truth, RadioParams(per=0.0), n=10, circ=500.0, steps=5)
    radio.reset_rows([3])
    est = radio.estimate(np.array([3, 0, 3]), np.array([0, 3, -1]), 0.5)
    assert not est.valid.any()
    assert np.isinf(est.age).all()
    assert radio.estimate(np.array([0]), np.array([1]), 0.5).valid[0]


def test_nakagami_delivery_falls_with_distance(ring_truth):
    params = RadioParams(per=0.1, loss_model="nakagami", fading_range=200.0, comm_range=300.0,
                         metrics_every=1, distance_bin=50.0)
    radio = run_ring(ring_truth, params, n=60, circ=1500.0, steps=60)
    m = radio.metrics()
    ratio = [r for r in m["delivery_by_distance"]["ratio"] if r is not None]
    att = m["delivery_by_distance"]["attempted"]
    assert len(ratio) >= 5
    assert ratio[0] > 0.85
    assert ratio[-1] < 0.6
    assert all(a >= b - 0.02 for a, b in zip(ratio, ratio[1:]))
    # bin 150-200 m: expected (1 - PER) * P_nak averaged over the bin, loose check
    from cosim.network import nakagami_reception

    d = np.linspace(150, 200, 101)
    expect = 0.9 * nakagami_reception(d * d, 200.0).mean()
    assert att[3] > 500
    assert abs(ratio[3] - expect) < 0.05


def test_metrics_json_ready(ring_truth):
    radio = run_ring(ring_truth, RadioParams(metrics_every=1), n=20, steps=20)
    hosts, targets = all_pairs(20)
    x, y, v, *_ = ring_truth(20, 2000.0, 2.0)
    radio.record_tracking_error(2.0, hosts, targets, x[targets], y[targets], v[targets])
    m = json.loads(json.dumps(radio.metrics()))
    assert m["tracking_error"]["count"][0] + m["tracking_error"]["count"][1] > 0
    assert sum(m["delivery_by_distance"]["attempted"]) > 0
    assert m["inter_reception_gap"]["total"] > 0


def test_invalid_step_rejected():
    with pytest.raises(ValueError, match="step"):
        Radio(simpy.Environment(), RadioParams(), 3, np.random.default_rng(0), step=0.03)
