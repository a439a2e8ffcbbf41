"""What happens after a crash (MODEL.md section 2).

SUMO runs with ``--collision.action warn``: it reports a contact and leaves both vehicles where
they are. cosim then
1. records the crash once (a pair that is already wrecked and still touching is not a new crash;
   a moving vehicle that hits a wreck is a new crash, a pile-up);
2. stops both vehicles on the spot and keeps them there, blocking the lane, for a duration drawn
   uniformly from [block_min, block_max] (one draw per crash; a vehicle already blocking keeps
   its own clock);
3. removes them when their time is up and, ``reinsert_delay`` seconds later, re-inserts each
   driver (same row, same driver parameters, fresh vehicle state) into the middle of the largest
   free gap of the network once that gap is at least ``reinsert_gap`` long, at the speed of the
   vehicle ahead of the gap; if no gap is long enough it tries again every step.
The fleet size is therefore constant apart from drivers waiting for re-insertion.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from cosim.sumo_bridge.bridge import Collision, SumoBridge

_EMPTY = np.zeros(0, dtype=np.int64)


@dataclass
class CrashEvent:
    """A crash as cosim records it (one per new contact)."""

    collision: Collision
    pile_up: bool  # the victim was already a wreck
    block_until: float  # s


@dataclass
class Aftermath:
    bridge: SumoBridge
    block_min: float
    block_max: float
    reinsert_delay: float
    reinsert_gap: float
    rng: np.random.Generator
    clear_at: np.ndarray = field(init=False)  # (n,) s, when a wreck is removed; inf otherwise
    reinsert_at: np.ndarray = field(init=False)  # (n,) s, when re-insertion may start; inf none
    crashes: list[CrashEvent] = field(default_factory=list)
    removed_total: int = 0
    reinserted_total: int = 0

    def __post_init__(self) -> None:
        n = self.bridge.n
        self.clear_at = np.full(n, np.inf)
        self.reinsert_at = np.full(n, np.inf)
        self._next = np.inf  # s, the next time update() has work
        self._next_try = -np.inf  # s, next look for a free gap
        self.retry_every = 0.5  # s between looks for a gap while drivers wait

    def on_collisions(self, collisions: list[Collision], t: float) -> list[CrashEvent]:
        """Register the step's collisions; return the new crashes."""
        st = self.bridge.state
        new = []
        for c in collisions:
            a_wrecked, b_wrecked = bool(st.wrecked[c.collider]), bool(st.wrecked[c.victim])
            if a_wrecked and b_wrecked:
                continue  # an ongoing contact between wrecks
            duration = float(self.rng.uniform(self.block_min, self.block_max))
            rows = [r for r, w in ((c.collider, a_wrecked), (c.victim, b_wrecked)) if not w]
            for r in rows:
                st.wrecked[r] = True
                self.clear_at[r] = t + duration
            self.bridge.hold(np.array(rows))
            self._next = min(self._next, t + duration)
            ev = CrashEvent(c, pile_up=b_wrecked, block_until=t + duration)
            self.crashes.append(ev)
            new.append(ev)
        return new

    def update(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Remove wrecks whose time is up and re-insert waiting drivers.

        Returns (removed rows, re-inserted rows) of this step.
        """
        st = self.bridge.state
        if t + 1e-9 < self._next and not self.bridge.departed_rows:
            return _EMPTY, _EMPTY
        due = np.flatnonzero(self.clear_at <= t + 1e-9)
        if due.size:
            self.bridge.remove(due)
            self.clear_at[due] = np.inf
            self.reinsert_at[due] = t + self.reinsert_delay
            self.removed_total += due.size
        # drivers whose vehicle left the network on its own (dead-end networks) wait too
        for r in self.bridge.departed_rows:
            if not st.active[r] and not st.pending[r]:
                self.reinsert_at[r] = t
        self.bridge.departed_rows.clear()
        back = []
        waiting = np.flatnonzero(self.reinsert_at <= t + 1e-9)
        if waiting.size and t + 1e-9 >= self._next_try:
            self._next_try = t + self.retry_every
            gaps = self.bridge.free_gaps(self.reinsert_gap)  # only gaps _spot can use
            for r in waiting:
                spot = self._spot(int(r), gaps)
                if spot is None:
                    break  # no gap fits now: try again next step
                lane, pos, speed = spot
                self.bridge.insert(int(r), lane, pos, speed)
                self.reinsert_at[r] = np.inf
                back.append(int(r))
                gaps = self.bridge.free_gaps(self.reinsert_gap)
        self.reinserted_total += len(back)
        # the next time there is work: a wreck to clear, or a look for a gap for someone
        # waiting (not before the next try: until then update() would find nothing to do)
        self._next = min(self.clear_at.min(), max(self.reinsert_at.min(), self._next_try))
        return due, np.asarray(back, dtype=np.int64)

    def secure_gap(self, row: int, v: float, leader: int, v_leader: float) -> float:
        """m, the gap SUMO's insertion check asks of driver ``row`` at speed ``v`` behind
        ``leader`` at ``v_leader``: its brake gap v*tau + v^2/(2 b) minus the leader's
        v_l^2/(2 b_l), plus its minGap (SUMO's MSCFModel::getSecureGap), plus 1 m margin."""
        d = self.bridge.types[row]
        b_l = self.bridge.types[leader].decel if leader >= 0 else d.decel
        brake = v * d.tau + v * v / (2.0 * d.decel) - v_leader * v_leader / (2.0 * b_l)
        return max(0.0, brake) + d.min_gap + 1.0

    def _spot(self, row: int, gaps) -> tuple[int, float, float] | None:
        """Where and how fast to re-insert ``row``: in the largest gap whose space passes SUMO's
        insertion checks for both the vehicle and its new follower (secure gaps), at a speed
        between the speeds of the vehicles behind and ahead (the fastest that fits)."""
        st = self.bridge.state
        length = float(self.bridge._length[row])
        for lane, lo, hi, behind, ahead in gaps:
            if hi - lo < self.reinsert_gap:
                return None  # sorted: no later gap is larger
            v_a = float(st.speed[ahead]) if ahead >= 0 else None
            v_b = float(st.speed[behind]) if behind >= 0 else None
            known = [v for v in (v_a, v_b) if v is not None]
            lo_v, hi_v = (min(known), max(known)) if known else (0.0, 0.0)
            for u in np.linspace(hi_v, lo_v, 5):
                back = self.secure_gap(behind, v_b, row, u) if behind >= 0 else 1.0
                front = self.secure_gap(row, u, ahead, v_a) if ahead >= 0 else 1.0
                if back + length + front <= hi - lo:
                    pos = lo + back + length + 0.5 * (hi - lo - back - length - front)
                    if pos <= float(self.bridge.lanes.length[lane]):
                        return lane, pos, float(u)
        return None

    @property
    def waiting(self) -> int:
        return int(np.isfinite(self.reinsert_at).sum())
