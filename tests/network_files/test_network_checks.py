"""Networks that used to fail: each is now a run or a one-line error (exit 2) before any work.

- a gzipped network (``.net.xml.gz``, SUMO reads it): runs;
- a network with no lane a passenger car may use: ConfigError on network.net;
- a fleet that does not fit on the network's passenger lanes: ConfigError on fleet.vehicles,
  raised by the validation (before the output directory exists);
- an OSM network whose edges are joined by bicycle- or footway-only connections (the wheel's
  Ingolstadt): random routes use only connections a passenger car may drive, so it runs.
"""

from __future__ import annotations

import gzip
import subprocess
import sys
from pathlib import Path

import pytest

from cosim.config import ConfigError
from cosim.engine import run
from cosim.scenario import (
    NETS_DIR,
    check_fleet_fits,
    is_net_path,
    load_scenario,
    net_lanes,
    resolve_net,
    scenario_from_dict,
)

RING = NETS_DIR / "ring_2km" / "ring_2km.net.xml"
COSIM = [sys.executable, "-m", "cosim.cli"]


def wheel_net(rel: str) -> Path:
    import sumo

    p = Path(sumo.SUMO_HOME) / "tools" / rel
    if not p.is_file():
        pytest.skip(f"{rel} is not in this eclipse-sumo wheel")
    return p


def cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([*COSIM, *args], capture_output=True, text=True, cwd=cwd, timeout=300)


def small(net: str, **extra) -> dict:
    return {"duration": 10.0, "mode": "cfm", "network": {"net": net},
            "fleet": {"vehicles": 30}, "population": {"exact_counts": []},
            "output": {"progress": False}, **extra}


# ------------------------------------------------------------------ .net.xml.gz
def test_gz_name_is_a_path_not_a_shipped_name():
    assert is_net_path("city.net.xml.gz") and is_net_path("city.net.xml")
    assert not is_net_path("ring_2km")
    assert resolve_net("city.net.xml.gz", "/data") == Path("/data/city.net.xml.gz")


@pytest.mark.sumo
def test_gzipped_network_runs(tmp_path):
    gz = tmp_path / "ring.net.xml.gz"
    gz.write_bytes(gzip.compress(RING.read_bytes()))
    assert net_lanes(gz) == net_lanes(RING)
    sc = scenario_from_dict(small("ring.net.xml.gz"), base_dir=tmp_path)
    res = run(sc)
    assert res.metadata["complete"] is True
    assert res.summary["active_at_end"] == 30 and (res.vehicles["distance"] > 0).all()


def test_corrupt_gz_is_a_config_error(tmp_path):
    bad = tmp_path / "bad.net.xml.gz"
    bad.write_bytes(b"not gzip at all")
    with pytest.raises(ConfigError) as err:
        scenario_from_dict(small(str(bad)))
    assert err.value.field == "network.net" and "cannot be read" in str(err.value)


# ------------------------------------------------------------------ no passenger lanes
def bicycle_ring(tmp_path: Path) -> Path:
    """The ring with every lane for bicycles only."""
    text = RING.read_text().replace("<lane ", '<lane allow="bicycle" ')
    p = tmp_path / "bike_ring.net.xml"
    p.write_text(text)
    return p


def test_network_without_passenger_lanes_is_one_config_error(tmp_path):
    with pytest.raises(ConfigError) as err:
        scenario_from_dict(small(str(bicycle_ring(tmp_path))))
    assert err.value.field == "network.net"
    msg = str(err.value)
    assert "no lane a passenger car may use" in msg and "bicycle" in msg


def test_cli_no_passenger_lanes_exits_2_in_one_line(tmp_path):
    out = tmp_path / "out"
    r = cli("run", "--net", str(bicycle_ring(tmp_path)), "--out", str(out), cwd=tmp_path)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "passenger car" in lines[0], r.stderr
    assert not out.exists()


def test_disallow_wins_as_in_sumolib(tmp_path):
    text = RING.read_text().replace("<lane ", '<lane disallow="passenger" ')
    p = tmp_path / "nocar.net.xml"
    p.write_text(text)
    with pytest.raises(ConfigError, match="no lane a passenger car"):
        scenario_from_dict(small(str(p)))


# ------------------------------------------------------------------ the fleet fits
def test_fleet_that_does_not_fit_is_a_validation_error():
    # the ring: 3 lanes x 2000 m; 4.5 m car + 2 m s0 per vehicle: 923 fit
    assert sum(length for length, car, _ in net_lanes(RING) if car) == pytest.approx(6000, abs=1)
    check_fleet_fits(load_scenario(overrides={"fleet.vehicles": 923}))
    with pytest.raises(ConfigError) as err:
        load_scenario(overrides={"fleet.vehicles": 924})
    assert err.value.field == "fleet.vehicles" and err.value.value == 924
    assert "at most 923" in str(err.value)


def test_fit_uses_the_scenarios_car_and_s0():
    # a longer car and a larger s0 in one class: fewer fit
    with pytest.raises(ConfigError, match="at most 600"):
        load_scenario(overrides={"fleet.vehicles": 700, "vehicle.length": 6.0,
                                 "vehicle.wheelbase": 3.5, "population.normal.s0": 4.0})


def test_cli_fleet_too_large_exits_2_before_the_output_directory(tmp_path):
    out = tmp_path / "out"
    r = cli("run", "--vehicles", "5000", "--out", str(out), cwd=tmp_path)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "fleet.vehicles = 5000" in lines[0], r.stderr
    assert not out.exists()


# ------------------------------------------------------------------ vClass-aware routes
def test_ingolstadt_routes_only_over_passenger_connections():
    from cosim.sumo_bridge.geometry import successor_edges

    net = wheel_net("game/fkk_in/ingolstadt.net.xml.gz")
    succ = successor_edges(net)
    # the only connection 116687469#0 -> -gneE9 joins their bicycle lanes (SUMO: "No connection
    # between edge '116687469#0' and edge '-gneE9'" at t = 0 before)
    assert "-gneE9" not in succ["116687469#0"]
    assert "248012815" in succ["116687469#0"]


@pytest.mark.sumo
def test_ingolstadt_runs_in_both_modes():
    net = wheel_net("game/fkk_in/ingolstadt.net.xml.gz")
    for mode in ("cfm", "dil"):
        sc = scenario_from_dict(small(str(net), mode=mode, duration=20.0,
                                      driver={"distracted_fraction": 0.0}))
        res = run(sc)
        assert res.metadata["complete"] is True, (mode, res.metadata)
        assert res.vehicles["distance"].sum() > 30 * 20.0, mode  # the fleet drives
