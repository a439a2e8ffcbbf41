"""Pure-CFM runs of the paper's scenario on the real SUMO, end to end."""

import json

import pandas as pd
import pytest

from cosim.engine import Engine, RunIncomplete, run
from cosim.scenario import load_scenario

pytestmark = pytest.mark.sumo


def test_cfm_ten_minutes_150_vehicles(tmp_path):
    sc = load_scenario(overrides={"mode": "cfm", "duration": 600.0})
    res = run(sc, out_dir=tmp_path)
    s = res.summary
    assert s["vehicles"] == 150 and s["simulated_time_s"] == pytest.approx(600.0)
    assert s["active_at_end"] == 150  # nobody left the ring
    assert s["collisions"] == 0  # SUMO's IDM is collision-free
    shares = s["class_shares"]
    assert shares["aggressive"] == pytest.approx(0.19, abs=0.02)
    assert shares["normal"] == pytest.approx(0.43, abs=0.02)
    assert shares["conservative"] == pytest.approx(0.38, abs=0.02)
    # NGSIM-like congested speeds on the 3-lane ring (MODEL.md section 2: about 8-16 m/s)
    assert 8.0 <= s["mean_speed_at_end"] <= 16.0
    for name in ("scenario.toml", "collisions.parquet", "vehicles.parquet", "summary.json",
                 "metadata.json"):
        assert (tmp_path / name).is_file(), name
    meta = json.loads((tmp_path / "metadata.json").read_text())
    assert meta["complete"] is True and meta["seed"] == 1
    veh = pd.read_parquet(tmp_path / "vehicles.parquet")
    assert len(veh) == 150
    assert {"driver", "class", "tau", "alpha", "beta", "v0", "s0", "distance"} <= set(veh.columns)
    # every vehicle drove: 10 minutes at congested speed is several km
    assert (veh["distance"] > 2000).all()
    # the run's scenario.toml runs again as it is
    again = load_scenario(tmp_path / "scenario.toml")
    assert again.duration == 600.0 and again.mode == "cfm"


def test_same_seed_same_run_other_seed_differs():
    sc = load_scenario(overrides={"mode": "cfm", "duration": 60.0})
    a, b = run(sc), run(sc)
    pd.testing.assert_frame_equal(a.vehicles, b.vehicles)
    c = run(sc.replace(seed=2))
    assert not a.vehicles["tau"].equals(c.vehicles["tau"])


def test_failure_keeps_partial_results_marked_incomplete(tmp_path, monkeypatch):
    sc = load_scenario(overrides={"mode": "cfm", "duration": 60.0})
    eng = Engine(sc, out_dir=tmp_path)
    real_step = eng.bridge.step
    calls = {"n": 0}

    def failing_step():
        calls["n"] += 1
        if calls["n"] == 201:
            raise KeyboardInterrupt  # as Ctrl-C would, after 200 steps (20 s)
        return real_step()

    monkeypatch.setattr(eng.bridge, "step", failing_step)
    with pytest.raises(RunIncomplete) as exc:
        eng.run()
    meta = json.loads((tmp_path / "metadata.json").read_text())
    assert meta["complete"] is False and meta["status"] == "interrupted"  # Ctrl-C, not a failure
    assert meta["simulated_time_s"] == pytest.approx(20.0)
    assert (tmp_path / "vehicles.parquet").is_file()  # what was done is kept
    assert exc.value.results.summary["simulated_time_s"] == meta["simulated_time_s"]


@pytest.mark.parametrize(("model", "imperfection"), [("idm", -1.0), ("krauss", 0.3)])
def test_cfm_model_is_the_vtype_sumo_drives_with(tmp_path, model, imperfection):
    over = {"mode": "cfm", "cfm.model": model, "cfm.sigma": 0.3, "duration": 1.0,
            "fleet.vehicles": 20, "population.exact_counts": []}
    eng = Engine(load_scenario(overrides=over), progress=False)
    eng.bridge.start(eng.driver_types(), tmp_path)
    try:
        vt = eng.bridge.api.vehicletype
        for i in (0, 19):
            # SUMO reports no imperfection (-1) for IDM, Krauss's sigma for Krauss
            assert vt.getImperfection(f"drv{i}") == pytest.approx(imperfection)
            assert vt.getAccel(f"drv{i}") == pytest.approx(eng.pop.alpha[i], rel=1e-5)
            assert vt.getTau(f"drv{i}") == pytest.approx(eng.pop.tau[i], rel=1e-5)
    finally:
        eng.bridge.close()


def test_dil_keeps_idm_vtypes_whatever_the_cfm_model():
    sc = load_scenario(overrides={"cfm.model": "krauss", "duration": 1.0})
    assert {t.model for t in Engine(sc, progress=False).driver_types()} == {"IDM"}
