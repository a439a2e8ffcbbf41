"""Compiled (numba) kernels of the radio's hot path: one call per stage, explicit loops over rows.

Each kernel reproduces a numpy expression chain of :mod:`cosim.network.radio` (the reference,
``Radio(..., backend="numpy")``) operation by operation, in the same floating-point order, so
the two backends give the same receptions, estimates and metrics (tests/network/test_kernels.py:
integers and booleans exactly, floats within 1e-12 relative; sin/cos/exp may differ by an ulp
between numpy's and LLVM's implementations).

- :func:`set_truth`: copy the fleet's truth into the (6, n) truth array, activity and finiteness,
  the Verlet-list validity test and (when the list is still valid) the range test of its pairs:
  the in-range pairs of the next batch, in the list's (lexicographic) order.
- :func:`build_pairs`: the Verlet list, all active pairs (a < b) within ``reach``, from a cell
  list (cells of side ``reach``, linear in the fleet size), sorted lexicographically.
- :func:`range_pairs`: the range test alone (after a rebuild).
- :func:`batch`: one broadcast batch: the senders' ring-buffer row, the loss decision of every
  directed link from the loss bytes (or uniforms), ``last_rx`` updates, the totals and the
  sampled per-link histograms; when a byte ties the threshold it returns and is called again
  (phase 1) with the uniforms drawn after the bytes.
- :func:`estimate`: gather each (host, target) track and extrapolate it (constant acceleration
  or constant speed, constant curvature), NaN where invalid.
- :func:`tracking_errors`: score estimates against the truth into the age-binned accumulators.

Lazy reception (``RadioParams.reception = "lazy"``, see :mod:`cosim.network.radio`):
:func:`link_uniform` (the counter-based per-packet uniform), :func:`lazy_truth`,
:func:`lazy_batch` (buffers and batch ring only), :func:`lazy_sample` (a sampled batch's links
counted, cell list in the same pass; :func:`lazy_links` over a pair list as the fallback),
:func:`lazy_resolve`, :func:`estimate_lazy` (resolve + :func:`estimate`), :func:`reset_lazy`.

All kernels are ``@numba.njit(cache=True)`` without fastmath or parallel; arguments always have
the same dtypes (float64, int64, int32 for ``last_rx``, uint8 for the loss bytes, bool). Hot
loops call no jitted helper that takes arrays: such a call reference-counts each array
argument (atomic operations), ~45-90 ns per link here, even with ``inline="always"``.
"""

from __future__ import annotations

import math

import numba
import numpy as np

_TINY = 1e-300  # same guard as cosim.network.estimator


@numba.njit(cache=True)
def _extrapolate1(x, y, v, a, h, w, dt, constant_speed, max_curvature):
    """Scalar :func:`cosim.network.estimator.extrapolate`: (x, y, speed, accel, heading,
    yaw_rate) after ``dt`` (scalars only: no array reference counting per call)."""
    if constant_speed:
        v_end = v + 0.0 * dt
        s = v * dt
        a_out = a + 0.0 * dt
    else:
        v_lin = a * dt + v
        stopped = v_lin <= 0.0 and a <= 0.0
        v_end = v_lin if v_lin >= 0.0 else 0.0
        if stopped:
            s = v * v / max(-2.0 * a, _TINY)
            a_out = 0.0
        else:
            s = (v + v_end) * (0.5 * dt)
            a_out = a
    kappa = w / v if v > 0.0 else 0.0
    if kappa > max_curvature:
        kappa = max_curvature
    if kappa < -max_curvature:
        kappa = -max_curvature
    half = kappa * s * 0.5
    sinc = math.sin(half) / half if half != 0.0 else 1.0
    chord = s * sinc
    ang = h + half
    return (x + chord * math.cos(ang), y + chord * math.sin(ang), v_end, a_out, ang + half,
            kappa * v_end)


@numba.njit(cache=True, inline="always")
def delivery_nakagami(d2, per, fading2):
    """P(delivered) at squared distance ``d2`` (m^2): (1 - per) times the Nakagami-m (m = 3)
    reception probability, ``fading2`` the fading range squared (the numpy reference:
    :func:`cosim.network.loss.nakagami_reception`)."""
    u = d2 / fading2
    return (1.0 - per) * (math.exp(-3.0 * u) * (1.0 + 3.0 * u + 4.5 * u * u))


@numba.njit(cache=True, inline="always")
def pair_d2(truth, a, b):
    """m^2: the squared distance between rows ``a`` and ``b`` of ``truth`` (x row 0, y row 1)."""
    dx = truth[0, a] - truth[0, b]
    dy = truth[1, a] - truth[1, b]
    return dx * dx + dy * dy


@numba.njit(cache=True)
def range_pairs(truth, pa, pb, comm2, in_a, in_b, in_d2):
    """In-range pairs of the Verlet list: writes them to in_a, in_b, in_d2; returns the count."""
    m = 0
    for q in range(pa.shape[0]):
        a = pa[q]
        b = pb[q]
        d2 = pair_d2(truth, a, b)
        if d2 <= comm2:
            in_a[m] = a
            in_b[m] = b
            in_d2[m] = d2
            m += 1
    return m


@numba.njit(cache=True)
def set_truth(x, y, v, a, h, w, on, sub_index, truth, active, n_snd_sub, force, xb, yb,
              active_b, half2, pa, pb, comm2, in_a, in_b, in_d2):
    """Store the truth and prepare the next batch.

    Rows with ``on`` False or a non-finite field become inactive and their truth 0 (as the
    reference). Counts the active senders per sub-batch into ``n_snd_sub``. Returns the number
    of in-range pairs (written to in_a, in_b, in_d2), or -1 when the Verlet list must be
    rebuilt first (``force``, the active set changed, or a row moved more than half the skin).
    """
    n = truth.shape[1]
    changed = force
    for s in range(n_snd_sub.shape[0]):
        n_snd_sub[s] = 0
    for i in range(n):
        total = x[i] + y[i]
        total += v[i]
        total += a[i]
        total += h[i]
        total += w[i]
        act = on[i] and math.isfinite(total)
        if act:
            truth[0, i] = x[i]
            truth[1, i] = y[i]
            truth[2, i] = v[i]
            truth[3, i] = a[i]
            truth[4, i] = h[i]
            truth[5, i] = w[i]
            n_snd_sub[sub_index[i]] += 1
        else:
            for f in range(6):
                truth[f, i] = 0.0
        active[i] = act
        if act != active_b[i]:
            changed = True
    if changed:
        return -1
    for i in range(n):
        dx = truth[0, i] - xb[i]
        dy = truth[1, i] - yb[i]
        if dx * dx + dy * dy > half2:
            return -1
    return range_pairs(truth, pa, pb, comm2, in_a, in_b, in_d2)


@numba.njit(cache=True)
def _cell_pairs(store, x, y, rows, cx, cy, mx, my, ny, ukey, ustart, nu, srow, reach2, pa, pb):
    """Count (``store`` False) or write the pairs of :func:`build_pairs`, unsorted; returns the
    count. (Two passes into fixed arrays: an array re-bound inside a loop is reference-counted
    at every use.)"""
    p = 0
    for i in range(rows.shape[0]):
        a = rows[i]
        xa = x[a]
        ya = y[a]
        for ddx in range(-1, 2):
            ix = cx[i] + ddx
            if ix < 0 or ix > mx:
                continue
            for ddy in range(-1, 2):
                iy = cy[i] + ddy
                if iy < 0 or iy > my:
                    continue
                kk = ix * ny + iy
                lo = 0
                hi = nu
                while lo < hi:  # first distinct cell >= kk
                    mid = (lo + hi) >> 1
                    if ukey[mid] < kk:
                        lo = mid + 1
                    else:
                        hi = mid
                if lo == nu or ukey[lo] != kk:
                    continue
                for q in range(ustart[lo], ustart[lo + 1]):
                    b = srow[q]
                    if b > a:
                        dx = xa - x[b]
                        dy = ya - y[b]
                        if dx * dx + dy * dy <= reach2:
                            if store:
                                pa[p] = a
                                pb[p] = b
                            p += 1
    return p


@numba.njit(cache=True)
def build_pairs(x, y, active, reach):
    """All active pairs (a, b), a < b, within ``reach`` (m), sorted by (a, b): (p,) int64 twice.

    Cell list with cells of side ``reach``: the active rows sorted (stably) by cell, the
    distinct cells and where each starts; each row looks at the 3 x 3 cells around its own
    (binary search among the distinct cells) and keeps the rows b > a within reach; the pairs
    are then put in lexicographic order by two stable counting sorts (by b, then by a).
    """
    rows = np.flatnonzero(active)
    m = rows.shape[0]
    if m < 2:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    inv = 1.0 / reach
    xmin = x[rows[0]]
    ymin = y[rows[0]]
    for r in rows:
        xmin = min(xmin, x[r])
        ymin = min(ymin, y[r])
    cx = np.empty(m, np.int64)
    cy = np.empty(m, np.int64)
    mx = 0
    my = 0
    for i in range(m):
        r = rows[i]
        cx[i] = np.int64(math.floor((x[r] - xmin) * inv))
        cy[i] = np.int64(math.floor((y[r] - ymin) * inv))
        mx = max(mx, cx[i])
        my = max(my, cy[i])
    ny = my + 1
    key = cx * ny + cy
    order = np.argsort(key, kind="mergesort")
    srow = rows[order]
    # distinct cells (ascending) and the start of each in srow; ustart[nu] = m
    ukey = np.empty(m, np.int64)
    ustart = np.empty(m + 1, np.int64)
    nu = 0
    for q in range(m):
        kq = key[order[q]]
        if nu == 0 or kq != ukey[nu - 1]:
            ukey[nu] = kq
            ustart[nu] = q
            nu += 1
    ustart[nu] = m
    reach2 = reach * reach
    p = _cell_pairs(False, x, y, rows, cx, cy, mx, my, ny, ukey, ustart, nu, srow, reach2,
                    np.empty(0, np.int64), np.empty(0, np.int64))
    pa = np.empty(p, np.int64)
    pb = np.empty(p, np.int64)
    _cell_pairs(True, x, y, rows, cx, cy, mx, my, ny, ukey, ustart, nu, srow, reach2, pa, pb)
    # lexicographic order: stable counting sort by b, then by a (O(p + n))
    n = x.shape[0]
    cnt = np.zeros(n + 1, np.int64)
    sa = np.empty(p, np.int64)
    sbb = np.empty(p, np.int64)
    for q in range(p):
        cnt[pb[q] + 1] += 1
    for v in range(n):
        cnt[v + 1] += cnt[v]
    for q in range(p):
        w = cnt[pb[q]]
        cnt[pb[q]] = w + 1
        sa[w] = pa[q]
        sbb[w] = pb[q]
    cnt[:] = 0
    for q in range(p):
        cnt[sa[q] + 1] += 1
    for v in range(n):
        cnt[v + 1] += cnt[v]
    out_a = np.empty(p, np.int64)
    out_b = np.empty(p, np.int64)
    for q in range(p):
        w = cnt[sa[q]]
        cnt[sa[q]] = w + 1
        out_a[w] = sa[q]
        out_b[w] = sbb[q]
    return out_a, out_b


@numba.njit(cache=True)
def batch(phase, g, row, sb, sub_mode, active, sub_index, truth, t_truth, buf, buf_tref,
          buf_slot, in_a, in_b, in_d2, m_in, lossbytes, lo, frac, nakagami, uniforms, per,
          fading2, last_rx, n, counts, sample, dist_hist, gap_hist, inv_bin, n_dist, n_gap,
          ties, olds, nt_in):
    """Send batch ``g`` (slot) of sub-batch ``sb`` and deliver it; returns the number of ties.

    Directed link i (0 <= i < 2 m_in): first every a -> b link of the in-range pairs, in list
    order, then every b -> a link; links whose sender does not send in sub-batch ``sb`` are
    not attempted. ``counts`` = [broadcasts, attempted, delivered].

    ``phase`` 0: write the senders' ring-buffer row, then decide and apply every link.
    Constant loss: lost when ``lossbytes[i] < lo``, delivered when greater; a byte equal to
    ``lo`` is a tie, left undecided and listed in ``ties`` (in link order, attempted or not:
    the reference draws a uniform for each). Nakagami: delivered when ``uniforms[i]`` <
    (1 - per) P_nak(d). ``phase`` 1 (when phase 0 returned ties): decide the ``nt_in`` tied
    links with the uniforms drawn after the bytes (``uniforms[j]`` < ``frac``: lost) and
    apply them. Applying a link: totals, ``last_rx[host, sender] = g`` when delivered, and
    when ``sample`` the distance and inter-reception-gap histograms (``olds``: scratch, the
    previous ``last_rx`` of each link of the phase, -2 for links not applied).

    (One loop body for both phases rather than a helper: a call of a jitted helper with array
    arguments reference-counts each array, ~45 ns per link, more than the work itself.)
    """
    if phase == 0:
        for i in range(active.shape[0]):
            snd = active[i] and (not sub_mode or sub_index[i] == sb)
            if snd:
                counts[0] += 1
            if snd or not sub_mode:
                for f in range(6):
                    buf[f, row, i] = truth[f, i]
                buf_tref[row, i] = t_truth
                buf_slot[row, i] = g if snd else -1
        count = 2 * m_in
    else:
        count = nt_in
    nt = 0
    att = 0
    dlv = 0
    for jj in range(count):
        i = jj if phase == 0 else ties[jj]
        first = i < m_in
        q = i if first else i - m_in
        sender = in_a[q] if first else in_b[q]
        if phase == 0:
            if nakagami:
                p_ok = delivery_nakagami(in_d2[q], per, fading2)
                ok = uniforms[i] < p_ok
            else:
                byte = np.int64(lossbytes[i])
                if byte == lo:
                    ties[nt] = i
                    nt += 1
                    olds[jj] = -2
                    continue
                ok = byte > lo
        else:
            ok = not uniforms[jj] < frac
        if sub_mode and sub_index[sender] != sb:
            olds[jj] = -2
            continue
        host = in_b[q] if first else in_a[q]
        att += 1
        flat = host * n + sender
        old = last_rx[flat]
        olds[jj] = old
        # branchless: the loss outcome is random, a branch on it mispredicts a third of the time
        dlv += ok
        last_rx[flat] = g if ok else old
    if sample:  # histograms in a pass of their own: in the loop above they slow every batch
        for jj in range(count):
            old = olds[jj]
            if old == -2:
                continue
            i = jj if phase == 0 else ties[jj]
            first = i < m_in
            q = i if first else i - m_in
            sender = in_a[q] if first else in_b[q]
            host = in_b[q] if first else in_a[q]
            ok = last_rx[host * n + sender] == g  # g is new: only this batch wrote it
            db = np.int64(math.sqrt(in_d2[q]) * inv_bin)
            if db > n_dist - 1:
                db = n_dist - 1
            dist_hist[2 * db + (1 if ok else 0)] += 1
            if ok and old >= 0:
                gap = g - old
                if gap > n_gap + 1:
                    gap = n_gap + 1
                gap_hist[gap] += 1
    counts[1] += att
    counts[2] += dlv
    return nt


@numba.njit(cache=True)
def estimate(hosts, targets, t, last_rx, phase, buf, buf_tref, buf_slot, length, period, t0,
             timeout, constant_speed, max_curvature, out, valid):
    """Each host's estimate of its target at ``t``: out rows x, y, speed, accel, heading,
    yaw_rate, length, age (8, m); ``valid`` (m,). Returns -1, or the first position of a row
    index out of range (the caller raises)."""
    n = last_rx.shape[0]
    K = buf_slot.shape[0]
    nan = np.nan
    for i in range(hosts.shape[0]):
        h = hosts[i]
        tg = targets[i]
        if h < 0 or h >= n or tg >= n:
            return i
        ok = False
        age = np.inf
        r = 0
        t_tx = 0.0
        if tg >= 0:
            slot = np.int64(last_rx[h, tg])
            if slot >= 0:
                t_tx = slot * period
                t_tx += t0
                t_tx += phase[tg]
                age = t - t_tx
                r = slot % K
                ok = buf_slot[r, tg] == slot and age <= timeout
        out[7, i] = age
        valid[i] = ok
        if not ok:
            for f in range(7):
                out[f, i] = nan
            continue
        tref = buf_tref[r, tg]
        x0 = buf[0, r, tg]
        y0 = buf[1, r, tg]
        v0 = buf[2, r, tg]
        a0 = buf[3, r, tg]
        h0 = buf[4, r, tg]
        w0 = buf[5, r, tg]
        if constant_speed:  # rebuild the sent message, then constant speed from it
            x0, y0, v0, a0, h0, w0 = _extrapolate1(x0, y0, v0, a0, h0, w0, t_tx - tref, False,
                                                   max_curvature)
            e = _extrapolate1(x0, y0, v0, a0, h0, w0, age, True, max_curvature)
        else:
            e = _extrapolate1(x0, y0, v0, a0, h0, w0, t - tref, False, max_curvature)
        for f in range(6):
            out[f, i] = e[f]
        out[6, i] = length[tg]
    return -1


@numba.njit(cache=True)
def tracking_errors(ex, ey, es, age, valid, tx, ty, ts, period, err_count, err_f):
    """Accumulate position / speed errors of valid rows by age bin (one period wide).

    ``err_f`` rows: position sum, sum of squares, max; speed sum, sum of squares, max. Sums are
    formed per call and then added, as the reference's ``np.bincount`` does.
    """
    nb = err_count.shape[0]
    s = np.zeros((4, nb))
    for i in range(ex.shape[0]):
        if not valid[i]:
            continue
        b = np.int64(age[i] / period)
        if b < 0:
            b = 0
        if b > nb - 1:
            b = nb - 1
        pos = math.hypot(ex[i] - tx[i], ey[i] - ty[i])
        spd = abs(es[i] - ts[i])
        err_count[b] += 1
        s[0, b] += pos
        s[1, b] += pos * pos
        s[2, b] += spd
        s[3, b] += spd * spd
        err_f[2, b] = max(err_f[2, b], pos)
        err_f[5, b] = max(err_f[5, b], spd)
    for b in range(nb):
        err_f[0, b] += s[0, b]
        err_f[1, b] += s[1, b]
        err_f[3, b] += s[2, b]
        err_f[4, b] += s[3, b]


# ---------------------------------------------------------------------- lazy receptions
# (RadioParams.reception = "lazy"; see cosim.network.radio for the model)

_GAMMA = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
_U53 = 1.0 / 9007199254740992.0  # 2^-53


@numba.njit(cache=True)
def link_uniform(seed, g, sender, host, n):
    """U[0, 1) of the packet of slot ``g`` from ``sender`` to ``host`` (rows of an n-row fleet).

    SplitMix64 (Steele, Lea and Flood 2014) evaluated at the counter ``key = (g n + sender) n +
    host``: the key-th output of the SplitMix64 stream seeded with ``seed`` (uint64), i.e. the
    finaliser of ``seed + (key + 1) * 0x9E3779B97F4A7C15``; its upper 53 bits / 2^53. Distinct
    (slot, sender, host) have distinct keys (up to g ~ 2^64 / n^2), so every packet-receiver
    pair has its own draw, whatever the order in which they are asked for.
    """
    nu = np.uint64(n)
    key = (np.uint64(g) * nu + np.uint64(sender)) * nu + np.uint64(host)
    z = seed + (key + np.uint64(1)) * _GAMMA
    z = (z ^ (z >> np.uint64(30))) * _MIX1
    z = (z ^ (z >> np.uint64(27))) * _MIX2
    z = z ^ (z >> np.uint64(31))
    return np.float64(z >> np.uint64(11)) * _U53


@numba.njit(cache=True)
def lazy_truth(x, y, v, a, h, w, on, truth, active):
    """:func:`set_truth` without the neighbour list: store the truth, activity and finiteness
    (inactive or non-finite rows: inactive, truth 0)."""
    for i in range(truth.shape[1]):
        _truth_row(i, x[i], y[i], v[i], a[i], h[i], w[i], on[i], truth, active)


@numba.njit(cache=True)
def lazy_truth_curvature(x, y, v, a, h, curvature, on, truth, active):
    """:func:`lazy_truth` with the yaw rate computed as speed x path curvature
    (:func:`cosim.dynamics.yaw_rate`, the same product) instead of passed in."""
    for i in range(truth.shape[1]):
        _truth_row(i, x[i], y[i], v[i], a[i], h[i], v[i] * curvature[i], on[i], truth, active)


@numba.njit(cache=True, inline="always")
def _truth_row(i, x, y, v, a, h, w, on, truth, active):
    total = x + y
    total += v
    total += a
    total += h
    total += w
    act = on and math.isfinite(total)
    if act:
        truth[0, i] = x
        truth[1, i] = y
        truth[2, i] = v
        truth[3, i] = a
        truth[4, i] = h
        truth[5, i] = w
    else:
        for f in range(6):
            truth[f, i] = 0.0
    active[i] = act


@numba.njit(cache=True)
def lazy_batch(j, g, sb, sub_mode, active, sub_index, truth, t_truth, buf, buf_tref, buf_slot,
               counts, ring, ring_on, ring_j):
    """Batch ``j`` (slot ``g``, sub-batch ``sb``) without deciding any reception: the senders'
    ring-buffer row (as :func:`batch`, phase 0) and row ``j mod R`` of the batch ring (every
    row's range-test position ``ring[0:2]`` and activity ``ring_on``; ``ring_j`` = j). Returns
    the number of senders."""
    row = g % buf_slot.shape[0]
    rr = j % ring_j.shape[0]
    nsnd = 0
    for i in range(active.shape[0]):
        act = active[i]
        snd = act and (not sub_mode or sub_index[i] == sb)
        if snd:
            nsnd += 1
        if snd or not sub_mode:
            for f in range(6):
                buf[f, row, i] = truth[f, i]
            buf_tref[row, i] = t_truth
            buf_slot[row, i] = g if snd else -1
        ring[0, rr, i] = truth[0, i]
        ring[1, rr, i] = truth[1, i]
        ring_on[rr, i] = act
    ring_j[rr] = j
    counts[0] += nsnd
    return nsnd


@numba.njit(cache=True)
def lazy_links(pa, pb, truth, sub_index, sb, sub_mode, g, seed, per, nakagami, fading2, counts,
               dist_hist, inv_bin, n_dist):
    """Sampled batch: decide (with the same per-packet uniforms the pairs will see) every
    directed link of the in-range pairs (pa, pb) whose sender sends in sub-batch ``sb`` and
    count them: totals ``counts[1:3]`` and the distance histogram. No pair state changes."""
    n = truth.shape[1]
    att = 0
    dlv = 0
    p_ok = 1.0 - per
    for q in range(pa.shape[0]):
        a = pa[q]
        b = pb[q]
        d2 = pair_d2(truth, a, b)
        if nakagami:
            p_ok = delivery_nakagami(d2, per, fading2)
        db = np.int64(math.sqrt(d2) * inv_bin)
        if db > n_dist - 1:
            db = n_dist - 1
        for k in range(2):
            s = a if k == 0 else b
            h = b if k == 0 else a
            if sub_mode and sub_index[s] != sb:
                continue
            ok = link_uniform(seed, g, s, h, n) < p_ok
            att += 1
            dlv += ok
            dist_hist[2 * db + (1 if ok else 0)] += 1
    counts[1] += att
    counts[2] += dlv


@numba.njit(cache=True)
def lazy_resolve(hosts, targets, jlast, sub, sub_index, ring, ring_on, ring_j, seed, comm2, per,
                 nakagami, fading2, pairs, gap_hist, n_gap):
    """Decide every still undecided chance of the (host, target) pairs up to batch ``jlast``.

    ``pairs`` (3, n, n) int32: [0] last slot received (last_rx), [1] last slot decided
    (resolved through), [2] slot of the last reception if the pair has been decided without a
    hole since (else -1; the base of the inter-reception gaps). For each pair, in slot order,
    the slots g after max(resolved, g_last - K) (K = slots in the batch ring), g_last = the
    sender's last slot whose batch j = g sub + sub_index has run: a chance when ring row j
    holds batch j, both rows were active and within range there; delivered when
    :func:`link_uniform` < (1 - per) [P_nak(d)]. A hole (undecided slots older than the ring)
    sets [2] to -1. Targets < 0 and host == target are skipped. Returns -1, or the first
    position of a row index out of range.
    """
    n = pairs.shape[1]
    R = ring_j.shape[0]
    K = R // sub
    rx = pairs[0]
    res = pairs[1]
    gf = pairs[2]
    p_ok = 1.0 - per
    for i in range(hosts.shape[0]):
        h = hosts[i]
        s = targets[i]
        if h < 0 or h >= n or s >= n:
            return i
        if s < 0 or s == h:
            continue
        si = sub_index[s]
        gl = (jlast - si) // sub
        r0 = np.int64(res[h, s])
        if r0 >= gl:
            continue
        start = r0 + 1
        g_lo = gl - K + 1
        base = np.int64(gf[h, s])
        if start < g_lo:
            start = g_lo
            base = -1
        last = np.int64(rx[h, s])
        a = min(h, s)
        b = max(h, s)
        for g in range(start, gl + 1):
            jj = g * sub + si
            rr = jj % R
            if ring_j[rr] != jj or not (ring_on[rr, s] and ring_on[rr, h]):
                continue
            dx = ring[0, rr, a] - ring[0, rr, b]
            dy = ring[1, rr, a] - ring[1, rr, b]
            d2 = dx * dx + dy * dy
            if d2 > comm2:
                continue
            if nakagami:
                p_ok = delivery_nakagami(d2, per, fading2)
            if link_uniform(seed, g, s, h, n) < p_ok:
                if base >= 0:
                    gap = g - base
                    if gap > n_gap + 1:
                        gap = n_gap + 1
                    gap_hist[gap] += 1
                base = g
                last = g
        rx[h, s] = last
        res[h, s] = gl
        gf[h, s] = base
    return -1


@numba.njit(cache=True)
def estimate_lazy(hosts, targets, t, jlast, sub, sub_index, ring, ring_on, ring_j, seed, comm2,
                  per, nakagami, fading2, pairs, gap_hist, n_gap, phase, buf, buf_tref,
                  buf_slot, length, period, t0, timeout, constant_speed, max_curvature, out,
                  valid):
    """:func:`lazy_resolve` of the pairs, then :func:`estimate` from ``pairs[0]`` (one call)."""
    bad = lazy_resolve(hosts, targets, jlast, sub, sub_index, ring, ring_on, ring_j, seed, comm2,
                       per, nakagami, fading2, pairs, gap_hist, n_gap)
    if bad >= 0:
        return bad
    return estimate(hosts, targets, t, pairs[0], phase, buf, buf_tref, buf_slot, length, period,
                    t0, timeout, constant_speed, max_curvature, out, valid)


@numba.njit(cache=True)
def reset_lazy(rows, jlast, sub, sub_index, pairs, buf_slot):
    """Forget the rows' pairs in both directions and mark them decided through batch
    ``jlast`` (nothing before the reset counts); the rows' sent messages are dropped."""
    n = pairs.shape[1]
    for q in range(rows.shape[0]):
        r = rows[q]
        for k in range(buf_slot.shape[0]):
            buf_slot[k, r] = -1
        for o in range(n):
            # r as host (sender o) and r as sender (host o)
            pairs[0, r, o] = -1
            pairs[1, r, o] = (jlast - sub_index[o]) // sub
            pairs[2, r, o] = -1
            pairs[0, o, r] = -1
            pairs[1, o, r] = (jlast - sub_index[r]) // sub
            pairs[2, o, r] = -1


@numba.njit(cache=True)
def lazy_sample(truth, active, sub_index, sb, sub_mode, g, seed, per, nakagami, fading2, reach,
                counts, dist_hist, inv_bin, n_dist):
    """:func:`lazy_links` of every active pair within ``reach`` (m), found in the same pass.

    Cell list (cells of side ``reach``, rows counting-sorted by cell) visited with a half
    stencil (own cell after the row, then the 4 forward cells), so each candidate pair is
    tested once and no pair list is built; the order does not matter (the draws are keyed by
    the link). Returns 1, or 0 when the grid would have more than 16 m + 64 cells for m active
    rows (the caller then uses :func:`build_pairs` + :func:`lazy_links`).
    """
    n = truth.shape[1]
    rows = np.empty(n, np.int64)
    m = 0
    xmin = np.inf
    ymin = np.inf
    xmax = -np.inf
    ymax = -np.inf
    for i in range(n):
        if active[i]:
            rows[m] = i
            m += 1
            xmin = min(xmin, truth[0, i])
            xmax = max(xmax, truth[0, i])
            ymin = min(ymin, truth[1, i])
            ymax = max(ymax, truth[1, i])
    if m < 2:
        return 1
    inv = 1.0 / reach
    nxg = np.int64(math.floor((xmax - xmin) * inv)) + 1
    nyg = np.int64(math.floor((ymax - ymin) * inv)) + 1
    if nxg * nyg > 16 * m + 64:
        return 0
    ncell = nxg * nyg
    start = np.zeros(ncell + 1, np.int64)
    cell = np.empty(m, np.int64)
    for q in range(m):
        r = rows[q]
        c = np.int64(math.floor((truth[0, r] - xmin) * inv)) * nyg + np.int64(
            math.floor((truth[1, r] - ymin) * inv))
        cell[q] = c
        start[c + 1] += 1
    for c in range(ncell):
        start[c + 1] += start[c]
    fill = start[:ncell].copy()
    srt = np.empty(m, np.int64)
    for q in range(m):
        c = cell[q]
        srt[fill[c]] = rows[q]
        fill[c] += 1
    comm2 = reach * reach
    p_ok = 1.0 - per
    att = 0
    dlv = 0
    for c in range(ncell):
        cx = c // nyg
        cy = c - cx * nyg
        for i in range(start[c], start[c + 1]):
            a = srt[i]
            xa = truth[0, a]
            ya = truth[1, a]
            for k in range(5):  # own cell (after i), then (+1,-1), (+1,0), (+1,+1), (0,+1)
                if k == 0:
                    lo = i + 1
                    hi = start[c + 1]
                else:
                    ddx = 0 if k == 4 else 1
                    ddy = 1 if k == 4 else k - 2
                    ix = cx + ddx
                    iy = cy + ddy
                    if ix >= nxg or iy < 0 or iy >= nyg:
                        continue
                    d = ix * nyg + iy
                    lo = start[d]
                    hi = start[d + 1]
                for jp in range(lo, hi):
                    b = srt[jp]
                    dx = xa - truth[0, b]
                    dy = ya - truth[1, b]
                    d2 = dx * dx + dy * dy
                    if d2 > comm2:
                        continue
                    if nakagami:
                        p_ok = delivery_nakagami(d2, per, fading2)
                    na = 0
                    nd = 0
                    if not sub_mode or sub_index[a] == sb:
                        na += 1
                        nd += link_uniform(seed, g, a, b, n) < p_ok
                    if not sub_mode or sub_index[b] == sb:
                        na += 1
                        nd += link_uniform(seed, g, b, a, n) < p_ok
                    if na:
                        db = np.int64(math.sqrt(d2) * inv_bin)
                        if db > n_dist - 1:
                            db = n_dist - 1
                        dist_hist[2 * db] += na - nd
                        dist_hist[2 * db + 1] += nd
                        att += na
                        dlv += nd
    counts[1] += att
    counts[2] += dlv
    return 1
