"""Compiled (numba) kernels of the built-in FCW algorithms: one call per evaluation.

Each kernel is a row-by-row transcription of the numpy reference in
:mod:`cosim.fcw.algorithms` with the same floating-point operations in the same order (numba
without ``fastmath``: no re-association, no fused multiply-add), so alerts are identical and the
warning ranges / miss distances equal the reference to the last bit in practice (tests assert
``rtol=1e-12``). The numpy functions stay the readable reference and the way to add an algorithm
of one's own (:mod:`cosim.fcw.registry`).

Kernel contract: ``R, vF, aF, vL, aL`` are (n,) float64 arrays (same length); scalars are
float64 parameters; the output is a new (n,) bool (or int8 level) array. A row with a
non-finite input never alerts. Negative speeds are treated as 0 (as in the reference).

The ``bind_*`` functions take a params dataclass and return ``f(R, vF, aF, vL, aL) -> (n,)``:
the parameters are read once at binding, so a call costs one dispatch into compiled code plus the
conversion of the inputs to contiguous float64 (a no-op for float64 arrays).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numba
import numpy as np

FT = 0.3048
"""one foot in m (exact); same constant as cosim.fcw.algorithms.FT"""
G = 9.80665
"""standard gravity, m/s^2"""
MPH = 0.44704
"""one mile per hour in m/s (exact)"""

_INF = math.inf
_F64 = np.float64

_jit = numba.njit(cache=True, nogil=True)


@numba.njit(cache=True)
def _fmin(a, b):
    """np.minimum for two floats (NaN propagates)."""
    if a != a:
        return a
    if b != b:
        return b
    return a if a <= b else b


@numba.njit(cache=True)
def _fmax(a, b):
    """np.maximum for two floats (NaN propagates)."""
    if a != a:
        return a
    if b != b:
        return b
    return a if a >= b else b


@numba.njit(cache=True)
def _finite5(r, vf, af, vl, al):
    return (math.isfinite(r) and math.isfinite(vf) and math.isfinite(af)
            and math.isfinite(vl) and math.isfinite(al))


@numba.njit(cache=True)
def _stop_time(v0, a):
    """Time to stop at constant a (inf if a >= 0), as travel() computes it."""
    if a < 0.0:
        return v0 / (-a)
    return _INF


# --------------------------------------------------------------------------------------------
# CAMP


@numba.njit(cache=True)
def _camp_rw(vF, aF, vL, aL, delay, ft_set, min_decel, moving_speed):
    """CAMP warning range R_w (m) of one valid row; speeds already clamped at 0."""
    te = _fmin(delay, _stop_time(vF, aF))
    sF = vF * te + 0.5 * aF * te * te
    vFp = _fmax(vF + aF * te, 0.0)
    te = _fmin(delay, _stop_time(vL, aL))
    sL = vL * te + 0.5 * aL * te * te
    vLp = _fmax(vL + aL * te, 0.0)
    r_d = sF - sL
    closing = vFp - vLp
    moving = 1.0 if vL > moving_speed else 0.0
    if ft_set:
        d = -5.308 + 0.685 * (aL / FT) + 2.570 * moving - 0.086 * (closing / FT)
        d_req = d * FT
    else:
        d = -0.164 + 0.668 * (aL / G) - 0.00368 * (closing / MPH) + 0.078 * moving
        d_req = d * G
    Dh = _fmax(-d_req, min_decel)
    DL = _fmax(-aL, 0.0)
    if closing <= 0.0:
        bor = 0.0
    elif vLp <= 0.0:
        bor = vFp * vFp / (2.0 * Dh)
    else:
        dd = Dh - DL
        ddp = dd if dd > 0.0 else 1.0
        t_eq = closing / ddp
        t_lead_stop = vLp / DL if DL > 0.0 else _INF
        if DL == 0.0 or (dd > 0.0 and t_eq <= t_lead_stop):
            bor = closing * closing / (2.0 * ddp)
        else:
            bor = vFp * vFp / (2.0 * Dh) - vLp * vLp / (2.0 * (DL if DL > 0.0 else 1.0))
    return _fmax(0.0, bor + r_d)


@_jit
def camp_warning_range_kernel(R, vF, aF, vL, aL, delay, ft_set, min_decel, moving_speed):
    """(n,) float64 R_w (m), NaN for invalid rows. See cosim.fcw.algorithms.camp_warning_range."""
    n = R.shape[0]
    out = np.empty(n, np.float64)
    for i in range(n):
        if not _finite5(R[i], vF[i], aF[i], vL[i], aL[i]):
            out[i] = np.nan
            continue
        out[i] = _camp_rw(_fmax(vF[i], 0.0), aF[i], _fmax(vL[i], 0.0), aL[i],
                          delay, ft_set, min_decel, moving_speed)
    return out


@_jit
def camp_kernel(R, vF, aF, vL, aL, delay, ft_set, min_decel, moving_speed):
    """(n,) bool: R <= R_w. See cosim.fcw.algorithms.camp."""
    n = R.shape[0]
    out = np.empty(n, np.bool_)
    for i in range(n):
        if not _finite5(R[i], vF[i], aF[i], vL[i], aL[i]):
            out[i] = False
            continue
        rw = _camp_rw(_fmax(vF[i], 0.0), aF[i], _fmax(vL[i], 0.0), aL[i],
                      delay, ft_set, min_decel, moving_speed)
        out[i] = R[i] <= rw
    return out


# --------------------------------------------------------------------------------------------
# NHTSA


@numba.njit(cache=True)
def _gap(t, R, vF, aF, vL, aL, td, A, tsF1, tsL, vF1):
    te = _fmin(t, tsL)
    sL = te * (vL + (0.5 * aL) * te)
    te = _fmin(_fmin(t, td), tsF1)
    s1 = te * (vF + (0.5 * aF) * te)
    te = _fmin(_fmax(t - td, 0.0), vF1 / A)
    s2 = te * (vF1 - (0.5 * A) * te)
    return (R + sL) - (s1 + s2)


@numba.njit(cache=True)
def _miss(R, vF, aF, vL, aL, A, td):
    """NHTSA miss distance of one valid row (speeds clamped at 0), FCW.md section 2."""
    tsF1 = _stop_time(vF, aF)
    tsL = _stop_time(vL, aL)
    da1 = aL - aF
    t1 = (vF - vL) / da1 if da1 > 0.0 else _INF
    if not (t1 > 0.0 and t1 < td and t1 < tsF1 and t1 < tsL):
        t1 = _INF
    te = _fmin(td, tsF1)
    vF1 = _fmax(vF + aF * te, 0.0)
    te = _fmin(td, tsL)
    vL1 = _fmax(vL + aL * te, 0.0)
    host_stop = tsF1 if tsF1 <= td else td + vF1 / A
    da2 = aL + A
    s2 = (vF1 - vL1) / da2 if da2 > 0.0 else _INF
    t2 = td + s2
    if not (s2 > 0.0 and t2 < host_stop and t2 < tsL):
        t2 = _INF
    m = _INF
    if math.isfinite(td):
        m = _fmin(m, _gap(td, R, vF, aF, vL, aL, td, A, tsF1, tsL, vF1))
    if math.isfinite(t1):
        m = _fmin(m, _gap(t1, R, vF, aF, vL, aL, td, A, tsF1, tsL, vF1))
    if math.isfinite(t2):
        m = _fmin(m, _gap(t2, R, vF, aF, vL, aL, td, A, tsF1, tsL, vF1))
    if math.isfinite(host_stop):
        m = _fmin(m, _gap(host_stop, R, vF, aF, vL, aL, td, A, tsF1, tsL, vF1))
    return _fmin(R, m)


@_jit
def nhtsa_miss_kernel(R, vF, aF, vL, aL, A, delay, delay_braking, braking_decel):
    """(n,) float64 miss distance (m), NaN for invalid rows. A: float64 scalar (m/s^2)."""
    n = R.shape[0]
    out = np.empty(n, np.float64)
    for i in range(n):
        if not _finite5(R[i], vF[i], aF[i], vL[i], aL[i]):
            out[i] = np.nan
            continue
        a_f = aF[i]
        td = delay_braking if a_f <= -braking_decel else delay
        out[i] = _miss(R[i], _fmax(vF[i], 0.0), a_f, _fmax(vL[i], 0.0), aL[i], A, td)
    return out


@_jit
def nhtsa_kernel(R, vF, aF, vL, aL, A, delay, delay_braking, braking_decel, th_base, lookahead):
    """(n,) bool: miss distance <= threshold_base + lookahead * max(vF, 0)."""
    n = R.shape[0]
    out = np.empty(n, np.bool_)
    for i in range(n):
        if not _finite5(R[i], vF[i], aF[i], vL[i], aL[i]):
            out[i] = False
            continue
        v_f = _fmax(vF[i], 0.0)
        a_f = aF[i]
        td = delay_braking if a_f <= -braking_decel else delay
        th = th_base + lookahead * v_f
        out[i] = _miss(R[i], v_f, a_f, _fmax(vL[i], 0.0), aL[i], A, td) <= th
    return out


@_jit
def nhtsa_level_kernel(R, vF, aF, vL, aL, A1, A2, A3, delay, delay_braking, braking_decel,
                       th_base, lookahead):
    """(n,) int8: the most severe of the three settings (A1 early .. A3 imminent) that fires."""
    n = R.shape[0]
    out = np.zeros(n, np.int8)
    for i in range(n):
        if not _finite5(R[i], vF[i], aF[i], vL[i], aL[i]):
            continue
        v_f = _fmax(vF[i], 0.0)
        v_l = _fmax(vL[i], 0.0)
        a_f = aF[i]
        td = delay_braking if a_f <= -braking_decel else delay
        th = th_base + lookahead * v_f
        lev = 0
        if _miss(R[i], v_f, a_f, v_l, aL[i], A1, td) <= th:
            lev = 1
        if _miss(R[i], v_f, a_f, v_l, aL[i], A2, td) <= th:
            lev = 2
        if _miss(R[i], v_f, a_f, v_l, aL[i], A3, td) <= th:
            lev = 3
        out[i] = lev
    return out


# --------------------------------------------------------------------------------------------
# Knipling, Honda, Mazda


@_jit
def knipling_kernel(R, vF, aF, vL, aL, delay, host_decel, max_range, stopped_speed,
                    lead_braking_decel):
    """(n,) bool. See cosim.fcw.algorithms.knipling."""
    n = R.shape[0]
    out = np.empty(n, np.bool_)
    for i in range(n):
        if not _finite5(R[i], vF[i], aF[i], vL[i], aL[i]):
            out[i] = False
            continue
        v_f = _fmax(vF[i], 0.0)
        v_l = _fmax(vL[i], 0.0)
        a_l = aL[i]
        DL = _fmax(-a_l, 0.0)
        lead_term = v_l * v_l / (2.0 * DL) if (v_l >= stopped_speed and DL > 0.0) else 0.0
        rw = v_f * delay + v_f * v_f / (2.0 * host_decel) - lead_term
        rw = _fmin(_fmax(rw, 0.0), max_range)
        threat = (v_l < stopped_speed and v_f > v_l) or (v_l < v_f and a_l < -lead_braking_decel)
        out[i] = threat and rw >= R[i]
    return out


@_jit
def honda_kernel(R, vF, aF, vL, aL, time_gain, offset):
    """(n,) bool. See cosim.fcw.algorithms.honda."""
    n = R.shape[0]
    out = np.empty(n, np.bool_)
    for i in range(n):
        if not _finite5(R[i], vF[i], aF[i], vL[i], aL[i]):
            out[i] = False
            continue
        vrel = _fmax(vF[i], 0.0) - _fmax(vL[i], 0.0)
        out[i] = vrel > 0.0 and time_gain * vrel + offset >= R[i]
    return out


@_jit
def mazda_kernel(R, vF, aF, vL, aL, a1, a2, t1, t2, d0):
    """(n,) bool. See cosim.fcw.algorithms.mazda."""
    n = R.shape[0]
    out = np.empty(n, np.bool_)
    for i in range(n):
        if not _finite5(R[i], vF[i], aF[i], vL[i], aL[i]):
            out[i] = False
            continue
        v = _fmax(vF[i], 0.0)
        v_l = _fmax(vL[i], 0.0)
        vrel = v - v_l
        w = v - vrel
        d = 0.5 * (v * v / a1 - w * w / a2) + v * t1 + vrel * t2 + d0
        out[i] = v > v_l and d >= R[i]
    return out


# --------------------------------------------------------------------------------------------
# binding: params dataclass -> f(R, vF, aF, vL, aL)


def _prepare(R, vF, aF, vL, aL):
    """Contiguous 1-D float64 arrays of one length, and the output shape to restore."""
    xs = [np.ascontiguousarray(x, dtype=_F64) for x in (R, vF, aF, vL, aL)]
    shape = xs[0].shape
    if len(shape) == 1 and all(x.shape == shape for x in xs):
        return xs, None
    b = np.broadcast_arrays(*xs)
    shape = b[0].shape
    return [np.ascontiguousarray(x.reshape(-1)) for x in b], shape


def _bind(kernel, *scalars) -> Callable[..., np.ndarray]:
    def f(R, vF, aF, vL, aL):
        asc = np.ascontiguousarray
        R = asc(R, dtype=_F64)
        vF = asc(vF, dtype=_F64)
        aF = asc(aF, dtype=_F64)
        vL = asc(vL, dtype=_F64)
        aL = asc(aL, dtype=_F64)
        n = R.shape
        if len(n) == 1 and vF.shape == n and aF.shape == n and vL.shape == n and aL.shape == n:
            return kernel(R, vF, aF, vL, aL, *scalars)
        xs, shape = _prepare(R, vF, aF, vL, aL)
        return kernel(*xs, *scalars).reshape(shape)

    f.kernel = kernel  # type: ignore[attr-defined]
    f.scalars = scalars  # type: ignore[attr-defined]
    return f


@_jit
def none_kernel(R, vF, aF, vL, aL):
    """(n,) bool, all False (the ``none`` algorithm)."""
    return np.zeros(R.shape[0], np.bool_)


def bind_none(params) -> Callable[..., np.ndarray]:
    return _bind(none_kernel)


def bind_camp(params) -> Callable[..., np.ndarray]:
    return _bind(camp_kernel, float(params.delay), params.coefficients == "ft",
                 float(params.min_decel), float(params.moving_speed))


def bind_nhtsa(params) -> Callable[..., np.ndarray]:
    return _bind(nhtsa_kernel, float(params.decel), float(params.delay),
                 float(params.delay_braking), float(params.braking_decel),
                 float(params.threshold_base), float(params.lookahead))


def bind_nhtsa_level(params) -> Callable[..., np.ndarray]:
    a1, a2, a3 = (float(a) for a in params.levels)
    return _bind(nhtsa_level_kernel, a1, a2, a3, float(params.delay),
                 float(params.delay_braking), float(params.braking_decel),
                 float(params.threshold_base), float(params.lookahead))


def bind_knipling(params) -> Callable[..., np.ndarray]:
    return _bind(knipling_kernel, float(params.delay), float(params.host_decel),
                 float(params.max_range), float(params.stopped_speed),
                 float(params.lead_braking_decel))


def bind_honda(params) -> Callable[..., np.ndarray]:
    return _bind(honda_kernel, float(params.time_gain), float(params.offset))


def bind_mazda(params) -> Callable[..., np.ndarray]:
    return _bind(mazda_kernel, float(params.a1), float(params.a2), float(params.t1),
                 float(params.t2), float(params.d0))


# float-valued companions (for tests against the reference's ranges / miss distances)

def camp_warning_range(R, vF, aF, vL, aL, params) -> np.ndarray:
    """Kernel version of cosim.fcw.algorithms.camp_warning_range (same shapes, NaN invalid)."""
    xs, shape = _prepare(R, vF, aF, vL, aL)
    out = camp_warning_range_kernel(*xs, float(params.delay), params.coefficients == "ft",
                                    float(params.min_decel), float(params.moving_speed))
    return out if shape is None else out.reshape(shape)


def nhtsa_miss_distance(R, vF, aF, vL, aL, params, decel=None) -> np.ndarray:
    """Kernel version of cosim.fcw.algorithms.nhtsa_miss_distance (scalar ``decel`` only)."""
    xs, shape = _prepare(R, vF, aF, vL, aL)
    A = float(params.decel if decel is None else decel)
    out = nhtsa_miss_kernel(*xs, A, float(params.delay), float(params.delay_braking),
                            float(params.braking_decel))
    return out if shape is None else out.reshape(shape)


# --------------------------------------------------------------------------------------------
# warning episodes (cosim.fcw.episodes.AlertEpisodes.update)


@_jit
def episodes_update_kernel(t, alert, in_episode, off_since, threshold):
    """One evaluation of the hold-off bookkeeping, in place; returns (n,) bool new warnings.

    ``threshold`` = holdoff - 1e-9 (s). Row by row the same steps as the numpy reference.
    """
    n = alert.shape[0]
    new = np.empty(n, np.bool_)
    for i in range(n):
        on = alert[i]
        ep = in_episode[i]
        if ep:
            if not on and off_since[i] != off_since[i]:
                off_since[i] = t
            if t - off_since[i] >= threshold:  # False while off_since is NaN
                ep = False
                off_since[i] = np.nan
        new[i] = on and not ep
        if on:
            ep = True
            off_since[i] = np.nan
        in_episode[i] = ep
    return new


# --------------------------------------------------------------------------------------------
# engine glue: host alerts -> one flag per vehicle row


@_jit
def host_alerts_kernel(n, hosts, alert_h, valid, v, min_speed):
    """(n,) bool: row hosts[q] alerts when alert_h[q] and valid[q] and v[hosts[q]] >= min_speed.

    Returns an empty array if a host row is outside 0..min(n, v.size)-1 (caller raises)."""
    lim = min(n, v.shape[0])
    for q in range(hosts.shape[0]):
        if hosts[q] < 0 or hosts[q] >= lim:
            return np.zeros(0, np.bool_)
    out = np.zeros(n, np.bool_)
    for q in range(hosts.shape[0]):
        h = hosts[q]
        if alert_h[q] and valid[q] and v[h] >= min_speed:
            out[h] = True
    return out


@numba.njit(cache=True)
def rear_range_kernel(ex, ey, length, heading, x, y, hosts):
    """Straight-line range (m) from each host's front bumper to its target's estimated rear."""
    k = hosts.size
    out = np.empty(k)
    for q in range(k):
        h = hosts[q]
        rx = ex[q] - length[q] * math.cos(heading[q])
        ry = ey[q] - length[q] * math.sin(heading[q])
        out[q] = math.hypot(rx - x[h], ry - y[h])
    return out
