"""The driver-in-the-loop step between SUMO's reads and writes as one compiled call.

A dil step does, between reading SUMO and commanding it, four compiled stages: the bridge's
fleet update (:func:`cosim.sumo_bridge._kernels.pull_update`), the drivers
(:func:`cosim.driver._kernels.driver_step`), the vehicles
(:func:`cosim.dynamics._kernels.step_kernel`) and the choice of speeds to send
(:func:`cosim.sumo_bridge._kernels.push_select`). Called one by one from Python, their
wrappers, argument checks and dispatches cost ~35 us a step inside a run (each call meets
caches that SUMO's own step has just evicted), against ~10 us for the arithmetic.
:func:`dil_step` runs the same four kernels, in the same order on the same arrays, in one call;
the engine uses it whenever no row is scripted. The results are bit for bit those of the staged
path (``tests/test_engine_kernel.py`` runs both).

numba's on-disk cache keys a function on its own file only, not on the functions it calls in
other files: a change to one of the four kernels would leave a stale compiled :func:`dil_step`
behind. So the kernel is built in a closure over a digest of the three kernel files' sources,
which numba's cache index includes (it hashes a closure's cell contents): edit a kernel and
the next process recompiles :func:`dil_step`.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numba

from cosim.driver import _kernels as _dk
from cosim.driver._kernels import B_DISTRACTED, F_PEDAL, driver_step, stamp_where
from cosim.dynamics import _kernels as _yk
from cosim.dynamics._kernels import step_kernel
from cosim.sumo_bridge import _kernels as _bk
from cosim.sumo_bridge._kernels import pull_update, push_select


def _sources_digest() -> int:
    h = hashlib.sha256()
    for mod in (_bk, _dk, _yk):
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

    return dil_step


dil_step = _build(_sources_digest())


@numba.njit(cache=True)
def observe_prep(active, wrecked, on, accel, ring_row):
    """The engine's per-step observer bookkeeping: ``on = active & ~wrecked`` (rows on the
    road) into ``on`` and ``accel`` into the acceleration history row ``ring_row``, in place.
    (Three numpy expressions cost ~8 us a step inside a run; this ~1.)"""
    for r in range(on.size):
        on[r] = active[r] and not wrecked[r]
        ring_row[r] = accel[r]
