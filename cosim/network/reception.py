"""Reception strategies of the radio: who heard which message (lazy or eager), compiled.

A :class:`Reception` owns the (host, sender) state of one radio and answers for it: it takes the
truth of every SUMO step, handles every batch of broadcasts, decides and estimates what a host
knows of a target, scores tracks and forgets re-inserted rows. The facade
(:class:`cosim.network.radio.Radio`) picks one at construction from
``RadioParams.reception`` and the backend and calls it through this interface only:

================  ==================================  ==================================
                  compiled (here, numba kernels)      numpy reference
================  ==================================  ==================================
``"lazy"``        :class:`LazyReception`              :class:`~cosim.network.reference.ReferenceLazyReception`
``"eager"``       :class:`EagerReception`             :class:`~cosim.network.reference.ReferenceEagerReception`
================  ==================================  ==================================

Both read the sending side (:class:`cosim.network.broadcast.Broadcasts`: truth, schedule,
message buffers, shared with the facade) and write the radio's metrics
(:class:`cosim.network.metrics.RadioMetrics`). The rules of each strategy are in the
:mod:`cosim.network.radio` docstring; the kernels in :mod:`cosim.network._kernels`.

- Lazy, compiled: ``set_truth`` = :func:`~cosim.network._kernels.lazy_truth`, a batch =
  :func:`~cosim.network._kernels.lazy_batch` (+ :func:`~cosim.network._kernels.lazy_sample` on
  sampled batches), ``estimate`` = :func:`~cosim.network._kernels.estimate_lazy` (resolve and
  estimate in one call; :meth:`LazyReception.kernel_args` hands its arguments to callers that
  run it inside a kernel of their own, the engine's fused FCW step).
- Eager, compiled: ``set_truth`` = :func:`~cosim.network._kernels.set_truth`, which also does the
  Verlet check and the range test of the next batch (the truth does not change between the
  two), a batch is one :func:`~cosim.network._kernels.batch` call (plus one for tied bytes),
  ``estimate`` and ``record_tracking_error`` one kernel each.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from cosim.dynamics.bicycle import yaw_rate
from cosim.kernel_state import bind
from cosim.network import _kernels
from cosim.network.broadcast import Broadcasts
from cosim.network.estimator import TrackEstimate
from cosim.network.loss import LossDraws
from cosim.network.metrics import RadioMetrics
from cosim.network.neighbours import VerletList

_EMPTY_U8 = np.zeros(0, dtype=np.uint8)
_EMPTY_F = np.zeros(0)
_F8 = np.dtype(np.float64)


def f64(a: Any, n: int) -> np.ndarray:
    """(n,) C-contiguous float64 view or copy of an array (scalars broadcast)."""
    if (type(a) is np.ndarray and a.dtype == _F8 and a.shape == (n,)
            and a.flags.c_contiguous):
        return a  # the engine's arrays: no conversion (a few us a step inside a run)
    a = np.asarray(a, dtype=np.float64)
    if a.shape != (n,):
        a = np.broadcast_to(a, (n,))
    return np.ascontiguousarray(a)


class Reception:
    """The interface of a reception strategy, and the state every strategy has.

    Parameters
    ----------
    tx : Broadcasts
        The sending side (shared with the facade).
    stats : RadioMetrics
        The radio's metrics (shared with the facade).
    rng : numpy.random.Generator
        The radio's own SFC64 generator (eager: the loss draws; lazy: the seed of its
        counter-based draws).
    neighbour_search : {"auto", "kdtree", "dense"}
        The numpy searches' method (:mod:`cosim.network.neighbours`).
    skin : float, m
        Verlet skin (eager reception).

    Attributes
    ----------
    rx : (n, n) int32
        The slot of the last message each host (row) received from each sender (column), -1 if
        none (lazy: as decided so far).
    rebuilds : int
        Neighbour searches so far (a work counter: Verlet builds, sampled batches' searches).
    """

    rx: np.ndarray

    def __init__(self, tx: Broadcasts, stats: RadioMetrics, rng: np.random.Generator,
                 neighbour_search: str, skin: float):
        p = tx.params
        self.tx = tx
        self.stats = stats
        self.params = p
        self.neighbour_search = neighbour_search
        self.rebuilds = 0
        self.comm2 = p.comm_range * p.comm_range
        self.nakagami = p.loss_model == "nakagami"
        self.fading2 = p.fading_range * p.fading_range
        self.constant_speed = p.estimator == "constant_speed"

    def set_truth(self, x, y, speed, accel, heading, yaw_rate_, active) -> None:
        """Take the fleet's truth (``Radio.set_truth``; ``tx.t_truth`` is already set)."""
        raise NotImplementedError

    def set_truth_curvature(self, x, y, speed, accel, heading, curvature, active) -> None:
        """:meth:`set_truth` with yaw rate = speed x ``curvature``."""
        n = self.tx.n
        self.set_truth(x, y, speed, accel, heading, yaw_rate(f64(speed, n), f64(curvature, n)),
                       active)

    def batch(self, j: int) -> None:
        """Handle batch ``j`` (``tx.batches`` already counts it; there is a truth)."""
        raise NotImplementedError

    def resolve(self, hosts: np.ndarray, targets: np.ndarray) -> None:
        """Decide the pending receptions of the (host, target) pairs (eager: none pending)."""

    def estimate(self, hosts: np.ndarray, targets: np.ndarray, t: float) -> TrackEstimate:
        """``Radio.estimate``."""
        raise NotImplementedError

    def record_tracking_error(self, t, hosts, targets, true_x, true_y, true_speed,
                              est: TrackEstimate | None) -> None:
        """``Radio.record_tracking_error``."""
        raise NotImplementedError

    def reset_rows(self, rows: np.ndarray) -> None:
        """``Radio.reset_rows``, ``rows`` a non-empty (k,) intp array."""
        raise NotImplementedError

    def kernel_args(self) -> tuple | None:
        """``Radio.estimate_kernel_args`` (None: no compiled estimate to hand out)."""
        return None

    def kernel_state(self) -> dict | None:
        """``Radio.estimate_kernel_state`` (None: no compiled estimate to hand out)."""
        return None

    def _forget(self, rows: np.ndarray) -> None:
        """The rows' receptions in both directions and their buffered messages are gone."""
        self.rx[rows, :] = -1
        self.rx[:, rows] = -1
        self.tx.buf_slot[:, rows] = -1


class EagerState(Reception):
    """Eager reception's state: the (n, n) reception matrix, the loss stream, the Verlet list."""

    def __init__(self, tx: Broadcasts, stats: RadioMetrics, rng: np.random.Generator,
                 neighbour_search: str, skin: float):
        super().__init__(tx, stats, rng, neighbour_search, skin)
        n = tx.n
        self.rx = np.full((n, n), -1, dtype=np.int32)
        self.rx_flat = self.rx.reshape(-1)
        self.loss = LossDraws(rng, self.params.per)
        self.neighbours = VerletList(n, skin, neighbour_search)

    def reset_rows(self, rows: np.ndarray) -> None:
        self._forget(rows)
        self.neighbours.rebuild = True


class LazyState(Reception):
    """Lazy reception's state: per (host, sender) the last slot received, decided through and
    the gap base; the ring of the last R = K * sub batches' positions and activity; the seed of
    the counter-based draws."""

    def __init__(self, tx: Broadcasts, stats: RadioMetrics, rng: np.random.Generator,
                 neighbour_search: str, skin: float):
        super().__init__(tx, stats, rng, neighbour_search, skin)
        n = tx.n
        # per (host, sender): [0] last slot received, [1] last slot decided, [2] gap base
        self.pairs = np.full((3, n, n), -1, dtype=np.int32)
        self.rx = self.pairs[0]
        # batch ring: every row's range-test position and activity in the last R batches
        self.R = tx.K * tx.sub
        self.ring = np.zeros((2, self.R, n))
        self.ring_on = np.zeros((self.R, n), dtype=bool)
        self.ring_j = np.full(self.R, -1, dtype=np.int64)
        self.seed = np.uint64(rng.bit_generator.random_raw())


class _Compiled:
    """What the compiled strategies share: the truth kernels' inputs, the estimate kernels'
    buffers and results, the tracking-error kernel."""

    tx: Broadcasts
    stats: RadioMetrics
    params: Any
    estimate: Any

    def _truth_inputs(self, x, y, speed, accel, heading, w, active) -> tuple:
        """The compiled truth kernels' inputs, (n,) float64 and bool arrays (the engine's pass
        through unconverted)."""
        n = self.tx.n
        on = np.asarray(active, dtype=np.bool_)
        if on.shape != (n,):
            on = np.broadcast_to(on, (n,))
        return (f64(x, n), f64(y, n), f64(speed, n), f64(accel, n), f64(heading, n),
                f64(w, n), np.ascontiguousarray(on))

    @staticmethod
    def _estimate_buffers(hosts, targets) -> tuple:
        """The compiled estimates' (m,) int64 hosts and targets (checked) and their outputs."""
        hosts = np.ascontiguousarray(hosts, dtype=np.int64)
        targets = np.ascontiguousarray(targets, dtype=np.int64)
        if hosts.ndim != 1 or targets.shape != hosts.shape:
            raise ValueError(
                f"hosts {hosts.shape} and targets {targets.shape} must be (m,) arrays of one "
                "length"
            )
        m = hosts.shape[0]
        return hosts, targets, np.empty((8, m)), np.empty(m, dtype=np.bool_)

    def _check_rows(self, bad: int, hosts, targets) -> None:
        """``bad`` >= 0 (a kernel's answer): the first (host, target) out of range."""
        if bad >= 0:
            raise IndexError(
                f"host {hosts[bad]} / target {targets[bad]} out of range for {self.tx.n} rows"
            )

    def record_tracking_error(self, t, hosts, targets, true_x, true_y, true_speed,
                              est: TrackEstimate | None) -> None:
        """``Radio.record_tracking_error`` in one kernel call."""
        if est is None:
            est = self.estimate(hosts, targets, t)
        m = est.valid.shape[0]
        st = self.stats
        _kernels.tracking_errors(
            f64(est.x, m), f64(est.y, m), f64(est.speed, m), f64(est.age, m),
            np.ascontiguousarray(est.valid, dtype=np.bool_), f64(true_x, m), f64(true_y, m),
            f64(true_speed, m), self.params.period, st.err_count, st.err_f)


class EagerReception(_Compiled, EagerState):
    """Eager reception, compiled: every in-range link of every batch draws its loss at the
    batch (the module docstring of :mod:`cosim.network.radio`)."""

    def __init__(self, tx: Broadcasts, stats: RadioMetrics, rng: np.random.Generator,
                 neighbour_search: str, skin: float):
        super().__init__(tx, stats, rng, neighbour_search, skin)
        # in-range pairs of the next batch (filled by set_truth), scratch of the batch kernel
        self.in_a = np.zeros(0, dtype=np.int64)
        self.in_b = np.zeros(0, dtype=np.int64)
        self.in_d2 = np.zeros(0)
        self.ties = np.zeros(0, dtype=np.int64)
        self.olds = np.zeros(0, dtype=np.int64)
        self.m_in = 0
        self.n_snd_sub = np.zeros(tx.sub, dtype=np.int64)

    def set_truth(self, x, y, speed, accel, heading, yaw_rate_, active) -> None:
        """One kernel, which also range-tests the pairs of the next batch."""
        tx, nb = self.tx, self.neighbours
        m = _kernels.set_truth(
            *self._truth_inputs(x, y, speed, accel, heading, yaw_rate_, active),
            tx.sub_index, tx.truth, tx.active, self.n_snd_sub, nb.rebuild, nb.xb, nb.yb,
            nb.active_b, nb.half2, nb.pa, nb.pb, self.comm2, self.in_a, self.in_b, self.in_d2)
        if m < 0:
            self._build_neighbours()
            m = _kernels.range_pairs(tx.truth, nb.pa, nb.pb, self.comm2, self.in_a, self.in_b,
                                     self.in_d2)
        self.m_in = m

    def _build_neighbours(self) -> None:
        nb = self.neighbours
        nb.build_compiled(self.tx.truth, self.tx.active, self.params.comm_range)
        if self.in_a.size < nb.pa.size:
            cap = max(nb.pa.size, 2 * self.in_a.size)
            self.in_a = np.zeros(cap, dtype=np.int64)
            self.in_b = np.zeros(cap, dtype=np.int64)
            self.in_d2 = np.zeros(cap)
            self.ties = np.zeros(2 * cap, dtype=np.int64)
            self.olds = np.zeros(2 * cap, dtype=np.int64)
        self.rebuilds += 1

    def batch(self, j: int) -> None:
        """One kernel call (two when a loss byte ties the threshold)."""
        tx = self.tx
        sub = tx.sub
        sb = j % sub
        if self.n_snd_sub[sb] == 0:
            return
        g = j // sub
        m = self.m_in
        k = 2 * m
        loss = self.loss
        lossbytes, uni = _EMPTY_U8, _EMPTY_F
        if k:
            if self.nakagami:
                uni = loss.rng.random(k)
            else:
                lossbytes = loss.bytes(k)
        st = self.stats
        sample = tx.batches % self.params.metrics_every == 0
        args = [0, g, g % tx.K, sb, sub != 1, tx.active, tx.sub_index, tx.truth,
                tx.t_truth, tx.buf, tx.buf_tref, tx.buf_slot, self.in_a, self.in_b,
                self.in_d2, m, lossbytes, loss.lo, loss.frac, self.nakagami, uni,
                self.params.per, self.fading2, self.rx_flat, tx.n, st.counts, sample,
                st.dist_hist, st.gap_hist, st.inv_bin, st.n_dist, st.n_gap, self.ties,
                self.olds, 0]
        nt = _kernels.batch(*args)
        if nt:  # bytes equal to the threshold: one uniform each, drawn after all the bytes
            args[0] = 1
            args[20] = loss.rng.random(nt)
            args[-1] = nt
            _kernels.batch(*args)

    def estimate(self, hosts: np.ndarray, targets: np.ndarray, t: float) -> TrackEstimate:
        """One kernel call."""
        hosts, targets, out, valid = self._estimate_buffers(hosts, targets)
        p, tx = self.params, self.tx
        bad = _kernels.estimate(hosts, targets, float(t), self.rx, tx.phase, tx.buf,
                                tx.buf_tref, tx.buf_slot, tx.length, p.period, tx.t0,
                                p.track_timeout, self.constant_speed, p.max_curvature, out,
                                valid)
        self._check_rows(bad, hosts, targets)
        return TrackEstimate(*out, valid)


class LazyReception(_Compiled, LazyState):
    """Lazy reception, compiled: a packet's loss on a link is decided when someone asks what
    the host knows of the sender (the module docstring of :mod:`cosim.network.radio`)."""

    def __init__(self, tx: Broadcasts, stats: RadioMetrics, rng: np.random.Generator,
                 neighbour_search: str, skin: float):
        super().__init__(tx, stats, rng, neighbour_search, skin)
        self._est_static: tuple | None = None  # kernel_args' fixed part

    def set_truth(self, x, y, speed, accel, heading, yaw_rate_, active) -> None:
        """One kernel (no neighbour list, no range test)."""
        _kernels.lazy_truth(
            *self._truth_inputs(x, y, speed, accel, heading, yaw_rate_, active),
            self.tx.truth, self.tx.active)

    def set_truth_curvature(self, x, y, speed, accel, heading, curvature, active) -> None:
        """One kernel (what the engine calls every step)."""
        _kernels.lazy_truth_curvature(
            *self._truth_inputs(x, y, speed, accel, heading, curvature, active),
            self.tx.truth, self.tx.active)

    def batch(self, j: int) -> None:
        """Buffers only (one kernel); a sampled batch also counts its links."""
        tx = self.tx
        sub = tx.sub
        g, sb = divmod(j, sub)
        st = self.stats
        nsnd = _kernels.lazy_batch(j, g, sb, sub != 1, tx.active, tx.sub_index, tx.truth,
                                   tx.t_truth, tx.buf, tx.buf_tref, tx.buf_slot, st.counts,
                                   self.ring, self.ring_on, self.ring_j)
        if nsnd and tx.batches % self.params.metrics_every == 0:
            p = self.params
            self.rebuilds += 1
            if _kernels.lazy_sample(tx.truth, tx.active, tx.sub_index, sb, sub != 1, g,
                                    self.seed, p.per, self.nakagami, self.fading2,
                                    p.comm_range, st.counts, st.dist_hist, st.inv_bin,
                                    st.n_dist):
                return
            pa, pb = _kernels.build_pairs(tx.truth[0], tx.truth[1], tx.active, p.comm_range)
            _kernels.lazy_links(pa, pb, tx.truth, tx.sub_index, sb, sub != 1, g, self.seed,
                                p.per, self.nakagami, self.fading2, st.counts, st.dist_hist,
                                st.inv_bin, st.n_dist)

    def resolve(self, hosts: np.ndarray, targets: np.ndarray) -> None:
        """One kernel call."""
        hosts = np.ascontiguousarray(hosts, dtype=np.int64)
        targets = np.ascontiguousarray(targets, dtype=np.int64)
        tx, p, st = self.tx, self.params, self.stats
        bad = _kernels.lazy_resolve(hosts, targets, tx.batches - 1, tx.sub, tx.sub_index,
                                    self.ring, self.ring_on, self.ring_j, self.seed,
                                    self.comm2, p.per, self.nakagami, self.fading2,
                                    self.pairs, st.gap_hist, st.n_gap)
        self._check_rows(bad, hosts, targets)

    def kernel_state(self) -> dict:
        """What :func:`_kernels.estimate_lazy` takes after ``jlast`` and before ``out``, by its
        parameter names (:mod:`cosim.kernel_state`): the radio's state, fixed after
        ``__init__`` (its arrays are updated in place by the kernel); ``jlast`` is
        ``tx.batches - 1``, the batch count the only part that changes."""
        p, tx, st = self.params, self.tx, self.stats
        return {"sub": tx.sub, "sub_index": tx.sub_index, "ring": self.ring,
                "ring_on": self.ring_on, "ring_j": self.ring_j, "seed": self.seed,
                "comm2": self.comm2, "per": p.per, "nakagami": self.nakagami,
                "fading2": self.fading2, "pairs": self.pairs, "gap_hist": st.gap_hist,
                "n_gap": st.n_gap, "phase": tx.phase, "buf": tx.buf, "buf_tref": tx.buf_tref,
                "buf_slot": tx.buf_slot, "length": tx.length, "period": p.period, "t0": tx.t0,
                "timeout": p.track_timeout, "constant_speed": self.constant_speed,
                "max_curvature": p.max_curvature}

    def kernel_args(self) -> tuple:
        """What :func:`_kernels.estimate_lazy` takes between ``t`` and ``out``: ``jlast``,
        then :meth:`kernel_state` in the kernel's order."""
        static = self._est_static
        if static is None:  # everything but the batch count is fixed after __init__
            static = self._est_static = bind(_kernels.estimate_lazy, self.kernel_state(),
                                             "sub", stop="out")
        return (self.tx.batches - 1, *static)

    def estimate(self, hosts: np.ndarray, targets: np.ndarray, t: float) -> TrackEstimate:
        """Resolve the pairs and estimate in one kernel call."""
        hosts, targets, out, valid = self._estimate_buffers(hosts, targets)
        bad = _kernels.estimate_lazy(hosts, targets, float(t), *self.kernel_args(), out, valid)
        self._check_rows(bad, hosts, targets)
        return TrackEstimate(*out, valid)

    def reset_rows(self, rows: np.ndarray) -> None:
        """One kernel: forgotten, decided through the last batch, no gap base."""
        tx = self.tx
        _kernels.reset_lazy(rows.astype(np.int64), tx.batches - 1, tx.sub, tx.sub_index,
                            self.pairs, tx.buf_slot)
