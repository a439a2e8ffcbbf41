"""Known-answer tests of the longitudinal model (closed forms computed here from the parameters)."""

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from cosim.dynamics import (
    GRAVITY,
    VehicleParams,
    acceleration,
    init_state,
    max_acceleration,
    max_deceleration,
    reset,
    simulate,
    step,
)

DT = 0.1


def run_until_stopped(params, v0, dt=DT, max_steps=2000):
    rec = simulate(-np.ones(max_steps), dt, params, speed0=v0)
    speed = rec["speed"][:, 0]
    stopped = np.flatnonzero(speed == 0.0)
    assert stopped.size, "the car never stopped"
    return rec, stopped[0]


def test_full_brake_distance_from_25_m_s_dry_road(params):
    p = params
    v0 = 25.0
    a_friction = p.friction_mu * GRAVITY
    a_brake = p.braked_wheels * p.max_brake_torque / (p.wheel_radius * p.mass * p.rotating_mass_factor)
    a_expected = min(a_friction, a_brake)
    assert a_friction < a_brake  # 1500 N*m per wheel: the tyres, not the brakes, limit
    rec, i_stop = run_until_stopped(p, v0)
    distance = rec["distance"][i_stop, 0]
    expected = v0**2 / (2.0 * a_expected)
    assert distance == pytest.approx(expected, rel=0.05)
    # resistances only add: the car stops a little shorter, never longer
    assert distance <= expected
    # once stopped it stays stopped, with zero acceleration
    assert np.all(rec["speed"][i_stop:, 0] == 0.0)
    assert np.all(rec["accel"][i_stop + 1:, 0] == 0.0)


@pytest.mark.parametrize(
    ("kwargs", "limit", "rel"),
    [
        ({}, "friction", 0.005),
        ({"friction_mu": 0.3}, "friction", 0.005),  # wet / snowy road
        # weak brakes: brake-torque limited; engine braking (not in the closed form) shortens it
        ({"max_brake_torque": 300.0}, "brake", 0.05),
    ],
)
def test_braking_distance_with_drag_closed_form(kwargs, limit, rel):
    """v dv/dx = -(a0 + c v^2) gives x = ln(1 + c v0^2 / a0) / (2 c)."""
    p = VehicleParams(**kwargs)
    v0 = 25.0
    m, delta = p.mass, p.rotating_mass_factor
    f_brake = p.braked_wheels * p.max_brake_torque / p.wheel_radius
    friction_limited = p.friction_mu * GRAVITY < f_brake / (m * delta)
    assert friction_limited == (limit == "friction")
    eff = m if friction_limited else m * delta  # slipping tyres: the driveline inertia drops out
    f0 = (p.friction_mu * m * GRAVITY if friction_limited else f_brake) + p.rolling_resistance * m * GRAVITY
    a0 = f0 / eff
    c = 0.5 * p.air_density * p.drag_area / eff
    expected = math.log(1 + c * v0**2 / a0) / (2 * c)
    rec, i_stop = run_until_stopped(p, v0)
    distance = rec["distance"][i_stop, 0]
    assert distance == pytest.approx(expected, rel=rel)
    assert distance <= expected * 1.001


def test_full_brake_deceleration_is_friction_limit_plus_resistances(params):
    v = np.array([0.0, 10.0, 25.0])
    a = acceleration(v, np.array([1, 3, 5]), -np.ones(3), params)
    resist = (params.rolling_resistance * GRAVITY
              + 0.5 * params.air_density * params.drag_area * v**2 / params.mass)
    np.testing.assert_allclose(-a, params.friction_mu * GRAVITY + resist, rtol=1e-12)
    assert max_deceleration(params) == pytest.approx(
        params.friction_mu * GRAVITY + params.rolling_resistance * GRAVITY)


def full_drive_force(v, gear, p):
    """Full-throttle wheel force, N, from the parameters (rpm not below the launch speed)."""
    i = p.gear_ratios[gear - 1] * p.final_drive
    rpm = max(v * i / p.wheel_radius * 60 / (2 * math.pi), p.launch_rpm)
    return np.interp(rpm, p.engine_rpm, p.engine_torque) * i * p.driveline_efficiency / p.wheel_radius


def resistance(v, p):
    return p.mass * GRAVITY * p.rolling_resistance + 0.5 * p.air_density * p.drag_area * v * v


def analytic_top_speed(p):
    """Highest speed where the full-throttle drive force of some gear equals the resistances."""
    best = 0.0
    for g in range(1, p.n_gears + 1):
        i = p.gear_ratios[g - 1] * p.final_drive
        v_red = p.engine_rpm[-1] / (i / p.wheel_radius * 60 / (2 * math.pi))
        excess = lambda v, g=g: full_drive_force(v, g, p) - resistance(v, p)  # noqa: E731
        if excess(1.0) > 0 > excess(v_red):
            best = max(best, brentq(excess, 1.0, v_red, xtol=1e-9))
    return best


def test_full_throttle_0_100_and_top_speed(params):
    rec = simulate(np.ones(4000), DT, params)
    t, v = rec["t"], rec["speed"][:, 0]
    j = np.flatnonzero(v >= 100 / 3.6)[0]
    t100 = t[j - 1] + (100 / 3.6 - v[j - 1]) / (v[j] - v[j - 1]) * DT
    assert 6.0 <= t100 <= 14.0
    v_top = analytic_top_speed(params)
    assert 40.0 < v_top < 80.0
    assert v[-1] == pytest.approx(v_top, rel=0.03)
    # and it has settled there: speed no longer rises
    assert v[-1] - v[-100] < 0.01 * v_top
    # the gearbox shifts up through the gears, never beyond the redline by more than the cut band
    gears = rec["gear"][:, 0]
    assert np.all(np.diff(gears) >= 0)
    assert gears.max() >= 4
    assert rec["rpm"].max() <= params.redline_rpm * 1.01


def test_low_friction_launch_is_traction_limited():
    p = VehicleParams(friction_mu=0.1)  # ice
    a = acceleration(np.array([0.0, 1.0]), np.array([1, 1]), np.ones(2), p)
    expected = p.friction_mu * p.driven_axle_load * GRAVITY - p.rolling_resistance * GRAVITY
    np.testing.assert_allclose(a[0], expected, rtol=1e-12)
    assert max_acceleration(p) < p.friction_mu * GRAVITY


def test_max_acceleration_bounds_a_full_throttle_run(params):
    a_max = max_acceleration(params)
    assert 0 < a_max <= params.friction_mu * params.driven_axle_load * GRAVITY
    rec = simulate(np.ones(300), DT, params)
    assert rec["accel"].max() <= a_max + 1e-9
    assert rec["accel"].max() > 0.9 * a_max


def test_coasting_deceleration_is_resistances_and_engine_braking(params):
    p = params
    v = np.array([2.0, 8.0, 15.0, 25.0, 35.0, 50.0])
    state = init_state(v.size, v, p)
    new = step(state, np.zeros(v.size), 1e-3, p, substeps=1)
    gear = new.gear
    i = np.array(p.gear_ratios)[gear - 1] * p.final_drive
    rpm = v * i / p.wheel_radius * 60 / (2 * math.pi)
    t_drag = np.interp(np.maximum(rpm, p.engine_rpm[0]), p.engine_rpm, p.engine_drag_torque)
    f_engine = t_drag * i * p.driveline_efficiency / p.wheel_radius
    f_res = resistance(v, p)
    expected = -(f_res + f_engine) / (p.mass * p.rotating_mass_factor)
    np.testing.assert_allclose(new.accel, expected, rtol=1e-9)
    # engine braking is really there above idle (the slowest car is below the coupling speed)
    assert np.all(f_engine[1:] > 0)
    assert np.all(new.accel[1:] < -f_res[1:] / (p.mass * p.rotating_mass_factor))
    # a plausible size: 0.2-1.0 m/s^2 at highway speed in gear
    assert 0.2 < -new.accel[3] < 1.0


def test_released_pedal_at_rest_neither_creeps_nor_rolls_back(params):
    state = init_state(3, 0.0, params)
    for _ in range(20):
        state = step(state, np.array([0.0, -1.0, -0.3]), DT, params)
    assert np.all(state.speed == 0.0)
    assert np.all(state.accel == 0.0)
    assert np.all(state.gear == 1)
    assert np.all(state.rpm == params.idle_rpm)


def test_grade(params):
    # uphill from rest with the pedal released: it stays (no rolling backwards)
    s = init_state(1, 0.0, params)
    s = step(s, np.zeros(1), DT, params, grade=0.1)
    assert s.speed[0] == 0.0
    # downhill with the pedal released it rolls forward
    s = step(init_state(1, 0.0, params), np.zeros(1), DT, params, grade=-0.1)
    assert s.speed[0] > 0.0
    # a grade costs g sin(theta) / delta while the tyres grip; per-vehicle grades work
    v = np.full(2, 20.0)
    g = np.array([0.0, 0.05])
    a = acceleration(v, np.array([4, 4]), np.full(2, 0.5), params, grade=g)
    cos = 1 / math.sqrt(1 + 0.05**2)
    d_expected = GRAVITY * (0.05 * cos + params.rolling_resistance * (cos - 1)) / params.rotating_mass_factor
    assert a[0] - a[1] == pytest.approx(d_expected, rel=1e-9)


def test_init_state_picks_a_gear_inside_the_shift_band(params):
    v = np.linspace(0.0, 60.0, 61)
    s = init_state(v.size, v, params)
    assert s.gear.dtype == np.int64
    assert s.gear[0] == 1
    assert np.all(np.diff(s.gear) >= 0)
    ratios = np.array(params.gear_ratios)
    per_mps = params.final_drive / params.wheel_radius * 60 / (2 * math.pi)  # rpm per (m/s) per ratio
    wheel_rpm = v * ratios[s.gear - 1] * per_mps
    up_gear = s.gear > 1
    assert up_gear.any()
    assert np.all(wheel_rpm[up_gear] >= params.downshift_rpm_light)
    np.testing.assert_allclose(s.rpm, np.maximum(wheel_rpm, params.idle_rpm), rtol=1e-12)
    # it is the highest such gear: one gear up would fall below the downshift line
    below_top = s.gear < params.n_gears
    assert below_top.any()
    next_rpm = v * ratios[np.minimum(s.gear, params.n_gears - 1)] * per_mps
    assert np.all(next_rpm[below_top] < params.downshift_rpm_light)
    moving = v > 0
    # a coasting step keeps the gear the init picked
    new = step(s, np.zeros(v.size), DT, params)
    np.testing.assert_array_equal(new.gear[moving], s.gear[moving])
    assert init_state(4, 10.0, params).speed.shape == (4,)
    with pytest.raises(ValueError, match="speed"):
        init_state(2, -1.0, params)


def test_kick_down_and_no_upshift_while_braking(params):
    s = init_state(1, 20.0, params)  # coasting gear at 20 m/s
    g0 = s.gear[0]
    assert step(s, np.ones(1), DT, params).gear[0] == g0 - 1  # full throttle: kick-down
    s3 = init_state(1, 20.0, params)
    s3.gear[:] = 3  # 3rd gear at 20 m/s: above the closed-throttle upshift line
    assert step(s3, np.zeros(1), DT, params).gear[0] == 4  # lifted foot: upshift
    assert step(s3, -0.5 * np.ones(1), DT, params).gear[0] == 3  # braking: no upshift


def test_substeps_converge(params):
    pedal = np.concatenate([np.ones(150), np.full(50, 0.2), -np.ones(60)])
    coarse = simulate(pedal, DT, params, substeps=1)
    fine = simulate(pedal, DT, params, substeps=20)
    np.testing.assert_allclose(coarse["speed"], fine["speed"], atol=0.05 * 25)
    assert np.abs(coarse["speed"] - fine["speed"]).max() < 0.3  # m/s
    # default sub-steps follow max_substep
    s = init_state(1, 10.0, params)
    np.testing.assert_array_equal(step(s, np.ones(1), DT, params).speed,
                                  step(s, np.ones(1), DT, params, substeps=2).speed)


def test_out_in_place_matches_fresh_and_input_untouched(params):
    rng = np.random.default_rng(3)
    s = init_state(50, rng.uniform(0, 40, 50), params)
    before = s.copy()
    pedal = rng.uniform(-1, 1, 50)
    fresh = step(s, pedal, DT, params)
    for name in ("speed", "accel", "gear", "rpm"):
        np.testing.assert_array_equal(getattr(s, name), getattr(before, name))
    other = init_state(50, 0.0, params)
    assert step(s, pedal, DT, params, out=other) is other
    same = step(s, pedal, DT, params, out=s)
    assert same is s
    for name in ("speed", "accel", "gear", "rpm"):
        np.testing.assert_array_equal(getattr(fresh, name), getattr(s, name))
        np.testing.assert_array_equal(getattr(fresh, name), getattr(other, name))


def test_pedal_is_clipped(params):
    s = init_state(2, 10.0, params)
    a = step(s, np.array([5.0, -5.0]), DT, params)
    b = step(s, np.array([1.0, -1.0]), DT, params)
    np.testing.assert_array_equal(a.speed, b.speed)


def test_bad_arguments(params):
    s = init_state(1, 1.0, params)
    with pytest.raises(ValueError, match="dt"):
        step(s, np.zeros(1), 0.0, params)
    with pytest.raises(ValueError, match="substeps"):
        step(s, np.zeros(1), DT, params, substeps=0)


def test_reset_rows(params):
    s = init_state(5, 30.0, params)
    s = step(s, np.ones(5), DT, params)
    reset(s, np.array([1, 3]), np.array([0.0, 12.0]), params)
    fresh = init_state(2, np.array([0.0, 12.0]), params)
    np.testing.assert_array_equal(s.speed[[1, 3]], fresh.speed)
    np.testing.assert_array_equal(s.gear[[1, 3]], fresh.gear)
    np.testing.assert_array_equal(s.rpm[[1, 3]], fresh.rpm)
    assert np.all(s.accel[[1, 3]] == 0.0)
    assert np.all(s.accel[[0, 2, 4]] > 0.0)
    mask = np.zeros(5, bool)
    mask[0] = True
    reset(s, mask, 5.0, params)
    assert s.speed[0] == 5.0
