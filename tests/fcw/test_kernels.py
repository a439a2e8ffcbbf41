"""Compiled FCW kernels == numpy references (alerts exactly, ranges / miss distances to 1e-12)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cosim.fcw import AlertEpisodes, FcwParams, registry
from cosim.fcw import algorithms as alg
from cosim.fcw import builtins as K
from cosim.fcw import params as p

G = 9.80665
BUILTINS = ("none", "camp", "camp-alt", "nhtsa", "nhtsa-early", "nhtsa-intermediate",
            "nhtsa-imminent", "knipling", "honda", "mazda")

# values that hit the branch edges: zero speeds and accelerations, stopped leaders, NaN / inf
_edge = st.sampled_from([0.0, -0.0, np.nan, np.inf, -np.inf, 1e-12, -1e-12, 0.44704, 1.0, -1.0])


def _col(lo, hi):
    return st.one_of(st.floats(lo, hi, allow_nan=False), _edge)


_row = st.tuples(_col(-5.0, 200.0), _col(-1.0, 45.0), _col(-10.0, 5.0), _col(-1.0, 45.0),
                 _col(-10.0, 5.0))
states = st.lists(_row, min_size=1, max_size=40).map(
    lambda rows: [np.array(c, dtype=float) for c in zip(*rows)])


def random_states(n: int, seed: int):
    """Physical ranges plus edge cases injected into every column."""
    rng = np.random.default_rng(seed)
    R = rng.uniform(-2.0, 150.0, n)
    vF = rng.uniform(0.0, 40.0, n)
    aF = rng.uniform(-9.0, 4.0, n)
    vL = rng.uniform(0.0, 40.0, n)
    aL = rng.uniform(-9.0, 4.0, n)
    X = [R, vF, aF, vL, aL]
    for x in X:
        k = rng.random(n)
        x[k < 0.05] = 0.0
        x[(k >= 0.05) & (k < 0.07)] = np.nan
        x[(k >= 0.07) & (k < 0.08)] = np.inf
        x[(k >= 0.08) & (k < 0.09)] = -1.0
    vL[rng.random(n) < 0.1] = 0.0  # stopped leaders
    aL[vL == 0.0] = np.where(rng.random(int((vL == 0.0).sum())) < 0.5, 0.0, -3.0)
    return X


def both(name, X, params=None):
    algo = registry.get(name)
    return algo(*X, params, backend="numba"), algo(*X, params, backend="numpy")


@pytest.mark.parametrize("name", BUILTINS)
def test_every_builtin_has_a_kernel_used_by_default(name):
    algo = registry.get(name)
    assert algo.kernel is not None
    f = algo.bind()
    assert f is not None and not hasattr(f, "__wrapped__")
    if name != "none":
        assert f.kernel.__class__.__name__ == "CPUDispatcher"


@settings(max_examples=150, deadline=None)
@given(states)
def test_kernels_equal_reference_on_generated_states(X):
    for name in BUILTINS:
        k, r = both(name, X)
        assert k.dtype == r.dtype, name
        np.testing.assert_array_equal(k, r, err_msg=name)


@settings(max_examples=150, deadline=None)
@given(states)
def test_ranges_and_miss_distances_equal_reference(X):
    for params in (p.CampParams(), p.CampAltParams(), p.CampParams(moving_speed=0.5)):
        np.testing.assert_allclose(K.camp_warning_range(*X, params),
                                   alg.camp_warning_range(*X, params), rtol=1e-12, atol=0)
    for A in (0.32 * G, 0.40 * G, 0.55 * G):
        np.testing.assert_allclose(K.nhtsa_miss_distance(*X, p.NhtsaParams(), decel=A),
                                   alg.nhtsa_miss_distance(*X, p.NhtsaParams(), decel=A),
                                   rtol=1e-12, atol=0)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_kernels_equal_reference_on_many_random_states(seed):
    X = random_states(20_000, seed)
    for name in BUILTINS:
        k, r = both(name, X)
        np.testing.assert_array_equal(k, r, err_msg=name)
    # the test is not vacuous: every alerting algorithm fires on some rows and not on others
    for name in BUILTINS[1:]:
        k, _ = both(name, X)
        assert 0 < np.count_nonzero(k) < k.size, name


def test_kernels_equal_reference_with_non_default_params():
    X = random_states(5000, 7)
    rng = np.random.default_rng(3)
    for _ in range(20):
        cases = {
            "camp": p.CampParams(delay=rng.uniform(0, 4), min_decel=rng.uniform(0.1, 3),
                                 moving_speed=rng.uniform(0, 2),
                                 coefficients=str(rng.choice(["ft", "g"]))),
            "nhtsa-early": p.NhtsaEarlyParams(decel=rng.uniform(1, 8), delay=rng.uniform(0, 3),
                                              delay_braking=rng.uniform(0, 1),
                                              braking_decel=rng.uniform(0, 3),
                                              threshold_base=rng.uniform(-2, 5),
                                              lookahead=rng.uniform(0, 1)),
            "nhtsa": p.NhtsaLevelsParams(levels=tuple(np.sort(rng.uniform(1, 8, 3)))),
            "knipling": p.KniplingParams(delay=rng.uniform(0, 4), host_decel=rng.uniform(1, 8),
                                         max_range=rng.uniform(10, 200),
                                         stopped_speed=rng.uniform(0, 2),
                                         lead_braking_decel=rng.uniform(0, 2)),
            "honda": p.HondaParams(time_gain=rng.uniform(0, 4), offset=rng.uniform(0, 10)),
            "mazda": p.MazdaParams(a1=rng.uniform(1, 9), a2=rng.uniform(1, 9)),
        }
        for name, params in cases.items():
            k, r = both(name, X, params)
            np.testing.assert_array_equal(k, r, err_msg=f"{name} {params}")


@pytest.mark.parametrize("name", BUILTINS)
def test_kernel_broadcasts_scalars_and_lists_like_reference(name):
    R = [5.0, 30.0, 80.0, np.nan]
    k, r = both(name, (R, 20.0, 0.0, [0.0, 5.0, 10.0, 10.0], -2.0))
    assert k.shape == r.shape == (4,)
    np.testing.assert_array_equal(k, r)
    k, r = both(name, (np.array([[5.0, 50.0]]), 20.0, 0.0, 0.0, 0.0))
    assert k.shape == r.shape == (1, 2)
    np.testing.assert_array_equal(k, r)
    k, r = both(name, (np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0)))
    assert k.shape == r.shape == (0,)


@pytest.mark.parametrize("name", BUILTINS)
def test_evaluator_default_equals_numpy_backend(name):
    X = random_states(3000, 11)
    fast = registry.evaluator(FcwParams(algorithm=name))
    ref = registry.evaluator(FcwParams(algorithm=name), backend="numpy")
    a, b = fast(*X), ref(*X)
    assert a.dtype == b.dtype == bool
    np.testing.assert_array_equal(a, b)


def test_backend_errors_and_user_kernel():
    with pytest.raises(ValueError, match="backend"):
        registry.get("camp").bind(backend="fortran")

    @dataclasses.dataclass(frozen=True)
    class P:
        r0: float = 10.0

    def rule(R, vF, aF, vL, aL, params):
        return params.r0 >= R

    calls = []

    def kernel(params):
        def g(R, vF, aF, vL, aL):
            calls.append(1)
            R = np.asarray(R, float)
            return np.isfinite(R) & (params.r0 >= R)
        return g

    registry.register("test-kernel-rule", rule, P, kernel=kernel)
    registry.register("test-plain-rule", rule, P)
    try:
        R = np.array([5.0, 50.0, np.nan])
        z = np.zeros(3)
        assert registry.get("test-kernel-rule")(R, z, z, z, z).tolist() == [True, False, False]
        assert calls == [1]
        assert registry.get("test-kernel-rule")(R, z, z, z, z, backend="numpy").tolist() == [
            True, False, False]
        assert calls == [1]
        plain = registry.get("test-plain-rule")
        assert plain(R, z, z, z, z).tolist() == [True, False, False]
        with pytest.raises(ValueError, match="no compiled kernel"):
            plain(R, z, z, z, z, backend="numba")
        with pytest.raises(TypeError, match="kernel"):
            registry.register("test-bad-kernel", rule, P, kernel=42)
    finally:
        registry.unregister("test-kernel-rule")
        registry.unregister("test-plain-rule")


# --------------------------------------------------------------------------------------------
# multi-step runs: algorithm + episodes, kernel vs reference


def _evolve(X, rng, dt=0.1):
    R, vF, aF, vL, aL = (x.copy() for x in X)
    with np.errstate(invalid="ignore"):
        R = R + (vL - vF) * dt
        vF = np.maximum(vF + aF * dt, 0.0)
        vL = np.maximum(vL + aL * dt, 0.0)
    aF = np.where(rng.random(R.size) < 0.1, rng.uniform(-8, 3, R.size), aF)
    aL = np.where(rng.random(R.size) < 0.1, rng.uniform(-8, 3, R.size), aL)
    R = np.where(rng.random(R.size) < 0.02, np.nan, R)  # a packet gap: no estimate
    R = np.where(np.isnan(R) & (rng.random(R.size) < 0.3), rng.uniform(0, 80, R.size), R)
    return [R, vF, aF, vL, aL]


@pytest.mark.parametrize("name", ["camp", "nhtsa-early", "nhtsa", "knipling"])
@pytest.mark.parametrize("holdoff", [0.0, 0.3, 2.0])
def test_multi_step_alerts_and_episodes_equal_reference(name, holdoff):
    rng = np.random.default_rng(5)
    n = 300
    X = random_states(n, 9)
    fast = registry.evaluator(FcwParams(algorithm=name))
    ref = registry.evaluator(FcwParams(algorithm=name), backend="numpy")
    ep_k = AlertEpisodes(n, holdoff)
    ep_r = AlertEpisodes(n, holdoff, backend="numpy")
    t = 0.0
    total_new = 0
    for step in range(300):
        t += 0.1
        a_k, a_r = fast(*X), ref(*X)
        np.testing.assert_array_equal(a_k, a_r)
        new_k, new_r = ep_k.update(t, a_k), ep_r.update(t, a_r)
        np.testing.assert_array_equal(new_k, new_r)
        np.testing.assert_array_equal(ep_k.in_episode, ep_r.in_episode)
        np.testing.assert_array_equal(ep_k.off_since, ep_r.off_since)
        total_new += int(new_k.sum())
        if step % 37 == 0:
            rows = rng.choice(n, 5, replace=False)
            ep_k.reset(rows)
            ep_r.reset(rows)
        X = _evolve(X, rng)
    assert total_new > 0


@settings(max_examples=100, deadline=None)
@given(st.lists(st.lists(st.booleans(), min_size=6, max_size=6), min_size=1, max_size=40),
       st.sampled_from([0.0, 0.1, 0.25, 0.3, 1.0]))
def test_episodes_kernel_equals_reference(seq, holdoff):
    ep_k = AlertEpisodes(6, holdoff)
    ep_r = AlertEpisodes(6, holdoff, backend="numpy")
    for k, a in enumerate(seq):
        a = np.array(a, bool)
        np.testing.assert_array_equal(ep_k.update(0.1 * k, a), ep_r.update(0.1 * k, a))
        np.testing.assert_array_equal(ep_k.off_since, ep_r.off_since)


def test_episodes_kernel_accepts_levels_and_lists():
    ep = AlertEpisodes(3, 0.5)
    assert ep.update(0.0, np.array([0, 2, 1], np.int8)).tolist() == [False, True, True]
    assert ep.update(0.1, [1, 0, 0]).tolist() == [True, False, False]
    with pytest.raises(ValueError, match="backend"):
        AlertEpisodes(3, 0.5, backend="cuda")


def test_host_alerts_equals_reference():
    from cosim.fcw.alerts import host_alerts, host_alerts_reference

    rng = np.random.default_rng(4)
    for _ in range(50):
        n = int(rng.integers(1, 300))
        hosts = np.sort(rng.choice(n, int(rng.integers(0, n + 1)), replace=False))
        k = hosts.size
        args = (n, hosts, rng.random(k) < 0.5, rng.random(k) < 0.9, rng.uniform(0, 10, n), 2.78)
        np.testing.assert_array_equal(host_alerts(*args), host_alerts_reference(*args))
    with pytest.raises(IndexError):
        host_alerts(3, np.array([3]), np.array([True]), np.array([True]), np.ones(3), 0.0)


def test_rear_range_equals_reference():
    from cosim.fcw.alerts import rear_range, rear_range_reference

    rng = np.random.default_rng(11)
    n, k = 60, 25
    x, y = rng.uniform(-300, 300, n), rng.uniform(-300, 300, n)
    hosts = np.sort(rng.choice(n, k, replace=False))
    ex, ey = rng.uniform(-300, 300, k), rng.uniform(-300, 300, k)
    length = rng.uniform(3.0, 12.0, k)
    heading = rng.uniform(-np.pi, np.pi, k)
    ex[:3] = np.nan  # invalid estimates stay NaN
    got = rear_range(ex, ey, length, heading, x, y, hosts)
    want = rear_range_reference(ex, ey, length, heading, x, y, hosts)
    np.testing.assert_allclose(got, want, rtol=1e-12)
    assert np.isnan(got[:3]).all()
    # a target straight ahead: range = distance between the bumpers
    r = rear_range(np.array([20.0]), np.array([0.0]), np.array([5.0]), np.array([0.0]),
                   np.array([0.0]), np.array([0.0]), np.array([0]))
    assert r[0] == pytest.approx(15.0)
