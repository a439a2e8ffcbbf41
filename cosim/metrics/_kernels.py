"""Compiled (numba) kernels of the per-step metrics: headway/TTC, histogram counts, warning
windows, acceleration/jerk statistics.

Each is a row-by-row transcription of the numpy reference next to it (same floating-point
operations in the same order; numba without ``fastmath``), so the results are identical: counts
exactly, sums in the same summation order. Fixed dtypes (float64 values, int64 codes and rows,
bool masks) so each kernel has one compiled signature, cached on disk (``cache=True``).
"""

from __future__ import annotations

import math

import numba
import numpy as np

_jit = numba.njit(cache=True, nogil=True)


@_jit
def headway_ttc_kernel(gap, v, v_leader, where):
    """((n,) time headway gap / v, (n,) TTC gap / (v - v_leader)), float64, s, in one pass:
    NaN where v <= 0, the gap is negative or not finite, or ``where`` (bool, (n,) or (0,) =
    everywhere) is False; the TTC also where the follower is not closing (v <= v_leader)."""
    n = gap.shape[0]
    thw = np.empty(n, np.float64)
    ttc = np.empty(n, np.float64)
    masked = where.shape[0] > 0
    for i in range(n):
        g = gap[i]
        s = v[i]
        ok = s > 0.0 and g >= 0.0 and math.isfinite(g) and (not masked or where[i])
        thw[i] = g / s if ok else np.nan
        closing = s - v_leader[i]
        ttc[i] = g / closing if ok and closing > 0.0 else np.nan
    return thw, ttc


@numba.njit(cache=True)
def _bin(x, lo, width, nbins):
    """Column of value x in a [under, bins..., over] row (x not NaN)."""
    f = np.floor((x - lo) / width)  # float (math.floor would convert inf to an int)
    if f < -1.0:
        f = -1.0
    elif f > nbins:
        f = float(nbins)
    return int(f) + 1


@_jit
def histogram_add_kernel(counts, values, codes, lo, width):
    """Count ``values`` (NaN skipped) into ``counts[code, column]`` in place.

    Returns 0, or -1 (nothing counted) when a code of a non-NaN value is outside
    0..counts.shape[0]-1.
    """
    ncls = counts.shape[0]
    nbins = counts.shape[1] - 2
    n = values.shape[0]
    for i in range(n):
        if values[i] == values[i] and (codes[i] < 0 or codes[i] >= ncls):
            return -1
    for i in range(n):
        x = values[i]
        if x != x:
            continue
        counts[codes[i], _bin(x, lo, width, nbins)] += 1
    return 0


# rows of WarningLog._f
_T, _MIN, _TMIN, _CLOSED, _TTC_V, _THW_V, _TTC_T, _THW_T = range(8)


@_jit
def warning_add_kernel(n0, t, include_instant, hosts, ttc_v2v, thw_v2v, ttc_true, thw_true, f,
                       host_arr, open_buf, n_open):
    """Write k = hosts.size new warnings into columns n0.. of the buffers (capacity checked by
    the caller) and append their ids to ``open_buf[n_open:]``. Returns the largest host row, or
    -1 (nothing written) if a host row is negative."""
    k = hosts.shape[0]
    hmax = -1
    for q in range(k):
        if hosts[q] < 0:
            return -1
        if hosts[q] > hmax:
            hmax = hosts[q]
    for q in range(k):
        w = n0 + q
        f[_T, w] = t
        host_arr[w] = hosts[q]
        if include_instant:
            f[_MIN, w] = ttc_true[q]
            f[_TMIN, w] = np.nan if ttc_true[q] != ttc_true[q] else t
        f[_TTC_V, w] = ttc_v2v[q]
        f[_THW_V, w] = thw_v2v[q]
        f[_TTC_T, w] = ttc_true[q]
        f[_THW_T, w] = thw_true[q]
        open_buf[n_open + q] = w
    return hmax


@_jit
def warning_update_kernel(open_buf, n_open, t, horizon, eps, thr, ttc_all, collided, f,
                          host_arr, outcome_arr, censored_arr):
    """Advance the open classification windows ``open_buf[:n_open]`` (warning ids) to time
    ``t``, in place.

    Folds each host's ground-truth TTC into its window minimum, classifies the windows that
    expired or whose host collided, and compacts the still-open ids to the front of
    ``open_buf`` (order kept). Returns the number of ids still open.
    """
    keep = 0
    t_lo = t - eps
    nc = collided.shape[0]
    for q in range(n_open):
        w = open_buf[q]
        t0 = f[_T, w]
        h = host_arr[w]
        inside = t0 + horizon >= t_lo
        if inside and t > t0 + eps:
            val = ttc_all[h]
            if val == val:
                cur = f[_MIN, w]
                if cur != cur or val < cur:
                    f[_MIN, w] = val
                    f[_TMIN, w] = t
        hit = False
        if nc and inside and t >= t0 - eps:
            for c in range(nc):
                if collided[c] == h:
                    hit = True
                    break
        if hit or t >= t0 + horizon - eps:
            if hit:
                outcome_arr[w] = 3
            elif f[_MIN, w] <= thr:
                outcome_arr[w] = 1
            else:
                outcome_arr[w] = 2
            f[_CLOSED, w] = t
            censored_arr[w] = False
        else:
            open_buf[keep] = w
            keep += 1
    return keep


@_jit
def smoothness_add_kernel(accel, on, cls, prev, dt, acc_counts, acc_lo, acc_w,
                          jerk_counts, jerk_lo, jerk_w, blk_a2, blk_j2, n_a, n_j):
    """One step of the acceleration / jerk statistics, in place.

    a = accel where on else NaN; jerk = (a - prev) / dt; prev <- a. Finite |a| and |jerk| are
    counted into the histograms, a^2 and jerk^2 summed into the block sums (flushed by the
    caller), counts into n_a / n_j. Returns 0, or -1 (nothing changed) for a class code outside
    the histograms' classes.
    """
    n = accel.shape[0]
    ncls = acc_counts.shape[0]
    for i in range(n):
        if cls[i] < 0 or cls[i] >= ncls:
            return -1
    nb_a = acc_counts.shape[1] - 2
    nb_j = jerk_counts.shape[1] - 2
    for i in range(n):
        a = accel[i] if on[i] else np.nan
        j = (a - prev[i]) / dt
        prev[i] = a
        c = cls[i]
        if math.isfinite(a):
            acc_counts[c, _bin(abs(a), acc_lo, acc_w, nb_a)] += 1
            blk_a2[c] += a * a
            n_a[c] += 1
        if math.isfinite(j):
            jerk_counts[c, _bin(abs(j), jerk_lo, jerk_w, nb_j)] += 1
            blk_j2[c] += j * j
            n_j[c] += 1
    return 0
