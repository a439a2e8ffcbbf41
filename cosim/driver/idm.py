"""Intelligent Driver Model reference acceleration (MODEL.md 4.1), vectorised.

    a_ref = alpha * (1 - (v / v0)^delta - (G / s)^2)
    G     = s0 + max(0, v * tau + v * dv / (2 * sqrt(alpha * beta)))

(Treiber, Hennecke & Helbing 2000; Treiber & Kesting 2013, eq. 11.3-11.4). The dynamic part of
the desired gap G is clamped at zero from below as in Treiber's formulation, so a leader that
pulls away never makes the follower brake. The interaction term is dropped where there is no
leader (free flow): callers pass ``gap = inf`` there, which makes (G / s)^2 exactly 0.

Our choices: speeds below 0 are treated as 0; gaps are floored at ``min_gap`` (1 cm) so an
overlap gives a finite, very negative value; the result is clipped to [-b_floor, alpha] when
``b_floor`` is given (the driver model passes the vehicle's maximum deceleration: a reference
beyond what the car can do carries no information and only saturates the pedal).

(v / v0)^delta for the usual integer exponents 1, 2 and 4 is computed by multiplications
((r r)(r r) for 4), not ``np.power``: numpy's SIMD power (AVX-512 builds) differs from the C
library's ``pow`` by one ulp in about 5 % of samples, and the compiled driver kernel
(:mod:`cosim.driver._kernels`) must give bit-identical results. Other exponents use
``np.power`` (the kernel then uses libm ``pow``: equal within one ulp).
"""

from __future__ import annotations

import numpy as np


def idm_acceleration(
    v: np.ndarray,
    gap: np.ndarray,
    leader_speed: np.ndarray,
    v0: np.ndarray,
    tau: np.ndarray,
    s0: np.ndarray,
    alpha: np.ndarray,
    beta: np.ndarray,
    delta: float | np.ndarray = 4.0,
    b_floor: float | None = None,
    min_gap: float = 0.01,
) -> np.ndarray:
    """IDM acceleration with Treiber's clamp, (n,) m/s^2.

    Parameters
    ----------
    v : (n,) float, m/s
        Own speed.
    gap : (n,) float, m
        Net (bumper-to-bumper) gap to the leader; ``inf`` where there is no leader (free flow).
    leader_speed : (n,) float, m/s
        Leader speed; ignored (may be anything finite) where ``gap`` is inf.
    v0, tau, s0, alpha, beta : (n,) float
        Desired speed (m/s), desired time headway (s), minimum gap (m), comfortable
        acceleration and deceleration (m/s^2, both > 0).
    delta : float
        Acceleration exponent.
    b_floor : float, optional
        m/s^2 > 0: clip the result from below at ``-b_floor``.
    min_gap : float
        m, gaps are floored here before dividing.
    """
    v = np.maximum(v, 0.0)
    dv = v - leader_speed
    dyn = v * tau + v * dv / (2.0 * np.sqrt(alpha * beta))
    g_star = s0 + np.maximum(dyn, 0.0)
    ratio = g_star / np.maximum(gap, min_gap)
    a = alpha * (1.0 - power(v / v0, delta) - ratio * ratio)
    if b_floor is not None:
        a = np.maximum(a, -b_floor, out=a)
    return a


def power(r: np.ndarray, delta: float | np.ndarray) -> np.ndarray:
    """r ** delta, by multiplications for delta in (1, 2, 4) (same operations as the kernel)."""
    if np.ndim(delta) == 0:
        if delta == 4.0:
            r2 = r * r
            return r2 * r2
        if delta == 2.0:
            return r * r
        if delta == 1.0:
            return r * 1.0
    return r**delta


def equilibrium_gap(
    v: np.ndarray | float,
    v0: np.ndarray | float,
    tau: np.ndarray | float,
    s0: np.ndarray | float,
    delta: float = 4.0,
) -> np.ndarray:
    """Steady-state gap (m) of the IDM behind a leader at the same speed v < v0 (m/s)."""
    v = np.asarray(v, dtype=float)
    return (s0 + v * tau) / np.sqrt(1.0 - (v / v0) ** delta)
