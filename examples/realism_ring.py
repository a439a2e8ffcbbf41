"""Ring traffic without distraction against NGSIM I-80: |acceleration|, deceleration, headway.

    python examples/realism_ring.py [--duration 600] [--warmup 120] [--set KEY=VALUE ...]
        [--vehicles N ...] [--density K|ngsim ...] [--speed-bins 0,5,10,15]
        [--ngsim FILE] [--out docs/results/realism/ring.md]

Runs the default scenario (dil, 150 vehicles, the 2 km ring) with ``driver.distracted_fraction
= 0`` and no FCW, traces every vehicle every step, drops the first ``warmup`` seconds (the fleet
starts from rest) and compares with the NGSIM pair file through
:mod:`cosim.experiments.realism` (the same smoothing and filters on both sides). Each ``--set``
variant is run too (at the first fleet size), so the table shows the model with and without a
mechanism (for example ``--set driver.perception_noise=false``).

Like for like (issue 14): ``--vehicles`` adds runs of the defaults with other fleet sizes and
``--density`` with the fleet that gives a density in veh/km/lane on the ring's lane length
(``ngsim``: the density measured on the NGSIM pair file). A fleet other than 150 keeps the
paper's class shares (the exact counts scaled, :func:`cosim.experiments.realism.scaled_counts`);
no driver parameter changes. The report adds the traffic state of every side (density, speeds,
headways; NGSIM per period and the Coifman & Li segment count as a cross-check) and the
speed-conditioned |a| comparison (``--speed-bins``) of every run.
"""

from __future__ import annotations

import argparse
import sys
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd

from cosim.engine import Engine
from cosim.experiments.compare import default_ngsim_file
from cosim.experiments.realism import (
    compare,
    compare_by_speed,
    fleet_for_density,
    scaled_counts,
    segment_density,
    traces_to_frame,
    traffic_state,
)
from cosim.ngsim.data import data_dir
from cosim.ngsim.loader import load
from cosim.scenario import apply_overrides, load_scenario, scenario_from_dict, scenario_to_dict

COIFMAN = "i80_0400-0415_coifman_li_2017_reextracted.csv.gz"
"""every vehicle of the camera-6 segment, 4:00-4:15 pm: the direct density count"""


def fleet_overrides(n: int, base_vehicles: int, counts: list[int]) -> dict:
    """Overrides of a fleet of ``n`` (none for the base size): class counts scaled."""
    if n == base_vehicles:
        return {}
    return {"fleet.vehicles": n,
            "population.exact_counts": scaled_counts(counts, n) if counts else []}


def run(overrides: dict, duration: float, warmup: float) -> tuple[pd.DataFrame, int, int]:
    """(loader frame of the traces after ``warmup``, crashes after ``warmup``, fleet size)."""
    base = load_scenario(None)
    d = scenario_to_dict(base)
    d = apply_overrides(d, {"driver.distracted_fraction": 0.0, "fcw.algorithm": "none",
                            "duration": duration + warmup, "output.progress": False,
                            **overrides})
    sc = scenario_from_dict(d, base_dir=base.base_dir)
    res = Engine(sc, trace_rows=list(range(sc.fleet.vehicles))).run()
    tr = res.traces
    tr = tr[tr["time"] >= warmup]
    col = res.collisions
    crashes = int((col["time"] >= warmup).sum()) if len(col) else 0
    return traces_to_frame(tr, sc.step_length, float(sc.vehicle.length)), crashes, sc.fleet.vehicles


def ring_lane_km() -> float:
    """Lane-kilometres of the default network (sum of its lane lengths, internal lanes too)."""
    import sumolib

    net = sumolib.net.readNet(str(load_scenario(None).net_file), withInternal=True)
    return sum(lane.getLength() for e in net.getEdges(withInternal=True)
               for lane in e.getLanes()) / 1000.0


def markdown(df: pd.DataFrame) -> str:
    def cell(x):
        if isinstance(x, float | np.floating):
            return "-" if not np.isfinite(x) else f"{x:.3f}"
        return str(x)

    lines = ["| " + " | ".join(df.columns) + " |", "|" + "---|" * len(df.columns)]
    lines += ["| " + " | ".join(cell(x) for x in r) + " |" for r in df.itertuples(index=False)]
    return "\n".join(lines)


def ngsim_states(ngsim: pd.DataFrame, path: Path) -> list[dict]:
    """Traffic state of the pair file, overall and per period, and the Coifman & Li count."""
    rows = [traffic_state(ngsim, "NGSIM I-80 pair file").__dict__]
    labels = np.array([lab.split(":")[0] for lab in ngsim.attrs.get("driver_labels", [])])
    if labels.size:
        period = labels[ngsim["driver"].to_numpy()]
        for p in np.unique(period):
            sub = ngsim[period == p].reset_index(drop=True)
            rows.append(traffic_state(sub, f"NGSIM pair file, {p}").__dict__)
    coif = path.parent / COIFMAN
    if coif.is_file():
        c = load(coif)
        for lanes, name in (((2, 3, 4, 5), "lanes 2-5"), ((1, 2, 3, 4, 5, 6), "lanes 1-6")):
            st = traffic_state(c[c["lane"].isin(lanes)].reset_index(drop=True),
                               f"NGSIM Coifman & Li, 4:00-4:15 camera 6, {name}").__dict__
            # the segment file holds every vehicle: count it (Edie) instead of its spacings,
            # which miss the leaders beyond the 84 m segment; it has no lengths: no net headway
            st["density"] = segment_density(c, lanes)
            st["spacing_mean"] = float("nan")
            st["flow"] = st["density"] * st["speed_mean"] * 3.6
            rows.append(st)
    return rows


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=600.0)
    ap.add_argument("--warmup", type=float, default=120.0)
    ap.add_argument("--set", action="append", default=[], metavar="VARIANT",
                    help="a variant: comma-separated KEY=VALUE (TOML values; no commas in values)")
    ap.add_argument("--vehicles", type=int, nargs="+", default=None,
                    help="fleet sizes of the defaults (the first also runs the variants)")
    ap.add_argument("--density", nargs="+", default=[],
                    help="more fleet sizes, as veh/km/lane on the ring ('ngsim': the pair file's)")
    ap.add_argument("--speed-bins", default="0,5,10,15",
                    help="speed-bin edges, m/s (the last bin is open)")
    ap.add_argument("--ngsim", default=None)
    ap.add_argument("--out", default="docs/results/realism/ring.md")
    a = ap.parse_args(argv)
    ngsim_path = Path(a.ngsim or default_ngsim_file() or data_dir())
    ngsim = load(ngsim_path)
    bins = [float(x) for x in a.speed_bins.split(",")] + [float("inf")]
    base = load_scenario(None)
    base_n = base.fleet.vehicles
    counts = list(base.population.exact_counts)
    lane_km = ring_lane_km()
    states = ngsim_states(ngsim, ngsim_path)
    ngsim_density = states[0]["density"]

    fleets = list(a.vehicles or [base_n])
    for k in a.density:
        n = fleet_for_density(ngsim_density if k == "ngsim" else float(k), lane_km)
        if n not in fleets:
            fleets.append(n)
    runs = [(n, "", fleet_overrides(n, base_n, counts)) for n in fleets[:1]]
    for v in a.set:
        ov = dict(fleet_overrides(fleets[0], base_n, counts))
        for kv in filter(None, v.split(",")):
            k, val = kv.split("=", 1)
            ov[k] = tomllib.loads(f"x = {val}")["x"]
        runs.append((fleets[0], v, ov))
    runs += [(n, "", fleet_overrides(n, base_n, counts)) for n in fleets[1:]]

    rows, state_rows, speed_tables = [], [], []
    for n, variant, ov in runs:
        name = variant or "cosim defaults"
        if n != base_n:
            name += f", {n} vehicles ({n / lane_km:.1f} veh/km/lane nominal)"
        print(f"running {name} ...", file=sys.stderr, flush=True)
        frame, crashes, _ = run(ov, a.duration, a.warmup)
        df = compare(frame, ngsim, sim_name=name)
        rows.append(df if not rows else df.iloc[1:])
        st = traffic_state(frame, name).__dict__
        st["crashes"] = crashes
        state_rows.append(st)
        speed_tables.append((name, compare_by_speed(frame, ngsim, name, bins)))
    table = pd.concat(rows, ignore_index=True)
    states_df = pd.DataFrame(states + state_rows)
    states_df["crashes"] = states_df["crashes"].map(lambda x: "-" if pd.isna(x) else str(int(x)))

    sizes = ", ".join(str(n) for n in fleets)
    text = [f"Ring (dil, {sizes} vehicles on {lane_km:g} lane-km), distraction off, no FCW, "
            f"{a.duration:g} s after a {a.warmup:g} s warm-up, against the NGSIM I-80 pair file; "
            "both through the NGSIM analysis' 0.5 s smoothing (cosim.experiments.realism). "
            f"A fleet other than {base_n} keeps the class shares of the exact counts "
            f"{counts}; no driver parameter differs between the rows.",
            "", "Command:", "",
            "    python examples/realism_ring.py " + " ".join(
                f"'{x}'" if any(c in x for c in "\" ") else x for x in (argv or sys.argv[1:])),
            "", "## Kinematics and headways", "", markdown(table), "",
            "## Traffic state", "",
            "density: veh/km/lane, 1000 / mean front-to-front spacing of the frames with a "
            "leader (the Coifman & Li rows: Edie's count of every vehicle in the 84 m segment); "
            "speeds: smoothed, all frames (stopped: v < 1 m/s); thw: net time headway, moving "
            "frames; flow: density x mean speed, veh/h/lane; crashes: after the warm-up. A "
            "row's nominal density is its fleet over the lane-km; the measured one is lower "
            "when crashed vehicles are off the road (blocked, or waiting for a gap to re-enter).",
            "",
            markdown(states_df), "",
            "## |a| within speed bins (moving frames, v >= 1 m/s)", "",
            "Per bin: each side's share of its moving frames and |a| / deceleration p95. "
            "`weighted`: the NGSIM-share-weighted mean of the per-bin |a| p95 ratios (bins "
            "either side lacks left out). `reweighted`: the simulated |a| p95 with every frame "
            "weighted by NGSIM's share of its bin over the simulation's, against NGSIM's p95 "
            "(its ngsim_share: the NGSIM share the simulation has frames for)."]
    for name, sp in speed_tables:
        text += ["", f"### {name}", "", markdown(sp.drop(columns=["source"]))]
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(text) + "\n")
    print("\n".join(text))


if __name__ == "__main__":
    main()
