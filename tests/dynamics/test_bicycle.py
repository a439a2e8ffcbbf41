import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cosim.dynamics import (
    VehicleParams,
    lateral_acceleration,
    polyline_curvature,
    steering_angle,
    update_heading,
    wrap_angle,
    yaw_rate,
)


def ring(radius, m=400, clockwise=False):
    phi = np.linspace(0.0, 2 * np.pi, m, endpoint=False)
    if clockwise:
        phi = -phi
    return radius * np.cos(phi), radius * np.sin(phi)


@pytest.mark.parametrize("radius", [20.0, 318.3, 1000.0])
def test_yaw_rate_on_a_ring_is_v_over_r(radius):
    x, y = ring(radius)
    kappa = polyline_curvature(x, y)
    np.testing.assert_allclose(kappa, 1.0 / radius, rtol=1e-9)
    v = np.array([0.0, 5.0, 13.9, 30.0])
    np.testing.assert_allclose(yaw_rate(v, np.full(4, kappa[7])), v / radius, rtol=1e-9)
    np.testing.assert_allclose(lateral_acceleration(v, 1.0 / radius), v**2 / radius)


def test_clockwise_ring_and_straight_line():
    x, y = ring(50.0, clockwise=True)
    np.testing.assert_allclose(polyline_curvature(x, y), -1 / 50.0, rtol=1e-9)
    s = np.linspace(0, 100, 11)
    np.testing.assert_allclose(polyline_curvature(s, 2 * s + 1), 0.0, atol=1e-15)
    assert polyline_curvature([0.0, 1.0], [0.0, 0.0]).tolist() == [0.0, 0.0]
    # repeated vertices do not produce NaN
    assert np.all(np.isfinite(polyline_curvature([0, 0, 1, 2], [0, 0, 0, 1.0])))


def test_steering_angle_kinematic_bicycle():
    p = VehicleParams()
    kappa = np.array([0.0, 1 / 50.0, -1 / 50.0, 1 / 5.0])
    delta = steering_angle(kappa, p.wheelbase)
    np.testing.assert_allclose(delta, np.arctan(p.wheelbase * kappa))
    assert delta[1] == pytest.approx(math.atan(2.7 / 50.0))
    assert delta[2] == -delta[1]
    # the bicycle model's own yaw rate v tan(delta) / L equals v * kappa
    v = 12.0
    np.testing.assert_allclose(v * np.tan(delta) / p.wheelbase, yaw_rate(v, kappa), rtol=1e-12)


def test_heading_after_a_full_lap_returns_and_tracks_the_tangent():
    radius, v, dt = 318.3, 15.0, 0.1
    steps = round(2 * np.pi * radius / v / dt)
    lap_time = 2 * np.pi * radius / v
    heading = np.array([np.pi / 2])  # at (R, 0), driving counter-clockwise: heading north
    for _ in range(steps):
        update_heading(heading, np.array([v]), np.array([1 / radius]), dt, out=heading)
        assert -np.pi <= heading[0] < np.pi
    expected = wrap_angle(np.array([np.pi / 2 + v / radius * steps * dt]))
    assert heading[0] == pytest.approx(expected[0], abs=1e-9)
    assert abs(steps * dt - lap_time) < dt  # one lap, so the heading is back to north
    assert heading[0] == pytest.approx(np.pi / 2, abs=v / radius * dt)


@settings(max_examples=100, deadline=None)
@given(st.floats(-1e3, 1e3, allow_nan=False))
def test_wrap_angle_range_and_equivalence(a):
    w = wrap_angle(np.array([a]))[0]
    assert -np.pi <= w < np.pi + 1e-12
    assert math.isclose(math.cos(w), math.cos(a), abs_tol=1e-9)
    assert math.isclose(math.sin(w), math.sin(a), abs_tol=1e-9)
