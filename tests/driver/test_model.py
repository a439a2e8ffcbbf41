"""DriverModel: delays, pedal switch, alerts and the emergency state, vision, reset, closed loop."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cosim.config import ConfigError, from_dict, to_dict
from cosim.driver import EMERGENCY, FOLLOWING, FREE_FLOW, DriverModel, DriverParams
from cosim.driver.idm import equilibrium_gap

DT = 0.1


def drive(m, steps, speed, gap, vl, present=True, accel=0.0, k0=0, alerts=()):
    """Run ``m`` open loop on per-step scene functions of k; return the per-step records."""
    n = m.n
    rec = {"pedal": [], "gap": [], "a_ref": [], "state": [], "t": []}
    for k in range(k0, k0 + steps):
        t = k * DT
        f = [x(k) if callable(x) else x for x in (speed, gap, vl, present, accel)]
        s, g, v_l, pr, a = (np.broadcast_to(np.asarray(x), (n,)).copy() for x in f)
        m.step(t, s.astype(float), a.astype(float), g.astype(float), v_l.astype(float),
               pr.astype(bool))
        if k in alerts:
            m.alert(np.arange(n), t)
        rec["pedal"].append(m.pedal.copy())
        rec["gap"].append(m.perceived_gap.copy())
        rec["a_ref"].append(m.a_ref.copy())
        rec["state"].append(m.state.copy())
        rec["t"].append(t)
    return {k: np.array(v) for k, v in rec.items()}


def test_perception_delay_is_exactly_1_4_s(helpers):
    m = helpers.model(cls=(0, 1, 2))
    r = drive(m, 120, speed=15.0, gap=lambda k: 50.0 if k < 50 else 30.0, vl=15.0)
    changed = np.flatnonzero(r["gap"][:, 0] == 30.0)
    assert changed[0] == 64  # stepped at k = 50 (5.0 s), seen at k = 64 (6.4 s)
    assert np.all(r["gap"][:64] == 50.0)
    assert np.all(r["gap"][64:] == 30.0)
    assert np.all(r["a_ref"][63] == r["a_ref"][50])
    assert np.all(r["a_ref"][64] < r["a_ref"][63])
    assert m.delay_steps == 14
    assert m.reaction_time == pytest.approx(1.4)


def test_leader_appearance_is_delayed_and_sets_state(helpers):
    m = helpers.model()
    r = drive(m, 60, speed=15.0, gap=40.0, vl=15.0, present=lambda k: k >= 20)
    s = r["state"][:, 0]
    assert np.all(s[:34] == FREE_FLOW)
    assert np.all(s[34:] == FOLLOWING)


def sign_runs(p):
    """Lengths of the zero runs between a positive and a negative output (either order)."""
    runs, last_sign, zeros = [], 0, 0
    for x in p:
        if x == 0.0:
            zeros += 1
            continue
        s = 1 if x > 0 else -1
        if last_sign and s != last_sign:
            runs.append(zeros)
        last_sign, zeros = s, 0
    return runs


@pytest.mark.parametrize(("switch", "zeros"), [(0.2, 2), (0.5, 5), (0.0, 0)])
def test_pedal_switch_leaves_exact_gap(helpers, switch, zeros):
    # free road at 10 m/s: throttle; a stopped car appears 8 m ahead at 3 s: brake;
    # it vanishes at 8 s: back to the throttle
    m = helpers.model(params=DriverParams(perception_noise=False, distracted_fraction=0.0, pedal_switch_time=switch))
    r = drive(m, 200, speed=10.0, gap=8.0, vl=0.0, present=lambda k: 30 <= k < 80)
    p = r["pedal"][:, 0]
    assert p[20] > 0
    assert p[60] < 0
    assert p[180] > 0
    assert sign_runs(p) == [zeros, zeros]


FULL = DriverParams(perception_noise=False, distracted_fraction=0.0, alert_response="full")


def test_alert_brakes_exactly_1_3_s_later_from_the_throttle(helpers):
    m = helpers.model(params=FULL)
    r = drive(m, 200, speed=10.0, gap=np.inf, vl=0.0, present=False, alerts=(100,))
    p, s = r["pedal"][:, 0], r["state"][:, 0]
    assert np.all(p[90:111] > 0)  # throttle until 11.0 s
    assert p[111] == 0
    assert p[112] == 0
    assert p[113] == -1.0
    assert s[113] == EMERGENCY
    assert s[112] != EMERGENCY
    assert np.all(p[113:123] == -1.0)  # held 1 s (free road: exit after the minimum hold)


def test_alert_while_braking_keeps_normal_braking_until_1_3_s(helpers):
    m = helpers.model(params=FULL)
    # closed loop, 10 m/s towards a stopped car 60 m ahead: the driver starts braking by
    # itself at about 2.9 s; an alert at 3.2 s brings full braking at exactly 4.5 s
    v, a, gap, peds = np.array([10.0]), np.zeros(1), np.array([60.0]), []
    for k in range(60):
        ped = m.step(k * DT, v, a, gap, np.zeros(1), np.array([True]))
        if k == 32:
            m.alert(np.array([0]), k * DT)
        peds.append(ped[0])
        v, a = helpers.plant(ped, v, a)
        gap = gap - v * DT
    p = np.array(peds)
    assert np.all(p[33:45] < 0)
    assert np.all(p[33:45] > -0.9)
    assert np.all(p[45:55] == -1.0)


def test_emergency_exit_when_leader_stops_closing(helpers):
    # closing until 12.0 s, then the leader is faster; alert at 10.0 s (exit rule (b) alone)
    m = helpers.model(params=DriverParams(perception_noise=False, distracted_fraction=0.0,
                                          emergency_exit_comfortable=False,
                                          alert_response="full"))
    r = drive(m, 200, speed=12.0, gap=25.0, vl=lambda k: 8.0 if k < 120 else 14.0, alerts=(100,))
    s = r["state"][:, 0]
    # braking from 11.3 s; the opening is seen at 13.4 s: emergency ends there
    assert np.all(s[113:134] == EMERGENCY)
    assert s[134] != EMERGENCY
    assert r["pedal"][134, 0] > -1.0  # easing off the brake
    assert not m.alert_pending[0]
    assert np.isnan(m.emergency_since[0])


def test_graded_emergency_brakes_on_the_live_view_and_exits_when_both_views_are_safe(helpers):
    # the same scene with the graded response: the brake follows what the driver sees now
    # (the live need, ~0.5 m/s^2), but the emergency ends only when the 1.4 s old view agrees
    # (13.4 s, as with full braking), so IDM never takes over on a stale, rosier view
    m = helpers.model(params=DriverParams(perception_noise=False, distracted_fraction=0.0,
                                          emergency_exit_comfortable=False))
    r = drive(m, 200, speed=12.0, gap=25.0, vl=lambda k: 8.0 if k < 120 else 14.0, alerts=(100,))
    s = r["state"][:, 0]
    assert np.all(s[113:134] == EMERGENCY)
    assert s[134] != EMERGENCY
    # the driver was braking on its own (pedal near -1); the graded brake eases towards the
    # live need at brake_jerk (0.125 pedal a step with b_max 8)
    ped = r["pedal"][113:134, 0]
    assert np.all(ped <= 0) and np.all(ped > -1.0)
    np.testing.assert_allclose(np.diff(ped)[:5], 0.125)


def test_emergency_exit_when_stopped_and_minimum_hold(helpers):
    m = helpers.model(params=DriverParams(perception_noise=False, distracted_fraction=0.0,
                                          emergency_exit_comfortable=False))
    # closing forever, the car "stops" at 13.0 s: exit then (held since 11.3 s > 1 s)
    r = drive(m, 160, speed=lambda k: 12.0 if k < 130 else 0.0, gap=25.0, vl=8.0, alerts=(100,))
    s = r["state"][:, 0]
    assert np.all(s[113:130] == EMERGENCY)
    assert s[130] != EMERGENCY
    # an opening already visible at braking onset: held for emergency_min_duration (1 s) only
    m = helpers.model()
    r = drive(m, 160, speed=12.0, gap=25.0, vl=14.0, alerts=(100,))
    s = r["state"][:, 0]
    assert np.all(s[113:123] == EMERGENCY)
    assert s[123] != EMERGENCY


def test_free_road_emergency_ends_after_minimum_hold(helpers):
    m = helpers.model()
    r = drive(m, 200, speed=10.0, gap=np.inf, vl=0.0, present=False, alerts=(100,))
    s = r["state"][:, 0]
    assert np.all(s[113:123] == EMERGENCY)
    assert s[123] == FREE_FLOW


def test_repeated_alerts_keep_the_earliest_and_are_ignored_in_emergency(helpers):
    m = helpers.model()
    r = drive(m, 200, speed=12.0, gap=25.0, vl=8.0, alerts=(100, 105, 110, 115, 120, 125))
    s = r["state"][:, 0]
    assert s[112] != EMERGENCY
    assert s[113] == EMERGENCY
    assert not m.alert_pending[0]  # alerts at 11.5 s and later arrived during the emergency


def test_alert_ends_distraction(helpers):
    p = DriverParams(perception_noise=False, distracted_fraction=0.999)  # eyes off the road nearly all the time
    m = helpers.model(params=p)
    drive(m, 5, speed=10.0, gap=20.0, vl=10.0)
    assert m.distracted[0]
    m.alert(np.array([0]), 0.45)
    assert not m.distracted[0]
    assert m.alert_pending[0]
    assert m.alert_time[0] == 0.45
    p = DriverParams(perception_noise=False, distracted_fraction=0.999, alert_ends_distraction=False)
    m = helpers.model(params=p)
    drive(m, 5, speed=10.0, gap=20.0, vl=10.0)
    m.alert(np.array([True]), 0.45)
    assert m.distracted[0]
    assert m.alert_pending[0]


def test_field_of_view(helpers):
    m = helpers.model(cls=(1, 1, 1))
    r = drive(m, 20, speed=10.0, gap=np.array([100.0, 149.0, 151.0]), vl=10.0)
    assert list(r["state"][-1]) == [FOLLOWING, FOLLOWING, FREE_FLOW]
    # the old glance: a distracted driver sees distracted_range (5 m) ahead
    m = helpers.model(cls=(1, 1, 1), params=DriverParams(
        perception_noise=False, distracted_fraction=0.999, glance_model="free_flow"))
    r = drive(m, 20, speed=10.0, gap=np.array([4.0, 6.0, 100.0]), vl=10.0)
    assert m.distracted.all()
    assert list(r["state"][-1]) == [FOLLOWING, FREE_FLOW, FREE_FLOW]
    # NaN / inf gaps and absent leaders are free road
    m = helpers.model(cls=(1, 1, 1))
    r = drive(m, 20, speed=10.0, gap=np.array([np.nan, np.inf, 30.0]), vl=10.0,
              present=np.array([True, True, False]))
    assert list(r["state"][-1]) == [FREE_FLOW] * 3
    assert np.isfinite(r["pedal"]).all()


def test_reset_rows_gives_fresh_state(helpers):
    m = helpers.model(cls=(1, 1))
    drive(m, 150, speed=12.0, gap=25.0, vl=0.0, alerts=(100,))  # a standing car: braking on
    assert m.emergency.all()
    m.reset_rows(np.array([1]), 20.0)
    assert m.emergency[0]
    assert not m.emergency[1]
    assert m.pedal[1] == 0.0
    assert m.state[1] == FREE_FLOW
    assert m.foot[1] == 0
    assert m.a_ref[1] == pytest.approx(2.0 * (1 - (20 / 30) ** 4))
    r = drive(m, 1, speed=20.0, gap=60.0, vl=20.0, k0=150)
    assert r["gap"][0, 1] == 60.0  # history back-filled with the first new perception
    assert r["gap"][0, 0] == 25.0  # the other row keeps its 1.4 s old view
    assert m.pedal[1] != -1.0


@pytest.mark.parametrize(("cls", "tau"), [(0, 1.8), (1, 2.5), (2, 3.3)])
def test_closed_loop_settles_at_idm_equilibrium(helpers, cls, tau):
    m = helpers.model(cls=(cls,), tau=tau)
    v, a, gap, vl = np.array([20.0]), np.zeros(1), np.array([80.0]), 15.0
    for k in range(3000):
        ped = m.step(k * DT, v, a, gap, np.array([vl]), np.array([True]))
        v, a = helpers.plant(ped, v, a)
        gap = gap + (vl - v) * DT
        assert gap[0] > 0
        assert v[0] >= 0
    s_e = float(equilibrium_gap(vl, 30.0, tau, 2.0))
    assert gap[0] == pytest.approx(s_e, rel=0.01)
    assert v[0] == pytest.approx(vl, abs=0.02)
    assert m.state[0] == FOLLOWING
    assert m.pedal[0] > 0


@settings(max_examples=10, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_random_scenes_invariants_and_permutation(seed):
    rng = np.random.default_rng(seed)
    n, steps = 12, 250
    from cosim.driver.population import Population

    pop = Population(
        tau=rng.uniform(1.0, 4.0, n), cls=rng.integers(0, 3, n).astype(np.int8),
        alpha=rng.uniform(1.3, 2.7, n), beta=rng.uniform(1.3, 2.7, n),
        v0=rng.uniform(20, 35, n), s0=np.full(n, 2.0), delta=4.0,
    )
    perm = rng.permutation(n)
    pop_p = Population(pop.tau[perm], pop.cls[perm], pop.alpha[perm], pop.beta[perm],
                       pop.v0[perm], pop.s0[perm], 4.0)
    par = DriverParams(perception_noise=False, distracted_fraction=0.0)
    m = DriverModel(pop, par, DT, np.random.default_rng(0), 3.0, 8.0)
    mp = DriverModel(pop_p, par, DT, np.random.default_rng(0), 3.0, 8.0)
    outs = []
    for k in range(steps):
        speed = rng.uniform(0, 30, n)
        args = (speed, rng.normal(0, 2, n), rng.uniform(-1, 200, n),
                speed + rng.normal(0, 3, n), rng.random(n) > 0.1)
        ped = m.step(k * DT, *args).copy()
        ped_p = mp.step(k * DT, *(x[perm] for x in args))
        np.testing.assert_array_equal(ped_p, ped[perm])
        if k % 50 == 7:
            rows = rng.choice(n, 3, replace=False)
            m.alert(rows, k * DT)
            mp.alert(np.argsort(perm)[rows], k * DT)
        assert np.all(np.abs(ped) <= 1.0)
        assert np.isfinite(ped).all()
        outs.append(ped)
    for run in sign_runs_all(np.array(outs)):
        assert run >= 2  # every throttle <-> brake reversal passes 0.2 s at 0


def sign_runs_all(p):
    return [r for j in range(p.shape[1]) for r in sign_runs(p[:, j])]


def test_params_validation_and_toml_round_trip():
    p = DriverParams()
    assert from_dict(DriverParams, to_dict(p)) == p
    q = from_dict(DriverParams, {"reaction_time": 1.0, "fuzzy_aggressive": {
        "input_centers": [0.05, 0.1, 0.3]}})
    assert q.fuzzy_aggressive.input_centers == (0.05, 0.1, 0.3)
    assert q.reaction_time == 1.0
    with pytest.raises(ConfigError, match="driver.fuzzy_normal.input_centers"):
        from_dict(DriverParams, {"fuzzy_normal": {"input_centers": [0.5, 0.2, 0.9]}}, "driver")
    with pytest.raises(ConfigError, match="distracted_range"):
        DriverParams(distracted_range=200.0)
    with pytest.raises(ConfigError, match="unknown key"):
        from_dict(DriverParams, {"reaction_tim": 1.0})


def test_time_not_multiple_of_dt_warns_and_rounds(helpers):

    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        m = DriverModel(helpers.population([1]), DriverParams(), 0.3, np.random.default_rng(0),
                        3.0, 8.0)
    assert m.delay_steps == 5
    assert any("reaction_time" in str(x.message) for x in w)
    with pytest.raises(ValueError, match="dt"):
        DriverModel(helpers.population([1]), DriverParams(), 0.0, np.random.default_rng(0), 3, 8)


def test_standstill_hold_and_start_up_delay(helpers):
    # stopped 10 m behind a stopped car; the leader pulls away (1 m/s) at 5.0 s
    m = helpers.model()
    r = drive(m, 100, speed=0.0, gap=10.0, vl=lambda k: 0.0 if k < 50 else 1.0)
    p = r["pedal"][:, 0]
    assert np.all(r["a_ref"][:64, 0] <= 0.0)
    assert np.all(p[:64] <= 0.0)
    assert r["a_ref"][64, 0] > 0.0  # seen 1.4 s later
    m = helpers.model(params=DriverParams(perception_noise=False, distracted_fraction=0.0, standstill_hold=False))
    r = drive(m, 30, speed=0.0, gap=10.0, vl=0.0)
    assert np.all(r["a_ref"][:, 0] > 0.0)  # plain IDM creeps up towards s0


def test_delay_own_speed_switch(helpers):
    # own speed drops from 15 to 5 m/s at 5.0 s on a free road
    for delayed, first in ((True, 64), (False, 50)):
        m = helpers.model(params=DriverParams(perception_noise=False, distracted_fraction=0.0, delay_own_speed=delayed))
        r = drive(m, 80, speed=lambda k: 15.0 if k < 50 else 5.0, gap=np.inf, vl=0.0,
                  present=False)
        a = r["a_ref"][:, 0]
        assert np.flatnonzero(a != a[0])[0] == first


def test_emergency_ends_once_comfortable_braking_suffices(helpers):
    # closing at 4 m/s with 25 m to go: after the 1 s minimum hold, stopping needs
    # 4^2 / (2 (25 - 2 - 4 * 1.4)) = 0.46 m/s^2 < beta: exit rule (c) hands over to IDM
    m = helpers.model()
    r = drive(m, 200, speed=12.0, gap=25.0, vl=8.0, alerts=(100,))
    s = r["state"][:, 0]
    assert np.all(s[113:123] == EMERGENCY)
    assert s[123] != EMERGENCY
    # a hard case keeps braking: closing at 12 m/s, 25 m to go
    m = helpers.model()
    r = drive(m, 200, speed=12.0, gap=25.0, vl=0.0, alerts=(100,))
    assert np.all(r["state"][113:200, 0] == EMERGENCY)


def test_glance_holds_the_pedal_and_the_remembered_leader(helpers):
    """glance_model = "hold": looking away, the foot stays where it was and the delayed view
    carries the last seen leader; no looming inside 40 m, so the eyes stay off."""
    m = helpers.model(cls=(1,), params=DriverParams(perception_noise=False,
                                                    distracted_fraction=0.0))
    # following a steady leader 30 m ahead, closing slowly (0.5 m/s: inverse TTC 0.017 /s)
    drive(m, 100, speed=12.0, gap=30.0, vl=11.5)
    m.distract(np.array([0]), 100 * DT, 3.0)
    r = drive(m, 30, speed=12.0, gap=lambda k: 30.0 - 0.05 * (k - 100), vl=11.5, k0=100)
    ped = r["pedal"][:, 0]
    assert np.all(ped == ped[0])  # held for the whole 3 s glance
    assert m.distracted[0]
    # the view the driver acts on is 1.4 s old and, from 1.4 s into the glance, the remembered
    # leader: the gap shrinks with the closing speed it had when last seen
    g = r["gap"][:, 0]
    assert np.all(np.isfinite(g)) and np.all(np.diff(g[15:]) < 0)
    assert r["state"][-1, 0] == FOLLOWING


def test_strong_looming_in_the_periphery_catches_the_eyes(helpers):
    m = helpers.model(cls=(1,), params=DriverParams(perception_noise=False,
                                                    distracted_fraction=0.0))
    drive(m, 100, speed=12.0, gap=30.0, vl=12.0)
    m.distract(np.array([0]), 100 * DT, 5.0)
    # the leader brakes: closing 8 m/s at 30 m is an inverse TTC of 0.27 /s > 0.25
    r = drive(m, 30, speed=12.0, gap=lambda k: 30.0 - 0.8 * (k - 100), vl=4.0, k0=100)
    assert m.attention.captured[0] and m.attention.distracted[0]  # episode cut short
    ped = r["pedal"][:, 0]
    assert not np.all(ped == ped[0])  # the foot moves again (braking 1.4 s later)
    assert ped[-1] < 0
    # the same scene with the old glance model: free road while distracted, no capture
    m2 = helpers.model(cls=(1,), params=DriverParams(
        perception_noise=False, distracted_fraction=0.0, glance_model="free_flow"))
    drive(m2, 100, speed=12.0, gap=30.0, vl=12.0)
    m2.distract(np.array([0]), 100 * DT, 5.0)
    r2 = drive(m2, 30, speed=12.0, gap=lambda k: 30.0 - 0.8 * (k - 100), vl=4.0, k0=100)
    assert not m2.attention.captured[0]
    assert r2["state"][-1, 0] == FREE_FLOW


def test_equal_gain_scales_the_throttle_by_its_acceleration_per_unit(helpers):
    """On the throttle the pedal rate is multiplied by b_max / G(v): a car whose throttle gives
    half the acceleration per unit moves its pedal twice as fast (same jerk)."""
    pop = helpers.population([1])
    par = DriverParams(perception_noise=False, distracted_fraction=0.0)
    peds = []
    for gain in (4.0, 2.0):
        m = DriverModel(pop, par, DT, np.random.default_rng(0), 3.0, 8.0,
                        throttle_gain=(np.array([0.0, 100.0]), np.array([gain, gain])))
        r = drive(m, 3, speed=10.0, gap=np.inf, vl=10.0)  # free road: throttle up
        peds.append(r["pedal"][:, 0])
    assert np.all(peds[0] > 0)
    np.testing.assert_allclose(peds[1][0], 2.0 * peds[0][0])
