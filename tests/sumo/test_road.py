"""The driver perceives the road (issue 15): traffic lights, right of way, speed limits, lane ends.

Integration tests on the real SUMO, audited independently of the driver's own view
(:mod:`road_audit`: red crossings from SUMO's signal states, speeds from SUMO's getters, the
dilemma zone written again from its documented rule), plus the static tables read from real
network files.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from cosim.engine import Engine, run
from cosim.scenario import load_scenario

sys.path.insert(0, str(Path(__file__).parent))
from road_audit import AuditedEngine  # noqa: E402

pytestmark = pytest.mark.sumo


def wheel_net(rel: str) -> Path:
    import sumo

    p = Path(sumo.SUMO_HOME) / "tools" / rel
    if not p.is_file():
        pytest.skip(f"{rel} is not in this eclipse-sumo wheel")
    return p


def scenario(net, mode="dil", duration=150.0, vehicles=80, **extra):
    return load_scenario(overrides={
        "network.net": str(net), "mode": mode, "duration": duration, "fleet.vehicles": vehicles,
        "population.exact_counts": [], "driver.distracted_fraction": 0.0,
        "output.progress": False, **extra})


@pytest.mark.parametrize("net", ["urban_grid", "game/grid6/grid6.net.xml"])
def test_signalised_networks_no_red_running_no_speeding_few_crashes(net):
    path = net if "/" not in net else wheel_net(net)
    eng = AuditedEngine(scenario(path))
    res = eng.run()
    assert eng.crossings > 150  # the traffic flows through the junctions
    # a crossing on red only from inside the dilemma zone at the yellow onset
    assert eng.red_crossings == []
    assert eng.speeding == []  # never over 1.1 x limit x class factor past the lane's first 50 m
    cfm = run(scenario(path, mode="cfm")).summary["collisions"]
    assert res.summary["collisions"] <= cfm + 2


def test_without_road_perception_the_driver_runs_red_lights():
    """The audit catches what the road perception prevents (the test can fail)."""
    eng = AuditedEngine(scenario("urban_grid", **{"driver.road_perception": False}))
    res = eng.run()
    assert len(eng.red_crossings) > 20
    assert res.summary["collisions"] > 5


def test_motorway_merge_and_lane_drop_no_lane_end_crash():
    eng = AuditedEngine(scenario("motorway_ramp", duration=200.0))
    res = eng.run()
    assert eng.speeding == []
    assert eng.lane_end_crashes == []
    c = res.collisions
    # nobody runs into a car standing at the end of the acceleration lane or the dropped lane
    for lane, pos in zip(c.get("lane", []), c.get("pos", [])):
        assert not (lane == "main2_0" and pos > 494.5 - 6.0)  # 494.5 m: main2_0's length
    assert res.summary["collisions"] <= 2


@pytest.mark.parametrize("net", ["game/highway/highway.net.xml", "game/ramp/ramp.net.xml"])
def test_lane_drops_no_crash_at_a_lane_end(net):
    """The SUMO wheel's networks with lane drops and off-ramps: nobody runs into a car standing
    at the end of its lane (the audit: SUMO's lane, position and route of every victim)."""
    eng = AuditedEngine(scenario(wheel_net(net), duration=150.0, vehicles=100))
    eng.run()
    assert eng.lane_end_crashes == []
    assert eng.speeding == []


def test_without_road_perception_drivers_run_into_lane_ends():
    """The lane-end audit catches what the road perception prevents (the test can fail)."""
    eng = AuditedEngine(scenario(wheel_net("game/highway/highway.net.xml"), duration=150.0,
                                 vehicles=100, **{"driver.road_perception": False}))
    eng.run()
    assert len(eng.lane_end_crashes) > 5


@pytest.mark.parametrize("mode", ["dil", "cfm"])
def test_reinsertions_do_not_fill_the_console_with_sumo_errors(mode, capfd):
    """grid6's dead ends re-insert drivers all the time. SUMO refuses, and prints an Error for,
    a departure at a given speed above the limit of a slower lane within its brake gap ("slow
    lane ahead": 115 lines in 120 s before the aftermath's spots respected it). None now, and
    most insertions SUMO is asked for succeed."""
    eng = Engine(scenario(wheel_net("game/grid6/grid6.net.xml"), mode=mode, duration=120.0,
                          vehicles=100))
    eng.run()
    err = capfd.readouterr().err
    assert "will not be able to depart" not in err, err[-500:]
    asked = eng.aftermath.reinserted_total + int(eng.bridge.failed_insertions.sum())
    assert eng.aftermath.reinserted_total > 100
    assert eng.bridge.failed_insertions.sum() < 0.2 * asked


def test_ring_has_no_road_perception():
    """On the ring nothing acts: the engine keeps the plain fused step (results bit for bit,
    tests/test_results_digest.py)."""
    eng = Engine(load_scenario(overrides={"duration": 1.0, "output.progress": False}))
    assert eng.road is None


def test_static_tables_of_a_priority_merge():
    """ramp.net.xml's gneJ14: the minor link (m) from gneE16 yields to the major one from gneE17,
    as the junction's <request> response bits say; the major yields to nobody."""
    from cosim.sumo_bridge.bridge import SumoBridge
    from cosim.sumo_bridge.road import read_road

    net = wheel_net("game/ramp/ramp.net.xml")
    b = SumoBridge(net, n=2, step_length=0.1, seed=1)
    T = read_road(net, b.lane_index, b.edge_code, b.lane_edge, b.drive_lanes,
                  b.lanes.speed, b.lanes.length)
    ids = b.lanes.ids

    def link(frm, to):
        lane = b.lane_index[frm]
        for k in range(T.lane_link0[lane], T.lane_link0[lane + 1]):
            if ids[T.link_to_lane[k]] == to:
                return k
        raise AssertionError(f"no link {frm} -> {to}")

    minor, major = link("gneE16_0", "gneE18_0"), link("gneE17_0", "gneE18_0")
    assert chr(T.link_state[minor]) == "m" and chr(T.link_state[major]) == "M"
    assert T.foes[T.foe0[minor]:T.foe0[minor + 1]].tolist() == [major]
    assert T.foe0[major + 1] == T.foe0[major]
    assert T.int_link[b.lane_index[":gneJ14_1_0"]] == minor
    assert T.acts and T.tls_ids


def test_a_driver_stopped_just_past_a_yield_line_still_yields():
    """ramp.net.xml's gneJ14, the tables of the real network and a made-up state: a driver
    standing 0.5 m into the minor link's junction lane (a stop that overshot the line) is held
    there (an obstacle at 0 m) while a car on the major road comes within the time gap; not
    when the major road is clear, nor once it rolls (then it has gone)."""
    from cosim.driver.params import DriverParams
    from cosim.sumo_bridge import _road as _r
    from cosim.sumo_bridge.bridge import SumoBridge
    from cosim.sumo_bridge.road import RoadPerception, read_road

    net = wheel_net("game/ramp/ramp.net.xml")
    b = SumoBridge(net, n=2, step_length=0.1, seed=1)
    T = read_road(net, b.lane_index, b.edge_code, b.lane_edge, b.drive_lanes,
                  b.lanes.speed, b.lanes.length)
    dp = DriverParams()
    two = np.ones(2)
    road = RoadPerception(
        b, T, ref_limit=30.0, reaction_time=dp.reaction_time, dilemma_decel=dp.dilemma_decel,
        yield_timegap=dp.yield_timegap, yield_accel=dp.yield_accel,
        limit_decel_factor=dp.limit_decel_factor, lane_end_margin=dp.lane_end_margin,
        stop_speed=dp.stop_speed, brake_buildup=dp.dilemma_buildup, v0_base=30.0 * two,
        driver_rows=(1.5 * two, 1.2 * two, 1.0 * two, 2.0 * two), v0_out=30.0 * two)
    road.set_route(1, ["gneE17", "gneE18"])
    st = b.state
    st.active[:] = True
    st.wrecked[:] = False
    st.leader[:] = -1
    st.gap[:] = np.inf
    major = b.lane_index["gneE17_0"]
    st.lane[:] = [b.lane_index[":gneJ14_1_0"], major]
    speed, accel = np.zeros(2), np.zeros(2)

    def view(v_minor, major_pos, v_major=14.0, major_there=True):
        st.active[1] = major_there
        st.pos[:] = [0.5, major_pos]
        speed[:] = [v_minor, v_major]
        road.ri[0] = 0  # (route index)
        # (road.step without reading SUMO's signals: gneJ14 has none)
        _r.road_step(0.0, st.active, st.wrecked, st.lane, st.pos, speed, accel, st.gap,
                     st.leader_speed, st.leader, b.veh_length, *road.kernel_args())
        return road.gap[0]

    near = b.lanes.length[major] - 20.0  # 1.4 s from the junction at 14 m/s
    assert view(0.0, near) == 0.0
    assert view(0.0, near, major_there=False) > 0.0  # the major road clear: it goes
    assert view(2.0, near) > 0.0  # rolling: it has gone, the major road's car must see it


def test_a_left_turn_behind_an_internal_junction_has_both_junction_lanes():
    """RiLSA1's em_1 -> ms turns left through :0_5_0 and, behind the internal junction, :0_13_0
    (the second part is the via of a connection of the first): both are the link's junction
    lanes, in order, and the link's length through the junction is theirs."""
    from cosim.sumo_bridge.bridge import SumoBridge
    from cosim.sumo_bridge.road import read_road

    net = wheel_net("sumolib/scenario/scenarios/RealWorld/RiLSA_example1/rilsa1.net.xml")
    b = SumoBridge(net, n=2, step_length=0.1, seed=1)
    T = read_road(net, b.lane_index, b.edge_code, b.lane_edge, b.drive_lanes,
                  b.lanes.speed, b.lanes.length)
    ids = b.lanes.ids
    lane = b.lane_index["em_1"]
    (k,) = [k for k in range(T.lane_link0[lane], T.lane_link0[lane + 1])
            if ids[T.link_to_lane[k]] == "ms_0"]
    via = [ids[q] for q in T.link_via[T.link_via0[k]:T.link_via0[k + 1]]]
    assert via == [":0_5_0", ":0_13_0"]
    assert T.link_via_len[k] == pytest.approx(sum(b.lanes.length[b.lane_index[v]] for v in via))
    assert T.int_link[b.lane_index[":0_13_0"]] == k
    assert T.int_rest[b.lane_index[":0_5_0"]] == pytest.approx(
        b.lanes.length[b.lane_index[":0_13_0"]])


def test_junction_paths_within_a_cars_width_are_tabled():
    """grid6's junction 2/0: the two junction lanes that leave bottom2to2/0_0 (:2/0_4_0 and
    :2/0_5_0) run side by side from the stop line for a few metres, an entry each way starting
    at 0 on both; a crossing starts inside both paths. Entries come in mirrored pairs and only
    within one junction; a stretch lies within its link's path."""
    from cosim.sumo_bridge.bridge import SumoBridge
    from cosim.sumo_bridge.road import read_road

    net = wheel_net("game/grid6/grid6.net.xml")
    b = SumoBridge(net, n=2, step_length=0.1, seed=1)
    T = read_road(net, b.lane_index, b.edge_code, b.lane_edge, b.drive_lanes,
                  b.lanes.speed, b.lanes.length, width=1.8)
    ids = b.lanes.ids

    def link_of(via):
        return int(T.int_link[b.lane_index[via]])

    entries = {}
    for k in range(T.link_to_lane.size):
        for e in range(T.x0[k], T.x0[k + 1]):
            entries[(k, int(T.x_link[e]))] = T.x_geo[:, e]
    a, c = link_of(":2/0_4_0"), link_of(":2/0_5_0")
    for k, j in ((a, c), (c, a)):
        a_lo, a_hi, b_lo, b_hi = entries[(k, j)]
        assert a_lo == 0.0 and b_lo == 0.0
        assert 2.0 < a_hi < 10.0 and 2.0 < b_hi < 10.0
    crossings = [g for (k, j), g in entries.items() if g[0] > 0.0 and g[2] > 0.0]
    assert crossings
    node = {}
    for k in range(T.link_to_lane.size):
        for q in T.link_via[T.link_via0[k]:T.link_via0[k + 1]]:
            node[k] = ids[q].rsplit("_", 2)[0]
    for (k, j), g in entries.items():
        assert node[k] == node[j]
        np.testing.assert_allclose(entries[(j, k)], [g[2], g[3], g[0], g[1]])
        assert 0.0 <= g[0] <= g[1] <= T.link_via_len[k] + 1e-9
        assert 0.0 <= g[2] <= g[3] <= T.link_via_len[j] + 1e-9


class _JunctionWatch(Engine):
    """Every step, independently of the road tables: each car standing on a junction lane
    (SUMO's speed < 0.1 m/s), its body from SUMO's position, angle and its length, against the
    junction lane each driver approaching that junction enters next (SUMO's getNextLinks,
    sumolib's lane shape). Where the two come within a car's width, the driver's view this step
    (the road perception's gap: obstacle or leader) must be no farther than that point plus
    2 m (the tables' 0.5 m spacing, and a body is a straight chord across a curved lane:
    measured over 600 s, at most 1.8 m)."""

    WIDTH = 1.8

    def __init__(self, *a, **k):
        super().__init__(*a, **k)
        import sumolib

        net = sumolib.net.readNet(str(self.bridge.net_file), withInternal=True)
        self._shape = {}
        for e in net.getEdges(withInternal=True):
            for ln in e.getLanes():
                if ln.getID().startswith(":"):
                    pts = np.asarray(ln.getShape(), float)[:, :2]
                    seg = np.hypot(*np.diff(pts, axis=0).T)
                    cum = np.concatenate([[0.0], np.cumsum(seg)])
                    d = np.arange(0.0, cum[-1] + 1e-9, 0.25)
                    self._shape[ln.getID()] = (np.column_stack(
                        [np.interp(d, cum, pts[:, 0]), np.interp(d, cum, pts[:, 1])]), d)
        self.checked = 0
        self.misses = []

    def observe(self, k):
        super().observe(k)
        v = self.bridge.v
        b = self.bridge
        standing = []
        for row, vid in enumerate(b.ids):
            if vid is None or not b.state.active[row]:
                continue
            lane = v.getLaneID(vid)
            if lane.startswith(":") and v.getSpeed(vid) < 0.1:
                x, y = v.getPosition(vid)
                a = np.radians(v.getAngle(vid))
                u = np.array([np.sin(a), np.cos(a)])  # SUMO: 0 north, clockwise
                body = np.array([x, y]) - np.outer(np.linspace(0, v.getLength(vid), 6), u)
                standing.append((row, lane[1:].rsplit("_", 2)[0], body))
        if not standing:
            return
        for row, vid in enumerate(b.ids):
            if vid is None or not b.state.active[row] or b.state.wrecked[row]:
                continue
            lane = v.getLaneID(vid)
            if lane.startswith(":"):
                continue
            to_end = b.lanes.length[b.lane_index[lane]] - v.getLanePosition(vid)
            links = v.getNextLinks(vid)
            if to_end > 40.0 or not links or not links[0][4].startswith(":"):
                continue
            via = links[0][4]
            pts, along = self._shape[via]
            node = via[1:].rsplit("_", 2)[0]
            for q, q_node, body in standing:
                if q == row or q_node != node:
                    continue
                d = np.hypot(pts[:, None, 0] - body[None, :, 0], pts[:, None, 1] - body[None, :, 1])
                touch = np.flatnonzero((d < self.WIDTH).any(axis=1))
                if not touch.size:
                    continue
                self.checked += 1
                limit = to_end + along[touch[0]] + 2.0
                if not self.road.gap[row] <= limit:
                    self.misses.append((self.t, vid, b.ids[q], via, float(self.road.gap[row]),
                                        limit))


def test_a_car_standing_in_a_junction_is_seen_by_the_drivers_it_is_in_the_way_of():
    """grid6, 3 % distraction: cars stand inside the junctions (queued into them, waiting to
    turn); every driver about to enter a junction lane that such a car's body reaches sees an
    obstacle there (_JunctionWatch: SUMO's positions and sumolib's shapes, not the road
    tables). Before the road perception saw them, drivers ran into them: 5 of the 6
    collisions of this network in 600 s of seed 1 (the note of issue 15)."""
    path = wheel_net("game/grid6/grid6.net.xml")
    eng = _JunctionWatch(scenario(path, duration=600.0, vehicles=100,
                                  **{"driver.distracted_fraction": 0.03}))
    eng.run()
    assert eng.checked > 100
    assert not eng.misses, eng.misses[:5]


@pytest.mark.parametrize("net", ["urban_grid", "motorway_ramp", "game/grid6/grid6.net.xml",
                                 "game/ramp/ramp.net.xml", "game/highway/highway.net.xml",
                                 "sumolib/scenario/scenarios/RealWorld/RiLSA_example1/rilsa1.net.xml"])
def test_lane_fronts_leaders_walked_as_sumo_reports_them(net):
    """The lane fronts' leaders walked on the road's tables (getLeader asked only near occupied
    junction links) against SUMO's getLeader for every walked front at every step
    (verify_leaders raises on a different vehicle or a gap off by more than 1e-6 m; allowed:
    SUMO none where it stops at a closed link). Most fronts are walked, some are asked."""
    path = net if "/" not in net else wheel_net(net)
    eng = Engine(scenario(path, duration=150.0, vehicles=100,
                          **{"driver.distracted_fraction": 0.05}))
    b = eng.bridge
    b.verify_leaders = True
    eng.run()
    total = b.leaders_walked + b.leaders_asked
    assert b.leaders_walked > 0.5 * total
    assert b.leaders_asked > 0  # junctions with traffic: SUMO is asked there
    assert b.leaders_hidden < 0.05 * total


def test_walked_leaders_cost_no_collisions_on_networks():
    """The same run with getLeader for every front and with walked leaders: both within the
    acceptance (cfm + 2) on grid6, whose junctions carry the most traffic."""
    path = wheel_net("game/grid6/grid6.net.xml")
    counts = []
    for own in (False, True):
        eng = Engine(scenario(path, duration=150.0, vehicles=100))
        eng.bridge.own_leaders = own
        counts.append(eng.run().summary["collisions"])
    cfm = run(scenario(path, mode="cfm", duration=150.0, vehicles=100)).summary["collisions"]
    assert max(counts) <= cfm + 2


def test_dilemma_distance_is_the_documented_rule():
    from cosim.sumo_bridge._road import dilemma_distance

    # 12 m/s, not accelerating, t_r 1.4 s, build-up 1 s, 3 m/s^2: 16.8 + 12 + 24 m
    assert dilemma_distance(12.0, 0.0, 1.4, 1.0, 3.0) == pytest.approx(52.8)
    # accelerating at 1 m/s^2 through the reaction time: faster and further at the brake
    v_r = 13.4
    want = 12 * 1.4 + 0.5 * 1.4**2 + v_r * 1.0 + v_r**2 / 6.0
    assert dilemma_distance(12.0, 1.0, 1.4, 1.0, 3.0) == pytest.approx(want)
    assert dilemma_distance(12.0, -2.0, 1.4, 1.0, 3.0) == pytest.approx(52.8)


def test_speed_limit_follows_the_lane():
    """urban_grid's junction lanes are slower than its streets: the drivers' v0 there is the
    class factor x the junction lane's limit (from the road kernel), never the network's top."""
    eng = Engine(scenario("urban_grid", duration=60.0, vehicles=60))
    eng.run()
    st = eng.bridge.state
    on = np.flatnonzero(st.active & (st.lane >= 0))
    lim = eng.bridge.lanes.speed[st.lane[on]]
    factor = eng.pop.v0[on] / eng.speed_limit
    assert np.all(eng.driver.v0[on] <= factor * lim + 1e-9)
    assert np.any(eng.driver.v0[on] < eng.pop.v0[on])


def test_road_crash_columns_are_written_and_documented(tmp_path):
    """On a road network the collision table has the road columns, as docs/outputs.md's
    collisions_road table names them, whether or not a crash happened."""
    import re

    import pandas as pd

    from cosim.metrics.collisions import ROAD_COLUMNS

    sc = load_scenario(overrides={"network.net": "urban_grid", "mode": "dil", "duration": 30.0,
                                  "fleet.vehicles": 60, "population.exact_counts": [],
                                  "output.progress": False})
    Engine(sc, out_dir=tmp_path / "run").run()
    c = pd.read_parquet(tmp_path / "run" / "collisions.parquet")
    text = (Path(__file__).parents[2] / "docs" / "outputs.md").read_text()
    m = re.search(r"<!-- columns: collisions_road -->\n(.*?)(?:\n\n|\Z)", text, re.S)
    documented = {re.match(r"\| `([^`]+)`", ln).group(1) for ln in m.group(1).splitlines()
                  if ln.startswith("| `")}
    assert set(ROAD_COLUMNS) <= documented <= set(c.columns)
    # and the rest is the ring's table (docs/outputs.md, collisions)
    m = re.search(r"<!-- columns: collisions -->\n(.*?)(?:\n\n|\Z)", text, re.S)
    ring = {re.match(r"\| `([^`]+)`", ln).group(1) for ln in m.group(1).splitlines()
            if ln.startswith("| `")}
    assert set(c.columns) == ring | documented


def test_red_light_and_yield_causes_blame_who_ran_it():
    import pandas as pd

    from cosim.metrics import attribute_collisions

    base = {"collider": [1, 3, 5], "victim": [2, 4, 6], "collider_class": [0, 0, 0],
            "victim_class": [2, 2, 2], "collider_distracted": [True, False, False],
            "victim_accel": [0.0, -5.0, 0.0], "collider_thw": [1.0, 3.0, 3.0]}
    road = {"collider_ran_red": [False, False, False], "victim_ran_red": [True, False, False],
            "collider_failed_yield": [False, True, False],
            "victim_failed_yield": [False, False, False]}
    out = attribute_collisions(pd.DataFrame({**base, **road}))
    # the victim ran the red light: it is at fault, whatever the collider's distraction
    assert list(out["cause"]) == ["red-light-running", "failure-to-yield", "other"]
    assert list(out["at_fault"]) == [2, 3, 5]
    assert list(out["at_fault_class"]) == ["conservative", "aggressive", "aggressive"]
    # without the road columns (the ring) the causes and the columns are as before
    plain = attribute_collisions(pd.DataFrame(base))
    assert list(plain["cause"]) == ["distraction", "leader-hard-braking", "other"]
    assert "f_red_light_running" not in plain.columns


def test_fused_and_staged_road_steps_agree():
    """dil_step_road (one compiled call) and the staged path (road.step, then the driver's and
    the dynamics' own calls) give the same run, bit for bit."""
    out = []
    for fused in (True, False):
        eng = Engine(scenario("urban_grid", duration=60.0, vehicles=60))
        eng.fused = fused
        res = eng.run()
        out.append((res.collisions, eng.dyn.speed.copy(), eng.driver.v0.copy(),
                    eng.bridge.state.pos.copy()))
    (c1, v1, w1, p1), (c2, v2, w2, p2) = out
    pd.testing.assert_frame_equal(c1, c2)
    np.testing.assert_array_equal(v1, v2)
    np.testing.assert_array_equal(w1, w2)
    np.testing.assert_array_equal(p1, p2)


@pytest.mark.parametrize("net", ["urban_grid", "game/grid6/grid6.net.xml",
                                 "sumolib/scenario/scenarios/RealWorld/RiLSA_example1/rilsa1.net.xml"])
def test_signal_states_read_at_switches_equal_reading_every_step(net):
    """Fixed-time lights are read again only at the switches SUMO announces: at every step of a
    run their states equal SUMO's read light by light (verify_signals raises otherwise), also
    after a snapshot is restored (a loaded SUMO state drops the cache)."""
    path = net if "/" not in net else wheel_net(net)
    eng = Engine(scenario(path, duration=100.0, vehicles=60))
    road = eng.road
    road.verify_signals = True
    eng.start()
    try:
        eng.advance(20.0)
        assert all(road._static)  # these networks' programs are fixed-time
        snap = eng.snapshot()
        sig_then = road.sig.copy()
        reads = []
        get = road._get_state
        road._get_state = lambda tid: reads.append(tid) or get(tid)
        road.verify_signals = False
        eng.advance(80.0)  # 600 steps
        n_tls = len(road.table.tls_ids)
        assert 0 < len(reads) < 600 * n_tls / 20  # the programs switch every >= 2 s
        road._get_state = get
        road.verify_signals = True
        eng.restore(snap)
        np.testing.assert_array_equal(road.sig, sig_then)
        eng.advance(100.0)  # verified at every step, from the restored state on
    finally:
        eng.close()


@pytest.mark.parametrize("net", ["urban_grid", "game/grid6/grid6.net.xml",
                                 "game/highway/highway.net.xml"])
def test_sparse_lane_read_equals_reading_every_lane(net):
    """dil on a network with more lanes than vehicles reads only the lanes the fleet can be on
    and keeps the lists of single lanes nobody can enter or leave in the step; at every step
    the lists equal SUMO's, lane by lane (verify_sparse), and the run is the same, bit for bit,
    as one that reads every lane."""
    path = net if "/" not in net else wheel_net(net)
    out = []
    for sparse in (True, False):
        eng = Engine(scenario(path, duration=150.0, vehicles=100,
                              **{"driver.distracted_fraction": 0.05}))
        assert eng.bridge.sparse_read
        eng.bridge.sparse_read = sparse
        eng.bridge.verify_sparse = True  # every step: the lanes read hold every vehicle
        res = eng.run()
        assert eng.bridge.sparse_misses == 0  # the neighbourhood alone held every vehicle
        if sparse:  # single-lane edges' lists were taken from the last read, lane by lane equal
            assert eng.bridge.lanes_kept > 0
        out.append((res.collisions, eng.bridge.state.pos.copy(),
                    eng.bridge.state.lane.copy(), res.vehicles["distance"].to_numpy()))
    pd.testing.assert_frame_equal(out[0][0], out[1][0])  # (NaN fields equal too)
    for a, b in zip(out[0][1:], out[1][1:]):
        np.testing.assert_array_equal(a, b)


def test_lane_change_partners_are_perceived_only_when_asked_for():
    """driver.lane_change_follow / lane_change_yield (off by default): on ramp, where lane
    ends force changes, drivers with a blocked change perceive the target lane's leader
    (follow) and blocking followers the changer (yield); off, nobody does. The fused and the
    staged steps agree bit for bit with both on."""
    path = wheel_net("game/ramp/ramp.net.xml")
    seen = {}
    for on in (False, True):
        extra = {"driver.lane_change_follow": on, "driver.lane_change_yield": on}
        eng = Engine(scenario(path, duration=80.0, vehicles=100, **extra))
        road = eng.road
        hits = [0]
        read = road.read_lane_changes

        def counted(this_read=None, _read=read, _road=road, _hits=hits):
            _read(this_read)
            _hits[0] += int(np.isfinite(_road.lc_gap).sum())

        road.read_lane_changes = counted
        res = eng.run()
        seen[on] = hits[0]
        if on:
            out = []
            for fused in (True, False):
                e2 = Engine(scenario(path, duration=60.0, vehicles=100, **extra))
                e2.fused = fused
                r2 = e2.run()
                out.append((r2.collisions, e2.dyn.speed.copy()))
            pd.testing.assert_frame_equal(out[0][0], out[1][0])
            np.testing.assert_array_equal(out[0][1], out[1][1])
        assert res.complete
    assert seen[False] == 0
    assert seen[True] > 20  # row-steps with a partner perceived
