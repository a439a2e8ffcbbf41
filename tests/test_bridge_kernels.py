"""The bridge's compiled kernels against their numpy references (no SUMO needed)."""

import numpy as np

from cosim.sumo_bridge import _kernels as k
from cosim.sumo_bridge.geometry import read_lanes


def test_pose_kernel_equals_lane_table_pose(ring_net):
    table = read_lanes(ring_net)
    rng = np.random.default_rng(3)
    m = 400
    lanes = rng.integers(0, len(table.ids), m)
    # positions over the whole lane, a little outside it, and exactly at its ends
    pos = rng.uniform(-2.0, 1.02, m) * table.length[lanes]
    pos[:5] = 0.0
    pos[5:10] = table.length[lanes[5:10]]
    length = rng.choice([0.0, 0.3, 4.5, 12.0], m)
    rows = rng.permutation(m).astype(np.int64)
    out = [np.full(m, np.nan) for _ in range(4)]
    veh_len = np.empty(m)
    veh_len[rows] = length
    k.pose_into(rows, lanes.astype(np.int64), pos, veh_len, table.key, table.px, table.py,
                table.seg_cos, table.seg_sin, table.seg_heading, table.seg_curvature, table.shape_scale, *out,
                np.full(m, -1, np.int64), np.full(m, -1, np.int64))
    ref = table.pose(lanes, pos, length)
    for got, want in zip(out, ref):
        np.testing.assert_allclose(got[rows], want, rtol=1e-12, atol=1e-9)
    # segment hints (right, one segment behind, wrong, out of range) change nothing
    for hint in (0, 1, 7, -5, table.key.size + 3):
        hf = np.full(m, 0, np.int64)
        hb = np.full(m, 0, np.int64)
        k.pose_into(rows, lanes.astype(np.int64), pos, veh_len, table.key, table.px, table.py,
                    table.seg_cos, table.seg_sin, table.seg_heading, table.seg_curvature,
                    table.shape_scale, *out, hf, hb)  # hints found without any
        got1 = [o.copy() for o in out]
        hf2 = np.clip(hf - (hint % 3 if hint >= 0 else hint), -1, None)
        hb2 = np.clip(hb + hint, -1, None)
        k.pose_into(rows, lanes.astype(np.int64), pos, veh_len, table.key, table.px, table.py,
                    table.seg_cos, table.seg_sin, table.seg_heading, table.seg_curvature,
                    table.shape_scale, *out, hf2, hb2)
        for a, b in zip(got1, out):
            np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(hf2, hf)


def test_pull_update_leaders_gaps_and_lane_changes():
    # two lanes of one edge (0, 1) and one of another edge (2); rows in lane order
    lane_edge = np.array([0, 0, 1], np.int64)
    index_in_edge = np.array([0, 1, 0], np.int64)
    n = 6
    veh_len = np.full(n, 4.0)
    min_gap = np.full(n, 2.0)
    st = dict(pending=np.ones(n, bool), active=np.zeros(n, bool), lane=np.array([1, 0, -1, 2, 0, 0]),
              last_lane_change=np.full(n, -np.inf), st_pos=np.zeros(n), speed=np.arange(n, dtype=float),
              accel=np.zeros(n), prev_speed=np.zeros(n), leader=np.full(n, -9), gap=np.zeros(n),
              leader_speed=np.zeros(n))
    rows = np.array([0, 1, 4, 3, 5], np.int64)  # lane 0: 0, 1, 4; lane 2: 3, 5
    nonempty = np.array([0, 2], np.int64)
    counts = np.array([3, 2], np.int64)
    pos = np.array([10.0, 30.0, 50.0, 5.0, 20.0])
    speed_read = np.array([1.0, 2.0, 3.0, 4.0, 5.0])
    k.pull_update(rows, nonempty, counts, pos, speed_read, True, np.array([3, -1], np.int64),
                  np.array([7.0, -1.0]), 12.0, 0.5, lane_edge, index_in_edge, veh_len, min_gap,
                  *st.values())
    assert st["active"][rows].all() and not st["pending"][rows].any()
    # row 0 moved lane 1 -> 0 (same edge: a lane change); row 3 moved edge 1 -> 2 (not one)
    assert st["last_lane_change"][0] == 12.0
    assert np.isneginf(st["last_lane_change"][[1, 3, 4, 5]]).all()
    np.testing.assert_array_equal(st["leader"][[0, 1, 4, 3, 5]], [1, 4, 3, 5, -1])
    np.testing.assert_allclose(st["gap"][[0, 1, 4, 3]], [16.0, 16.0, 9.0, 11.0])
    assert np.isinf(st["gap"][5]) and np.isnan(st["leader_speed"][5])
    np.testing.assert_allclose(st["leader_speed"][[0, 1, 4, 3]], [2.0, 3.0, 4.0, 5.0])
    np.testing.assert_allclose(st["accel"][[0, 1, 4, 3, 5]], np.array([1.0, 2, 3, 4, 5]) / 0.5)
    assert st["leader"][2] == -9  # rows not on the network are left alone


def test_push_select_sends_changes_and_holds_rows_off_the_road():
    n = 5
    speed = np.array([10.0, 11.0, 12.0, 13.0, 14.0])
    accel = np.ones(n)
    active = np.array([True, True, True, False, False])
    pending = np.array([False, False, False, True, False])
    wrecked = np.array([False, True, False, False, False])
    sent = np.array([10.0, 5.0, 1.0, np.nan, np.nan])
    fresh = np.array([False, False, True, False, False])
    st_speed = np.full(n, -1.0)
    act, val = k.push_select(speed, accel, True, active, pending, wrecked, sent, fresh, st_speed)
    # row 0 unchanged (not sent), the wreck is sent 0, row 2 is new; 3 waits, 4 is off the road
    np.testing.assert_array_equal(act, [1, 2])
    np.testing.assert_array_equal(val, [0.0, 12.0])
    np.testing.assert_array_equal(speed, [10.0, 0.0, 12.0, 13.0, 0.0])
    np.testing.assert_array_equal(accel, [1.0, 0.0, 1.0, 1.0, 0.0])
    np.testing.assert_array_equal(st_speed, [10.0, 0.0, 12.0, -1.0, -1.0])
    assert not fresh.any() and sent[1] == 0.0 and sent[2] == 12.0
    # without hold the caller's arrays are left alone
    speed2, acc2 = np.array([3.0, 4.0]), np.zeros(0)
    k.push_select(speed2, acc2, False, np.ones(2, bool), np.zeros(2, bool), np.array([False, True]),
                  np.zeros(2), np.zeros(2, bool), np.zeros(2))
    np.testing.assert_array_equal(speed2, [3.0, 4.0])


def _assemble(lists, which, read, start, count, prev, store=True, cap=16):
    """assemble_lanes over SUMO-style id lists of the lanes read; returns its outputs."""
    buf = np.frombuffer(("|".join("".join(ids) for ids in lists) + "|").encode(), np.uint8)
    out = np.full(cap, -9, np.int64)
    lanes, counts, fronts = (np.full(8, -9, np.int64) for _ in range(3))
    m, kk = k.assemble_lanes(buf, np.array(which, np.int64), np.array(read, bool), start, count,
                             prev, out, lanes, counts, fronts, store)
    return m, out[:max(m, 0)], lanes[:max(kk, 0)], counts[:max(kk, 0)], fronts[:max(kk, 0)]


def test_assemble_lanes_parses_cosim_ids_and_keeps_the_lanes_not_read():
    start, count = np.zeros(6, np.int64), np.zeros(6, np.int64)
    # lanes 1, 2, 4 read: ids d<row> and re-insertions d<row>.<generation>; lane 2 empty
    m, rows, lanes, counts, fronts = _assemble(
        [["d7", "d12.3"], [], ["d0", "d149.12", "d5"]], [1, 2, 4], [True, True, True],
        start, count, np.zeros(0, np.int64))
    assert m == 5
    np.testing.assert_array_equal(rows, [7, 12, 0, 149, 5])
    np.testing.assert_array_equal(lanes, [1, 4])
    np.testing.assert_array_equal(counts, [2, 3])
    np.testing.assert_array_equal(fronts, [12, 5])
    np.testing.assert_array_equal(start[[1, 2, 4]], [0, 2, 2])
    np.testing.assert_array_equal(count[[1, 2, 4]], [2, 0, 3])
    # next listing: lane 4 kept (its rows from the last one), lanes 1 and 3 read
    m2, rows2, lanes2, counts2, fronts2 = _assemble(
        [["d12.3"], ["d8"]], [1, 3, 4], [True, True, False], start, count, rows.copy())
    assert m2 == 5
    np.testing.assert_array_equal(rows2, [12, 8, 0, 149, 5])
    np.testing.assert_array_equal(lanes2, [1, 3, 4])
    np.testing.assert_array_equal(fronts2, [12, 8, 5])
    np.testing.assert_array_equal(start[[1, 3, 4]], [0, 1, 2])


def test_assemble_lanes_rejects_other_formats_and_a_short_buffer():
    z = np.zeros(4, np.int64)
    assert _assemble([["d1", "veh2"]], [0], [True], z.copy(), z.copy(), z)[0] == -1
    assert _assemble([["d1.x"]], [0], [True], z.copy(), z.copy(), z)[0] == -1
    assert _assemble([["d1", "d2", "d3"]], [0], [True], z.copy(), z.copy(), z, cap=2)[0] == -1
    assert _assemble([[]], [0], [True], z.copy(), z.copy(), z)[:1] == (0,)


def test_any_true():
    a = np.zeros(300, bool)
    assert not k.any_true(a)
    a[299] = True
    assert k.any_true(a)


def _four_lanes():
    """Neighbourhood tables of 4 lanes: 0 and 1 one edge (siblings), 2 the lane after them,
    3 unrelated (its edge's only lane); and the lanes' lengths (m)."""
    return (np.array([0, 3, 6, 7, 8]), np.array([0, 1, 2, 0, 1, 2, 2, 3]),
            np.array([0, 2, 4, 5, 6]), np.array([0, 1, 0, 1, 2, 3]),
            np.array([100.0, 100.0, 50.0, 80.0]))


def test_candidate_lanes_reads_lanes_ahead_only_for_vehicles_that_can_reach_them():
    from cosim.sumo_bridge._kernels import CROSS_MARGIN, candidate_lanes

    near0, near, sib0, sib, length = _four_lanes()
    mark = np.zeros(4, bool)
    keep = np.zeros(4, bool)
    no_cache = np.zeros(4, bool)
    active = np.array([True, True, False, False])
    pending = np.array([False, False, True, False])
    lane = np.array([0, 3, 3, -1])
    speed = np.array([10.0, 10.0, 0.0, 0.0])
    # row 0 far from the end of lane 0: its edge only; row 2 pending on lane 3
    pos = np.array([50.0, 10.0, 0.0, 0.0])
    lanes, got = candidate_lanes(active, pending, lane, pos, speed, 0.1, length, near0, near,
                                 sib0, sib, mark, keep, no_cache)
    assert lanes[got].tolist() == [0, 1, 3] and lanes.tolist() == [0, 1, 3]
    assert not mark.any() and not keep.any()
    # row 0 within reach of the end (its step of 1 m plus the margin): the lane ahead too
    pos[0] = 100.0 - 1.0 - CROSS_MARGIN + 1e-9
    lanes, got = candidate_lanes(active, pending, lane, pos, speed, 0.1, length, near0, near,
                                 sib0, sib, mark, keep, no_cache)
    assert lanes[got].tolist() == [0, 1, 2, 3] and lanes.tolist() == [0, 1, 2, 3]


def test_candidate_lanes_keep_the_list_of_a_single_lane_nobody_can_enter_or_leave():
    from cosim.sumo_bridge._kernels import candidate_lanes

    near0, near, sib0, sib, length = _four_lanes()
    mark = np.zeros(4, bool)
    keep = np.zeros(4, bool)
    cache_ok = np.ones(4, bool)
    active = np.array([True, True, True])
    pending = np.zeros(3, bool)
    speed = np.array([10.0, 10.0, 10.0])
    # row 1 on lane 3 (its edge's only lane) far from the end: kept; row 0 on the two-lane
    # edge: read (a lane change may come); row 2 on lane 2, the only lane of its edge, too
    lane = np.array([0, 3, 2])
    pos = np.array([50.0, 10.0, 5.0])
    lanes, got = candidate_lanes(active, pending, lane, pos, speed, 0.1, length, near0, near,
                                 sib0, sib, mark, keep, cache_ok)
    assert lanes[got].tolist() == [0, 1] and lanes.tolist() == [0, 1, 2, 3]  # 2, 3 kept
    assert not mark.any() and not keep.any()
    # no list of lane 3 from the last step: read
    cache_ok[3] = False
    lanes, got = candidate_lanes(active, pending, lane, pos, speed, 0.1, length, near0, near,
                                 sib0, sib, mark, keep, cache_ok)
    assert lanes[got].tolist() == [0, 1, 3] and lanes.tolist() == [0, 1, 2, 3]  # 2 kept
    # row 0 can reach the end of lane 0: lane 2 ahead is read, not kept
    pos[0] = 99.5
    lanes, got = candidate_lanes(active, pending, lane, pos, speed, 0.1, length, near0, near,
                                 sib0, sib, mark, keep, cache_ok)
    assert lanes[got].tolist() == [0, 1, 2, 3] and lanes.tolist() == [0, 1, 2, 3]


def test_a_vehicle_in_the_way_in_a_junction():
    """_road._in_the_way: link 0's path meets link 1's (leaving the same lane side by side over
    0-5 m of both) and link 2's (a crossing at 6-8 m of link 0, 3-5 m of link 2)."""
    from cosim.sumo_bridge._road import _in_the_way

    x0 = np.array([0, 2, 2, 2], np.int64)
    x_link = np.array([1, 2], np.int64)
    x_geo = np.array([[0.0, 6.0], [5.0, 8.0], [0.0, 3.0], [5.0, 5.0]])
    jv = np.zeros((3, 4))
    jv_link = np.zeros(4, np.int64)

    def way(s_front, v, veh):
        for q, (link, front, back, speed) in enumerate(veh):
            jv_link[q] = link
            jv[:, q] = front, back, speed
        return _in_the_way(0, s_front, v, 1.0, 1.0, x0, x_link, x_geo, jv, jv_link, len(veh))

    # standing on the sibling lane with its back 2 m in: level with its back, 2 m past the
    # line; from 10 m before the line 12 m
    assert way(0.0, 5.0, [(1, 6.5, 2.0, 0.0)]) == 2.0
    assert way(-10.0, 5.0, [(1, 6.5, 2.0, 0.0)]) == 12.0
    # its back beyond the shared stretch, or the driver already alongside it: not in the way
    assert way(0.0, 5.0, [(1, 10.0, 5.5, 0.0)]) == np.inf
    assert way(3.0, 5.0, [(1, 6.5, 2.0, 0.0)]) == np.inf
    # standing across the crossing: where link 0's stretch starts
    assert way(-10.0, 5.0, [(2, 6.0, 1.5, 0.0)]) == 16.0
    # crossing at 10 m/s with 1 m left to clear: gone long before a driver 40 m away arrives
    assert way(-40.0, 5.0, [(2, 8.0, 4.0, 10.0)]) == np.inf
    # the same 1 m at 0.2 m/s: still there
    assert way(-40.0, 5.0, [(2, 8.0, 4.0, 0.2)]) == 46.0
    # vehicles on link 0 itself (the driver's own lane: leaders) or unrelated links: none
    assert way(-10.0, 5.0, [(0, 6.0, 1.5, 0.0), (3, 6.0, 1.5, 0.0)]) == np.inf
    # the nearer of two
    assert way(-10.0, 5.0, [(2, 6.0, 1.5, 0.0), (1, 6.5, 2.0, 0.0)]) == 12.0
