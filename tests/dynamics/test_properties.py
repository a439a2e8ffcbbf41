"""Hypothesis properties: speed never negative, vectorised == scalar reference, permutation."""

import dynamics_reference as reference
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from cosim.dynamics import VehicleParams, init_state, step

PARAMS = VehicleParams()
LOW_MU = VehicleParams(friction_mu=0.2, max_brake_torque=400.0)
DT = 0.1

pedal_values = st.floats(-1.5, 1.5, allow_nan=False)  # out-of-range pedals are clipped
speeds = st.floats(0.0, 70.0, allow_nan=False)
grades = st.floats(-0.15, 0.15, allow_nan=False)


@st.composite
def fleets(draw, max_n=12, max_steps=25):
    n = draw(st.integers(1, max_n))
    steps = draw(st.integers(1, max_steps))
    v0 = draw(arrays(float, n, elements=speeds))
    pedal = draw(arrays(float, (steps, n), elements=pedal_values))
    grade = draw(st.one_of(grades, arrays(float, n, elements=grades)))
    substeps = draw(st.integers(1, 4))
    params = draw(st.sampled_from([PARAMS, LOW_MU]))
    return v0, pedal, grade, substeps, params


@settings(max_examples=150, deadline=None)
@given(fleets())
def test_speed_never_negative_and_state_stays_valid(case):
    v0, pedal, grade, substeps, p = case
    s = init_state(v0.size, v0, p)
    for row in pedal:
        s = step(s, row, DT, p, grade=grade, substeps=substeps, out=s)
        assert np.all(s.speed >= 0.0)
        assert np.all(np.isfinite(s.speed))
        assert np.all(np.isfinite(s.accel))
        assert np.all((s.gear >= 1) & (s.gear <= p.n_gears))
        assert np.all(s.rpm >= p.idle_rpm)
        # the realised acceleration stays within the tyre limits plus gravity along the grade
        g_slope = 9.80665 * np.abs(grade)  # >= g sin(theta)
        assert np.all(s.accel <= p.friction_mu * p.driven_axle_load * 9.80665 + g_slope + 1e-9)
        drag = 0.5 * p.air_density * p.drag_area / p.mass * 80.0**2
        assert np.all(s.accel >= -(p.friction_mu + p.rolling_resistance) * 9.80665 - g_slope - drag)


@settings(max_examples=150, deadline=None)
@given(fleets(max_n=6, max_steps=15))
def test_vectorised_step_equals_scalar_reference(case):
    v0, pedal, grade, substeps, p = case
    n = v0.size
    s = init_state(n, v0, p)
    ref = [(float(s.speed[i]), 0.0, int(s.gear[i]), float(s.rpm[i])) for i in range(n)]
    grade_i = np.broadcast_to(grade, (n,))
    for row in pedal:
        s = step(s, row, DT, p, grade=grade, substeps=substeps)
        ref = [reference.step(ref[i][0], ref[i][2], float(row[i]), DT, p, float(grade_i[i]),
                              substeps) for i in range(n)]
        np.testing.assert_array_equal(s.gear, [r[2] for r in ref])
        np.testing.assert_allclose(s.speed, [r[0] for r in ref], rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(s.accel, [r[1] for r in ref], rtol=1e-9, atol=1e-8)
        np.testing.assert_allclose(s.rpm, [r[3] for r in ref], rtol=1e-9, atol=1e-6)


@settings(max_examples=100, deadline=None)
@given(fleets(max_n=20, max_steps=10), st.randoms(use_true_random=False))
def test_permuting_vehicles_permutes_outputs(case, rnd):
    v0, pedal, grade, substeps, p = case
    n = v0.size
    perm = np.array(rnd.sample(range(n), n))
    grade_p = grade[perm] if np.ndim(grade) else grade
    a = init_state(n, v0, p)
    b = init_state(n, v0[perm], p)
    for row in pedal:
        a = step(a, row, DT, p, grade=grade, substeps=substeps)
        b = step(b, row[perm], DT, p, grade=grade_p, substeps=substeps)
        for name in ("speed", "accel", "gear", "rpm"):
            np.testing.assert_array_equal(getattr(a, name)[perm], getattr(b, name))
