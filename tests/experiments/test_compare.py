"""cfm against dil on the real SUMO: same population, every measure computed, KS vs NGSIM."""

import numpy as np
import pytest

from cosim.experiments.compare import default_ngsim_file, run_compare
from cosim.experiments.runner import load_run

pytestmark = pytest.mark.sumo


def test_compare_same_population_and_all_measures(tmp_path):
    ngsim = default_ngsim_file()
    assert ngsim is not None, "shipped NGSIM pair file not found (set COSIM_NGSIM_DIR)"
    res = run_compare(None, tmp_path, overrides={"duration": 30.0, "fleet.vehicles": 40,
                                                 "population.exact_counts": []},
                      scheduler="serial", progress=False)
    assert [r.config for r in res.records] == ["cfm", "cfm-krauss", "dil"]
    assert [r.status for r in res.records] == ["done", "done", "done"]
    cfm, krauss, dil = (load_run(r.out_dir) for r in res.records)
    assert cfm.summary["mode"] == krauss.summary["mode"] == "cfm"
    assert dil.summary["mode"] == "dil"
    assert cfm.vehicles["tau"].tolist() == dil.vehicles["tau"].tolist()
    assert krauss.vehicles["tau"].tolist() == dil.vehicles["tau"].tolist()
    assert set(cfm.traces["row"]) == set(range(40))
    # Krauss's random slowdowns (sigma 0.5) against IDM: a rougher ride, even in the 30 s
    # start-up that dominates IDM's jerk here (8.7 against 4.9 m/s^3 RMS)
    t = res.table
    assert t.loc["jerk_rms", "cfm-krauss"] > 1.3 * t.loc["jerk_rms", "cfm"]
    assert t.loc["jerk_share_above_limit", "cfm-krauss"] > t.loc["jerk_share_above_limit", "cfm"]
    t = res.table
    for m in ("collisions", "accel_sd", "jerk_rms", "false_share", "thw_ks_vs_ngsim",
              "false_per_vehicle_hour", "thw_median"):
        assert m in t.index
    for mode in ("cfm", "cfm-krauss", "dil"):
        assert 0.0 <= t.loc["thw_ks_vs_ngsim", mode] <= 1.0
        assert np.isfinite(t.loc["accel_sd", mode])
        assert t.loc["collisions", mode] == load_run(tmp_path / "runs" / f"{mode}-seed1"
                                                     ).summary["collisions"]
    assert t.loc["ngsim_thw_median", "cfm"] == pytest.approx(t.loc["ngsim_thw_median", "dil"])
    assert (tmp_path / "compare.csv").is_file()
    assert "data:image/png;base64," in res.report.read_text()
