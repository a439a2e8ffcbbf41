"""The numpy reference of the radio's reception strategies (:mod:`cosim.network.reception`).

:class:`ReferenceLazyReception` and :class:`ReferenceEagerReception` are the lazy and eager
receptions as readable array code (``Radio(..., backend="numpy")``); the compiled
:class:`~cosim.network.reception.LazyReception` and
:class:`~cosim.network.reception.EagerReception` run the same rules as numba kernels. The tests
check that both give the same receptions, buffers and metrics (exact) and estimates (within
1e-12): tests/network/test_kernels.py.

- Eager: the Verlet list is built with a dense distance matrix or a k-d tree
  (:class:`cosim.network.neighbours.VerletList`); the in-range links of a batch draw their
  losses from :class:`cosim.network.loss.LossDraws` in canonical link order.
- Lazy: pairs are resolved one by one (:meth:`ReferenceLazyReception.resolve`); a sampled
  batch finds its pairs with :func:`cosim.network.neighbours.pairs_in_range`; the draws are
  :func:`link_uniform`, the numpy twin of :func:`cosim.network._kernels.link_uniform`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from cosim.network.broadcast import Broadcasts
from cosim.network.estimator import TrackEstimate, extrapolate
from cosim.network.loss import delivery_probability
from cosim.network.metrics import RadioMetrics
from cosim.network.neighbours import pairs_in_range
from cosim.network.reception import EagerState, LazyState


def link_uniform(seed: np.uint64, g: Any, sender: Any, host: Any, n: int) -> np.ndarray:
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


def estimate_tracks(tx: Broadcasts, rx: np.ndarray, hosts: np.ndarray, targets: np.ndarray,
                    t: float) -> TrackEstimate:
    """Each host's estimate of its target at time ``t`` from the last slot it received
    (``rx[host, target]``) and the target's message buffer (``Radio.estimate``)."""
    p = tx.params
    hosts = np.asarray(hosts, dtype=np.intp)
    targets = np.asarray(targets, dtype=np.intp)
    tg = np.maximum(targets, 0)
    slot = rx[hosts, tg].astype(np.int64)
    idx = slot % tx.K
    idx *= tx.n
    idx += tg
    t_tx = slot * p.period
    t_tx += tx.t0
    t_tx += tx.phase.take(tg)
    heard = slot >= 0
    heard &= targets >= 0
    age = np.where(heard, t - t_tx, np.inf)
    valid = tx.buf_slot.reshape(-1).take(idx) == slot
    valid &= heard
    valid &= age <= p.track_timeout
    b = tx.buf.reshape(6, -1)
    src = [b[f].take(idx) for f in range(6)]
    tref = tx.buf_tref.reshape(-1).take(idx)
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
        length=np.where(valid, tx.length.take(tg), np.nan),
        age=age,
        valid=valid,
    )


class _Reference:
    """What the numpy strategies share: taking the truth, storing a batch's messages, scoring
    tracks."""

    tx: Broadcasts
    stats: RadioMetrics
    estimate: Any

    def set_truth(self, x, y, speed, accel, heading, yaw_rate_, active) -> None:
        """Copy the truth; rows with a non-finite value are inactive (and zeroed)."""
        tx = self.tx
        tr = tx.truth
        for f, a in enumerate((x, y, speed, accel, heading, yaw_rate_)):
            np.copyto(tr[f], a)
        np.copyto(tx.active, active)
        total = tr[0] + tr[1]
        total += tr[2]
        total += tr[3]
        total += tr[4]
        total += tr[5]
        tx.active &= np.isfinite(total)
        if not tx.active.all():
            tr[:, ~tx.active] = 0.0

    def _store(self, g: int, snd: np.ndarray) -> None:
        """The senders ``snd`` (bool (n,)) of slot ``g``: their messages into the buffer."""
        tx = self.tx
        row = g % tx.K
        if tx.sub == 1:
            tx.buf[:, row] = tx.truth
            tx.buf_tref[row] = tx.t_truth
            tx.buf_slot[row] = np.where(snd, g, -1)
        else:
            s = np.flatnonzero(snd)
            tx.buf[:, row, s] = tx.truth[:, s]
            tx.buf_tref[row, s] = tx.t_truth
            tx.buf_slot[row, s] = g

    def record_tracking_error(self, t, hosts, targets, true_x, true_y, true_speed,
                              est: TrackEstimate | None) -> None:
        """Score the valid tracks against the targets' truth."""
        if est is None:
            est = self.estimate(hosts, targets, t)
        v = est.valid
        if not v.any():
            return
        pos = np.hypot(est.x[v] - np.asarray(true_x)[v], est.y[v] - np.asarray(true_y)[v])
        spd = np.abs(est.speed[v] - np.asarray(true_speed)[v])
        self.stats.add_errors(est.age[v], pos, spd)


class ReferenceEagerReception(_Reference, EagerState):
    """Eager reception in numpy: every in-range link of a batch draws its loss at the batch."""

    def batch(self, j: int) -> None:
        """Send every BSM of batch ``j`` and deliver it to the receivers in range."""
        tx, p = self.tx, self.params
        g = j // tx.sub
        snd_mask = tx.active if tx.sub == 1 else tx.active & (tx.sub_index == j % tx.sub)
        n_snd = int(np.count_nonzero(snd_mask))
        if n_snd == 0:
            return
        self._store(g, snd_mask)
        self.stats.broadcasts += n_snd

        # receivers in range (Verlet list of candidate pairs, undirected)
        nb = self.neighbours
        if not nb.current(tx.truth, tx.active):
            nb.build(tx.truth, tx.active, p.comm_range)
            self.rebuilds += 1
        pa, pb = nb.pa, nb.pb
        if pa.size == 0:
            return
        x, y = tx.truth[0], tx.truth[1]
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
        flat = np.concatenate((nb.flat_ab.take(inr), nb.flat_ba.take(inr)))
        k = flat.size
        if p.loss_model == "constant":
            ok = ~self.loss.lost(k)
        else:
            d2l = d2.take(inr)
            ok = self.loss.rng.random(k) < np.tile(delivery_probability(d2l, p), 2)
        if tx.sub != 1:
            attempted = snd_mask.take(np.concatenate((pa.take(inr), pb.take(inr))))
            ok &= attempted
        else:
            attempted = None
        old = self.rx_flat.take(flat)
        new = old.copy()
        np.copyto(new, g, where=ok)
        self.rx_flat[flat] = new
        st = self.stats
        st.attempted += k if attempted is None else int(np.count_nonzero(attempted))
        st.delivered += int(np.count_nonzero(ok))
        if tx.batches % p.metrics_every == 0:
            d2l = np.tile(d2.take(inr), 2)
            if attempted is None:
                st.add_links(d2l, ok)
            else:
                st.add_links(d2l[attempted], ok[attempted])
            st.add_gaps((g - old)[ok & (old >= 0)])

    def estimate(self, hosts: np.ndarray, targets: np.ndarray, t: float) -> TrackEstimate:
        return estimate_tracks(self.tx, self.rx, hosts, targets, t)


class ReferenceLazyReception(_Reference, LazyState):
    """Lazy reception in numpy: pairs resolved one by one, with the compiled one's draws."""

    def batch(self, j: int) -> None:
        """The senders' and the batch ring's rows; on a sampled batch, every in-range link of
        the batch is decided (the draws its pair will see) and counted."""
        tx, p = self.tx, self.params
        g, sb = divmod(j, tx.sub)
        snd = tx.active if tx.sub == 1 else tx.active & (tx.sub_index == sb)
        self._store(g, snd)
        n_snd = int(np.count_nonzero(snd))
        self.stats.broadcasts += n_snd
        rr = j % self.R
        self.ring[:, rr] = tx.truth[:2]
        self.ring_on[rr] = tx.active
        self.ring_j[rr] = j
        if n_snd == 0 or tx.batches % p.metrics_every:
            return
        pa, pb = pairs_in_range(tx.truth, tx.active, p.comm_range, self.neighbour_search)
        self.rebuilds += 1
        x, y = tx.truth[0], tx.truth[1]
        dx = x[pa] - x[pb]
        dy = y[pa] - y[pb]
        d2 = np.tile(dx * dx + dy * dy, 2)
        sender = np.concatenate((pa, pb))
        host = np.concatenate((pb, pa))
        att = snd[sender]
        sender, host, d2 = sender[att], host[att], d2[att]
        ok = link_uniform(self.seed, g, sender, host, tx.n) < delivery_probability(d2, p)
        st = self.stats
        st.attempted += int(sender.size)
        st.delivered += int(np.count_nonzero(ok))
        st.add_links(d2, ok)

    def resolve(self, hosts: np.ndarray, targets: np.ndarray) -> None:
        """Decide the pending receptions of the (host, target) pairs, pair by pair in order:
        the sender's slots after what was decided (at most the K slots of the batch ring), in
        slot order; see :func:`cosim.network._kernels.lazy_resolve`."""
        tx, p = self.tx, self.params
        n, sub, R, K = tx.n, tx.sub, self.R, tx.K
        jlast = tx.batches - 1
        rx, res, gf = self.pairs
        ring, ring_on, ring_j = self.ring, self.ring_on, self.ring_j
        for h, s in zip(np.asarray(hosts).tolist(), np.asarray(targets).tolist()):
            if h < 0 or h >= n or s >= n:
                raise IndexError(f"host {h} / target {s} out of range for {n} rows")
            if s < 0 or s == h:
                continue
            si = int(tx.sub_index[s])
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
            chance &= d2 <= self.comm2
            ok = link_uniform(self.seed, gs, s, h, n) < delivery_probability(d2, p)
            got = gs[chance & ok]
            if got.size:
                seq = got if base < 0 else np.concatenate((np.array([base]), got))
                self.stats.add_gaps(np.diff(seq))
                base = int(got[-1])
                rx[h, s] = base
            res[h, s] = gl
            gf[h, s] = base

    def estimate(self, hosts: np.ndarray, targets: np.ndarray, t: float) -> TrackEstimate:
        self.resolve(hosts, targets)
        return estimate_tracks(self.tx, self.rx, hosts, targets, t)

    def reset_rows(self, rows: np.ndarray) -> None:
        """Forgotten in both directions, decided through the last batch, no gap base."""
        tx = self.tx
        self._forget(rows)
        g_last = (tx.batches - 1 - tx.sub_index) // tx.sub
        self.pairs[1, rows, :] = g_last
        self.pairs[1][:, rows] = g_last[rows]
        self.pairs[2, rows, :] = -1
        self.pairs[2][:, rows] = -1
