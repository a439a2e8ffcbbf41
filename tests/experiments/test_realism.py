"""The NGSIM comparison of simulated traffic (cosim.experiments.realism): one pipeline, both sides."""

import numpy as np
import pandas as pd
import pytest

from cosim.experiments.compare import default_ngsim_file
from cosim.experiments.realism import (
    compare,
    compare_by_speed,
    fleet_for_density,
    kinematics,
    kinematics_by_speed,
    ks_distance,
    scaled_counts,
    segment_density,
    traces_to_frame,
    traffic_state,
    weighted_percentile,
)


def test_traces_become_a_loader_frame_with_odometer_and_front_to_front_leader():
    t = np.round(np.arange(5) * 0.1, 10)
    tr = pd.DataFrame({
        "time": np.r_[t, t], "row": [0] * 5 + [3] * 5,
        "speed": [10.0] * 5 + [2.0] * 5, "accel": 0.0,
        "gap": [20.0] * 5 + [np.nan] * 5, "leader": [3.0] * 5 + [-1.0] * 5,
    })
    f = traces_to_frame(tr.sample(frac=1.0, random_state=0), 0.1, 4.5)  # any row order
    a = f[f["driver"] == 0]
    np.testing.assert_allclose(a["y"], [1.0, 2.0, 3.0, 4.0, 5.0])  # odometer of row 0
    np.testing.assert_allclose(a["y_leader"], a["y"] + 20.0 + 4.5)  # front to front
    assert (a["leader"] == 4).all()  # leader row + 1
    b = f[f["driver"] == 3]
    np.testing.assert_allclose(b["y"], [0.2, 0.4, 0.6, 0.8, 1.0])  # its own odometer
    assert (b["leader"] == 0).all() and b["y_leader"].isna().all()
    assert list(a["frame"]) == [0, 1, 2, 3, 4]
    with pytest.raises(ValueError, match="0.1 s"):
        traces_to_frame(tr, 0.2, 4.5)


def test_ngsim_side_is_the_ngsim_analysis():
    from cosim.ngsim.analysis import AnalysisParams, analyze_frame
    from cosim.ngsim.loader import load

    path = default_ngsim_file()
    assert path is not None, "the NGSIM pair file is not where the tests expect it"
    frame = load(path)
    k, tau = kinematics(frame, "ngsim")
    ref = analyze_frame(frame, AnalysisParams(bootstrap=0, headway="net"))
    rt = ref.frames["tau"].to_numpy(float)
    np.testing.assert_allclose(np.sort(tau), np.sort(rt[np.isfinite(rt)]))
    # the scale the issue quotes: I-80 deceleration p95 about 1.2-1.3 m/s^2
    assert 1.0 < k.decel_p95 < 1.5 and 0.9 < k.abs_accel_p95 < 1.5
    assert ks_distance(tau, tau) == 0.0


def _platoon(n: int, speed: float, amp: float, spacing: float = 20.0, frames: int = 600,
             driver0: int = 0) -> pd.DataFrame:
    """``n`` drivers in a platoon at ``speed``, front-to-front ``spacing``, each with a slow
    sinusoidal acceleration of amplitude ``amp`` (period 20 s: the 0.5 s smoothing keeps it)."""
    f = np.arange(frames)
    rows = []
    for i in range(n):
        y = speed * f * 0.1 - i * spacing
        rows.append(pd.DataFrame({
            "driver": driver0 + i, "leader": driver0 + i + 1000, "frame": f, "y": y,
            "v": speed, "a": amp * np.sin(2 * np.pi * f / 200 + i), "y_leader": y + spacing,
            "len_leader": 4.5, "lane": 1.0}))
    return pd.concat(rows, ignore_index=True)


def test_traffic_state_of_a_platoon_is_its_density_speed_and_headway():
    st = traffic_state(_platoon(5, 10.0, 0.5), "platoon")
    assert st.density == pytest.approx(50.0)  # 20 m front to front: 50 veh/km/lane
    assert st.speed_mean == pytest.approx(10.0) and st.stopped_share == 0.0
    assert st.thw_p50 == pytest.approx((20.0 - 4.5) / 10.0)  # net gap over speed
    assert st.flow == pytest.approx(50.0 * 10.0 * 3.6)


def test_ngsim_traffic_state_is_congested_and_agrees_with_the_kinematics():
    from cosim.ngsim.loader import load

    frame = load(default_ngsim_file())
    st = traffic_state(frame, "ngsim")
    k, _ = kinematics(frame, "ngsim")
    # I-80 4-5:30 pm: about 61 veh/km/lane (front-to-front spacing 16 m), mean speed 5.6 m/s
    assert 55.0 < st.density < 67.0 and 4.5 < st.speed_mean < 6.5
    assert st.thw_p50 == pytest.approx(k.thw_p50)
    by = kinematics_by_speed(frame, "ngsim")
    assert by["frames"].sum() == k.frames and by["share"].sum() == pytest.approx(1.0)
    assert list(by["bin"]) == ["1-5", "5-10", "10-15", "15+"]


def test_segment_density_counts_every_vehicle_of_the_segment():
    from cosim.ngsim.data import data_dir
    from cosim.ngsim.loader import load

    # two vehicles always inside a 100 m, one-lane segment: 20 veh/km/lane
    f = pd.DataFrame({"frame": np.r_[0:10, 0:10], "y": np.r_[np.linspace(0, 50, 10),
                                                           np.linspace(50, 100, 10)],
                      "lane": 1.0})
    assert segment_density(f) == pytest.approx(20.0)
    c = load(data_dir() / "i80_0400-0415_coifman_li_2017_reextracted.csv.gz")
    assert 40.0 < segment_density(c, [2, 3, 4, 5]) < 60.0  # measured 48.7
    assert segment_density(c, [1]) < segment_density(c, [2, 3, 4, 5])  # the HOV lane


def test_fleet_for_density_and_scaled_counts():
    assert fleet_for_density(25.0, 6.0) == 150 and fleet_for_density(61.14, 6.0) == 367
    with pytest.raises(ValueError, match="positive"):
        fleet_for_density(0.0, 6.0)
    assert scaled_counts([27, 66, 57], 150) == [27, 66, 57]
    c = scaled_counts([27, 66, 57], 367)
    assert sum(c) == 367 and np.allclose(np.array(c) / 367, np.array([27, 66, 57]) / 150, atol=0.003)
    assert sum(scaled_counts([1, 1, 1], 10)) == 10


def test_weighted_percentile():
    x = np.arange(1.0, 101.0)
    assert weighted_percentile(x, np.ones_like(x), 95) == np.percentile(x, 95, method="inverted_cdf")
    w = np.where(x > 50, 1.0, 0.0)  # only the upper half counts
    assert weighted_percentile(x, w, 50) == 75.0
    w = np.where(x <= 10, 9.0, 1.0)  # 90 of 180 weight units in 1..10
    assert weighted_percentile(x, w, 50) == 10.0
    assert np.isnan(weighted_percentile(x, np.zeros_like(x), 50))


def test_speed_conditioned_comparison_removes_the_time_share_of_each_state():
    # "NGSIM": mostly slow with small |a|; "sim": the same two states, mostly fast (large |a|)
    ng = pd.concat([_platoon(19, 3.0, 0.5), _platoon(1, 12.0, 2.0, driver0=100)], ignore_index=True)
    sim = pd.concat([_platoon(2, 3.0, 0.5), _platoon(8, 12.0, 2.0, driver0=100)], ignore_index=True)
    plain = compare(sim, ng)["abs_accel_p95_ratio"].iloc[1]
    assert plain > 2.0  # the share of time at speed drives the plain ratio
    t = compare_by_speed(sim, ng, "sim").set_index("bin")
    np.testing.assert_allclose(t.loc[["1-5", "10-15"], "abs_accel_p95_ratio"], 1.0, rtol=0.01)
    assert np.isnan(t.loc["5-10", "abs_accel_p95_ratio"])  # nobody there
    assert t.loc["weighted", "abs_accel_p95_ratio"] == pytest.approx(1.0, rel=0.01)
    assert t.loc["reweighted", "abs_accel_p95_ratio"] == pytest.approx(1.0, rel=0.02)
    assert t.loc["1-5", "ngsim_share"] == pytest.approx(0.95) and t.loc["1-5", "sim_share"] == pytest.approx(0.2)
    # twice the accelerations in every bin: ratio 2 however the time is shared
    sim2 = sim.assign(a=2.0 * sim["a"])
    t2 = compare_by_speed(sim2, ng, "sim").set_index("bin")
    assert t2.loc["reweighted", "abs_accel_p95_ratio"] == pytest.approx(2.0, rel=0.02)
    # a bin the simulation does not cover is left out on both sides
    only_fast = _platoon(8, 12.0, 2.0)
    t3 = compare_by_speed(only_fast, ng, "sim").set_index("bin")
    assert t3.loc["reweighted", "ngsim_share"] == pytest.approx(0.05)
    assert t3.loc["reweighted", "abs_accel_p95_ratio"] == pytest.approx(1.0, rel=0.02)
    with pytest.raises(ValueError, match="increasing"):
        kinematics_by_speed(ng, "x", bins=[5.0, 1.0])


@pytest.mark.sumo
def test_ring_with_estimation_errors_is_livelier_than_without():
    """Ring, 150 drivers, no distraction, 4 minutes after a 2-minute warm-up, both through the
    NGSIM pipeline: the HDM estimation errors make |a| p95 several times the noiseless one
    (measured 0.78 vs 0.10 m/s^2 over 10 minutes; NGSIM I-80: 1.23)."""
    from cosim.engine import Engine
    from cosim.ngsim.loader import load
    from cosim.scenario import load_scenario

    out = {}
    for noise in (True, False):
        sc = load_scenario(overrides={"duration": 360.0, "driver.distracted_fraction": 0.0,
                                      "driver.perception_noise": noise,
                                      "output.progress": False})
        res = Engine(sc, trace_rows=list(range(sc.fleet.vehicles))).run()
        tr = res.traces[res.traces["time"] >= 120.0]
        out[noise] = traces_to_frame(tr, sc.step_length, float(sc.vehicle.length))
    table = compare(out[True], load(default_ngsim_file()))
    assert list(table["source"]) == ["NGSIM I-80", "cosim"]
    noisy, quiet = (kinematics(out[x], "x")[0] for x in (True, False))
    assert noisy.abs_accel_p95 > 3.0 * quiet.abs_accel_p95
    assert 0.0 < table["thw_ks_to_ngsim"].iloc[1] < 1.0
