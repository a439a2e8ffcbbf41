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
  second uniform for the fractional part).
- Neighbour search: a Verlet list of pairs within ``comm_range + skin``, rebuilt (k-d tree, or
  a dense distance matrix for small fleets) when any vehicle has moved more than skin / 2 since
  the last build or the set of active vehicles changed; per batch only the listed pairs are
  tested, so the cost is linear in the number of pairs within range.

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
        self.buf = {f: np.zeros((self.K, n)) for f in _FIELDS}
        self.buf_flat = {f: a.reshape(-1) for f, a in self.buf.items()}
        self.buf_tref = np.zeros((self.K, n))
        self.buf_slot = np.full((self.K, n), -1, dtype=np.int64)
        # last slot received, [host, sender]
        self.last_rx = np.full((n, n), -1, dtype=np.int32)
        self._last_rx_flat = self.last_rx.reshape(-1)
        # truth of the last SUMO step
        self.t_truth: float | None = None
        self.truth = {f: np.zeros(n) for f in _FIELDS}
        self.active = np.zeros(n, dtype=bool)
        # loss draws: bytes below _lo are lost, above _lo delivered, equal: uniform < _frac lost
        self._lo = int(math.floor(256.0 * params.per))
        self._frac = 256.0 * params.per - self._lo
        # Verlet neighbour list
        self.neighbour_search = neighbour_search
        self.skin = float(skin)
        self._pa = np.zeros(0, dtype=np.intp)
        self._pb = np.zeros(0, dtype=np.intp)
        self._flat_ab = np.zeros(0, dtype=np.intp)
        self._flat_ba = np.zeros(0, dtype=np.intp)
        self._xb = np.zeros(n)
        self._yb = np.zeros(n)
        self._active_b = np.zeros(n, dtype=bool)
        self._rebuild = True
        self.rebuilds = 0
        self.batches = 0
        self.stats = RadioMetrics(params)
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
        for f, a in zip(_FIELDS, (x, y, speed, accel, heading, yaw_rate)):
            np.copyto(tr[f], a)
        np.copyto(self.active, active)
        total = tr["x"] + tr["y"]
        total += tr["speed"]
        total += tr["accel"]
        total += tr["heading"]
        total += tr["yaw_rate"]
        self.active &= np.isfinite(total)
        if not self.active.all():
            off = ~self.active
            for a in tr.values():
                a[off] = 0.0

    def reset_rows(self, rows: np.ndarray | list[int]) -> None:
        """Forget everything rows heard and everything heard from them (a re-inserted vehicle)."""
        rows = np.asarray(rows, dtype=np.intp)
        if rows.size == 0:
            return
        self.last_rx[rows, :] = -1
        self.last_rx[:, rows] = -1
        self.buf_slot[:, rows] = -1
        self._rebuild = True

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
        slot = self.last_rx[hosts, tg].astype(np.int64)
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
        b = self.buf_flat
        src = [b[f].take(idx) for f in _FIELDS]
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
        slot = self.last_rx[hosts, targets].astype(np.int64)
        idx = (slot % self.K) * self.n + targets
        ok = (slot >= 0) & (self.buf_slot.reshape(-1)[idx] == slot)
        t_tx = self.t0 + self.phase[targets] + slot * self.params.period
        src = [self.buf_flat[f][idx] for f in _FIELDS]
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
        cand = np.flatnonzero(self.last_rx[host] >= 0)
        est = self.estimate(np.full(cand.size, host), cand, t)
        keep = est.valid
        return cand[keep], TrackEstimate(*(a[keep] for a in est))

    # ------------------------------------------------------------------ the process
    def _run(self) -> Generator[simpy.Event, Any, None]:
        j = 0
        while True:
            wake = self.t0 + j * self.interval + WAKE_DELAY
            delay = wake - self.env.now
            if delay > 0:
                yield self.env.timeout(delay)
            self._batch(j)
            j += 1

    def _build_neighbours(self) -> None:
        rows = np.flatnonzero(self.active)
        x, y = self.truth["x"], self.truth["y"]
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
        pa = rows[pairs[:, 0]].astype(np.intp)
        pb = rows[pairs[:, 1]].astype(np.intp)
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
        dx = self.truth["x"] - self._xb
        dy = self.truth["y"] - self._yb
        dx *= dx
        dy *= dy
        dx += dy
        half = 0.5 * self.skin
        return bool(dx.max() <= half * half)

    def _lost(self, k: int) -> np.ndarray:
        """(k,) bool: independent Bernoulli(PER) losses, drawn one byte per link."""
        b = np.frombuffer(self.rng.bytes(k), dtype=np.uint8)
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
            for f in _FIELDS:
                self.buf[f][row] = self.truth[f]
            self.buf_tref[row] = self.t_truth
            self.buf_slot[row] = np.where(snd_mask, g, -1)
        else:
            s = np.flatnonzero(snd_mask)
            for f in _FIELDS:
                self.buf[f][row, s] = self.truth[f][s]
            self.buf_tref[row, s] = self.t_truth
            self.buf_slot[row, s] = g
        self.stats.broadcasts += n_snd

        # receivers in range (Verlet list of candidate pairs, undirected)
        if not self._neighbours_current():
            self._build_neighbours()
        pa, pb = self._pa, self._pb
        if pa.size == 0:
            return
        x, y = self.truth["x"], self.truth["y"]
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
