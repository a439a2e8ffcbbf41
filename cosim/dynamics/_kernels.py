"""Compiled (numba) kernel of the longitudinal step: the whole stage in one call.

:func:`step_kernel` is the loop-by-loop twin of the numpy reference
:func:`cosim.dynamics.longitudinal.step_reference`: the same equations, evaluated in the same
order of floating-point operations (so results agree to the last bit or within a few ulp):

- pedal -> throttle, brake deceleration, shift lines and rpm floor;
- the gear choice (at most one shift per call, no upshift while braking, clipped to 1 .. top);
- ``substeps`` explicit-Euler sub-steps of the net acceleration (torque tables interpolated as
  ``np.interp`` does, driveline force, brakes, resistances, rotating masses, tyre clip);
- the standstill clip of speed and of the reported acceleration, the engine rpm.

Choices made here (numerics only, no modelling): ``@numba.njit(cache=True)`` with numba's default
strict IEEE semantics (no fastmath, no parallel: reproducible, no fused multiply-adds) and
``error_model="numpy"`` (a division by zero gives inf/NaN as numpy does, no Python exception);
NaN inputs propagate as in numpy (``np.maximum`` / ``np.minimum`` return NaN when either argument
is NaN; ``np.interp`` returns NaN for a NaN abscissa). Every array has one fixed dtype (float64,
gear int64), so there is one compiled signature; the wrapper converts what it is given.

Packed tables (built once per :class:`~cosim.dynamics.params.VehicleParams` by
:func:`pack_tables`):

- ``gtab`` (2, n_gears + 1) float64: rpm per m/s and wheel force per engine torque per mass,
  1/(kg m), per gear (column 0 repeats first gear);
- ``ttab`` (5, m) float64: torque grid (rpm), closed-throttle torque, full-minus-closed torque
  (N*m), and the slopes of the two torque tables between grid points (N*m/rpm; last column 0);
- ``coef`` (10,) float64: brake deceleration at full pedal (m/s^2), aerodynamic drag per mass and
  v^2 (1/m), 1/delta, upshift line offset and slope, downshift line offset and slope, rpm floor
  offset and slope (rpm), top gear;
- ``road`` (3, k) float64, k = 1 or n: rolling + grade resistance, lower and upper tyre-force
  limit, each per mass (m/s^2), one column for the fleet or one per vehicle.
"""

from __future__ import annotations

import math

import numba
import numpy as np

# no nogil: the wrapper shares one scratch buffer per VehicleParams, the GIL keeps calls apart
_JIT = {"cache": True, "error_model": "numpy"}


@numba.njit(inline="always", **_JIT)
def _max(a, b):
    """np.maximum for two floats: NaN if either is NaN."""
    r = a if a >= b else b
    return a if a != a else r


@numba.njit(inline="always", **_JIT)
def _min(a, b):
    """np.minimum for two floats: NaN if either is NaN."""
    r = a if a <= b else b
    return a if a != a else r


@numba.njit(inline="always", **_JIT)
def _interp_pair(x, ttab, btab, inv_bw):
    """(span, drag) torque at engine speed ``x``, N*m, exactly as ``np.interp`` computes them."""
    grid = ttab[0]
    m = grid.shape[0]
    if x != x:
        return x, x
    if x < grid[0]:
        return ttab[2, 0], ttab[1, 0]
    if x >= grid[m - 1]:
        return ttab[2, m - 1], ttab[1, m - 1]
    # the interval: a bucket table (buckets narrower than the narrowest interval) names the
    # interval of its start; at most one step up, or one down at a rounding edge (branch-free)
    lo = btab[np.int64((x - grid[0]) * inv_bw)]
    lo += np.int64(x >= grid[lo + 1])
    lo -= np.int64(x < grid[lo])
    # (np.interp returns y[j] when x == grid[j]; with finite slopes, slope * 0 + y[j] is y[j])
    dx = x - grid[lo]
    return ttab[4, lo] * dx + ttab[2, lo], ttab[3, lo] * dx + ttab[1, lo]


@numba.njit(inline="always", **_JIT)
def _net_accel(v, krpm_g, kforce_g, thr, brake, floor, ttab, btab, inv_bw, aero, inv_delta, res0,
               lo, hi):
    """Net acceleration (m/s^2) at speed ``v`` in the gear of (krpm_g, kforce_g); also the rpm."""
    w = _max(v * krpm_g, floor)  # engine rpm
    span, drag = _interp_pair(w, ttab, btab, inv_bw)
    torque = span * thr
    torque = torque + drag  # engine torque, N*m
    a = torque * kforce_g  # driveline force at the wheels / m
    a = a + brake
    res = v * v
    res = res * aero
    res = res + res0  # resistances / m
    a = a - res
    a = a * inv_delta  # while the tyres grip (rotating masses included)
    a = a + res  # tyre-road force / m
    a = _max(a, lo)
    a = _min(a, hi)
    return a - res


@numba.njit(**_JIT)
def step_kernel(speed, accel, gear, rpm, pedal, h, substeps, road, gtab, ttab, btab, coef,
                work):
    """Advance every row by ``substeps`` sub-steps of ``h`` s, in place.

    Parameters
    ----------
    speed, accel, rpm : (n,) float64
        State on entry (speed, m/s) and on exit (speed m/s, accel m/s^2, rpm rev/min).
    gear : (n,) int64
        Gear on entry and on exit (1 .. top).
    pedal : (n,) float64
        Signed pedal (clipped to [-1, 1] here).
    h : float
        s, sub-step length.
    substeps : int
        Number of sub-steps (>= 1).
    road, gtab, ttab, coef : float64 arrays
        Packed tables, see the module docstring.
    work : (5, m) float64, m >= n
        Scratch (throttle, brake deceleration, rpm floor, gear rpm and force factors per row).

    Notes
    -----
    The rows are independent; the sub-steps of one row are a dependent chain. The loops run
    sub-steps outside and rows inside so that the CPU overlaps the rows (3x faster than one
    row at a time); every row still sees exactly the operations of the numpy reference.
    """
    n = speed.shape[0]
    per_row = road.shape[1] > 1
    brake_accel = coef[0]
    aero = coef[1]
    inv_delta = coef[2]
    up_off = coef[3]
    up_slope = coef[4]
    down_off = coef[5]
    down_slope = coef[6]
    floor_off = coef[7]
    floor_slope = coef[8]
    top = np.int64(coef[9])
    inv_bw = coef[10]
    thr_w = work[0]
    brake_w = work[1]
    floor_w = work[2]
    krpm_w = work[3]
    kforce_w = work[4]
    for i in range(n):
        p = pedal[i]
        thr = _min(_max(p, 0.0), 1.0)
        brake = _max(_min(p, 0.0), -1.0)
        brake = brake * brake_accel
        up = up_slope * thr
        up = up + up_off
        down = down_slope * thr
        down = down + down_off
        floor = floor_slope * thr
        floor_w[i] = floor + floor_off
        thr_w[i] = thr
        brake_w[i] = brake
        g = gear[i]
        if g < 0 or g > top:
            raise ValueError("gear out of range: must be 1 .. n_gears")
        # the gearbox: at most one shift per call, on the speed at the start of the step
        w = speed[i] * gtab[0, g]
        g += np.int64((w > up) & (brake == 0.0))
        g -= np.int64(w < down)
        g = max(g, 1)
        g = min(g, top)
        gear[i] = g
        krpm_w[i] = gtab[0, g]
        kforce_w[i] = gtab[1, g]
    res0 = road[0, 0]
    lo = road[1, 0]
    hi = road[2, 0]
    for _ in range(substeps - 1):
        for i in range(n):
            if per_row:
                res0 = road[0, i]
                lo = road[1, i]
                hi = road[2, i]
            v = speed[i]
            a = _net_accel(v, krpm_w[i], kforce_w[i], thr_w[i], brake_w[i], floor_w[i], ttab,
                           btab, inv_bw, aero, inv_delta, res0, lo, hi)
            speed[i] = _max(v + a * h, 0.0)
    neg_h = -h
    for i in range(n):
        if per_row:
            res0 = road[0, i]
            lo = road[1, i]
            hi = road[2, i]
        v = speed[i]
        krpm_g = krpm_w[i]
        floor = floor_w[i]
        a = _net_accel(v, krpm_g, kforce_w[i], thr_w[i], brake_w[i], floor, ttab, btab, inv_bw,
                       aero, inv_delta, res0, lo, hi)
        # realised acceleration of the last sub-step: a car cannot brake below standstill
        accel[i] = _max(v / neg_h, a)
        v = _max(v + a * h, 0.0)
        speed[i] = v
        rpm[i] = _max(v * krpm_g, floor)


def pack_tables(t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(gtab, ttab, coef) for :func:`step_kernel` from a ``VehicleParams.tables`` namespace."""
    grid = np.asarray(t.grid, dtype=np.float64)
    drag = np.asarray(t.drag_tab, dtype=np.float64)
    span = np.asarray(t.span_tab, dtype=np.float64)
    # np.interp's slopes: (y[j+1] - y[j]) / (x[j+1] - x[j]), the same expression, the same bits
    ttab = np.zeros((5, grid.size))
    ttab[0], ttab[1], ttab[2] = grid, drag, span
    ttab[3, :-1] = (drag[1:] - drag[:-1]) / (grid[1:] - grid[:-1])
    ttab[4, :-1] = (span[1:] - span[:-1]) / (grid[1:] - grid[:-1])
    off = np.asarray(t.line_offset, dtype=np.float64).ravel()
    slope = np.asarray(t.line_slope, dtype=np.float64).ravel()
    # interval lookup: buckets of half the narrowest interval, each naming the interval its start
    # lies in (the kernel then corrects by at most one interval)
    width = 0.5 * float(np.min(np.diff(grid)))
    n_buckets = int(math.ceil((grid[-1] - grid[0]) / width)) + 2
    starts = grid[0] + np.arange(n_buckets) * width
    btab = np.clip(np.searchsorted(grid, starts, side="right") - 1, 0, grid.size - 2)
    coef = np.array([float(t.brake_accel), float(t.aero_accel), float(t.inv_delta),
                     off[0], slope[0], off[1], slope[1], off[2], slope[2], float(t.top),
                     1.0 / width])
    gtab = np.ascontiguousarray(t.gear_tab, dtype=np.float64)
    return gtab, ttab, btab.astype(np.int64), coef
