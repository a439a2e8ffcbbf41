"""Forward-collision-warning algorithms: pure vectorised functions (FCW.md).

Every algorithm has the signature ``f(R, vF, aF, vL, aL, params) -> (n,) bool or int level``
over all hosts at once (SI units; see FCW.md for the symbols):

R : (n,) float, m        bumper-to-bumper range to the tracked vehicle ahead
vF, aF : (n,) float      host speed (m/s) and acceleration (m/s^2, < 0 braking)
vL, aL : (n,) float      tracked lead speed (m/s) and acceleration (m/s^2, < 0 braking)

The inputs are what the host knows (its tracked V2V estimate); ground truth never enters.
A host with no tracked leader has NaN inputs: every algorithm returns no alert for any row with a
non-finite input. Negative speeds are treated as 0.

Choices made here (FCW.md leaves them open):

- CAMP: the required deceleration uses the brake-onset closing speed and the lead-moving flag
  now; D_h = -d_req is floored at ``min_decel`` (0.05 g). ``R_w = max(0, BOR + r_d)``; alert when
  ``R <= R_w``.
- NHTSA: "already braking" means a_F <= -``braking_decel`` (1 m/s^2) because the kernel sees no
  brake switch. The miss distance is the minimum of the predicted gap over the candidate times
  of FCW.md section 2 (0, t_d, the zero crossings of the closing speed in each phase while both
  move, the host's stopping time), computed exactly from constant-acceleration motion with stop
  clamps.
- Knipling: the lead term v_L^2/(2 D_L) is dropped when the lead is nearly stopped
  (v_L < 1 mph) or not braking. Limits (documented, as FCW.md asks): the rule needs a braking or
  stopped lead, so a lead slower at constant speed never triggers it; it compares stopping
  distances only, so it misses conflicts whose closest approach comes before both vehicles stop
  (a host much faster than a lead that brakes gently); R_w is clipped to 100 m.
- Honda and Mazda (FCW.md section 4 extras) alert only while closing (v_F > v_L).

These numpy functions are an independent reference, the test oracle of the algorithms. The
algorithms themselves are the row functions of :mod:`cosim.fcw.builtins` (one host at a time,
the same operations in the same order; identical alerts, tested on generated states), which the
registry evaluates and the engine compiles into its fused FCW step; ``backend="numpy"`` selects
these functions instead. A new built-in needs no function here.
"""

from __future__ import annotations

import numpy as np

from cosim.fcw.params import (
    MPH,
    CampParams,
    HondaParams,
    KniplingParams,
    MazdaParams,
    NhtsaLevelsParams,
    NhtsaParams,
    NoneParams,
)

FT = 0.3048
"""one foot in m (exact)"""
G = 9.80665
"""standard gravity, m/s^2"""


def _inputs(R, vF, aF, vL, aL):
    """As float arrays, the validity mask, and NaN-free copies (invalid rows set to 0)."""
    R, vF, aF, vL, aL = (np.asarray(x, dtype=float) for x in (R, vF, aF, vL, aL))
    R, vF, aF, vL, aL = np.broadcast_arrays(R, vF, aF, vL, aL)
    valid = np.isfinite(R) & np.isfinite(vF) & np.isfinite(aF) & np.isfinite(vL) & np.isfinite(aL)
    if valid.all():
        return valid, R, np.maximum(vF, 0.0), aF, np.maximum(vL, 0.0), aL
    z = ~valid
    R, vF, aF, vL, aL = (np.where(z, 0.0, x) for x in (R, vF, aF, vL, aL))
    return valid, R, np.maximum(vF, 0.0), aF, np.maximum(vL, 0.0), aL


def travel(v0, a, t):
    """Distance and speed after time t at constant acceleration a, speed clamped at 0.

    Parameters
    ----------
    v0 : (n,) float, m/s, >= 0
    a : (n,) float, m/s^2
    t : float or (n,) float, s, >= 0

    Returns
    -------
    s : (n,) float, m   distance travelled (a vehicle that stops stays stopped)
    v : (n,) float, m/s speed at t
    """
    v0 = np.asarray(v0, dtype=float)
    a = np.asarray(a, dtype=float)
    t = np.asarray(t, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        t_stop = np.where(a < 0.0, v0 / np.where(a < 0.0, -a, 1.0), np.inf)
    te = np.minimum(t, t_stop)
    s = v0 * te + 0.5 * a * te * te
    v = np.maximum(v0 + a * te, 0.0)
    return s, v


# --------------------------------------------------------------------------------------------
# none


def no_warning(R, vF, aF, vL, aL, params: NoneParams | None = None) -> np.ndarray:
    """The ``none`` algorithm: never alerts. Returns (n,) bool, all False."""
    shape = np.broadcast_shapes(*(np.shape(x) for x in (R, vF, aF, vL, aL)))
    return np.zeros(shape, dtype=bool)


# --------------------------------------------------------------------------------------------
# CAMP


def camp_required_decel(closing, aL, lead_moving, params: CampParams) -> np.ndarray:
    """CAMP required deceleration d_req (m/s^2, negative = deceleration), uncapped.

    Parameters
    ----------
    closing : (n,) float, m/s   brake-onset closing speed v_Fp - v_Lp
    aL : (n,) float, m/s^2      lead acceleration now
    lead_moving : (n,) bool     lead moving now
    params : CampParams         ``coefficients`` selects the set (FCW.md 1)
    """
    moving = np.asarray(lead_moving, dtype=float)
    if params.coefficients == "ft":
        # Kiefer et al. 1999, ft/s and ft/s^2
        d = -5.308 + 0.685 * (aL / FT) + 2.570 * moving - 0.086 * (closing / FT)
        return d * FT
    # alternative set, g and mph
    d = -0.164 + 0.668 * (aL / G) - 0.00368 * (closing / MPH) + 0.078 * moving
    return d * G


def camp_warning_range(R, vF, aF, vL, aL, params: CampParams) -> np.ndarray:
    """CAMP warning range R_w (m), (n,); NaN for invalid input rows. FCW.md section 1."""
    valid, R, vF, aF, vL, aL = _inputs(R, vF, aF, vL, aL)
    td = params.delay
    sF, vFp = travel(vF, aF, td)
    sL, vLp = travel(vL, aL, td)
    r_d = sF - sL
    closing = vFp - vLp
    d_req = camp_required_decel(closing, aL, vL > params.moving_speed, params)
    Dh = np.maximum(-d_req, params.min_decel)
    DL = np.maximum(-aL, 0.0)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        stop_host = vFp * vFp / (2.0 * Dh)
        dd = Dh - DL
        equal_bor = closing * closing / (2.0 * np.where(dd > 0.0, dd, 1.0))
        # speeds equalise before the lead stops
        t_eq = closing / np.where(dd > 0.0, dd, 1.0)
        t_lead_stop = np.where(DL > 0.0, vLp / np.where(DL > 0.0, DL, 1.0), np.inf)
        equalise = (DL == 0.0) | ((dd > 0.0) & (t_eq <= t_lead_stop))
        lead_first = stop_host - vLp * vLp / (2.0 * np.where(DL > 0.0, DL, 1.0))
    bor = np.where(
        closing <= 0.0,
        0.0,
        np.where(vLp <= 0.0, stop_host, np.where(equalise, equal_bor, lead_first)),
    )
    rw = np.maximum(0.0, bor + r_d)
    return np.where(valid, rw, np.nan)


def camp(R, vF, aF, vL, aL, params: CampParams) -> np.ndarray:
    """CAMP required-deceleration algorithm (the paper's "CAMP Logistic Regression").

    Alert when R <= R_w (FCW.md section 1). Returns (n,) bool.
    """
    rw = camp_warning_range(R, vF, aF, vL, aL, params)
    with np.errstate(invalid="ignore"):
        return np.asarray(R, dtype=float) <= rw  # NaN rw -> False


# --------------------------------------------------------------------------------------------
# NHTSA


def _gap_at(t, R, vF, aF, vL, aL, td, A, tsF1, tsL, vF1):
    """Predicted gap R + s_L(t) - s_F(t) under the NHTSA assumptions, (k, n) for t (k, n).

    tsF1, tsL: stopping times of host (own acceleration) and lead (inf if they never stop);
    vF1: host speed at t_d. Constant-acceleration distances with stop clamps. The candidate
    axis comes first so that every operation broadcasts along the long vehicle axis.
    """
    te = np.minimum(t, tsL)
    sL = te * (vL + (0.5 * aL) * te)
    te = np.minimum(np.minimum(t, td), tsF1)
    s1 = te * (vF + (0.5 * aF) * te)
    te = np.minimum(np.maximum(t - td, 0.0), vF1 / A)
    s2 = te * (vF1 - (0.5 * A) * te)
    return (R + sL) - (s1 + s2)


def nhtsa_miss_distance(R, vF, aF, vL, aL, params: NhtsaParams, decel=None) -> np.ndarray:
    """NHTSA miss distance (m, signed; negative = predicted contact), (n,). FCW.md section 2.

    Phase 1, [0, t_d]: both vehicles keep their accelerations (speeds clamped at 0). Phase 2:
    the host decelerates at A until it stops; the lead keeps a_L until it stops. The miss
    distance is the minimum of the gap over the candidate times. NaN for invalid rows.

    ``decel`` overrides ``params.decel`` (A, m/s^2; scalar or (n,)).
    """
    valid, R, vF, aF, vL, aL = _inputs(R, vF, aF, vL, aL)
    n = R.shape
    R, vF, aF, vL, aL = (x.reshape(-1) for x in (R, vF, aF, vL, aL))
    A = np.broadcast_to(np.asarray(params.decel if decel is None else decel, float), R.shape)
    td = np.where(aF <= -params.braking_decel, params.delay_braking, params.delay)
    inf = np.inf
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        # stopping times in phase 1 (own acceleration)
        tsF1 = np.where(aF < 0.0, vF / np.where(aF < 0.0, -aF, 1.0), inf)
        tsL = np.where(aL < 0.0, vL / np.where(aL < 0.0, -aL, 1.0), inf)
        # phase 1 crossing of the closing speed: vF + aF t = vL + aL t
        da1 = aL - aF
        t1 = np.where(da1 > 0.0, (vF - vL) / np.where(da1 > 0.0, da1, 1.0), inf)
        ok1 = (t1 > 0.0) & (t1 < td) & (t1 < tsF1) & (t1 < tsL)
        t1 = np.where(ok1, t1, inf)
        # state at t_d
        _, vF1 = travel(vF, aF, td)
        _, vL1 = travel(vL, aL, td)
        host_stop = np.where(tsF1 <= td, tsF1, td + vF1 / A)
        # phase 2 crossing: vF1 - A s = vL1 + aL s
        da2 = aL + A
        s2 = np.where(da2 > 0.0, (vF1 - vL1) / np.where(da2 > 0.0, da2, 1.0), inf)
        t2 = td + s2
        ok2 = (s2 > 0.0) & (t2 < host_stop) & (t2 < tsL)
        t2 = np.where(ok2, t2, inf)
    # candidates, (k, n): t = 0 gives R itself; t_d, the two crossings, the host's stop
    cand = np.stack([td, t1, t2, host_stop])
    finite = np.isfinite(cand)
    gaps = _gap_at(np.where(finite, cand, 0.0), R, vF, aF, vL, aL, td, A, tsF1, tsL, vF1)
    miss = np.minimum(R, np.where(finite, gaps, inf).min(axis=0))
    return np.where(valid.reshape(-1), miss, np.nan).reshape(n)


def nhtsa_threshold(vF, params: NhtsaParams) -> np.ndarray:
    """Alert threshold d_th = threshold_base + lookahead * v_F (m), (n,)."""
    return params.threshold_base + params.lookahead * np.maximum(np.asarray(vF, float), 0.0)


def nhtsa(R, vF, aF, vL, aL, params: NhtsaParams) -> np.ndarray:
    """NHTSA miss-distance algorithm, one sensitivity setting (A = ``params.decel``).

    Alert when the miss distance <= d_th. Returns (n,) bool. FCW.md section 2.
    """
    miss = nhtsa_miss_distance(R, vF, aF, vL, aL, params)
    with np.errstate(invalid="ignore"):
        return miss <= nhtsa_threshold(vF, params)


def nhtsa_level(R, vF, aF, vL, aL, params: NhtsaLevelsParams) -> np.ndarray:
    """The three NHTSA settings together: the most severe level that fires, (n,) int8.

    0 = none, 1 = early, 2 = intermediate, 3 = imminent (``params.levels`` = the three A values,
    early first). FCW.md section 2, last paragraph.
    """
    th = nhtsa_threshold(vF, params)
    level = np.zeros(np.shape(th), dtype=np.int8)
    for k, A in enumerate(params.levels, start=1):
        miss = nhtsa_miss_distance(R, vF, aF, vL, aL, params, decel=A)
        with np.errstate(invalid="ignore"):
            level = np.where(miss <= th, np.int8(k), level)
    return level


# --------------------------------------------------------------------------------------------
# Knipling


def knipling_warning_range(R, vF, aF, vL, aL, params: KniplingParams) -> np.ndarray:
    """Knipling et al. 1993 warning range R_w (m), clipped to [0, max_range]; NaN if invalid."""
    valid, R, vF, aF, vL, aL = _inputs(R, vF, aF, vL, aL)
    DL = np.maximum(-aL, 0.0)
    lead_term_on = (vL >= params.stopped_speed) & (DL > 0.0)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        lead_term = np.where(lead_term_on, vL * vL / (2.0 * np.where(DL > 0.0, DL, 1.0)), 0.0)
    rw = vF * params.delay + vF * vF / (2.0 * params.host_decel) - lead_term
    rw = np.clip(rw, 0.0, params.max_range)
    return np.where(valid, rw, np.nan)


def knipling(R, vF, aF, vL, aL, params: KniplingParams) -> np.ndarray:
    """Knipling et al. 1993: alert when R <= R_w and the lead is nearly stopped or braking
    while the host is faster. Returns (n,) bool. FCW.md section 3 (limits: module docstring)."""
    valid, R_, vF_, _, vL_, aL_ = _inputs(R, vF, aF, vL, aL)
    rw = knipling_warning_range(R, vF, aF, vL, aL, params)
    threat = ((vL_ < params.stopped_speed) & (vF_ > vL_)) | (
        (vL_ < vF_) & (aL_ < -params.lead_braking_decel)
    )
    with np.errstate(invalid="ignore"):
        return valid & threat & (rw >= R_)


# --------------------------------------------------------------------------------------------
# Extras (FCW.md section 4)


def honda(R, vF, aF, vL, aL, params: HondaParams) -> np.ndarray:
    """Honda: alert when closing and R <= time_gain * (v_F - v_L) + offset. (n,) bool."""
    valid, R, vF, _, vL, _ = _inputs(R, vF, aF, vL, aL)
    vrel = vF - vL
    return valid & (vrel > 0.0) & (params.time_gain * vrel + params.offset >= R)


def mazda_distance(vF, vL, params: MazdaParams) -> np.ndarray:
    """Mazda braking distance d_br (m), (n,): v = v_F, v_rel = v_F - v_L."""
    v = np.maximum(np.asarray(vF, float), 0.0)
    vrel = v - np.maximum(np.asarray(vL, float), 0.0)
    p = params
    return 0.5 * (v * v / p.a1 - (v - vrel) ** 2 / p.a2) + v * p.t1 + vrel * p.t2 + p.d0


def mazda(R, vF, aF, vL, aL, params: MazdaParams) -> np.ndarray:
    """Mazda: alert when closing and R <= d_br. (n,) bool."""
    valid, R, vF, _, vL, _ = _inputs(R, vF, aF, vL, aL)
    return valid & (vF > vL) & (mazda_distance(vF, vL, params) >= R)
