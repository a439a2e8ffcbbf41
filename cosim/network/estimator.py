"""Motion extrapolation of a vehicle from its last known state (pure numpy kernel).

Used twice: by a sender to fill a BSM at its own send time from the truth of the last SUMO step,
and by a receiver to estimate a tracked vehicle between receptions (MODEL.md section 6).

Model (our choices, documented for the README):

- Longitudinal: constant acceleration along the path, speed clamped at 0: a braking vehicle that
  reaches standstill stays there (its acceleration is then reported as 0). The option
  ``constant_speed`` keeps the speed and ignores the acceleration for the motion; the reported
  acceleration is then the last one received.
- Lateral: constant path curvature kappa = yaw_rate / speed (|kappa| <= ``max_curvature``;
  kappa = 0 at standstill). At constant speed this is the constant-turn-rate model; under
  acceleration the yaw rate scales with speed (kappa * v) as on a fixed road curve, so on a ring
  of radius R (yaw rate v / R) the estimate stays exactly on the circle whatever the speed
  profile. The position moves along the arc: chord = s * sin(kappa s / 2) / (kappa s / 2) in the
  direction heading + kappa s / 2, with s the travelled arc length.
- Negative ``dt`` (a query before the message time) extrapolates backward with the same
  formulas (no clamping), which is only meaningful for short spans.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

_TINY = 1e-300


class MotionState(NamedTuple):
    """Extrapolated kinematic state, each (m,) float64, SI (m, m/s, m/s^2, rad, rad/s)."""

    x: np.ndarray
    y: np.ndarray
    speed: np.ndarray
    accel: np.ndarray
    heading: np.ndarray
    yaw_rate: np.ndarray


class TrackEstimate(NamedTuple):
    """What a host knows of a target, (m,) arrays, SI; NaN where not ``valid``."""

    x: np.ndarray
    """m, estimated reference-point (front bumper) position"""
    y: np.ndarray
    speed: np.ndarray
    """m/s"""
    accel: np.ndarray
    """m/s^2 (last reported; 0 once the constant-acceleration estimate has come to a stop)"""
    heading: np.ndarray
    """rad, from +x counter-clockwise"""
    yaw_rate: np.ndarray
    """rad/s"""
    length: np.ndarray
    """m, the target's length from its BSM"""
    age: np.ndarray
    """s since the last message received from the target (inf if nothing ever heard)"""
    valid: np.ndarray
    """bool: tracked and not stale"""


def extrapolate(
    x: np.ndarray,
    y: np.ndarray,
    speed: np.ndarray,
    accel: np.ndarray,
    heading: np.ndarray,
    yaw_rate: np.ndarray,
    dt: np.ndarray | float,
    *,
    constant_speed: bool = False,
    max_curvature: float = 0.2,
) -> MotionState:
    """State after ``dt`` seconds of constant acceleration (or speed) and constant curvature.

    Parameters
    ----------
    x, y : (m,) float, m
        Position (any fixed reference point of the vehicle, e.g. the front bumper).
    speed : (m,) float, m/s
        Speed, >= 0.
    accel : (m,) float, m/s^2
        Longitudinal acceleration (negative when braking).
    heading : (m,) float, rad
        Direction of travel, from +x counter-clockwise.
    yaw_rate : (m,) float, rad/s
        Counter-clockwise positive.
    dt : float or (m,) float, s
        Extrapolation time.
    constant_speed : bool
        Keep the speed constant (ignore ``accel`` for the motion).
    max_curvature : float, 1/m
        Bound on |yaw_rate / speed|.

    Returns
    -------
    MotionState
        x, y, speed, accel, heading, yaw_rate after ``dt``, each (m,) float64.
    """
    speed = np.asarray(speed, dtype=np.float64)
    accel = np.asarray(accel, dtype=np.float64)
    dt = np.asarray(dt, dtype=np.float64)
    if constant_speed:
        v_end = speed + 0.0 * dt
        s = speed * dt
        a_out = accel + 0.0 * dt
    else:
        v_lin = accel * dt
        v_lin += speed
        stopped = v_lin <= 0.0
        stopped &= accel <= 0.0
        v_end = np.maximum(v_lin, 0.0)
        # arc length: trapezoid while moving, v^2 / (2 |a|) once stopped (there a < 0 or v = 0)
        s_move = speed + v_end
        s_move *= 0.5 * dt
        s_stop = speed * speed
        s_stop /= np.maximum(-2.0 * accel, _TINY)
        s = np.where(stopped, s_stop, s_move)
        a_out = np.where(stopped, 0.0, accel)
    kappa = np.divide(yaw_rate, speed, out=np.zeros(speed.shape), where=speed > 0.0)
    np.minimum(kappa, max_curvature, out=kappa)
    np.maximum(kappa, -max_curvature, out=kappa)
    half = kappa * s
    half *= 0.5
    sinc = np.divide(np.sin(half), half, out=np.ones(half.shape), where=half != 0.0)
    chord = s * sinc
    ang = heading + half
    return MotionState(
        x=x + chord * np.cos(ang),
        y=y + chord * np.sin(ang),
        speed=v_end,
        accel=a_out,
        heading=ang + half,
        yaw_rate=kappa * v_end,
    )
