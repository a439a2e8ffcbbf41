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
  produced 5x cheaper from ``bit_generator.random_raw``: ``LossDraws.bytes``) go to the k directed
  in-range links in a canonical order: all pairs (a, b), a < b by row, in lexicographic order,
  first every a -> b link, then every b -> a link; then one ``random()`` per tied byte, in link
  order. The nakagami model draws one ``random()`` per link in the same order. Because the
  order is canonical, the receptions do not depend on the neighbour search, the Verlet skin or
  when the list is rebuilt. (Round 4 sorted the pair list: the k-d tree's order was not
  canonical.)
- Neighbour search: a Verlet list of pairs within ``comm_range + skin``, rebuilt when any
  vehicle has moved more than skin / 2 since the last build or the set of active vehicles
  changed; per batch only the listed pairs are tested, so the cost is linear in the number of
  pairs within range (:mod:`cosim.network.neighbours`). Compiled backend: a cell list in
  :mod:`cosim.network._kernels`; numpy reference: k-d tree, or a dense distance matrix for
  small fleets.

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

Layout (the parts of the radio; ``Radio`` is the only class the engine sees):

- :mod:`cosim.network.radio` (here): :class:`Radio`, the facade and the SimPy process; it
  validates, builds the parts, runs the batches and answers the engine's calls by delegating
  to its reception strategy.
- :mod:`cosim.network.broadcast`: :class:`~cosim.network.broadcast.Broadcasts`, the sending
  side every part reads (schedule, truth, the senders' message buffers).
- :mod:`cosim.network.reception`: the :class:`~cosim.network.reception.Reception` interface
  and the compiled strategies, :class:`~cosim.network.reception.LazyReception` and
  :class:`~cosim.network.reception.EagerReception` (kernels in :mod:`cosim.network._kernels`).
- :mod:`cosim.network.reference`: the numpy reference of both strategies (``backend="numpy"``;
  the same results: tests/network/test_kernels.py).
- :mod:`cosim.network.neighbours`: the eager reception's Verlet list (compiled cell list, or a
  dense matrix / k-d tree in numpy) and the numpy lazy reference's in-range search.
- :mod:`cosim.network.loss`: loss models and the eager loss draws; :mod:`cosim.network.estimator`:
  extrapolation and :class:`~cosim.network.estimator.TrackEstimate`;
  :mod:`cosim.network.metrics`: the run metrics.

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

from collections.abc import Generator
from typing import Any, Literal

import numpy as np
import simpy

from cosim.network.broadcast import FIELDS, Broadcasts
from cosim.network.bsm import BSM_DTYPE, msg_cnt, sec_mark
from cosim.network.estimator import TrackEstimate, extrapolate
from cosim.network.metrics import RadioMetrics
from cosim.network.neighbours import SEARCHES
from cosim.network.params import RadioParams
from cosim.network.reception import EagerReception, LazyReception, Reception
from cosim.network.reference import ReferenceEagerReception, ReferenceLazyReception

__all__ = ["WAKE_DELAY", "Radio", "TrackEstimate"]

WAKE_DELAY = 1e-9
"""s: batches run this long after their start time, so ``env.run(until=start)`` excludes them."""

RECEPTIONS: dict[tuple[str, str], type[Reception]] = {
    ("lazy", "numba"): LazyReception,
    ("eager", "numba"): EagerReception,
    ("lazy", "numpy"): ReferenceLazyReception,
    ("eager", "numpy"): ReferenceEagerReception,
}
"""(``RadioParams.reception``, backend) -> the reception strategy."""


def _sending(name: str, doc: str) -> property:
    """A read-only view of the sending side's attribute ``name``."""
    return property(lambda self: getattr(self.tx, name), doc=doc)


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
        How the numpy reference searches neighbours ("auto": dense up to
        ``neighbours.DENSE_MAX_N`` vehicles; :mod:`cosim.network.neighbours`).
    skin : float, m
        Verlet skin (performance only; results do not depend on it).
    backend : {"numba", "numpy"}
        Compiled kernels (default) or the numpy reference; same results.

    Attributes
    ----------
    tx : Broadcasts
        The sending side (schedule, truth, message buffers); its arrays are also readable here
        (``truth``, ``active``, ``buf``, ``phase``, ``K``, ...).
    reception : Reception
        The reception strategy (:mod:`cosim.network.reception`).
    stats : RadioMetrics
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
        if neighbour_search not in SEARCHES:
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
        step = params.period if step is None else float(step)
        self.tx = Broadcasts(params, int(n), env.now, step, rng, length, width)
        # the radio's own stream: the eager loss draws, the lazy draws' seed
        self.rng = np.random.Generator(np.random.SFC64(int(rng.integers(0, 2**63))))
        self.stats = RadioMetrics(params)
        self.reception = RECEPTIONS[params.reception, backend](
            self.tx, self.stats, self.rng, neighbour_search, float(skin))
        self.process = env.process(self._run())

    # the sending side's state, read here (inspection, tests; the rest is in ``tx``)
    n = _sending("n", "int: fleet rows")
    t0 = _sending("t0", "s: time of slot 0")
    K = _sending("K", "int: messages kept per sender")
    phase = _sending("phase", "(n,) s: each sender's offset in the period")
    truth = _sending("truth", "(6, n): the truth of the last set_truth (x, y, speed, accel, "
                              "heading, yaw_rate)")
    active = _sending("active", "(n,) bool: rows sending and receiving")
    t_truth = _sending("t_truth", "s: time of the last set_truth (None before the first)")
    buf = _sending("buf", "(6, K, n): the truth each buffered message was derived from")
    buf_tref = _sending("buf_tref", "(K, n) s: that truth's time")
    buf_slot = _sending("buf_slot", "(K, n) int64: the buffered message's slot, -1 empty")
    batches = _sending("batches", "int: batches run so far")

    @property
    def rebuilds(self) -> int:
        """Neighbour searches so far (a work counter)."""
        return self.reception.rebuilds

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
        self.tx.t_truth = float(t)
        self.reception.set_truth(x, y, speed, accel, heading, yaw_rate, active)

    def set_truth_curvature(self, t: float, x, y, speed, accel, heading, curvature,
                            active) -> None:
        """:meth:`set_truth` with the yaw rate given as the path ``curvature`` (1/m): yaw rate
        = speed x curvature (:func:`cosim.dynamics.yaw_rate`); one kernel in the lazy
        compiled radio (what the engine calls every step)."""
        self.tx.t_truth = float(t)
        self.reception.set_truth_curvature(x, y, speed, accel, heading, curvature, active)

    def reset_rows(self, rows: np.ndarray | list[int]) -> None:
        """Forget everything rows heard and everything heard from them (a re-inserted vehicle)."""
        rows = np.asarray(rows, dtype=np.intp)
        if rows.size:
            self.reception.reset_rows(rows)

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
        return self.reception.estimate(hosts, targets, t)

    def estimate_kernel_args(self) -> tuple | None:
        """What :func:`cosim.network._kernels.estimate_lazy` takes between ``t`` and ``out``
        (``last_batch``, then :meth:`estimate_kernel_state` in the kernel's order); None for
        the eager or numpy radio."""
        return self.reception.kernel_args()

    def estimate_kernel_state(self) -> dict | None:
        """What :func:`cosim.network._kernels.estimate_lazy` takes after ``jlast`` and before
        ``out``, by its parameter names (:mod:`cosim.kernel_state`; the radio's state, updated
        in place by the kernel), for callers that run it inside a kernel of their own (the
        FCW stage's fused step, :mod:`cosim.fcw.stage`); None for the eager or numpy radio."""
        return self.reception.kernel_state()

    @property
    def last_batch(self) -> int:
        """The index of the last BSM batch sent (``estimate_lazy``'s ``jlast``: -1 before the
        first)."""
        return self.tx.batches - 1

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
        self.reception.record_tracking_error(t, hosts, targets, true_x, true_y, true_speed,
                                             est)

    def metrics(self) -> dict[str, Any]:
        """JSON-ready radio metrics (see :mod:`cosim.network.metrics`)."""
        d = self.stats.to_dict()
        d["reception"] = self.params.reception
        d["batches"] = int(self.tx.batches)
        d["neighbour_rebuilds"] = int(self.reception.rebuilds)
        return d

    # ------------------------------------------------------------------ inspection
    @property
    def last_rx(self) -> np.ndarray:
        """(n, n) int32: the slot of the last message each host (row) received from each sender
        (column), -1 if none. Lazy reception: every pair is decided first (inspection only; the
        hot path decides only the pairs it asks for)."""
        n = self.tx.n
        h, s = np.divmod(np.arange(n * n, dtype=np.int64), n)
        self.reception.resolve(h, s)
        return self.reception.rx

    def last_bsm(self, hosts: np.ndarray, targets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The last BSM each host received from its target.

        Returns (m,) ``BSM_DTYPE`` records and a (m,) bool mask: the message is known (heard
        and still in the sender's buffer); records are zero where the mask is False.
        """
        tx = self.tx
        hosts = np.asarray(hosts, dtype=np.intp)
        targets = np.asarray(targets, dtype=np.intp)
        self.reception.resolve(hosts, targets)
        slot = self.reception.rx[hosts, targets].astype(np.int64)
        idx = (slot % tx.K) * tx.n + targets
        ok = (slot >= 0) & (tx.buf_slot.reshape(-1)[idx] == slot)
        t_tx = tx.t0 + tx.phase[targets] + slot * self.params.period
        src = [tx.buf[f].reshape(-1)[idx] for f in range(6)]
        st = extrapolate(
            *src, t_tx - tx.buf_tref.reshape(-1)[idx], max_curvature=self.params.max_curvature
        )
        rec = np.zeros(hosts.size, dtype=BSM_DTYPE)
        rec["id"] = targets
        rec["msg_cnt"] = msg_cnt(np.maximum(slot, 0))
        rec["sec_mark"] = sec_mark(np.maximum(t_tx, 0.0))
        rec["time"] = t_tx
        for f, a in zip(FIELDS, st):
            rec[f] = a
        rec["length"] = tx.length[targets]
        rec["width"] = tx.width[targets]
        rec[~ok] = np.zeros(1, dtype=BSM_DTYPE)
        return rec, ok

    def local_map(self, host: int, t: float) -> tuple[np.ndarray, TrackEstimate]:
        """Host's local map at time ``t``: the rows it tracks (valid tracks) and their estimates."""
        n = self.tx.n
        self.reception.resolve(np.full(n, host), np.arange(n))
        cand = np.flatnonzero(self.reception.rx[host] >= 0)
        est = self.estimate(np.full(cand.size, host), cand, t)
        keep = est.valid
        return cand[keep], TrackEstimate(*(a[keep] for a in est))

    # ------------------------------------------------------------------ the process
    def _run(self, j: int = 0) -> Generator[simpy.Event, Any, None]:
        tx = self.tx
        while True:
            wake = tx.t0 + j * tx.interval + WAKE_DELAY
            delay = wake - self.env.now
            if delay > 0:
                yield self.env.timeout(delay)
            self._batch(j)
            j += 1

    def _batch(self, j: int) -> None:
        """Batch ``j``: every BSM sent in [t0 + j h, t0 + (j + 1) h), handled by the reception
        strategy (nothing before the first truth)."""
        tx = self.tx
        tx.batches += 1
        if tx.t_truth is None:
            return
        self.reception.batch(j)

    # ------------------------------------------------------------------ snapshots (issue 18)
    _snapshot_exclude = ("env", "process")
    """The SimPy environment and the broadcast process: :meth:`restart` re-creates the process
    from plain state (everything else of the radio is captured by :mod:`cosim.snapshot`)."""

    def restart(self, env: simpy.Environment) -> None:
        """After a restore: the broadcast process again in ``env``, at the batch it was to run
        next (batch j runs at t0 + j h + 1 ns; ``batches`` counts the batches run so far, the
        generator's own counter). ``env.now`` must be the snapshot's."""
        self.env = env
        self.process = env.process(self._run(self.tx.batches))
