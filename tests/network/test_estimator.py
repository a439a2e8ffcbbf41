from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from cosim.network import extrapolate


def test_circle_stays_on_circle_constant_speed_and_acceleration():
    r, v = 318.0, 15.0
    th0 = np.linspace(0, 2 * np.pi, 7, endpoint=False)
    x, y = r * np.cos(th0), r * np.sin(th0)
    for cs, a in ((True, 0.0), (False, 0.0), (False, -2.0), (False, 1.0)):
        acc = np.full(7, a)
        s = extrapolate(x, y, np.full(7, v), acc, th0 + np.pi / 2, np.full(7, v / r), 3.0,
                        constant_speed=cs, max_curvature=0.2)
        assert np.allclose(np.hypot(s.x, s.y), r, atol=1e-9)
        arc = v * 3.0 + (0.0 if cs else 0.5 * a * 9.0)
        assert np.allclose(np.unwrap(np.arctan2(s.y, s.x) - th0), arc / r, atol=1e-12)
        assert np.allclose(s.heading, th0 + np.pi / 2 + arc / r)


def test_braking_to_stop_closed_form():
    s = extrapolate(np.zeros(3), np.zeros(3), np.full(3, 20.0), np.full(3, -4.0), np.zeros(3),
                    np.zeros(3), np.array([1.0, 5.0, 9.0]))
    assert np.allclose(s.x, [18.0, 50.0, 50.0])
    assert np.allclose(s.speed, [16.0, 0.0, 0.0])
    assert np.allclose(s.accel, [-4.0, 0.0, 0.0])


def test_constant_speed_ignores_acceleration():
    s = extrapolate(np.zeros(1), np.zeros(1), np.full(1, 20.0), np.full(1, -4.0),
                    np.full(1, np.pi / 2), np.zeros(1), 2.0, constant_speed=True)
    assert np.allclose([s.x[0], s.y[0], s.speed[0]], [0.0, 40.0, 20.0])


def test_standstill_start_moves_forward():
    s = extrapolate(np.zeros(1), np.zeros(1), np.zeros(1), np.full(1, 2.0), np.zeros(1),
                    np.zeros(1), 1.0)
    assert np.allclose([s.x[0], s.speed[0]], [1.0, 2.0])


# (speed, accel, heading, yaw rate) with a physical yaw rate: curvature |w / v| <= 0.2 1/m
state = st.tuples(
    st.floats(0.0, 40.0), st.floats(-9.0, 4.0), st.floats(-np.pi, np.pi), st.floats(-0.2, 0.2)
).map(lambda s: (s[0], s[1], s[2], s[3] * s[0]))


@settings(max_examples=200, deadline=None)
@given(state, st.floats(0.0, 3.0), st.floats(0.0, 3.0))
def test_extrapolation_composes(s0, d1, d2):
    v, a, h, w = s0
    args = (np.zeros(1), np.zeros(1), np.full(1, v), np.full(1, a), np.full(1, h), np.full(1, w))
    once = extrapolate(*args, d1 + d2)
    twice = extrapolate(*extrapolate(*args, d1), d2)
    assert np.allclose(once.x, twice.x, atol=1e-7)
    assert np.allclose(once.y, twice.y, atol=1e-7)
    assert np.allclose(once.speed, twice.speed, atol=1e-9)
    assert once.speed[0] >= 0.0


@settings(max_examples=50, deadline=None)
@given(st.lists(state, min_size=1, max_size=8), st.floats(0.0, 3.0))
def test_vector_equals_scalar(rows, dt):
    arr = np.array(rows)
    z = np.zeros(len(rows))
    vec = extrapolate(z, z, arr[:, 0], arr[:, 1], arr[:, 2], arr[:, 3], dt)
    for i, (v, a, h, w) in enumerate(rows):
        one = extrapolate(np.zeros(1), np.zeros(1), np.full(1, v), np.full(1, a), np.full(1, h),
                          np.full(1, w), dt)
        for f in range(6):
            assert np.isclose(vec[f][i], one[f][0], rtol=1e-12, atol=1e-12)
