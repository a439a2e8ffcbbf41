"""An independent audit of a dil run against SUMO's own state (tests of issue 15's road perception).

Every step it reads, through libsumo and sumolib only (not the driver's view or the road tables):
each vehicle's lane, lane position and speed, and every traffic light's state. From them:

- **red crossings**: a vehicle whose front enters a junction (from a normal lane onto a junction
  lane, or onto the next edge on a network without junction lanes) through a signalised
  connection whose signal showed red (``r``/``u``) at the step before; excused when the vehicle
  was inside the dilemma zone of that approach (any lane of the edge: a driver may change lanes
  on it) when it turned yellow (distance to the stop
  line below the critical distance of Gazis, Herman & Maradudin 1960: :meth:`critical_distance`,
  written here again from the documented rule, not imported from the kernel);
- **speeding**: samples over ``factor`` x the lane's limit x the driver's class factor, counted
  only on the lane's stretch beyond ``settle`` m from its start (the anticipation of a lower limit
  ends at the lane start; the driver then needs a few metres to shed the rest);
- **lane-end crashes**: collisions whose victim stood within 1 m of the end of a lane that has
  no connection at all or none on its route.
"""

from __future__ import annotations

from collections import defaultdict

from cosim.engine import Engine


class AuditedEngine(Engine):
    """An engine that audits every step (slow: per-vehicle getters; tests only)."""

    def __init__(self, *a, t_r: float = 1.4, t_b: float = 1.0, a_c: float = 3.0,
                 settle: float = 50.0, **k):
        super().__init__(*a, **k)
        import sumolib

        net = sumolib.net.readNet(str(self.bridge.net_file), withInternal=True)
        self._conn = {}  # (from lane, first lane after it) -> (tls, link index)
        self._lane_len = {}
        self._limit = {}
        for e in net.getEdges(withInternal=True):
            for ln in e.getLanes():
                self._lane_len[ln.getID()] = ln.getLength()
                self._limit[ln.getID()] = ln.getSpeed()
                if e.getFunction() == "internal":
                    continue
                for c in ln.getOutgoing():
                    if c.getTLSID():
                        nxt = c.getViaLaneID() or c.getToLane().getID()
                        self._conn[(ln.getID(), nxt)] = (c.getTLSID(), c.getTLLinkIndex())
        self._by_from = defaultdict(list)
        for (f, _nxt), tl in self._conn.items():
            self._by_from[f].append(tl)
        # the edges each normal lane has a connection to (lane ends: none to the route's next)
        self._reach = {ln.getID(): {c.getToLane().getEdge().getID() for c in ln.getOutgoing()}
                       for e in net.getEdges(withInternal=False) for ln in e.getLanes()}
        self.lane_end_crashes: list[tuple] = []
        self.t_r, self.t_b, self.a_c, self.settle = t_r, t_b, a_c, settle
        self.red_crossings: list[tuple] = []
        self.excused: list[tuple] = []
        self.crossings = 0
        self.speed_samples = 0
        self.speeding: list[tuple] = []
        self._prev = {}  # vid -> (lane, pos, speed)
        self._prev_sig: dict[str, str] = {}
        # (tls, approach edge) -> vids inside the dilemma zone at this cycle's yellow onset
        self._dilemma: dict[tuple, set] = defaultdict(set)
        self._zone_t: dict[tuple, float] = {}
        self._onset: dict[tuple, tuple] = {}  # (tls, idx, vid) -> (t, distance, speed) at yellow

    def _loop(self, n_steps, bar):
        step = self.bridge.step

        def audited():
            out = step()
            self._audit()
            return out

        self.bridge.step = audited
        try:
            super()._loop(n_steps, bar)
        finally:
            self.bridge.step = step

    def _record_crashes(self, events) -> None:
        """Lane-end crashes: the victim (SUMO's lane, position and route) stands within 1 m of
        the end of a lane that has no connection, or none to its route's next edge."""
        super()._record_crashes(events)
        api = self.bridge.api
        for ev in events:
            vid = self.bridge.ids[ev.collision.victim]
            if vid is None:
                continue
            try:
                lane = api.vehicle.getLaneID(vid)
                pos = api.vehicle.getLanePosition(vid)
                route = api.vehicle.getRoute(vid)
                idx = api.vehicle.getRouteIndex(vid)
            except api.TraCIException:
                continue
            if lane.startswith(":") or lane not in self._reach:
                continue
            nxt = route[idx + 1] if 0 <= idx < len(route) - 1 else None
            reach = self._reach[lane]
            if (not reach or (nxt is not None and nxt not in reach)) and \
                    self._lane_len[lane] - pos < 1.0:
                self.lane_end_crashes.append((self.t, vid, lane, pos))

    def critical_distance(self, v: float, a: float) -> float:
        """m: the dilemma zone's edge (Gazis, Herman & Maradudin 1960): reaction time t_r at the
        current acceleration (if positive), brake build-up t_b, then a_c."""
        a = max(a, 0.0)
        v_r = v + a * self.t_r
        return v * self.t_r + 0.5 * a * self.t_r ** 2 + v_r * self.t_b + v_r ** 2 / (2 * self.a_c)

    def _audit(self) -> None:
        b = self.bridge
        api = b.api
        sig = {t: api.trafficlight.getRedYellowGreenState(t) for t in api.trafficlight.getIDList()}
        now = {}
        for vid in api.vehicle.getIDList():
            now[vid] = (api.vehicle.getLaneID(vid), api.vehicle.getLanePosition(vid),
                        api.vehicle.getSpeed(vid), api.vehicle.getAcceleration(vid))
        prev_sig = self._prev_sig
        # yellow onsets: who is in the dilemma zone of that connection now
        for (f, _nxt), (tl, k) in self._conn.items():
            s_prev = prev_sig.get(tl, "")
            s_now = sig.get(tl, "")
            if k < len(s_now) and s_now[k] == "y" and (k >= len(s_prev) or s_prev[k] != "y"):
                zone = set()
                edge = f.rsplit("_", 1)[0]
                for vid, (ln, pos, v, a) in now.items():  # where the drivers are when it shows
                    # any lane of the approach: a driver inside the zone may change lanes on it
                    if ln.rsplit("_", 1)[0] == edge:
                        d = self._lane_len[f] - pos
                        self._onset[(tl, k, vid)] = (round(self.t, 1), round(d, 1), round(v, 2))
                        if d < self.critical_distance(v, a):
                            zone.add(vid)
                if self._zone_t.get((tl, edge)) != self.t:  # a new cycle's onset
                    self._dilemma[(tl, edge)] = set()
                    self._zone_t[(tl, edge)] = self.t
                self._dilemma[(tl, edge)].update(zone)
        for vid, (ln, pos, v, _) in now.items():
            p = self._prev.get(vid)
            if p is not None and p[0] != ln:
                key = (p[0], ln)
                if key in self._conn:
                    tl, k = self._conn[key]
                    self.crossings += 1
                    s = prev_sig.get(tl, "")
                    if k < len(s) and s[k] in "ru":
                        rec = (self.t, vid, p[0], tl, k, s[k], p[2], self._onset.get((tl, k, vid)))
                        if vid in self._dilemma.get((tl, p[0].rsplit("_", 1)[0]), ()):
                            self.excused.append(rec)
                        else:
                            self.red_crossings.append(rec)
            row = b.row_of.get(vid)
            if row is None or ln.startswith(":") or pos < self.settle:
                continue
            self.speed_samples += 1
            factor = self.pop.v0[row] / self.speed_limit
            lim = self._limit[ln] * factor
            if v > 1.1 * lim:
                self.speeding.append((self.t, vid, ln, pos, v, lim))
        self._prev = now
        self._prev_sig = sig
