"""What a driver perceives of the road besides the car ahead (dil mode; issue 15).

In dil mode SUMO's own checks are off (speed mode 32), so traffic lights, right of way, speed
limits and lane ends must come through the driver model. They are read here as arrays and
handed to the driver as part of the same view as the leader (MODEL.md section 4): a standing
obstacle (speed 0) at a stop line or a lane end replaces the leader when it is nearer, and v0
follows the speed limit. The driver's perception delay, field of view, glances and estimation
errors then act on them as on a braking leader: a driver looking away misses a light change.

What is covered (:func:`cosim.sumo_bridge._road.road_step`):

- **traffic lights**: a red (``r``) or red-yellow (``u``) signal ahead on the route is an
  obstacle at the stop line. At yellow (``y``) a driver decides once, when it first sees it:
  it goes on when it can no longer stop with ``dilemma_decel`` after its reaction time
  (Gazis, Herman & Maradudin 1960; ITE 2020), and then also crosses if the light turns red;
- **right of way**: on a link that must yield (``m``, ``g``, ``o``, stop ``s`` and all-way
  stop ``=`` after a full stop, zipper ``Z`` first-come-first-served), the foes it must yield to
  are those of SUMO's junction logic (the ``response`` bits of the network's ``<request>``
  elements). A foe blocks if a vehicle is on its junction lanes, or if one of the two vehicles
  that arrive first at it comes while the driver would be crossing, plus ``yield_timegap``;
  once it can no longer stop at ``dilemma_decel`` the driver is committed and goes;
- **speed limits**: v0 = the driver's class factor x the lane's limit, and the limits of the
  lanes ahead (junction lanes included: SUMO gives turns a lower speed) are anticipated at
  ``limit_decel_factor`` x beta;
- **lane ends**: where the vehicle's lane has no connection to its next route edge it must change
  lanes; the lane end is an obstacle once within the reaction distance plus the comfortable
  stopping distance, until SUMO's lane change has moved the vehicle, and (``lane_end_speed``)
  v0 is capped on the way at the speed from which it can still stop there. The end of a route at a
  network boundary (a dead end) is not an obstacle: the vehicle leaves the network there.

Not covered: pedestrians and crossings, a driver's turn signals, SUMO's internal junctions
(a left turn waiting inside the junction: the driver decides before entering), priority
changes of a traffic light program that SUMO computes per phase (the response bits are the
junction's static ones), and foes other than the two first arriving per link.

Cost: the static tables are read once with sumolib; per step one ``getRedYellowGreenState`` per
traffic light and one compiled call over all vehicles (no per-vehicle libsumo call).
"""

from __future__ import annotations

import gzip
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cosim.sumo_bridge import _road as _r

YIELD_STATES = "mgoZs=w"
"""link characters on which a driver yields (``w``: SUMO's 'allway' right-before-left)"""

# SUMO's LaneChangeAction bits (utils/common/SUMOVehicleClass... LaneChangeAction in
# SUMOTraCI / libsumo's getLaneChangeState)
LCA_LEFT, LCA_RIGHT, LCA_STRATEGIC, LCA_URGENT = 2, 4, 8, 256
LCA_BLOCKED_LEFT_LEADER, LCA_BLOCKED_LEFT_FOLLOWER = 512, 1024
LCA_BLOCKED_RIGHT_LEADER, LCA_BLOCKED_RIGHT_FOLLOWER = 2048, 4096
LC_NEED = LCA_STRATEGIC | LCA_URGENT


def _is_static(trafficlight, tid: str) -> bool:
    """Whether light ``tid`` runs a fixed-time program (its state changes only at the switch
    times SUMO announces; actuated, delay-based and NEMA programs may switch at any step)."""
    prog = trafficlight.getProgram(tid)
    for logic in trafficlight.getAllProgramLogics(tid):
        if logic.programID == prog:
            return int(logic.type) == 0  # TRAFFICLIGHT_TYPE_STATIC (libsumo's constants)
    return False


@dataclass(frozen=True)
class RoadTable:
    """Static link tables of a network, in the bridge's lane indices (``LaneTable`` order)."""

    lane_link0: np.ndarray  # (L+1,) int64, links of lane l: lane_link0[l]:lane_link0[l+1]
    link_to_lane: np.ndarray  # (K,) int64
    link_to_edge: np.ndarray  # (K,) int64, edge code
    link_via_len: np.ndarray  # (K,) m, length of the junction lanes
    link_via_speed: np.ndarray  # (K,) m/s, lowest speed limit of the junction lanes (inf: none)
    link_sig_pos: np.ndarray  # (K,) int64, position in the concatenated signal string, -1: none
    link_state: np.ndarray  # (K,) uint8, the static link state character
    foe0: np.ndarray  # (K+1,) int64, links k must yield to: foes[foe0[k]:foe0[k+1]]
    foes: np.ndarray  # (F,) int64
    int_link: np.ndarray  # (L,) int64, the link a junction lane belongs to (-1: normal lane)
    int_rest: np.ndarray  # (L,) m, junction lanes after this one on its link
    int_to_lane: np.ndarray  # (L,) int64, the lane a junction lane leads to
    edge_lane0: np.ndarray  # (E+1,) int64, lanes of edge e: edge_lane0[e]:edge_lane0[e+1]
    link_via0: np.ndarray  # (K+1,) int64, junction lanes of link k in order: link_via[...]
    link_via: np.ndarray  # (V,) int64
    conf0: np.ndarray  # (K+1,) int64, links near link k (foes, same from/to edge): conf[...]
    conf: np.ndarray  # (C,) int64
    lane_in0: np.ndarray  # (L+1,) int64, links entering lane l: lane_in[lane_in0[l]:...]
    lane_in: np.ndarray  # (I,) int64
    # where link k's path through the junction comes within a car's width of link j's
    # (_crossings): j = x_link[x0[k]:x0[k+1]], and per entry x_geo[:, e] = (first, last) m
    # along k's junction lanes and (first, last) m along j's of that stretch
    x0: np.ndarray  # (K+1,) int64
    x_link: np.ndarray  # (X,) int64
    x_geo: np.ndarray  # (4, X) m
    tls_ids: tuple[str, ...]
    tls_len: tuple[int, ...]  # links per traffic light (length of its state string)
    has_yield: bool  # any link that yields (static state)
    has_lane_ends: bool  # some lane lacks a connection its edge has
    has_limits: bool  # the drivable lanes' speed limits differ

    @property
    def acts(self) -> bool:
        """Whether the road perception can change anything on this network."""
        return bool(self.tls_ids) or self.has_yield or self.has_lane_ends or self.has_limits


def _open(path: Path):
    return gzip.open(path, "rb") if path.suffix == ".gz" else path.open("rb")


def _responses(net_file: Path) -> tuple[dict[str, dict[int, str]], dict[str, dict[int, str]]]:
    """junction id -> request index -> bit string: the ``response`` (whom a link yields to,
    SUMO's right-of-way logic) and the ``foes`` (every link it conflicts with)."""
    resp: dict[str, dict[int, str]] = {}
    foes: dict[str, dict[int, str]] = {}
    with _open(net_file) as fh:
        for _, el in ET.iterparse(fh, events=("end",)):
            if el.tag == "junction":
                reqs = list(el.iter("request"))
                if reqs:
                    resp[el.get("id")] = {int(r.get("index")): r.get("response", "")
                                          for r in reqs}
                    foes[el.get("id")] = {int(r.get("index")): r.get("foes", "") for r in reqs}
                el.clear()
    return resp, foes


def _junction_indices(node) -> dict[tuple[str, str], int]:
    """(from lane, to lane) -> link index within the junction, as SUMO numbers its requests
    (the order of ``sumolib``'s ``Node.getLinkIndex``, computed once per junction)."""
    out: dict[tuple[str, str], int] = {}
    ret = 0
    inc = {e.getID(): e for e in node.getIncoming()}
    for lane_id in node._incLanes:  # sumolib keeps the junction's incLanes order here
        cut = lane_id.rfind("_")
        if cut <= 0 or lane_id[:cut] not in inc:
            continue
        edge = inc[lane_id[:cut]]
        for c in edge.getLane(int(lane_id[cut + 1:])).getOutgoing():
            f_fn = c.getFromLane().getEdge().getFunction()
            t_fn = c.getToLane().getEdge().getFunction()
            if t_fn == "walkingarea" or (f_fn == "walkingarea" and t_fn != "crossing"):
                continue
            out[(c.getFromLane().getID(), c.getToLane().getID())] = ret
            ret += 1
    return out


CROSS_STEP = 0.5  # m: spacing of the points the junction lanes are compared at


def _path_points(net, via: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """Points every ~CROSS_STEP m along a link's junction lanes ``via`` (ids): (P, 2) x, y on
    their shapes and (P,) m along the link in lane positions (SUMO's lane lengths; a shape
    longer or shorter than its lane is scaled)."""
    xy, at = [], []
    off = 0.0
    for v_id in via:
        lane = net.getLane(v_id)
        shape = np.asarray(lane.getShape(), float)[:, :2]
        seg = np.hypot(*np.diff(shape, axis=0).T)
        cum = np.concatenate([[0.0], np.cumsum(seg)])
        length = float(lane.getLength())
        n = max(2, int(np.ceil(length / CROSS_STEP)) + 1)
        t = np.linspace(0.0, 1.0, n)
        d = t * cum[-1]
        xy.append(np.column_stack([np.interp(d, cum, shape[:, 0]),
                                   np.interp(d, cum, shape[:, 1])]))
        at.append(off + t * length)
        off += length
    if not xy:
        return np.zeros((0, 2)), np.zeros(0)
    return np.concatenate(xy), np.concatenate(at)


def _crossings(net, links: list, width: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per link k, the links j of the same junction whose path through it comes within
    ``width`` (m; centre lines closer than a car's width: two cars there would touch) of
    k's: crossing, merging and diverging ones (two junction lanes from the same lane run
    side by side from the stop line until they part). Returns ``(x0, x_link, x_geo)`` of
    :class:`RoadTable`: the stretch of k's path and of j's where they are that close
    (first and last m along each). Links without junction lanes have none."""
    paths = {}
    by_node: dict[str, list[int]] = {}
    for k, x in enumerate(links):
        if x[10]:
            paths[k] = _path_points(net, x[10])
            by_node.setdefault(x[7], []).append(k)
    lists: list[list[tuple]] = [[] for _ in links]
    for ks in by_node.values():
        for a in ks:
            pa, sa = paths[a]
            for b in ks:
                if a == b:
                    continue
                pb, sb = paths[b]
                d = np.hypot(pa[:, None, 0] - pb[None, :, 0], pa[:, None, 1] - pb[None, :, 1])
                close = d < width
                if not close.any():
                    continue
                on_a = sa[close.any(axis=1)]
                on_b = sb[close.any(axis=0)]
                lists[a].append((b, float(on_a.min()), float(on_a.max()),
                                 float(on_b.min()), float(on_b.max())))
    x0 = np.concatenate([[0], np.cumsum([len(f) for f in lists])]).astype(np.int64)
    x_link = np.array([e[0] for f in lists for e in f], np.int64)
    x_geo = np.array([e[1:] for f in lists for e in f], float).reshape(-1, 4).T.copy()
    return x0, x_link, x_geo


def read_road(net_file: str | Path, lane_index: dict[str, int], edge_code: dict[str, int],
              lane_edge: np.ndarray, drive: np.ndarray, lane_speed: np.ndarray,
              lane_length: np.ndarray, width: float = 1.8) -> RoadTable:
    """Build the :class:`RoadTable` of ``net_file``.

    ``lane_index``: lane id -> bridge lane index; ``edge_code``: edge id -> code; ``lane_edge``
    (L,) the edge code of each lane; ``drive`` the normal lanes passenger cars use;
    ``lane_speed``, ``lane_length`` (L,) the limits and lengths; ``width`` (m) the cars'
    width (:func:`_crossings`).
    """
    from cosim.sumo_bridge.geometry import passenger_connection, read_net, via_lanes

    net_file = Path(net_file)
    net = read_net(net_file, True)
    resp, conflicts = _responses(net_file)
    n_lanes = len(lane_index)
    tls_ids = tuple(sorted(t.getID() for t in net.getTrafficLights()))
    tls_len = []
    for tid in tls_ids:
        tl = net.getTLS(tid)
        idx = [c[2] for c in tl.getConnections()]
        tls_len.append(max(idx) + 1 if idx else 0)
    tls_off = dict(zip(tls_ids, np.concatenate([[0], np.cumsum(tls_len)[:-1]]).astype(int)))
    links = []  # (from lane, to lane, to edge, via len, via speed, sig pos, state, junction, jidx,
    #             via lanes, via lane ids)
    jidx_cache: dict[str, dict] = {}
    for e in net.getEdges(withInternal=False):
        for lane in e.getLanes():
            for c in lane.getOutgoing():
                if not passenger_connection(c):
                    continue
                to = c.getToLane()
                if to.getEdge().getFunction() == "internal" or to.getID() not in lane_index:
                    continue
                via = via_lanes(net, c)
                node = c.getJunction()
                nid = node.getID()
                if nid not in jidx_cache:
                    jidx_cache[nid] = _junction_indices(node)
                jx = jidx_cache[nid].get((lane.getID(), to.getID()), -1)
                tls = c.getTLSID()
                sig = int(tls_off[tls] + c.getTLLinkIndex()) if tls and c.getTLLinkIndex() >= 0 \
                    and tls in tls_off else -1
                links.append((lane_index[lane.getID()], lane_index[to.getID()],
                              edge_code[to.getEdge().getID()],
                              float(sum(v.getLength() for v in via)),
                              float(min((v.getSpeed() for v in via), default=np.inf)),
                              sig, ord(c.getState()[:1] or "M"), nid, jx,
                              [lane_index[v.getID()] for v in via if v.getID() in lane_index],
                              [v.getID() for v in via]))
    links.sort(key=lambda x: x[0])  # stable: a lane's links keep the network's order
    k_n = len(links)
    from_lane = np.array([x[0] for x in links], np.int64)
    lane_link0 = np.searchsorted(from_lane, np.arange(n_lanes + 1)).astype(np.int64)
    # foes: link k yields to link j of the same junction where k's response bit j is set
    by_junction: dict[tuple[str, int], int] = {(x[7], x[8]): k for k, x in enumerate(links)
                                              if x[8] >= 0}
    foe_lists = []
    for x in links:
        r = resp.get(x[7], {}).get(x[8], "")
        js = [by_junction[(x[7], b)] for b in range(len(r)) if r[len(r) - 1 - b] == "1"
              and (x[7], b) in by_junction]
        foe_lists.append(js)
    foe0 = np.concatenate([[0], np.cumsum([len(f) for f in foe_lists])]).astype(np.int64)
    foes = np.array([j for f in foe_lists for j in f], np.int64)
    # links whose vehicles SUMO's getLeader may report to a vehicle on link k (front_leaders
    # asks SUMO while one of them is occupied): the junction's foes of k (its <request> foes
    # bits: crossing and merging) and the links from or into the same edges as k (diverging
    # and parallel lanes; measured: without them getLeader saw vehicles front_leaders did not)
    from_edge = [int(lane_edge[x[0]]) for x in links]
    by_node: dict[str, list[int]] = {}
    for k, x in enumerate(links):
        by_node.setdefault(x[7], []).append(k)
    conf_lists = []
    for k, x in enumerate(links):
        r = conflicts.get(x[7], {}).get(x[8], "")
        js = {by_junction[(x[7], b)] for b in range(len(r))
              if r[len(r) - 1 - b] == "1" and (x[7], b) in by_junction}
        js.update(q for q in by_node[x[7]] if q != k and (
            from_edge[q] == from_edge[k] or links[q][2] == x[2]))
        conf_lists.append(sorted(js))
    conf0 = np.concatenate([[0], np.cumsum([len(f) for f in conf_lists])]).astype(np.int64)
    conf = np.array([j for f in conf_lists for j in f], np.int64)
    into = [[] for _ in range(n_lanes)]  # the links entering each lane
    for k, x in enumerate(links):
        into[x[1]].append(k)
    lane_in0 = np.concatenate([[0], np.cumsum([len(f) for f in into])]).astype(np.int64)
    lane_in = np.array([k for f in into for k in f], np.int64)
    x0, x_link, x_geo = _crossings(net, links, width)
    int_link = np.full(n_lanes, -1, np.int64)
    int_rest = np.zeros(n_lanes)
    int_to_lane = np.full(n_lanes, -1, np.int64)
    for k, x in enumerate(links):
        rest = 0.0
        for q in reversed(x[9]):  # the chain's junction lanes, last first
            if int_link[q] < 0:
                int_link[q] = k
                int_rest[q] = rest
                int_to_lane[q] = x[1]
            rest += float(lane_length[q])
    n_edges = int(lane_edge.max()) + 1 if lane_edge.size else 0
    edge_lane0 = np.searchsorted(lane_edge, np.arange(n_edges + 1)).astype(np.int64)
    if not np.all(np.diff(lane_edge) >= 0):
        raise ValueError("lanes of an edge are not contiguous in the lane table")
    link_via0 = np.concatenate([[0], np.cumsum([len(x[9]) for x in links])]).astype(np.int64)
    link_via = np.array([q for x in links for q in x[9]], np.int64)
    states = np.array([x[6] for x in links], np.uint8)
    yields = {ord(c) for c in YIELD_STATES}
    static_yield = any(int(s) in yields for s, x in zip(states, links) if x[5] < 0)
    # lane ends: a lane of an edge without a link to a successor that another lane of it has
    ends = False
    for e in net.getEdges(withInternal=False):
        lanes = [ln for ln in e.getLanes() if ln.getID() in lane_index and ln.allows("passenger")]
        if len(lanes) < 2:
            continue
        reach = [{lane_edge[lane_index[c.getToLane().getID()]] for c in ln.getOutgoing()
                  if c.getToLane().getID() in lane_index} for ln in lanes]
        union = set().union(*reach)
        if any(r != union for r in reach):
            ends = True
            break
    speeds = lane_speed[drive]
    via_speeds = [x[4] for x in links if np.isfinite(x[4])]
    all_speeds = np.concatenate([speeds, np.asarray(via_speeds, float)])
    limits = bool(all_speeds.size) and bool(np.any(all_speeds != all_speeds.max()))
    return RoadTable(
        lane_link0=lane_link0,
        link_to_lane=np.array([x[1] for x in links], np.int64),
        link_to_edge=np.array([x[2] for x in links], np.int64),
        link_via_len=np.array([x[3] for x in links], float),
        link_via_speed=np.array([x[4] for x in links], float),
        link_sig_pos=np.array([x[5] for x in links], np.int64),
        link_state=states if k_n else np.zeros(0, np.uint8),
        foe0=foe0, foes=foes, int_link=int_link, int_rest=int_rest, int_to_lane=int_to_lane,
        edge_lane0=edge_lane0, link_via0=link_via0, link_via=link_via,
        conf0=conf0, conf=conf, lane_in0=lane_in0, lane_in=lane_in, x0=x0, x_link=x_link,
        x_geo=x_geo, tls_ids=tls_ids,
        tls_len=tuple(int(x) for x in tls_len),
        has_yield=static_yield, has_lane_ends=ends, has_limits=limits)



class RoadPerception:
    """Per-row road state and the per-step call of :func:`cosim.sumo_bridge._road.road_step`.

    Owned by the engine in dil mode on networks where it acts (:attr:`RoadTable.acts`); the
    bridge tells it every route it gives a vehicle (:meth:`set_route`).
    """

    # libsumo's bindings, static tables and scratch: not state (cosim.snapshot); the signal
    # cache is captured and dropped by a loaded SUMO state (bridge.state_epoch)
    _snapshot_exclude = ("_get_state", "_get_next", "_lc_api", "_lead_buf", "_lead_static",
                         "_static", "_sig_off", "_lc_lane", "_jv", "_jv_link")

    def __init__(self, bridge, table: RoadTable, *, ref_limit: float, reaction_time: float,
                 dilemma_decel: float, yield_timegap: float, yield_accel: float,
                 limit_decel_factor: float, lane_end_margin: float, stop_speed: float,
                 brake_buildup: float, lane_end_speed: bool = True,
                 lane_change_follow: bool = False, lane_change_yield: bool = False,
                 v0_base: np.ndarray, driver_rows: tuple, v0_out: np.ndarray):
        n = bridge.n
        self.bridge = bridge
        self.table = table
        self._edge_code = bridge.edge_code
        self.capacity = 2 * bridge.route_edges + 4
        self.route = np.full((n, self.capacity), -1, np.int64)
        self.rlen = np.zeros(n, np.int64)
        self.ri = np.full((_r.N_RI, n), -1, np.int64)
        self.ri[_r.RI_IDX] = 0
        self.ri[_r.RI_FLAGS] = 0
        self.rf = np.full((_r.N_RF, n), -np.inf)
        k = table.link_to_lane.size
        self._arr = np.full((4, k), np.inf)
        self._occ = np.zeros(k, bool)
        self._jv = np.zeros((3, n))
        self._jv_link = np.zeros(n, np.int64)
        self.par = np.zeros(_r.N_Q)
        self.par[_r.Q_REF] = ref_limit
        self.par[_r.Q_TR] = reaction_time
        self.par[_r.Q_DILEMMA] = dilemma_decel
        self.par[_r.Q_GAP] = yield_timegap
        self.par[_r.Q_ACC] = yield_accel
        self.par[_r.Q_LIMIT] = limit_decel_factor
        self.par[_r.Q_MARGIN] = lane_end_margin
        self.par[_r.Q_LOOKAHEAD] = bridge.lookahead
        self.par[_r.Q_STOP_V] = stop_speed
        self.par[_r.Q_BUILD] = brake_buildup
        self.par[_r.Q_END_SPEED] = 1.0 if lane_end_speed else 0.0
        self.v0_base = np.array(v0_base, float)
        # the driver model's per-driver rows (views): beta, tau, alpha, s0
        self.beta, self.tau, self.alpha, self.s0 = driver_rows
        self.v0_out = v0_out
        self.sig = np.zeros(sum(table.tls_len), np.uint8)
        self.gap = np.full(n, np.inf)  # the driver's view: leader or obstacle
        self.leader_speed = np.full(n, np.nan)
        self.present = np.zeros(n, bool)
        self._get_state = None
        # front_leaders' scratch (first vehicle of each lane, occupied links, fronts to ask)
        # and its static tables
        n_lanes = bridge.lanes.length.size
        self._lead_buf = (np.full(n_lanes, -1, np.int64), np.zeros(table.link_to_lane.size, bool),
                          np.empty(n_lanes, np.int64))
        self._lead_static = (table.lane_link0, table.link_to_lane, table.link_to_edge,
                             table.link_via0, table.link_via, table.int_link, table.conf0,
                             table.conf, table.lane_in0, table.lane_in)
        self.verify_signals = False  # tests: read every light every step and compare
        self._end_since = np.full(n, np.inf)  # s, since when a row stands at its lane end
        # the lane change's partner each row perceives (read_lane_changes; inf: none), and the
        # rows with a lane end on their route ahead (written by road_step)
        self.lane_change_follow = lane_change_follow
        self.lane_change_yield = lane_change_yield
        self.lc_gap = np.full(n, np.inf)
        self.lc_vl = np.zeros(n)
        self.end_ahead = np.zeros(n, bool)
        self._lc_api = None
        self._lc_lane = np.full(n, -1, np.int64)
        bridge.road = self
        for row, edges in bridge.routes.items():
            self.set_route(row, edges)

    def set_route(self, row: int, edges: list[str], extension: bool = False) -> None:
        """The route SUMO drives ``row`` along from now (its current edge first);
        ``extension``: the same vehicle's route extended (its decisions are kept)."""
        codes = [self._edge_code[e] for e in edges][: self.capacity]
        self.route[row, : len(codes)] = codes
        self.route[row, len(codes):] = -1
        self.rlen[row] = len(codes)
        self.ri[_r.RI_IDX, row] = 0
        if not extension:
            for q in (_r.RI_DEC, _r.RI_COMMIT, _r.RI_STOPPED, _r.RI_LAST, _r.RI_END):
                self.ri[q, row] = -1
            self.ri[_r.RI_GO, row] = 0
            self.ri[_r.RI_FLAGS, row] = 0

    def front_leaders(self, rows: np.ndarray, lanes: np.ndarray, counts: np.ndarray,
                      pos: np.ndarray, f_leader: np.ndarray, f_gap: np.ndarray) -> np.ndarray:
        """The lane fronts' leaders from one read (:func:`_road.front_leaders`) into
        ``f_leader``/``f_gap``; returns the indices of ``lanes`` whose front SUMO must be asked
        (getLeader), those entries left unset."""
        first, link_occ, ask = self._lead_buf
        b = self.bridge
        n = _r.front_leaders(rows, lanes, counts, pos, b.veh_length, b.min_gap,
                             b.lanes.length, b.lanes.internal, b.lane_edge, self.route,
                             self.rlen, self.ri[_r.RI_IDX], *self._lead_static, b.lookahead,
                             first, link_occ, f_leader, f_gap, ask)
        return ask[:n]

    def read_signals(self) -> np.ndarray:
        """The traffic lights' current states into :attr:`sig`.

        A light with a fixed-time (static) program keeps its state until the switch SUMO
        announces (``getNextSwitch``): it is read again only from that time on (until the read
        shows the next switch ahead), the others every step. On grid6 that is 6 reads in ~45 s
        instead of 6 a step; the states are those of reading every light every step
        (``tests/sumo/test_road.py``). A loaded SUMO state (:meth:`SumoBridge.load_sumo_state`)
        reads every light again."""
        tls = self.table.tls_ids
        if not tls:
            return self.sig
        b = self.bridge
        if self._get_state is None:
            api = b.api
            lib = getattr(api, "_libsumo", None)
            raw = getattr(lib, "trafficlight_getRedYellowGreenState", None)
            self._get_state = raw if raw is not None else api.trafficlight.getRedYellowGreenState
            raw = getattr(lib, "trafficlight_getNextSwitch", None)
            self._get_next = raw if raw is not None else api.trafficlight.getNextSwitch
            self._static = [_is_static(api.trafficlight, tid) for tid in tls]
            self._sig_next = [-np.inf] * len(tls)  # s: when each light is read next
            self._sig_off = np.concatenate([[0], np.cumsum(self.table.tls_len)]).astype(int)
            self._epoch = None
        if self._epoch != b.state_epoch:  # a new or a loaded SUMO state: read every light
            self._epoch = b.state_epoch
            self._sig_next = [-np.inf] * len(tls)
        get, get_next, nxt, off = self._get_state, self._get_next, self._sig_next, self._sig_off

        def state(i: int) -> bytes:  # light i's state string, one character per link
            m = off[i + 1] - off[i]
            return get(tls[i]).ljust(m, "O")[:m].encode("ascii")

        now = b.t + 0.5 * b.dt  # (a switch at t lands on a step: half a step of rounding)
        sig = self.sig
        for i, tid in enumerate(tls):
            if nxt[i] > now:
                continue
            sig[off[i]:off[i + 1]] = np.frombuffer(state(i), np.uint8)
            if self._static[i]:
                nxt[i] = get_next(tid)
        if self.verify_signals:
            every = b"".join([state(i) for i in range(len(tls))])
            if every != sig.tobytes():
                raise AssertionError(f"t = {b.t}: cached signal states {sig.tobytes()!r} differ "
                                     f"from SUMO's {every!r}")
        return sig

    def read_lane_changes(self, read: tuple | None = None) -> None:
        """The speed requests of SUMO's lane changer, as partners the drivers perceive, into
        :attr:`lc_gap` / :attr:`lc_vl` (SUMO LC2013, Erdmann 2014: informLeader and
        informFollower; in dil they reach SUMO's own speed only as advice that cosim's setSpeed
        overrides). For a row with a lane end ahead whose strategic, urgent change is blocked:
        by the leader on the target lane, it follows that leader (to fall in behind it); by the
        follower there, that follower perceives it as a leader (to open the gap). road_step
        takes a partner only if it binds more than the leader or obstacle, and only when the
        driver can come down to its speed within the gap at beta. One ``getLaneChangeState``
        per direction and row with a lane end ahead, one neighbour query per blocked change."""
        if not (self.lane_change_follow or self.lane_change_yield):
            return  # (lc_gap stays all inf: nothing else writes it)
        gap, vl = self.lc_gap, self.lc_vl
        gap.fill(np.inf)
        b = self.bridge
        st = b.state
        rows = np.flatnonzero(self.end_ahead & st.active & ~st.wrecked)
        if rows.size == 0:
            return
        lane_of = st.lane
        if read is not None:  # (rows, lanes, counts) of this step's read, not yet in the state
            r_rows, r_lanes, r_counts = read
            lane_of = self._lc_lane
            lane_of.fill(-1)
            lane_of[r_rows] = np.repeat(r_lanes, r_counts)
        if self._lc_api is None:
            v = b.api.vehicle
            raw = getattr(b.api, "_libsumo", None)
            state = getattr(raw, "vehicle_getLaneChangeState", None) or v.getLaneChangeState
            self._lc_api = (state, {1: v.getLeftLeaders, -1: v.getRightLeaders},
                            {1: v.getLeftFollowers, -1: v.getRightFollowers})
        get_state, leaders, followers = self._lc_api
        T = self.table
        internal = b.lanes.internal
        in_edge = b.lanes.index_in_edge
        row_of = b.row_of
        for i in rows.tolist():
            L = int(lane_of[i])
            if L < 0 or internal[L]:
                continue
            e = b.lane_edge[L]
            n_l = T.edge_lane0[e + 1] - T.edge_lane0[e]
            if n_l < 2:
                continue
            vid = b.ids[i]
            idx = in_edge[L]
            for d in (-1, 1):
                if not 0 <= idx + d < n_l:
                    continue
                s = get_state(vid, d)[0]
                if (s & LC_NEED) != LC_NEED or not s & (LCA_LEFT if d > 0 else LCA_RIGHT):
                    continue
                if self.lane_change_follow and \
                        s & (LCA_BLOCKED_LEFT_LEADER if d > 0 else LCA_BLOCKED_RIGHT_LEADER):
                    nb = leaders[d](vid, True)
                    if nb:
                        nid, g = nb[0]
                        g += b.min_gap[i]  # SUMO's gap excludes the follower's minGap
                        j = row_of.get(nid)
                        if 0.0 < g < gap[i]:
                            gap[i] = g
                            vl[i] = st.speed[j] if j is not None else b.v.getSpeed(nid)
                if self.lane_change_yield and \
                        s & (LCA_BLOCKED_LEFT_FOLLOWER if d > 0 else LCA_BLOCKED_RIGHT_FOLLOWER):
                    nb = followers[d](vid, True)
                    if nb:
                        fid, g = nb[0]
                        j = row_of.get(fid)
                        # LC2013's informFollower asks for help of at most the follower's
                        # decel for one second (HELP_DECEL_FACTOR 1): a follower that would
                        # have to slow down more lets the changer wait
                        if j is not None and st.speed[j] - st.speed[i] <= self.beta[j] * 1.0:
                            g += b.min_gap[j]
                            if 0.0 < g < gap[j]:  # (beside it: no gap to open behind it)
                                gap[j] = g
                                vl[j] = st.speed[i]

    def kernel_state(self) -> dict:
        """The road's arrays by road_step's parameter names (after the fleet's block;
        :mod:`cosim.kernel_state`)."""
        T = self.table
        b = self.bridge
        return {"beta": self.beta, "tau": self.tau, "alpha": self.alpha, "s0": self.s0,
                "v0_base": self.v0_base, "v0_out": self.v0_out, "route": self.route,
                "rlen": self.rlen, "ri": self.ri, "rf": self.rf,
                "lane_internal": b.lanes.internal, "lane_length": b.lanes.length,
                "lane_speed": b.lanes.speed, "lane_edge": b.lane_edge,
                "edge_lane0": T.edge_lane0, "lane_link0": T.lane_link0,
                "link_to_lane": T.link_to_lane, "link_to_edge": T.link_to_edge,
                "link_via_len": T.link_via_len, "link_via_speed": T.link_via_speed,
                "link_sig_pos": T.link_sig_pos, "link_state": T.link_state, "foe0": T.foe0,
                "foes": T.foes, "int_link": T.int_link, "int_rest": T.int_rest,
                "int_to_lane": T.int_to_lane, "link_via0": T.link_via0,
                "link_via": T.link_via, "lane_in0": T.lane_in0, "lane_in": T.lane_in,
                "x0": T.x0, "x_link": T.x_link, "x_geo": T.x_geo, "sig": self.sig,
                "arr": self._arr, "occ": self._occ, "jv": self._jv, "jv_link": self._jv_link,
                "par": self.par, "lc_gap": self.lc_gap, "lc_vl": self.lc_vl,
                "end_ahead": self.end_ahead, "out_gap": self.gap,
                "out_vl": self.leader_speed, "present": self.present}

    def kernel_args(self) -> tuple:
        """road_step's arguments after the fleet's block, in its order."""
        from cosim.kernel_state import bind

        return bind(_r.road_step, self.kernel_state(), "beta")

    def step(self, t: float, speed: np.ndarray, accel: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The driver's view (gap, leader speed, present) with the road's obstacles, and v0
        written into the driver model's row (the staged path; the fused one calls the kernel
        inside :func:`cosim.engine_kernel.dil_step_road`)."""
        st = self.bridge.state
        self.read_signals()
        self.read_lane_changes()
        _r.road_step(t, st.active, st.wrecked, st.lane, st.pos, speed, accel, st.gap, st.leader_speed,
                     st.leader, self.bridge.veh_length, *self.kernel_args())
        return self.gap, self.leader_speed, self.present

    def stuck_rows(self, st, wait: float = 10.0) -> np.ndarray:
        """Rows standing (below the stop speed) at the end of their lane, which does not lead
        on along their route, for ``wait`` s (checked at the bridge's route checks)."""
        end = self.ri[_r.RI_END]
        at_end = st.active & ~st.wrecked & (end >= 0) & (end == st.lane) & \
            (st.speed <= self.par[_r.Q_STOP_V])
        since = self._end_since
        since[~at_end] = np.inf
        newly = at_end & ~np.isfinite(since)
        since[newly] = self.bridge.t
        return np.flatnonzero(at_end & (self.bridge.t - since >= wait))

    def crash_context(self, collider: int, victim: int, t: float, window: float) -> dict:
        """The road columns of a crash row (cosim.metrics.collisions.ROAD_COLUMNS): whether
        each vehicle entered a junction on red / while it had to yield, within ``window`` s."""
        red, yld = self.ran_red, self.failed_yield
        return {"collider_ran_red": bool(t - red[collider] <= window),
                "victim_ran_red": bool(t - red[victim] <= window),
                "collider_failed_yield": bool(t - yld[collider] <= window),
                "victim_failed_yield": bool(t - yld[victim] <= window)}

    @property
    def ran_red(self) -> np.ndarray:
        """s, per row: when it last entered a junction on red (-inf: never)."""
        return self.rf[_r.RF_RED_T]

    @property
    def failed_yield(self) -> np.ndarray:
        """s, per row: when it last entered a yield link while a foe was due (-inf: never)."""
        return self.rf[_r.RF_YIELD_T]
