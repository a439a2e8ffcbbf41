"""The V2V radio: 10 Hz BSM broadcasts with loss, and each host's tracking map (MODEL.md 6).

One SimPy process in the engine's environment handles the broadcasts batch by batch, all senders
of a batch at once in numpy: no Python object per packet and receiver.

Timing (our choices, documented for the README):

- Each vehicle i sends at t0 + phase_i + g * period (g = 0, 1, ...), phase_i ~ U[0, period) drawn
  once from the radio's generator (t0 = ``env.now`` at construction). ``g`` is the slot counter;
  msgCnt = g mod 128. Removed vehicles (``active`` False) skip their slots.
- The process wakes once per batch interval h (h = period, or the engine step when that is a
  divisor of the period), at t0 + j h + 1 ns, and handles every message sent in [t0 + j h,
  t0 + (j + 1) h). The 1 ns keeps the batch after ``env.run(until=t0 + j h)`` has returned, so
  at a query time t (a multiple of h) exactly the messages sent before t have been received.
  Single-hop delay is zero (MODEL.md 6).
- A BSM's content is the sender's truth of the last SUMO step (``set_truth``), extrapolated to
  the send time with the constant-acceleration / constant-curvature kernel of
  :mod:`cosim.network.estimator` (the sender knows its own state; span < one step). Because
  that kernel composes exactly (extrapolating by d1 then d2 equals extrapolating by d1 + d2),
  the buffer stores the truth snapshot and its time and the message fields are derived from it
  when read (``last_bsm``; the constant-speed estimator first rebuilds the sent message): the
  broadcast itself costs no extrapolation.
- Who can hear whom is decided with the positions of the last ``set_truth`` (movement within
  one step, < 4 m, is ignored for the range test and the distance bins).
- Loss: independent Bernoulli per packet and receiver (:mod:`cosim.network.loss`). The draws
  come from an SFC64 generator seeded once from the ``rng`` passed in (SFC64 is about twice as
  fast as PCG64 here): the same ``rng`` state gives the same phases and receptions. With the
  constant model one byte per link decides (exactly: a byte equal to floor(256 PER) draws a
  second uniform for the fractional part). The k bytes of a batch (``Generator.bytes(k)``,
  produced 5x cheaper from ``bit_generator.random_raw``: ``_loss_bytes``) go to the k directed
  in-range links in a canonical order: all pairs (a, b), a < b by row, in lexicographic order,
  first every a -> b link, then every b -> a link; then one ``random()`` per tied byte, in link
  order. The nakagami model draws one ``random()`` per link in the same order. Because the
  order is canonical, the receptions do not depend on the neighbour search, the Verlet skin or
  when the list is rebuilt. (Round 4 sorted the pair list: the k-d tree's order was not
  canonical.)
- Neighbour search: a Verlet list of pairs within ``comm_range + skin``, rebuilt when any
  vehicle has moved more than skin / 2 since the last build or the set of active vehicles
  changed; per batch only the listed pairs are tested, so the cost is linear in the number of
  pairs within range. Compiled backend: a cell list in :mod:`cosim.network._kernels`; numpy
  reference: k-d tree, or a dense distance matrix for small fleets.

Reception (``RadioParams.reception``; ours, documented for the README):

- ``"lazy"`` (default): a batch only stores what was sent (the senders' BSM ring buffer, as
  eager) and a ring over the last R = K * sub batches of every row's range-test position and
  active flag. The loss of the packet of slot g on link sender s -> host h is an independent
  Bernoulli draw that nobody needs until someone asks what h knows of s, so it is decided
  then: ``estimate``, ``record_tracking_error`` (through its estimate), ``local_map``,
  ``last_bsm`` and the ``last_rx`` property first *resolve* their (host, sender) pairs. Per
  pair we keep the last slot received, the last slot decided ("resolved through") and the
  base of the inter-reception gaps. Resolving decides, in slot order, every slot of the
  sender after max(resolved through, last slot - K) whose batch has run: a chance when that
  batch's ring row holds both rows active and within ``comm_range`` (the positions of the
  last ``set_truth`` before the batch, as eager), delivered when the link's uniform is below
  (1 - PER) [times P_nak(d)]. Older slots are never decided: a message older than K slots is
  stale anyway (K = floor(timeout / period) + 2), so a valid track, its estimate and its age
  have the same joint law as eager for every pair anybody looks at. (For a *stale* track of
  a pair not asked for K slots the reported age is that of the last reception decided, an
  upper bound of eager's; it is > ``track_timeout`` either way and nothing uses it.)
- The uniforms are counter-based: u(g, s, h) = SplitMix64 (Steele, Lea and Flood 2014) at
  counter (g n + s) n + h of a stream seeded once from the radio's generator
  (:func:`cosim.network._kernels.link_uniform`). Each packet-receiver pair has its own draw
  whatever the order or time of the question, so the same seed gives the same receptions
  whatever is queried when (tests/network/test_lazy.py), and deciding a link for a metric
  changes nothing for its pair.
- Metrics in lazy mode: every ``metrics_every``-th batch decides every in-range link of that
  batch (the same draws its pair will see; a cell list over the batch's positions) and counts
  it: ``delivery_by_distance`` as eager, and ``totals.attempted`` / ``totals.delivered`` are
  over these sampled batches only (eager: every batch; ``totals.broadcasts`` is exact in both;
  ``metrics()["reception"]`` says which). ``inter_reception_gap`` counts every reception of
  a pair whose slots since its previous reception were all decided (no slot skipped because
  it had fallen out of the K-slot window): in practice the pairs someone tracks (the FCW's
  host-leader pairs, asked every step), i.e. the gap distribution of tracked links, not of
  all links as eager's sampled batches (the same law when all links are alike, e.g. the
  constant loss model). A host asked once after a long silence contributes only the gaps
  between receptions within the last K slots.
- ``reset_rows`` forgets the rows' pairs in both directions and marks them decided through
  the last batch (nothing sent before the reset counts), gap base cleared.
- ``"eager"``: every in-range link of every batch draws its loss at the batch (loss bytes
  below, the stream of rounds 1-5), with exact totals of all links; kept for comparison.
  Lazy and eager use different random streams: the same law (chi-square tests of track ages
  and gaps), not the same numbers.

The rest of this section describes the eager decision.

Backends: ``backend="numba"`` (default) runs each stage as one compiled kernel
(:mod:`cosim.network._kernels`): ``set_truth`` also does the Verlet check and the range test
of the next batch (the truth does not change between the two), a batch is one kernel call
(plus one for tied bytes), ``estimate`` and ``record_tracking_error`` one each.
``backend="numpy"`` is the readable reference (the same results: tests/network/test_kernels.py).
Lazy, numba: ``set_truth`` = :func:`~cosim.network._kernels.lazy_truth`, a batch =
:func:`~cosim.network._kernels.lazy_batch` (+ :func:`~cosim.network._kernels.lazy_sample` on
sampled batches), ``estimate`` = :func:`~cosim.network._kernels.estimate_lazy` (resolve and
estimate in one call); the numpy reference resolves pair by pair (``Radio._resolve``) and
finds the sampled batch's pairs with a k-d tree, with the same draws and results.

Tracking:

- Per (host, sender) only the slot of the last reception is stored (dense int32 n x n matrix,
  -1 = nothing heard); per sender a ring buffer of its last K BSMs (K = floor(timeout /
  period) + 2, enough that a message still in the buffer is never older than the timeout).
- ``estimate`` extrapolates the last received BSM to the query time (constant acceleration by
  default, constant speed as an option). A track is valid when something was heard and the
  age (time since that message was sent) is at most ``track_timeout``; stale tracks are
  dropped (reported invalid, their estimates NaN). Invalid targets (< 0) are allowed and invalid.
- ``reset_rows`` forgets what a re-inserted vehicle heard and what others heard from it.
"""

from __future__ import annotations

import math
from collections.abc import Generator
from typing import Any, Literal, NamedTuple

import numpy as np
import simpy
from scipy.spatial import cKDTree

from cosim.network import _kernels
from cosim.network.bsm import BSM_DTYPE, msg_cnt, sec_mark
from cosim.network.estimator import extrapolate
from cosim.network.loss import delivery_probability
from cosim.network.metrics import RadioMetrics
from cosim.network.params import RadioParams

WAKE_DELAY = 1e-9
"""s: batches run this long after their start time, so ``env.run(until=start)`` excludes them."""

DENSE_MAX_N = 16
"""Fleets up to this size build the neighbour list from a dense distance matrix, larger ones with
a k-d tree (``benchmarks/bench_radio.py``: the k-d tree wins from 50 vehicles on)."""

_FIELDS = ("x", "y", "speed", "accel", "heading", "yaw_rate")
"""Rows of the (6, n) truth array and of the (6, K, n) message buffer."""

_EMPTY_U8 = np.zeros(0, dtype=np.uint8)
_EMPTY_F = np.zeros(0)
_F8 = np.dtype(np.float64)


def _f64(a: Any, n: int) -> np.ndarray:
    """(n,) C-contiguous float64 view or copy of an array (scalars broadcast)."""
    if (type(a) is np.ndarray and a.dtype == _F8 and a.shape == (n,)
            and a.flags.c_contiguous):
        return a  # the engine's arrays: no conversion (a few us a step inside a run)
    a = np.asarray(a, dtype=np.float64)
    if a.shape != (n,):
        a = np.broadcast_to(a, (n,))
    return np.ascontiguousarray(a)


def _link_uniform(seed: np.uint64, g: Any, sender: Any, host: Any, n: int) -> np.ndarray:
    """numpy :func:`cosim.network._kernels.link_uniform`: U[0, 1) of the packet of slot ``g``
    from ``sender`` to ``host`` (broadcast together), SplitMix64 at counter (g n + sender) n +
    host."""
    u64 = np.uint64
    nu = u64(n)
    with np.errstate(over="ignore"):
        g = np.atleast_1d(np.asarray(g, dtype=np.int64)).astype(u64)
        s = np.atleast_1d(np.asarray(sender, dtype=np.int64)).astype(u64)
        h = np.atleast_1d(np.asarray(host, dtype=np.int64)).astype(u64)
        key = (g * nu + s) * nu + h
        z = (key + u64(1)) * u64(0x9E3779B97F4A7C15) + u64(seed)
        z = (z ^ (z >> u64(30))) * u64(0xBF58476D1CE4E5B9)
        z = (z ^ (z >> u64(27))) * u64(0x94D049BB133111EB)
        z ^= z >> u64(31)
    return (z >> u64(11)).astype(np.float64) * (1.0 / 9007199254740992.0)


class TrackEstimate(NamedTuple):
    """What a host knows of a target, (m,) arrays, SI; NaN where not ``valid``."""

    x: np.ndarray
    """m, estimated reference-point (front bumper) position"""
    y: np.ndarray
    speed: np.ndarray
    """m/s"""
    accel: np.ndarray
    """m/s^2 (last reported; 0 once the constant-acceleration estimate has come to a stop)"""
    heading: np.ndarray
    """rad, from +x counter-clockwise"""
    yaw_rate: np.ndarray
    """rad/s"""
    length: np.ndarray
    """m, the target's length from its BSM"""
    age: np.ndarray
    """s since the last message received from the target (inf if nothing ever heard)"""
    valid: np.ndarray
    """bool: tracked and not stale"""


class Radio:
    """V2V broadcast and tracking for a fleet of ``n`` rows, driven by a SimPy environment.

    Parameters
    ----------
    env : simpy.Environment
        The engine's environment; the radio registers one process in it.
    params : RadioParams
    n : int
        Number of fleet rows (fixed; rows are re-used by re-inserted vehicles).
    rng : numpy.random.Generator
        The radio's own generator (phases, and the seed of the loss draws).
    length, width : float or (n,) float, m
        Vehicle size, carried in the BSM.
    step : float, s, optional
        The engine's step (query interval); the batch interval is the period, or ``step`` when
        it is a divisor of the period. Default: the period.
    neighbour_search : {"auto", "kdtree", "dense"}
        How the Verlet list is built ("auto": dense up to ``DENSE_MAX_N`` vehicles).
    skin : float, m
        Verlet skin (performance only; results do not depend on it).
    backend : {"numba", "numpy"}
        Compiled kernels (default) or the numpy reference; same results.
    """

    def __init__(
        self,
        env: simpy.Environment,
        params: RadioParams,
        n: int,
        rng: np.random.Generator,
        length: float | np.ndarray = 5.0,
        width: float | np.ndarray = 1.8,
        *,
        step: float | None = None,
        neighbour_search: Literal["auto", "kdtree", "dense"] = "auto",
        skin: float = 30.0,
        backend: Literal["numba", "numpy"] = "numba",
    ):
        if n < 1:
            raise ValueError(f"n = {n!r} is invalid: must be at least 1")
        if neighbour_search not in ("auto", "kdtree", "dense"):
            raise ValueError(
                f"neighbour_search = {neighbour_search!r} is invalid: "
                "must be one of 'auto', 'kdtree', 'dense'"
            )
        if not skin > 0:
            raise ValueError(f"skin = {skin!r} is invalid: must be > 0 m")
        if backend not in ("numba", "numpy"):
            raise ValueError(
                f"backend = {backend!r} is invalid: must be one of 'numba', 'numpy'"
            )
        self.backend = backend
        self.env = env
        self.params = params
        self.n = n = int(n)
        self.t0 = float(env.now)
        period = params.period
        step = period if step is None else float(step)
        msg = (
            f"step = {step!r} is invalid: must be a positive multiple or divisor of the BSM "
            f"period ({period:g} s)"
        )
        if not step > 0:
            raise ValueError(msg)
        if step >= period * (1.0 - 1e-9):
            if abs(step / period - round(step / period)) > 1e-6:
                raise ValueError(msg)
            self.sub = 1
        elif abs(period / step - round(period / step)) <= 1e-6:
            self.sub = int(round(period / step))
        else:
            raise ValueError(msg)
        self.interval = period / self.sub
        self.K = int(math.floor(params.track_timeout / period + 1e-9)) + 2
        self.phase = rng.uniform(0.0, period, n)
        self.rng = np.random.Generator(np.random.SFC64(int(rng.integers(0, 2**63))))
        # sub-batch in which each sender transmits (0 when one batch per period)
        self.sub_index = np.minimum((self.phase / self.interval).astype(np.int64), self.sub - 1)
        self.length = np.broadcast_to(np.asarray(length, dtype=np.float64), (n,)).copy()
        self.width = np.broadcast_to(np.asarray(width, dtype=np.float64), (n,)).copy()
        # per-sender buffer of the last K messages, (K, n), row = slot mod K: the truth snapshot
        # the message was derived from (fields + its time t_ref) and the slot (-1 = empty)
        self.buf = np.zeros((6, self.K, n))
        self.buf_tref = np.zeros((self.K, n))
        self.buf_slot = np.full((self.K, n), -1, dtype=np.int64)
        # last slot received, [host, sender]
        self.lazy = params.reception == "lazy"
        if self.lazy:
            # per (host, sender): [0] last slot received, [1] last slot decided, [2] gap base
            self._pairs = np.full((3, n, n), -1, dtype=np.int32)
            self._rx = self._pairs[0]
            # batch ring: every row's range-test position and activity in the last R batches
            self.R = self.K * self.sub
            self._ring = np.zeros((2, self.R, n))
            self._ring_on = np.zeros((self.R, n), dtype=bool)
            self._ring_j = np.full(self.R, -1, dtype=np.int64)
            self._seed = np.uint64(self.rng.bit_generator.random_raw())
        else:
            self._rx = np.full((n, n), -1, dtype=np.int32)
        self._last_rx_flat = self._rx.reshape(-1)
        # truth of the last SUMO step
        self.t_truth: float | None = None
        self.truth = np.zeros((6, n))
        self.active = np.zeros(n, dtype=bool)
        # loss draws: bytes below _lo are lost, above _lo delivered, equal: uniform < _frac lost
        self._lo = int(math.floor(256.0 * params.per))
        self._frac = 256.0 * params.per - self._lo
        self._raw = self.rng.bit_generator.random_raw
        self._pending_half: np.ndarray | None = None
        # Verlet neighbour list
        self.neighbour_search = neighbour_search
        self.skin = float(skin)
        self._pa = np.zeros(0, dtype=np.int64)
        self._pb = np.zeros(0, dtype=np.int64)
        self._flat_ab = np.zeros(0, dtype=np.intp)
        self._flat_ba = np.zeros(0, dtype=np.intp)
        self._xb = np.zeros(n)
        self._yb = np.zeros(n)
        self._active_b = np.zeros(n, dtype=bool)
        self._rebuild = True
        self.rebuilds = 0
        self.batches = 0
        self.stats = RadioMetrics(params)
        # compiled backend: in-range pairs of the next batch (filled by set_truth), scratch
        self._comm2 = params.comm_range * params.comm_range
        self._half2 = (0.5 * self.skin) ** 2
        self._in_a = np.zeros(0, dtype=np.int64)
        self._in_b = np.zeros(0, dtype=np.int64)
        self._in_d2 = np.zeros(0)
        self._ties = np.zeros(0, dtype=np.int64)
        self._olds = np.zeros(0, dtype=np.int64)
        self._m_in = 0
        self._n_snd_sub = np.zeros(self.sub, dtype=np.int64)
        self._nakagami = params.loss_model == "nakagami"
        self._fading2 = params.fading_range * params.fading_range
        self._cs = params.estimator == "constant_speed"
        self._lazy_numba = self.lazy and backend == "numba"
        self._est_static: tuple | None = None  # estimate_kernel_args' fixed part
        if self._lazy_numba:
            self.set_truth = self._set_truth_lazy_numba  # type: ignore[method-assign]
            self.estimate = self._estimate_lazy_numba  # type: ignore[method-assign]
            self._batch = self._batch_lazy_numba  # type: ignore[method-assign]
            self.record_tracking_error = self._record_numba  # type: ignore[method-assign]
            self._resolve = self._resolve_numba  # type: ignore[method-assign]
        elif self.lazy:
            self.estimate = self._estimate_lazy_numpy  # type: ignore[method-assign]
            self._batch = self._batch_lazy_numpy  # type: ignore[method-assign]
        elif backend == "numba":
            self.set_truth = self._set_truth_numba  # type: ignore[method-assign]
            self.estimate = self._estimate_numba  # type: ignore[method-assign]
            self._batch = self._batch_numba  # type: ignore[method-assign]
            self.record_tracking_error = self._record_numba  # type: ignore[method-assign]
        self.process = env.process(self._run())

    # ------------------------------------------------------------------ engine interface
    def set_truth(
        self,
        t: float,
        x: np.ndarray,
        y: np.ndarray,
        speed: np.ndarray,
        accel: np.ndarray,
        heading: np.ndarray,
        yaw_rate: np.ndarray,
        active: np.ndarray,
    ) -> None:
        """Store the fleet's true state at time ``t`` (s), once per SUMO step.

        All arrays (n,), SI: x, y (m, front bumper), speed (m/s), accel (m/s^2), heading (rad,
        from +x counter-clockwise), yaw_rate (rad/s), active (bool; inactive rows neither send
        nor receive). Rows with a non-finite value are treated as inactive.
        """
        self.t_truth = float(t)
        tr = self.truth
        for f, a in enumerate((x, y, speed, accel, heading, yaw_rate)):
            np.copyto(tr[f], a)
        np.copyto(self.active, active)
        total = tr[0] + tr[1]
        total += tr[2]
        total += tr[3]
        total += tr[4]
        total += tr[5]
        self.active &= np.isfinite(total)
        if not self.active.all():
            tr[:, ~self.active] = 0.0

    def reset_rows(self, rows: np.ndarray | list[int]) -> None:
        """Forget everything rows heard and everything heard from them (a re-inserted vehicle)."""
        rows = np.asarray(rows, dtype=np.intp)
        if rows.size == 0:
            return
        if self.lazy and self.backend == "numba":
            _kernels.reset_lazy(rows.astype(np.int64), self.batches - 1, self.sub,
                                self.sub_index, self._pairs, self.buf_slot)
            return
        self._rx[rows, :] = -1
        self._rx[:, rows] = -1
        self.buf_slot[:, rows] = -1
        self._rebuild = True
        if self.lazy:  # decided through the last batch; no gap base
            g_last = (self.batches - 1 - self.sub_index) // self.sub
            self._pairs[1, rows, :] = g_last
            self._pairs[1][:, rows] = g_last[rows]
            self._pairs[2, rows, :] = -1
            self._pairs[2][:, rows] = -1

    @property
    def last_rx(self) -> np.ndarray:
        """(n, n) int32: the slot of the last message each host (row) received from each sender
        (column), -1 if none. Lazy reception: every pair is decided first (inspection only; the
        hot path decides only the pairs it asks for)."""
        if self.lazy:
            h, s = np.divmod(np.arange(self.n * self.n, dtype=np.int64), self.n)
            self._resolve(h, s)
        return self._rx

    def estimate(self, hosts: np.ndarray, targets: np.ndarray, t: float) -> TrackEstimate:
        """Each host's estimate of its target at time ``t`` (s).

        Parameters
        ----------
        hosts, targets : (m,) int
            Row indices; a target < 0 (no leader) gives an invalid row.
        t : float, s
            Query time (normally the current step time).

        Returns
        -------
        TrackEstimate
            (m,) arrays; estimates are NaN where ``valid`` is False.
        """
        p = self.params
        hosts = np.asarray(hosts, dtype=np.intp)
        targets = np.asarray(targets, dtype=np.intp)
        tg = np.maximum(targets, 0)
        slot = self._rx[hosts, tg].astype(np.int64)
        idx = slot % self.K
        idx *= self.n
        idx += tg
        t_tx = slot * p.period
        t_tx += self.t0
        t_tx += self.phase.take(tg)
        heard = slot >= 0
        heard &= targets >= 0
        age = np.where(heard, t - t_tx, np.inf)
        valid = self.buf_slot.reshape(-1).take(idx) == slot
        valid &= heard
        valid &= age <= p.track_timeout
        b = self.buf.reshape(6, -1)
        src = [b[f].take(idx) for f in range(6)]
        tref = self.buf_tref.reshape(-1).take(idx)
        if p.estimator == "constant_speed":
            sent = extrapolate(*src, t_tx - tref, max_curvature=p.max_curvature)
            dt = np.where(valid, age, np.nan)
            st = extrapolate(*sent, dt, constant_speed=True, max_curvature=p.max_curvature)
        else:
            dt = np.where(valid, t - tref, np.nan)
            st = extrapolate(*src, dt, max_curvature=p.max_curvature)
        return TrackEstimate(
            x=st.x,
            y=st.y,
            speed=st.speed,
            accel=np.where(valid, st.accel, np.nan),
            heading=st.heading,
            yaw_rate=st.yaw_rate,
            length=np.where(valid, self.length.take(tg), np.nan),
            age=age,
            valid=valid,
        )

    def record_tracking_error(
        self,
        t: float,
        hosts: np.ndarray,
        targets: np.ndarray,
        true_x: np.ndarray,
        true_y: np.ndarray,
        true_speed: np.ndarray,
        est: TrackEstimate | None = None,
    ) -> None:
        """Score the hosts' estimates of their targets against ground truth at time ``t``.

        ``true_*`` are the targets' true states (m,) (m, m/s); pass ``est`` to reuse an estimate
        already computed for the same (hosts, targets, t). Only valid tracks are scored.
        """
        if est is None:
            est = self.estimate(hosts, targets, t)
        v = est.valid
        if not v.any():
            return
        pos = np.hypot(est.x[v] - np.asarray(true_x)[v], est.y[v] - np.asarray(true_y)[v])
        spd = np.abs(est.speed[v] - np.asarray(true_speed)[v])
        self.stats.add_errors(est.age[v], pos, spd)

    def metrics(self) -> dict[str, Any]:
        """JSON-ready radio metrics (see :mod:`cosim.network.metrics`)."""
        d = self.stats.to_dict()
        d["reception"] = self.params.reception
        d["batches"] = int(self.batches)
        d["neighbour_rebuilds"] = int(self.rebuilds)
        return d

    # ------------------------------------------------------------------ inspection
    def last_bsm(self, hosts: np.ndarray, targets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The last BSM each host received from its target.

        Returns (m,) ``BSM_DTYPE`` records and a (m,) bool mask: the message is known (heard
        and still in the sender's buffer); records are zero where the mask is False.
        """
        hosts = np.asarray(hosts, dtype=np.intp)
        targets = np.asarray(targets, dtype=np.intp)
        if self.lazy:
            self._resolve(hosts, targets)
        slot = self._rx[hosts, targets].astype(np.int64)
        idx = (slot % self.K) * self.n + targets
        ok = (slot >= 0) & (self.buf_slot.reshape(-1)[idx] == slot)
        t_tx = self.t0 + self.phase[targets] + slot * self.params.period
        src = [self.buf[f].reshape(-1)[idx] for f in range(6)]
        st = extrapolate(
            *src, t_tx - self.buf_tref.reshape(-1)[idx], max_curvature=self.params.max_curvature
        )
        rec = np.zeros(hosts.size, dtype=BSM_DTYPE)
        rec["id"] = targets
        rec["msg_cnt"] = msg_cnt(np.maximum(slot, 0))
        rec["sec_mark"] = sec_mark(np.maximum(t_tx, 0.0))
        rec["time"] = t_tx
        for f, a in zip(_FIELDS, st):
            rec[f] = a
        rec["length"] = self.length[targets]
        rec["width"] = self.width[targets]
        rec[~ok] = np.zeros(1, dtype=BSM_DTYPE)
        return rec, ok

    def local_map(self, host: int, t: float) -> tuple[np.ndarray, TrackEstimate]:
        """Host's local map at time ``t``: the rows it tracks (valid tracks) and their estimates."""
        if self.lazy:
            self._resolve(np.full(self.n, host), np.arange(self.n))
        cand = np.flatnonzero(self._rx[host] >= 0)
        est = self.estimate(np.full(cand.size, host), cand, t)
        keep = est.valid
        return cand[keep], TrackEstimate(*(a[keep] for a in est))

    # ------------------------------------------------------------------ compiled backend
    def _set_truth_numba(
        self,
        t: float,
        x: np.ndarray,
        y: np.ndarray,
        speed: np.ndarray,
        accel: np.ndarray,
        heading: np.ndarray,
        yaw_rate: np.ndarray,
        active: np.ndarray,
    ) -> None:
        """:meth:`set_truth` in one kernel, which also range-tests the pairs of the next batch."""
        m = _kernels.set_truth(
            *self._truth_inputs(t, x, y, speed, accel, heading, yaw_rate, active),
            self.sub_index, self.truth,
            self.active, self._n_snd_sub, self._rebuild, self._xb, self._yb, self._active_b,
            self._half2, self._pa, self._pb, self._comm2, self._in_a, self._in_b, self._in_d2)
        if m < 0:
            self._build_neighbours_numba()
            m = _kernels.range_pairs(self.truth, self._pa, self._pb, self._comm2, self._in_a,
                                     self._in_b, self._in_d2)
        self._m_in = m

    def _build_neighbours_numba(self) -> None:
        pa, pb = _kernels.build_pairs(self.truth[0], self.truth[1], self.active,
                                      self.params.comm_range + self.skin)
        self._pa, self._pb = pa, pb
        if self._in_a.size < pa.size:
            cap = max(pa.size, 2 * self._in_a.size)
            self._in_a = np.zeros(cap, dtype=np.int64)
            self._in_b = np.zeros(cap, dtype=np.int64)
            self._in_d2 = np.zeros(cap)
            self._ties = np.zeros(2 * cap, dtype=np.int64)
            self._olds = np.zeros(2 * cap, dtype=np.int64)
        np.copyto(self._xb, self.truth[0])
        np.copyto(self._yb, self.truth[1])
        np.copyto(self._active_b, self.active)
        self._rebuild = False
        self.rebuilds += 1

    def _batch_numba(self, j: int) -> None:
        """:meth:`_batch` as one kernel call (two when a loss byte ties the threshold)."""
        self.batches += 1
        if self.t_truth is None:
            return
        sub = self.sub
        sb = j % sub
        if self._n_snd_sub[sb] == 0:
            return
        g = j // sub
        m = self._m_in
        k = 2 * m
        lossbytes, uni = _EMPTY_U8, _EMPTY_F
        if k:
            if self._nakagami:
                uni = self.rng.random(k)
            else:
                lossbytes = self._loss_bytes(k)
        st = self.stats
        sample = self.batches % self.params.metrics_every == 0
        args = [0, g, g % self.K, sb, sub != 1, self.active, self.sub_index, self.truth,
                self.t_truth, self.buf, self.buf_tref, self.buf_slot, self._in_a, self._in_b,
                self._in_d2, m, lossbytes, self._lo, self._frac, self._nakagami, uni,
                self.params.per, self._fading2, self._last_rx_flat, self.n, st.counts, sample,
                st.dist_hist, st.gap_hist, st.inv_bin, st.n_dist, st.n_gap, self._ties,
                self._olds, 0]
        nt = _kernels.batch(*args)
        if nt:  # bytes equal to the threshold: one uniform each, drawn after all the bytes
            args[0] = 1
            args[20] = self.rng.random(nt)
            args[-1] = nt
            _kernels.batch(*args)

    def _estimate_buffers(self, hosts, targets) -> tuple:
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

    def _estimate_result(self, bad: int, hosts, targets, out, valid) -> TrackEstimate:
        """The kernel's outputs as a TrackEstimate; ``bad`` >= 0: the first row out of range."""
        if bad >= 0:
            raise IndexError(
                f"host {hosts[bad]} / target {targets[bad]} out of range for {self.n} rows"
            )
        return TrackEstimate(*out, valid)

    def _estimate_numba(self, hosts: np.ndarray, targets: np.ndarray, t: float) -> TrackEstimate:
        """:meth:`estimate` in one kernel call."""
        hosts, targets, out, valid = self._estimate_buffers(hosts, targets)
        p = self.params
        bad = _kernels.estimate(hosts, targets, float(t), self._rx, self.phase, self.buf,
                                self.buf_tref, self.buf_slot, self.length, p.period, self.t0,
                                p.track_timeout, self._cs, p.max_curvature, out, valid)
        return self._estimate_result(bad, hosts, targets, out, valid)

    def _record_numba(
        self,
        t: float,
        hosts: np.ndarray,
        targets: np.ndarray,
        true_x: np.ndarray,
        true_y: np.ndarray,
        true_speed: np.ndarray,
        est: TrackEstimate | None = None,
    ) -> None:
        """:meth:`record_tracking_error` in one kernel call."""
        if est is None:
            est = self.estimate(hosts, targets, t)
        m = est.valid.shape[0]
        st = self.stats
        _kernels.tracking_errors(
            _f64(est.x, m), _f64(est.y, m), _f64(est.speed, m), _f64(est.age, m),
            np.ascontiguousarray(est.valid, dtype=np.bool_), _f64(true_x, m), _f64(true_y, m),
            _f64(true_speed, m), self.params.period, st.err_count, st.err_f)

    # ------------------------------------------------------------------ lazy reception
    def _set_truth_lazy_numba(
        self,
        t: float,
        x: np.ndarray,
        y: np.ndarray,
        speed: np.ndarray,
        accel: np.ndarray,
        heading: np.ndarray,
        yaw_rate: np.ndarray,
        active: np.ndarray,
    ) -> None:
        """:meth:`set_truth` in one kernel (lazy: no neighbour list, no range test)."""
        _kernels.lazy_truth(*self._truth_inputs(t, x, y, speed, accel, heading, yaw_rate, active),
                            self.truth, self.active)

    def _truth_inputs(self, t, x, y, speed, accel, heading, w, active) -> tuple:
        """The compiled truth kernels' inputs, (n,) float64 and bool arrays (the engine's pass
        through unconverted); records ``t`` as the truth's time."""
        n = self.n
        on = np.asarray(active, dtype=np.bool_)
        if on.shape != (n,):
            on = np.broadcast_to(on, (n,))
        self.t_truth = float(t)
        return (_f64(x, n), _f64(y, n), _f64(speed, n), _f64(accel, n), _f64(heading, n),
                _f64(w, n), np.ascontiguousarray(on))

    def set_truth_curvature(self, t: float, x, y, speed, accel, heading, curvature,
                            active) -> None:
        """:meth:`set_truth` with the yaw rate given as the path ``curvature`` (1/m): yaw rate
        = speed x curvature (:func:`cosim.dynamics.yaw_rate`); one kernel in the lazy
        compiled radio (what the engine calls every step)."""
        n = self.n
        if not self._lazy_numba:
            from cosim.dynamics import yaw_rate

            return self.set_truth(t, x, y, speed, accel, heading,
                                  yaw_rate(_f64(speed, n), _f64(curvature, n)), active)
        _kernels.lazy_truth_curvature(
            *self._truth_inputs(t, x, y, speed, accel, heading, curvature, active), self.truth,
            self.active)
        return None

    def _batch_lazy_numba(self, j: int) -> None:
        """Lazy batch: buffers only (one kernel); a sampled batch also counts its links."""
        self.batches += 1
        if self.t_truth is None:
            return
        sub = self.sub
        g, sb = divmod(j, sub)
        st = self.stats
        nsnd = _kernels.lazy_batch(j, g, sb, sub != 1, self.active, self.sub_index, self.truth,
                                   self.t_truth, self.buf, self.buf_tref, self.buf_slot,
                                   st.counts, self._ring, self._ring_on, self._ring_j)
        if nsnd and self.batches % self.params.metrics_every == 0:
            p = self.params
            self.rebuilds += 1
            if _kernels.lazy_sample(self.truth, self.active, self.sub_index, sb, sub != 1, g,
                                    self._seed, p.per, self._nakagami, self._fading2,
                                    p.comm_range, st.counts, st.dist_hist, st.inv_bin,
                                    st.n_dist):
                return
            pa, pb = _kernels.build_pairs(self.truth[0], self.truth[1], self.active,
                                          p.comm_range)
            _kernels.lazy_links(pa, pb, self.truth, self.sub_index, sb, sub != 1, g, self._seed,
                                p.per, self._nakagami, self._fading2, st.counts, st.dist_hist,
                                st.inv_bin, st.n_dist)

    def _resolve_numba(self, hosts: np.ndarray, targets: np.ndarray) -> None:
        """Decide the pending receptions of the (host, target) pairs (one kernel call)."""
        hosts = np.ascontiguousarray(hosts, dtype=np.int64)
        targets = np.ascontiguousarray(targets, dtype=np.int64)
        p = self.params
        st = self.stats
        bad = _kernels.lazy_resolve(hosts, targets, self.batches - 1, self.sub, self.sub_index,
                                    self._ring, self._ring_on, self._ring_j, self._seed,
                                    self._comm2, p.per, self._nakagami, self._fading2,
                                    self._pairs, st.gap_hist, st.n_gap)
        if bad >= 0:
            raise IndexError(
                f"host {hosts[bad]} / target {targets[bad]} out of range for {self.n} rows"
            )

    def estimate_kernel_args(self) -> tuple | None:
        """What :func:`_kernels.estimate_lazy` takes between ``t`` and ``out`` (the radio's
        state now, updated in place by the kernel), for callers that run it inside a kernel of
        their own (the engine's fused FCW step); None for the eager or numpy radio."""
        if not self._lazy_numba:
            return None
        static = self._est_static
        if static is None:  # everything but the batch count is fixed after __init__
            p = self.params
            st = self.stats
            static = self._est_static = (
                self.sub, self.sub_index, self._ring, self._ring_on, self._ring_j, self._seed,
                self._comm2, p.per, self._nakagami, self._fading2, self._pairs, st.gap_hist,
                st.n_gap, self.phase, self.buf, self.buf_tref, self.buf_slot, self.length,
                p.period, self.t0, p.track_timeout, self._cs, p.max_curvature)
        return (self.batches - 1, *static)

    def _estimate_lazy_numba(self, hosts: np.ndarray, targets: np.ndarray,
                             t: float) -> TrackEstimate:
        """:meth:`estimate` (lazy): resolve the pairs and estimate in one kernel call."""
        hosts, targets, out, valid = self._estimate_buffers(hosts, targets)
        bad = _kernels.estimate_lazy(hosts, targets, float(t), *self.estimate_kernel_args(),
                                     out, valid)
        return self._estimate_result(bad, hosts, targets, out, valid)

    # numpy reference of the lazy reception (same draws: tests/network/test_lazy.py)
    def _resolve(self, hosts: np.ndarray, targets: np.ndarray) -> None:
        """Decide the pending receptions of the (host, target) pairs, pair by pair in order:
        the sender's slots after what was decided (at most the K slots of the batch ring), in
        slot order; see :func:`cosim.network._kernels.lazy_resolve`."""
        p = self.params
        n, sub, R, K = self.n, self.sub, self.R, self.K
        jlast = self.batches - 1
        rx, res, gf = self._pairs
        ring, ring_on, ring_j = self._ring, self._ring_on, self._ring_j
        for h, s in zip(np.asarray(hosts).tolist(), np.asarray(targets).tolist()):
            if h < 0 or h >= n or s >= n:
                raise IndexError(f"host {h} / target {s} out of range for {n} rows")
            if s < 0 or s == h:
                continue
            si = int(self.sub_index[s])
            gl = (jlast - si) // sub
            r0 = int(res[h, s])
            if r0 >= gl:
                continue
            start, base = r0 + 1, int(gf[h, s])
            if start < gl - K + 1:  # a hole older than the ring: the gap base is unknown
                start, base = gl - K + 1, -1
            gs = np.arange(start, gl + 1, dtype=np.int64)
            jj = gs * sub + si
            rr = jj % R
            a, b = min(h, s), max(h, s)
            dx = ring[0, rr, a] - ring[0, rr, b]
            dy = ring[1, rr, a] - ring[1, rr, b]
            d2 = dx * dx + dy * dy
            chance = (ring_j[rr] == jj) & ring_on[rr, s] & ring_on[rr, h]
            chance &= d2 <= self._comm2
            ok = _link_uniform(self._seed, gs, s, h, n) < delivery_probability(d2, p)
            got = gs[chance & ok]
            if got.size:
                seq = got if base < 0 else np.concatenate((np.array([base]), got))
                self.stats.add_gaps(np.diff(seq))
                base = int(got[-1])
                rx[h, s] = base
            res[h, s] = gl
            gf[h, s] = base

    def _estimate_lazy_numpy(self, hosts: np.ndarray, targets: np.ndarray,
                             t: float) -> TrackEstimate:
        self._resolve(hosts, targets)
        return Radio.estimate(self, hosts, targets, t)

    def _pairs_in_range(self) -> tuple[np.ndarray, np.ndarray]:
        """All active pairs (a < b) within ``comm_range`` of the current truth, (p,) twice."""
        rows = np.flatnonzero(self.active)
        x, y = self.truth[0], self.truth[1]
        method = self.neighbour_search
        if method == "auto":
            method = "dense" if rows.size <= DENSE_MAX_N else "kdtree"
        if rows.size < 2:
            pairs = np.zeros((0, 2), dtype=np.intp)
        elif method == "dense":
            pairs = np.argwhere(np.triu(np.ones((rows.size, rows.size), dtype=bool), 1))
        else:
            tree = cKDTree(np.column_stack((x[rows], y[rows])))
            pairs = tree.query_pairs(self.params.comm_range * (1.0 + 1e-9) + 1e-9,
                                     output_type="ndarray")
        pa = rows[pairs[:, 0]].astype(np.int64)
        pb = rows[pairs[:, 1]].astype(np.int64)
        pa, pb = np.minimum(pa, pb), np.maximum(pa, pb)
        dx = x[pa] - x[pb]
        dy = y[pa] - y[pb]
        keep = dx * dx + dy * dy <= self._comm2  # exactly the kernels' test
        return pa[keep], pb[keep]

    def _batch_lazy_numpy(self, j: int) -> None:
        """Lazy batch: the senders' and the batch ring's rows; on a sampled batch, every
        in-range link of the batch is decided (the draws its pair will see) and counted."""
        self.batches += 1
        if self.t_truth is None:
            return
        p = self.params
        g, sb = divmod(j, self.sub)
        snd = self.active if self.sub == 1 else self.active & (self.sub_index == sb)
        row = g % self.K
        if self.sub == 1:
            self.buf[:, row] = self.truth
            self.buf_tref[row] = self.t_truth
            self.buf_slot[row] = np.where(snd, g, -1)
        else:
            s = np.flatnonzero(snd)
            self.buf[:, row, s] = self.truth[:, s]
            self.buf_tref[row, s] = self.t_truth
            self.buf_slot[row, s] = g
        n_snd = int(np.count_nonzero(snd))
        self.stats.broadcasts += n_snd
        rr = j % self.R
        self._ring[:, rr] = self.truth[:2]
        self._ring_on[rr] = self.active
        self._ring_j[rr] = j
        if n_snd == 0 or self.batches % p.metrics_every:
            return
        pa, pb = self._pairs_in_range()
        self.rebuilds += 1
        x, y = self.truth[0], self.truth[1]
        dx = x[pa] - x[pb]
        dy = y[pa] - y[pb]
        d2 = np.tile(dx * dx + dy * dy, 2)
        sender = np.concatenate((pa, pb))
        host = np.concatenate((pb, pa))
        att = snd[sender]
        sender, host, d2 = sender[att], host[att], d2[att]
        ok = _link_uniform(self._seed, g, sender, host, self.n) < delivery_probability(d2, p)
        st = self.stats
        st.attempted += int(sender.size)
        st.delivered += int(np.count_nonzero(ok))
        st.add_links(d2, ok)

    # ------------------------------------------------------------------ the process
    def _run(self, j: int = 0) -> Generator[simpy.Event, Any, None]:
        while True:
            wake = self.t0 + j * self.interval + WAKE_DELAY
            delay = wake - self.env.now
            if delay > 0:
                yield self.env.timeout(delay)
            self._batch(j)
            j += 1

    # ------------------------------------------------------------------ snapshots (issue 18)
    _snapshot_exclude = ("env", "process")
    """The SimPy environment and the broadcast process: :meth:`restart` re-creates the process
    from plain state (everything else of the radio is captured by :mod:`cosim.snapshot`)."""

    def restart(self, env: simpy.Environment) -> None:
        """After a restore: the broadcast process again in ``env``, at the batch it was to run
        next (batch j runs at t0 + j h + 1 ns; ``batches`` counts the batches run so far, the
        generator's own counter). ``env.now`` must be the snapshot's."""
        self.env = env
        self.process = env.process(self._run(self.batches))

    def _build_neighbours(self) -> None:
        rows = np.flatnonzero(self.active)
        x, y = self.truth[0], self.truth[1]
        reach = self.params.comm_range + self.skin
        method = self.neighbour_search
        if method == "auto":
            method = "dense" if rows.size <= DENSE_MAX_N else "kdtree"
        if rows.size < 2:
            pairs = np.zeros((0, 2), dtype=np.intp)
        elif method == "dense":
            xr, yr = x[rows], y[rows]
            dx = xr[:, None] - xr[None, :]
            dy = yr[:, None] - yr[None, :]
            close = dx * dx + dy * dy <= reach * reach
            pairs = np.argwhere(np.triu(close, 1))
        else:
            tree = cKDTree(np.column_stack((x[rows], y[rows])))
            pairs = tree.query_pairs(reach, output_type="ndarray")
        pa = rows[pairs[:, 0]].astype(np.int64)
        pb = rows[pairs[:, 1]].astype(np.int64)
        # canonical order (a < b, lexicographic): the loss draws do not depend on the search
        lo_, hi_ = np.minimum(pa, pb), np.maximum(pa, pb)
        order = np.argsort(lo_ * self.n + hi_, kind="stable")
        pa, pb = lo_[order], hi_[order]
        self._pa, self._pb = pa, pb
        # flat index into last_rx[host, sender]: row 0 = a -> b (host b), row 1 = b -> a
        self._flat_ab = pb * self.n + pa
        self._flat_ba = pa * self.n + pb
        np.copyto(self._xb, x)
        np.copyto(self._yb, y)
        np.copyto(self._active_b, self.active)
        self._rebuild = False
        self.rebuilds += 1

    def _neighbours_current(self) -> bool:
        if self._rebuild or not np.array_equal(self.active, self._active_b):
            return False
        dx = self.truth[0] - self._xb
        dy = self.truth[1] - self._yb
        dx *= dx
        dy *= dy
        dx += dy
        half = 0.5 * self.skin
        return bool(dx.max() <= half * half)

    def _loss_bytes(self, k: int) -> np.ndarray:
        """(k,) uint8, exactly ``self.rng.bytes(k)`` at a fifth of its cost.

        ``Generator.bytes(k)`` consumes ceil(k / 4) 32-bit outputs, little-endian; SFC64 hands
        out each 64-bit output as its low then its high half, keeping the high half for the next
        32-bit request (``random()`` does not touch it). We draw the 64-bit outputs with
        ``random_raw`` and keep the pending half ourselves (only bytes and random() are ever
        drawn from this generator, so its own 32-bit buffer stays empty).
        """
        n32 = (k + 3) >> 2
        pend = self._pending_half
        need = n32 - (0 if pend is None else 1)
        w = self._raw((need + 1) >> 1).astype("<u8", copy=False).view("<u4")
        self._pending_half = w[need:].copy() if need & 1 else None
        w = w[:need] if pend is None else np.concatenate((pend, w[:need]))
        return w.view(np.uint8)[:k]

    def _lost(self, k: int) -> np.ndarray:
        """(k,) bool: independent Bernoulli(PER) losses, drawn one byte per link."""
        b = self._loss_bytes(k)
        lost = b < self._lo
        tie = np.flatnonzero(b == self._lo)
        if tie.size:
            lost[tie] = self.rng.random(tie.size) < self._frac
        return lost

    def _batch(self, j: int) -> None:
        """Send every BSM of batch ``j`` and deliver it to the receivers in range."""
        self.batches += 1
        if self.t_truth is None:
            return
        p = self.params
        g = j // self.sub
        snd_mask = self.active if self.sub == 1 else self.active & (self.sub_index == j % self.sub)
        n_snd = int(np.count_nonzero(snd_mask))
        if n_snd == 0:
            return
        row = g % self.K
        if self.sub == 1:
            self.buf[:, row] = self.truth
            self.buf_tref[row] = self.t_truth
            self.buf_slot[row] = np.where(snd_mask, g, -1)
        else:
            s = np.flatnonzero(snd_mask)
            self.buf[:, row, s] = self.truth[:, s]
            self.buf_tref[row, s] = self.t_truth
            self.buf_slot[row, s] = g
        self.stats.broadcasts += n_snd

        # receivers in range (Verlet list of candidate pairs, undirected)
        if not self._neighbours_current():
            self._build_neighbours()
        pa, pb = self._pa, self._pb
        if pa.size == 0:
            return
        x, y = self.truth[0], self.truth[1]
        dx = x.take(pa)
        dx -= x.take(pb)
        dy = y.take(pa)
        dy -= y.take(pb)
        dx *= dx
        dy *= dy
        dx += dy
        d2 = dx
        inr = np.flatnonzero(d2 <= p.comm_range * p.comm_range)
        if inr.size == 0:
            return
        # directed links: [a -> b ..., b -> a ...]
        flat = np.concatenate((self._flat_ab.take(inr), self._flat_ba.take(inr)))
        k = flat.size
        if p.loss_model == "constant":
            ok = ~self._lost(k)
        else:
            d2l = d2.take(inr)
            ok = self.rng.random(k) < np.tile(delivery_probability(d2l, p), 2)
        if self.sub != 1:
            attempted = snd_mask.take(np.concatenate((pa.take(inr), pb.take(inr))))
            ok &= attempted
        else:
            attempted = None
        old = self._last_rx_flat.take(flat)
        new = old.copy()
        np.copyto(new, g, where=ok)
        self._last_rx_flat[flat] = new
        st = self.stats
        st.attempted += k if attempted is None else int(np.count_nonzero(attempted))
        st.delivered += int(np.count_nonzero(ok))
        if self.batches % p.metrics_every == 0:
            d2l = np.tile(d2.take(inr), 2)
            if attempted is None:
                st.add_links(d2l, ok)
            else:
                st.add_links(d2l[attempted], ok[attempted])
            st.add_gaps((g - old)[ok & (old >= 0)])
