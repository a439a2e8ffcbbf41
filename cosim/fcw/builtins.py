"""The built-in FCW algorithms, one scalar row function each (FCW.md; choices: algorithms.py).

Each algorithm is written once here, as a function of one host's inputs::

    @row_algorithm({"honda": p.HondaParams}, reference=_alg.honda)
    def honda(R, vF, aF, vL, aL, time_gain, offset):
        vrel = vF - vL
        return vrel > 0.0 and time_gain * vrel + offset >= R

``R`` (m), ``vF``, ``aF``, ``vL``, ``aL`` (m/s, m/s^2) are finite and the speeds already clamped
at 0 (the loop does both: :func:`cosim.fcw._kernels.row_loop`); the arguments after them are
the params fields of the same names (or what ``scalars=`` returns: a function of the params).
The decorator compiles the row and says under which names, each with its params class (one
``[fcw.<name>]`` table in :class:`cosim.fcw.params.FcwParams`), the registry registers it;
the row then runs in the numpy callers' loop (``registry.get(name)(R, vF, ...)``) and compiled
into the engine's fused FCW step. ``output=np.int8`` makes it an alert level (alerting > 0);
``reference=`` names an independent numpy implementation (the test oracle of
:mod:`cosim.fcw.algorithms`, ``backend="numpy"``). Adding a built-in algorithm: a row here,
its params class and its ``FcwParams`` field in :mod:`cosim.fcw.params`.

Rows use only scalar float arithmetic with numba's IEEE semantics (no ``fastmath``), in the
order of the numpy references: alerts are identical to theirs, ranges and miss distances equal
to the last bit in practice (tests assert ``rtol=1e-12``).
"""

from __future__ import annotations

import math

import numpy as np

from cosim.fcw import algorithms as _alg
from cosim.fcw import params as p
from cosim.fcw._kernels import (
    RowAlgorithm,
    bind_loop,
    compile_row,
    fmax,
    fmin,
    row_algorithm,
    row_loop,
    scalars_tuple,
    stop_time,
)

FT = 0.3048
"""one foot in m (exact); the same constant as cosim.fcw.algorithms.FT"""
G = 9.80665
"""standard gravity, m/s^2"""
MPH = 0.44704
"""one mile per hour in m/s (exact)"""

_INF = math.inf


# --------------------------------------------------------------------------------------------
# none


@row_algorithm({"none": p.NoneParams}, reference=_alg.no_warning)
def none(R, vF, aF, vL, aL):
    """No FCW fitted (the no-warning baseline): never alerts."""
    return False


# --------------------------------------------------------------------------------------------
# CAMP (FCW.md section 1)


@compile_row
def camp_range(R, vF, aF, vL, aL, delay, ft_set, min_decel, moving_speed):
    """CAMP warning range R_w (m) of one host. See cosim.fcw.algorithms.camp_warning_range."""
    te = fmin(delay, stop_time(vF, aF))
    sF = vF * te + 0.5 * aF * te * te
    vFp = fmax(vF + aF * te, 0.0)
    te = fmin(delay, stop_time(vL, aL))
    sL = vL * te + 0.5 * aL * te * te
    vLp = fmax(vL + aL * te, 0.0)
    r_d = sF - sL
    closing = vFp - vLp
    moving = 1.0 if vL > moving_speed else 0.0
    if ft_set:
        d = -5.308 + 0.685 * (aL / FT) + 2.570 * moving - 0.086 * (closing / FT)
        d_req = d * FT
    else:
        d = -0.164 + 0.668 * (aL / G) - 0.00368 * (closing / MPH) + 0.078 * moving
        d_req = d * G
    Dh = fmax(-d_req, min_decel)
    DL = fmax(-aL, 0.0)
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
    return fmax(0.0, bor + r_d)


def _camp_scalars(params):
    return (params.delay, params.coefficients == "ft", params.min_decel, params.moving_speed)


@row_algorithm({"camp": p.CampParams, "camp-alt": p.CampAltParams}, scalars=_camp_scalars,
           reference=_alg.camp)
def camp(R, vF, aF, vL, aL, delay, ft_set, min_decel, moving_speed):
    """CAMP required-deceleration algorithm: alert when R <= R_w."""
    return camp_range(R, vF, aF, vL, aL, delay, ft_set, min_decel, moving_speed) >= R


def camp_warning_range(R, vF, aF, vL, aL, params) -> np.ndarray:
    """Compiled cosim.fcw.algorithms.camp_warning_range (same shapes, NaN for invalid rows)."""
    par = scalars_tuple(_camp_scalars(params))
    return bind_loop(row_loop(camp_range, np.float64), par)(R, vF, aF, vL, aL)


# --------------------------------------------------------------------------------------------
# NHTSA (FCW.md section 2)


@compile_row
def _gap(t, R, vF, aF, vL, aL, td, A, tsF1, tsL, vF1):
    te = fmin(t, tsL)
    sL = te * (vL + (0.5 * aL) * te)
    te = fmin(fmin(t, td), tsF1)
    s1 = te * (vF + (0.5 * aF) * te)
    te = fmin(fmax(t - td, 0.0), vF1 / A)
    s2 = te * (vF1 - (0.5 * A) * te)
    return (R + sL) - (s1 + s2)


@compile_row
def _miss(R, vF, aF, vL, aL, A, td):
    """NHTSA miss distance of one host with delay td and host deceleration A."""
    tsF1 = stop_time(vF, aF)
    tsL = stop_time(vL, aL)
    da1 = aL - aF
    t1 = (vF - vL) / da1 if da1 > 0.0 else _INF
    if not (t1 > 0.0 and t1 < td and t1 < tsF1 and t1 < tsL):
        t1 = _INF
    te = fmin(td, tsF1)
    vF1 = fmax(vF + aF * te, 0.0)
    te = fmin(td, tsL)
    vL1 = fmax(vL + aL * te, 0.0)
    host_stop = tsF1 if tsF1 <= td else td + vF1 / A
    da2 = aL + A
    s2 = (vF1 - vL1) / da2 if da2 > 0.0 else _INF
    t2 = td + s2
    if not (s2 > 0.0 and t2 < host_stop and t2 < tsL):
        t2 = _INF
    m = _INF
    if math.isfinite(td):
        m = fmin(m, _gap(td, R, vF, aF, vL, aL, td, A, tsF1, tsL, vF1))
    if math.isfinite(t1):
        m = fmin(m, _gap(t1, R, vF, aF, vL, aL, td, A, tsF1, tsL, vF1))
    if math.isfinite(t2):
        m = fmin(m, _gap(t2, R, vF, aF, vL, aL, td, A, tsF1, tsL, vF1))
    if math.isfinite(host_stop):
        m = fmin(m, _gap(host_stop, R, vF, aF, vL, aL, td, A, tsF1, tsL, vF1))
    return fmin(R, m)


@compile_row
def nhtsa_miss(R, vF, aF, vL, aL, decel, delay, delay_braking, braking_decel):
    """NHTSA miss distance (m, negative = predicted contact) with host deceleration ``decel``."""
    td = delay_braking if aF <= -braking_decel else delay
    return _miss(R, vF, aF, vL, aL, decel, td)


@row_algorithm({"nhtsa-early": p.NhtsaEarlyParams,
            "nhtsa-intermediate": p.NhtsaIntermediateParams,
            "nhtsa-imminent": p.NhtsaImminentParams}, reference=_alg.nhtsa)
def nhtsa(R, vF, aF, vL, aL, decel, delay, delay_braking, braking_decel, threshold_base,
          lookahead):
    """One NHTSA setting: alert when the miss distance <= threshold_base + lookahead * vF."""
    td = delay_braking if aF <= -braking_decel else delay
    return _miss(R, vF, aF, vL, aL, decel, td) <= threshold_base + lookahead * vF


def _levels_scalars(params):
    return (*params.levels, params.delay, params.delay_braking, params.braking_decel,
            params.threshold_base, params.lookahead)


@row_algorithm({"nhtsa": p.NhtsaLevelsParams}, scalars=_levels_scalars, output=np.int8,
           reference=_alg.nhtsa_level)
def nhtsa_level(R, vF, aF, vL, aL, A1, A2, A3, delay, delay_braking, braking_decel,
                threshold_base, lookahead):
    """The three NHTSA settings: the most severe level that fires (0 none .. 3 imminent)."""
    td = delay_braking if aF <= -braking_decel else delay
    th = threshold_base + lookahead * vF
    lev = 0
    if _miss(R, vF, aF, vL, aL, A1, td) <= th:
        lev = 1
    if _miss(R, vF, aF, vL, aL, A2, td) <= th:
        lev = 2
    if _miss(R, vF, aF, vL, aL, A3, td) <= th:
        lev = 3
    return lev


def nhtsa_miss_distance(R, vF, aF, vL, aL, params, decel=None) -> np.ndarray:
    """Compiled cosim.fcw.algorithms.nhtsa_miss_distance (scalar ``decel`` only)."""
    A = params.decel if decel is None else decel
    par = scalars_tuple((A, params.delay, params.delay_braking, params.braking_decel))
    return bind_loop(row_loop(nhtsa_miss, np.float64), par)(R, vF, aF, vL, aL)


# --------------------------------------------------------------------------------------------
# Knipling (FCW.md section 3)


@row_algorithm({"knipling": p.KniplingParams}, reference=_alg.knipling)
def knipling(R, vF, aF, vL, aL, delay, host_decel, max_range, stopped_speed,
             lead_braking_decel):
    """Knipling et al. 1993: R <= R_w and the lead nearly stopped or braking, host faster."""
    DL = fmax(-aL, 0.0)
    lead_term = vL * vL / (2.0 * DL) if (vL >= stopped_speed and DL > 0.0) else 0.0
    rw = vF * delay + vF * vF / (2.0 * host_decel) - lead_term
    rw = fmin(fmax(rw, 0.0), max_range)
    threat = (vL < stopped_speed and vF > vL) or (vL < vF and aL < -lead_braking_decel)
    return threat and rw >= R


# --------------------------------------------------------------------------------------------
# Honda and Mazda (FCW.md section 4)


@row_algorithm({"honda": p.HondaParams}, reference=_alg.honda)
def honda(R, vF, aF, vL, aL, time_gain, offset):
    """Honda: alert when closing and R <= time_gain * (vF - vL) + offset."""
    vrel = vF - vL
    return vrel > 0.0 and time_gain * vrel + offset >= R


@row_algorithm({"mazda": p.MazdaParams}, reference=_alg.mazda)
def mazda(R, vF, aF, vL, aL, a1, a2, t1, t2, d0):
    """Mazda: alert when closing and R <= d_br (the braking distance)."""
    vrel = vF - vL
    w = vF - vrel
    d = 0.5 * (vF * vF / a1 - w * w / a2) + vF * t1 + vrel * t2 + d0
    return vF > vL and d >= R


ALGORITHMS: tuple[RowAlgorithm, ...] = tuple(
    v for v in list(globals().values()) if isinstance(v, RowAlgorithm))
"""every built-in above, in the order written (the registry registers their names)"""
