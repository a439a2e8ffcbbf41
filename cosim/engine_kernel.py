"""The driver-in-the-loop step between SUMO's reads and writes as one compiled call.

A dil step does, between reading SUMO and commanding it, four compiled stages: the bridge's
fleet update (:func:`cosim.sumo_bridge._kernels.pull_update`), the drivers
(:func:`cosim.driver._kernels.driver_step`), the vehicles
(:func:`cosim.dynamics._kernels.step_kernel`) and the choice of speeds to send
(:func:`cosim.sumo_bridge._kernels.push_select`). :func:`dil_step` runs the same four
kernels, in the same order on the same arrays, in one call (the Python wrappers, argument
checks and four dispatches go): 24 us a step inside a run, 19 warm; end to end about 14 us a
step less than calling them one by one (``bench_modes.py --modes dil,dil/staged``). The engine
uses it whenever no row is scripted. The results are bit for bit those of the staged path
(``tests/sumo/test_engine_kernel.py`` runs both).

The FCW step is fused the same way: ``fcw_step_for(row)(...)`` (hosts, the lazy radio's
estimates, ranges, the algorithm, alert flags, warning episodes, the drivers' alerts) in one
call, for an algorithm written as a row function (every built-in: :mod:`cosim.fcw.builtins`),
which is compiled into it; for any other algorithm (a user's numpy function or kernel) two calls
around it, :func:`fcw_prepare` and :func:`fcw_finish`. They replace ~12 Python-level operations
a step. Their arguments are flat (fast at numba's boundary) and bound by name
(:mod:`cosim.kernel_state`): the dil step's after the step's readings, time and dt by the engine,
the FCW calls' after ``t`` and ``jlast`` (the radio's last batch) by the FCW stage
(:mod:`cosim.fcw.stage`); ``tests/test_kernel_state.py`` checks each signature against the
providers' fields.

numba's on-disk cache keys a function on its own file only, not on the functions it calls in
other files: a change to one of the kernels they call would leave a stale compiled fused kernel
behind. So they are built in closures over a digest of the called kernel files' sources,
which numba's cache index includes (it hashes a closure's cell contents): edit a kernel and
the next process recompiles the fused kernels. The fused FCW step of a row function is that
closure's code specialised to the row (:func:`cosim.fcw._kernels.specialise`: the row's loop a
global, the digest also covering the row's file).
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numba
import numpy as np

from cosim.driver import _kernels as _dk
from cosim.driver._kernels import (
    B_DISTRACTED,
    B_EMERGENCY,
    B_PENDING,
    F_PEDAL,
    driver_alert,
    driver_step,
    stamp_where,
)
from cosim.dynamics import _kernels as _yk
from cosim.dynamics._kernels import step_kernel
from cosim.fcw import _kernels as _fk
from cosim.fcw._kernels import (
    episodes_update_kernel,
    host_alerts_kernel,
    rear_range_kernel,
    row_digest,
    row_loop,
    row_tag,
    specialise,
)
from cosim.network import _kernels as _nk
from cosim.network._kernels import estimate_lazy
from cosim.sumo_bridge import _kernels as _bk
from cosim.sumo_bridge import _road as _rk
from cosim.sumo_bridge._kernels import pull_update, push_select
from cosim.sumo_bridge._road import road_step


def _sources_digest() -> int:
    """A digest of the sources of every kernel module the fused kernels call into."""
    h = hashlib.sha256()
    for mod in (_bk, _dk, _yk, _fk, _nk, _rk):
        h.update(Path(mod.__file__).read_bytes())
    return int.from_bytes(h.digest()[:7], "little")  # fits an int64


def _build(digest: int):
    @numba.njit(cache=True)
    def dil_step(rows, nonempty, counts, pos, front_leader, front_gap, t, dt_pull,
                 lane_edge, index_in_edge, veh_length, min_gap, pending, active, wrecked, lane,
                 last_lane_change, st_pos, st_speed, st_accel, prev_speed, leader, gap,
                 leader_speed, sent, fresh,
                 present, f, i8, b, idx, par, table, last_distracted,
                 speed, accel, gear, rpm, h, substeps, road, gtab, ttab, btab, coef, work):
        """pull_update -> driver_step -> last_distracted -> step_kernel -> push_select.

        The first block is the bridge's (readings of this step, then its fleet state and
        bookkeeping), the second the driver model's (``present`` is scratch), the third the
        dynamics state and tables. Returns push_select's (rows, speeds) to send to SUMO.
        """
        pull_update(rows, nonempty, counts, pos, pos, False, front_leader, front_gap, t,
                    dt_pull, lane_edge, index_in_edge, veh_length, min_gap, pending, active,
                    lane, last_lane_change, st_pos, st_speed, st_accel, prev_speed, leader,
                    gap, leader_speed)
        for r in range(present.size):
            present[r] = leader[r] >= 0
        driver_step(t, speed, accel, gap, leader_speed, present, f, i8, b, idx, par, table)
        stamp_where(last_distracted, t, b[B_DISTRACTED])
        step_kernel(speed, accel, gear, rpm, f[F_PEDAL], h, substeps, road, gtab, ttab, btab,
                    coef, work)
        hold = digest >= 0  # always true; the digest in the closure is in numba's cache key
        return push_select(speed, accel, hold, active, pending, wrecked, sent, fresh, st_speed)

    @numba.njit(cache=True)
    def dil_step_road(rows, nonempty, counts, pos, front_leader, front_gap, t, dt_pull,
                      lane_edge, index_in_edge, veh_length, min_gap, pending, active, wrecked,
                      lane, last_lane_change, st_pos, st_speed, st_accel, prev_speed, leader,
                      gap, leader_speed, sent, fresh,
                      present, f, i8, b, idx, par, table, last_distracted,
                      speed, accel, gear, rpm, h, substeps, road, gtab, ttab, btab, coef, work,
                      r_beta, r_tau, r_alpha, r_s0, r_v0_base, r_v0_out, r_route, r_rlen, r_ri,
                      r_rf, r_lane_internal, r_lane_length, r_lane_speed, r_lane_edge,
                      r_edge_lane0, r_lane_link0, r_link_to_lane, r_link_to_edge,
                      r_link_via_len, r_link_via_speed, r_link_sig_pos, r_link_state, r_foe0,
                      r_foes, r_int_link, r_int_rest, r_int_to_lane, r_link_via0, r_link_via,
                      r_lane_in0, r_lane_in, r_x0,
                      r_x_link, r_x_geo, r_sig, r_arr, r_occ, r_jv, r_jv_link, r_par,
                      r_lc_gap, r_lc_vl, r_end_ahead, r_out_gap, r_out_vl, r_present):
        """:func:`dil_step` with the road perception (:func:`cosim.sumo_bridge._road.road_step`)
        between the fleet update and the drivers: the drivers see its view (``r_out_gap``,
        ``r_out_vl``, ``r_present``), not the bare leader. The ``r_`` block is road_step's
        arguments after the fleet's (:meth:`cosim.sumo_bridge.road.RoadPerception.kernel_state`)."""
        pull_update(rows, nonempty, counts, pos, pos, False, front_leader, front_gap, t,
                    dt_pull, lane_edge, index_in_edge, veh_length, min_gap, pending, active,
                    lane, last_lane_change, st_pos, st_speed, st_accel, prev_speed, leader,
                    gap, leader_speed)
        road_step(t, active, wrecked, lane, st_pos, speed, accel, gap, leader_speed, leader,
                  veh_length, r_beta, r_tau, r_alpha, r_s0, r_v0_base, r_v0_out, r_route,
                  r_rlen, r_ri, r_rf, r_lane_internal, r_lane_length, r_lane_speed,
                  r_lane_edge, r_edge_lane0, r_lane_link0, r_link_to_lane, r_link_to_edge,
                  r_link_via_len, r_link_via_speed, r_link_sig_pos, r_link_state, r_foe0,
                  r_foes, r_int_link, r_int_rest, r_int_to_lane, r_link_via0, r_link_via,
                  r_lane_in0, r_lane_in, r_x0,
                  r_x_link, r_x_geo, r_sig, r_arr, r_occ, r_jv, r_jv_link, r_par,
                  r_lc_gap, r_lc_vl, r_end_ahead, r_out_gap, r_out_vl, r_present)
        driver_step(t, speed, accel, r_out_gap, r_out_vl, r_present, f, i8, b, idx, par,
                    table)
        stamp_where(last_distracted, t, b[B_DISTRACTED])
        step_kernel(speed, accel, gear, rpm, f[F_PEDAL], h, substeps, road, gtab, ttab, btab,
                    coef, work)
        hold = digest >= 0
        return push_select(speed, accel, hold, active, pending, wrecked, sent, fresh, st_speed)

    return dil_step, dil_step_road


_DIGEST = _sources_digest()
dil_step, dil_step_road = _build(_DIGEST)


@numba.njit(cache=True)
def observe_prep(active, wrecked, on, accel, ring_row):
    """The engine's per-step observer bookkeeping: ``on = active & ~wrecked`` (rows on the
    road) into ``on`` and ``accel`` into the acceleration history row ``ring_row``, in place.
    (Three numpy expressions cost ~8 us a step inside a run; this ~1.)"""
    for r in range(on.size):
        on[r] = active[r] and not wrecked[r]
        ring_row[r] = accel[r]


@numba.njit(cache=True, inline="always")
def _rows_of(mask):
    """np.flatnonzero of a bool array, as int64."""
    k = 0
    for r in range(mask.size):
        k += mask[r]
    rows = np.empty(k, np.int64)
    k = 0
    for r in range(mask.size):
        if mask[r]:
            rows[k] = r
            k += 1
    return rows


@numba.njit(cache=True)
def _prepare(t, jlast, on, leader, v, a, x, y, sub, sub_index, ring, ring_on, ring_j, seed,
             comm2, per, nakagami, fading2, pairs, gap_hist, n_gap, phase, buf, buf_tref,
             buf_slot, length, period, t0, timeout, constant_speed, max_curvature):
    n = on.size
    hosts = np.empty(n, np.int64)
    m = 0
    for r in range(n):
        if on[r] and leader[r] >= 0:
            hosts[m] = r
            m += 1
    hosts = hosts[:m]
    targets = np.empty(m, np.int64)
    vh = np.empty(m)
    ah = np.empty(m)
    for q in range(m):
        targets[q] = leader[hosts[q]]
        vh[q] = v[hosts[q]]
        ah[q] = a[hosts[q]]
    est = np.empty((8, m))
    valid = np.empty(m, np.bool_)
    bad = estimate_lazy(hosts, targets, t, jlast, sub, sub_index, ring, ring_on, ring_j, seed,
                        comm2, per, nakagami, fading2, pairs, gap_hist, n_gap, phase, buf,
                        buf_tref, buf_slot, length, period, t0, timeout, constant_speed,
                        max_curvature, est, valid)
    rng = rear_range_kernel(est[0], est[1], est[6], est[4], x, y, hosts)
    return bad, hosts, targets, est, valid, rng, vh, ah


@numba.njit(cache=True)
def _finish(hosts, alert_h, valid, t, v, min_speed, in_episode, off_since, threshold, respond,
            realert, b, f):
    n = in_episode.size
    none = np.zeros(0, np.int64)
    alert = host_alerts_kernel(n, hosts, alert_h, valid, v, min_speed)
    if alert.size != n:
        return False, none, none
    if respond and not realert:
        # a driver responding to its warning (alert pending or braking) stays in that episode
        held = alert.copy()
        for r in range(n):
            if in_episode[r] and (b[B_PENDING, r] or b[B_EMERGENCY, r]):
                held[r] = True
    else:
        held = alert
    new_rows = _rows_of(episodes_update_kernel(t, held, in_episode, off_since, threshold))
    if not respond:
        return True, new_rows, none
    rows = _rows_of(alert) if realert else new_rows
    out = np.empty(rows.size, np.int64)
    acc = driver_alert(rows, t, b, f, out)
    return True, new_rows, out[:acc]


def _build_fcw(digest: int):
    # the kernels they call are module globals, not locals: a closure cell holding a numba
    # dispatcher would put the dispatcher's per-process id into the cache key (a recompile,
    # ~1 s, in every process); only the digest may be a cell
    @numba.njit(cache=True)
    def fcw_prepare(t, jlast, on, leader, v, a, x, y, sub, sub_index, ring, ring_on, ring_j,
                    seed, comm2, per, nakagami, fading2, pairs, gap_hist, n_gap, phase, buf,
                    buf_tref, buf_slot, length, period, t0, timeout, constant_speed,
                    max_curvature):
        """The FCW inputs of every host on the road with a leader: hosts, targets (their
        leaders), the lazy radio's estimates (8, m) (TrackEstimate's fields) and validity,
        the range to the estimated rear bumper and the host's own speed and acceleration.
        ``bad`` is estimate_lazy's (>= 0: a row out of range)."""
        bad, hosts, targets, est, valid, rng, vh, ah = _prepare(
            t, jlast, on, leader, v, a, x, y, sub, sub_index, ring, ring_on, ring_j, seed,
            comm2, per, nakagami, fading2, pairs, gap_hist, n_gap, phase, buf, buf_tref,
            buf_slot, length, period, t0, timeout, constant_speed, max_curvature)
        if digest < 0:  # never; the digest in the closure is in numba's cache key
            bad = -2
        return bad, hosts, targets, est, valid, rng, vh, ah

    @numba.njit(cache=True)
    def fcw_finish(hosts, alert_h, valid, t, v, min_speed, in_episode, off_since, threshold,
                   respond, realert, b, f):
        """host_alerts -> episode update -> (with ``respond``) the drivers' alert. Returns
        whether the host rows were in range, the rows with a new warning (ascending) and the
        rows whose drivers accepted the alert. Without ``realert`` (the default rule) only a
        new warning alerts its driver, and a driver responding to a warning (alert pending or
        braking) stays in that warning's episode; with it every alert cycle alerts the driver
        again (the rule before issue 14)."""
        ok, new_rows, accepted = _finish(hosts, alert_h, valid, t, v, min_speed, in_episode,
                                         off_since, threshold, respond, realert, b, f)
        if digest < 0:
            ok = False
        return ok, new_rows, accepted

    def fcw_step(t, jlast, par, min_speed, in_episode, off_since, threshold, respond, realert,
                 b, f, on, leader, v, a, x, y, sub, sub_index, ring, ring_on, ring_j, seed,
                 comm2, per, nakagami, fading2, pairs, gap_hist, n_gap, phase, buf, buf_tref,
                 buf_slot, length, period, t0, timeout, constant_speed, max_curvature):
        """fcw_prepare -> the algorithm (its row loop ``_ALERTS`` with the row's scalars
        ``par``) -> fcw_finish in one call. Returns fcw_prepare's ``bad, hosts, targets, est,
        valid, rng`` and fcw_finish's ``ok, new_rows, accepted``. A template: compiled per row
        function by :func:`fcw_step_for`."""
        bad, hosts, targets, est, valid, rng, vh, ah = _prepare(
            t, jlast, on, leader, v, a, x, y, sub, sub_index, ring, ring_on, ring_j, seed,
            comm2, per, nakagami, fading2, pairs, gap_hist, n_gap, phase, buf, buf_tref,
            buf_slot, length, period, t0, timeout, constant_speed, max_curvature)
        if bad >= 0 or digest < 0:
            none = np.zeros(0, np.int64)
            return bad, hosts, targets, est, valid, rng, True, none, none
        alert_h = _ALERTS(rng, vh, ah, est[2], est[3], par)  # noqa: F821 (a global of each step)
        ok, new_rows, accepted = _finish(hosts, alert_h, valid, t, v, min_speed, in_episode,
                                         off_since, threshold, respond, realert, b, f)
        return bad, hosts, targets, est, valid, rng, ok, new_rows, accepted

    return fcw_prepare, fcw_finish, fcw_step


fcw_prepare, fcw_finish, _FCW_STEP = _build_fcw(_DIGEST)

_FCW_STEPS: dict = {}


def fcw_digest(row) -> int:
    """The digest in the closure of ``row``'s fused FCW step: the kernel sources' and the row's."""
    h = hashlib.sha256(_DIGEST.to_bytes(8, "little") + row_digest(row).to_bytes(8, "little"))
    return int.from_bytes(h.digest()[:7], "little")


def fcw_step_for(row):
    """The fused FCW step with the row function ``row`` (an algorithm's ``bound.row``, see
    :func:`cosim.fcw._kernels.bind_loop`) compiled in, memoised; None for None (an algorithm
    that is not a row function: the FCW stage calls it between :func:`fcw_prepare` and
    :func:`fcw_finish`). Called as ``step(t, jlast, par, min_speed, ...)``, the row's scalars
    ``par`` (the bound algorithm's ``scalars``) among the arguments of the template
    ``fcw_step`` in :func:`_build_fcw`, which :class:`cosim.fcw.stage.FcwStage` binds by name."""
    if row is None:
        return None
    step = _FCW_STEPS.get(row)
    if step is None:
        step = specialise(_FCW_STEP, row_tag(row), fcw_digest(row),
                          _ALERTS=row_loop(row, np.bool_))
        _FCW_STEPS[row] = step
    return step
