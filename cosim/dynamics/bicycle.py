"""Lateral motion: a kinematic bicycle model that follows the curvature of the path.

MODEL.md section 5. SUMO keeps each vehicle on its lanes; cosim only needs the vehicle's heading,
yaw rate (for the BSM) and the steering angle that makes the car follow the lane's curvature.

Modelling choices:

- Kinematic (no tyre slip) bicycle referenced at the rear axle: the rear-axle midpoint follows the
  path, so yaw rate = v * kappa and steering angle delta = atan(L * kappa) (L = wheelbase). On a
  ring of radius R, yaw rate = v / R.
- Angles in radians, mathematical convention: heading counter-clockwise from the +x (east) axis,
  positive curvature = turning left. Headings are wrapped to [-pi, pi).
- The curvature comes from SUMO's lane geometry (a polyline): :func:`polyline_curvature` gives the
  signed curvature at each vertex from the circle through it and its two neighbours (Menger
  curvature), exact for points on a circle.
"""

from __future__ import annotations

import numpy as np


def yaw_rate(speed, curvature, out=None) -> np.ndarray:
    """Yaw rate of a vehicle following a path, rad/s (positive counter-clockwise).

    Parameters
    ----------
    speed : (n,) float, m/s
    curvature : (n,) float, 1/m (signed, positive = left turn)
    out : (n,) float, optional
    """
    return np.multiply(speed, curvature, out=out)


def steering_angle(curvature, wheelbase: float) -> np.ndarray:
    """Front-wheel steering angle of the kinematic bicycle, rad: atan(L * kappa).

    Parameters
    ----------
    curvature : (n,) float, 1/m
    wheelbase : float, m
    """
    return np.arctan(np.multiply(curvature, wheelbase))


def lateral_acceleration(speed, curvature) -> np.ndarray:
    """Centripetal acceleration v^2 * kappa, m/s^2 (positive towards the left)."""
    speed = np.asarray(speed, dtype=float)
    return speed * speed * np.asarray(curvature, dtype=float)


def wrap_angle(angle, out=None) -> np.ndarray:
    """Angles wrapped to [-pi, pi), rad (rounding may give pi itself)."""
    out = np.add(angle, np.pi, out=out)
    np.mod(out, 2.0 * np.pi, out=out)
    out -= np.pi
    return out


def update_heading(heading, speed, curvature, dt: float, out=None) -> np.ndarray:
    """Heading after ``dt`` at constant speed and curvature: psi + v * kappa * dt, wrapped, rad.

    Parameters
    ----------
    heading : (n,) float, rad
    speed : (n,) float, m/s
    curvature : (n,) float, 1/m
    dt : float, s
    out : (n,) float, optional (may be ``heading`` for an in-place update)
    """
    rate = np.multiply(speed, curvature)
    rate *= dt
    out = np.add(heading, rate, out=out)
    return wrap_angle(out, out=out)


def polyline_curvature(x, y) -> np.ndarray:
    """Signed curvature at each vertex of a polyline, 1/m (Menger curvature of each triple).

    Parameters
    ----------
    x, y : (m,) float, m
        Vertices in order of travel (a SUMO lane shape), m >= 2.

    Returns
    -------
    (m,) float, 1/m
        4 * signed area / product of the three side lengths at interior vertices; the end
        vertices copy their neighbour (0 for a single segment). Positive = turning left.
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    m = x.shape[0]
    kappa = np.zeros(m)
    if m < 3:
        return kappa
    ax, ay = x[1:-1] - x[:-2], y[1:-1] - y[:-2]
    bx, by = x[2:] - x[1:-1], y[2:] - y[1:-1]
    cross = ax * by - ay * bx  # twice the signed triangle area
    la = np.hypot(ax, ay)
    lb = np.hypot(bx, by)
    lc = np.hypot(x[2:] - x[:-2], y[2:] - y[:-2])
    denom = la * lb * lc
    with np.errstate(divide="ignore", invalid="ignore"):
        k = np.where(denom > 0, 2.0 * cross / denom, 0.0)
    kappa[1:-1] = k
    kappa[0] = k[0]
    kappa[-1] = k[-1]
    return kappa
