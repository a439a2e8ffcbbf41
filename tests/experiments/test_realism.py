"""The NGSIM comparison of simulated traffic (cosim.experiments.realism): one pipeline, both sides."""

import numpy as np
import pandas as pd
import pytest

from cosim.experiments.compare import default_ngsim_file
from cosim.experiments.realism import compare, kinematics, ks_distance, traces_to_frame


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
