"""The shipped networks beyond the ring, and the odometer against SUMO's own measure.

- the ring, urban_grid and motorway_ramp are built by their scripts in sumo_nets/NAME/
  (netgenerate / netconvert from the eclipse-sumo wheel): rebuilding gives the shipped network
  (cosim/data/nets/NAME/, package data);
- each is selectable by name and runs in cfm and dil mode on the real SUMO (dil crashes are
  expected there until the driver perceives lights and lane ends, issue 15; not asserted);
- ``distance`` in vehicles.parquet is what SUMO measured: the sum of the tripinfo routeLength of
  all the driver's vehicles, including those that left at a dead end.
"""

from __future__ import annotations

import subprocess
import sys
import xml.etree.ElementTree as ET
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest

from cosim.engine import Engine, run
from cosim.scenario import NETS_DIR, load_scenario

pytestmark = pytest.mark.sumo

NEW_NETS = ["urban_grid", "motorway_ramp"]
BUILD_SCRIPTS = Path(__file__).resolve().parents[2] / "sumo_nets"


def scenario(net: str, mode: str, duration: float = 30.0, vehicles: int = 60, **extra):
    return load_scenario(overrides={
        "network.net": net, "mode": mode, "duration": duration, "fleet.vehicles": vehicles,
        "population.exact_counts": [], "driver.distracted_fraction": 0.0,
        "output.progress": False, **extra})


def net_body(path: Path) -> str:
    """The network without netconvert's header comment (it holds the date and the paths)."""
    text = path.read_text()
    return text[text.index("<net "):]


@pytest.mark.parametrize("name", ["ring_2km", *NEW_NETS])
def test_build_script_rebuilds_the_shipped_network(name, tmp_path):
    r = subprocess.run([sys.executable, str(BUILD_SCRIPTS / name / "build.py"), str(tmp_path)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert net_body(tmp_path / f"{name}.net.xml") == net_body(NETS_DIR / name / f"{name}.net.xml")


def test_urban_grid_is_signalised_and_motorway_has_a_merge_and_a_lane_drop():
    import sumolib

    grid = sumolib.net.readNet(str(NETS_DIR / "urban_grid" / "urban_grid.net.xml"))
    assert len(grid.getTrafficLights()) == 21
    mw = sumolib.net.readNet(str(NETS_DIR / "motorway_ramp" / "motorway_ramp.net.xml"))
    lanes = {e.getID(): e.getLaneNumber() for e in mw.getEdges()}
    assert lanes == {"main1": 3, "ramp": 1, "main2": 4, "main3": 3, "main4": 2}
    ending = {ln.getID() for e in mw.getEdges() for ln in e.getLanes()
              if not ln.getOutgoing() and e.getToNode().getID() != "E"}
    assert ending == {"main2_0", "main3_0"}  # the acceleration lane and the dropped lane


@pytest.mark.parametrize("mode", ["cfm", "dil"])
@pytest.mark.parametrize("name", NEW_NETS)
def test_new_network_runs_by_name(name, mode):
    sc = scenario(name, mode)
    assert sc.net_file == NETS_DIR / name / f"{name}.net.xml"
    res = run(sc)
    assert res.metadata["complete"] is True
    assert res.summary["simulated_time_s"] == pytest.approx(30.0)
    # the fleet drives: on average at least 3 m/s over the 30 s
    assert res.vehicles["distance"].sum() > 60 * 30 * 3.0
    if mode == "cfm":
        assert res.summary["collisions"] == 0  # SUMO's own model handles lights and merges


def tripinfo_distance(path: Path, n: int) -> tuple[np.ndarray, int]:
    """Per driver, SUMO's routeLength summed over all its vehicles; and how many arrived."""
    per = defaultdict(float)
    arrived = 0
    for t in ET.parse(path).getroot().iter("tripinfo"):
        per[int(t.get("id")[1:].split(".")[0])] += float(t.get("routeLength"))
        arrived += float(t.get("arrival")) >= 0
    return np.array([per[r] for r in range(n)]), arrived


@pytest.mark.parametrize("mode", ["cfm", "dil"])
def test_odometer_matches_sumo_on_a_dead_end_network(mode, tmp_path):
    """motorway_ramp ends at a dead end: vehicles leave there and their drivers come back.
    Before the fix the odometer dropped everything a vehicle drove before it left."""
    sc = scenario("motorway_ramp", mode, duration=60.0, vehicles=80)
    eng = Engine(sc)
    trip = tmp_path / "tripinfo.xml"
    eng.bridge.extra_args += ["--tripinfo-output", str(trip),
                          "--tripinfo-output.write-unfinished", "true"]
    res = eng.run()
    sumo_m, arrived = tripinfo_distance(trip, 80)
    assert arrived >= 10  # the case under test happened
    ours = res.vehicles["distance"].to_numpy()
    # tripinfo writes routeLength with 2 decimals: +-0.005 m per vehicle of the driver
    np.testing.assert_allclose(ours, sumo_m, atol=0.05)
    assert res.summary["distance_total_km"] == pytest.approx(sumo_m.sum() / 1000, abs=1e-3)


def test_cfm_reads_seconds_apart_do_not_take_departed_vehicles_back(tmp_path):
    """In plain cfm mode cosim reads SUMO only every ``headway_every``: a re-inserted vehicle
    that SUMO has put on the road is still "pending" in cosim's state until then. It must not be
    taken for an insertion SUMO keeps refusing (pending_timeout, 1 s) and removed: before the
    fix, with reads 5 s apart on a dead-end network, most re-inserted vehicles were removed
    while driving (here 82; on the wheel's highway in 300 s 2393 "failed insertions" against
    104 with reads 1 s apart)."""
    sc = scenario("motorway_ramp", "cfm", duration=90.0, vehicles=80,
                  **{"output.headway_every": 5.0})
    eng = Engine(sc)
    trip = tmp_path / "tripinfo.xml"
    eng.bridge.extra_args += ["--tripinfo-output", str(trip),
                          "--tripinfo-output.write-unfinished", "true"]
    res = eng.run()
    trips = list(ET.parse(trip).getroot().iter("tripinfo"))
    # SUMO marks a vehicle removed through libsumo "traci" (a run's end: "end")
    removed_while_driving = [t.get("id") for t in trips
                             if t.get("vaporized") == "traci" and float(t.get("routeLength")) > 0]
    assert sum(float(t.get("arrival")) >= 0 for t in trips) >= 10  # drivers came back
    assert removed_while_driving == []
    sumo_m, _ = tripinfo_distance(trip, 80)
    np.testing.assert_allclose(res.vehicles["distance"].to_numpy(), sumo_m, atol=0.05)
