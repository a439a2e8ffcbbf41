"""Ring traffic without distraction against NGSIM I-80: |acceleration|, deceleration, headway.

    python examples/realism_ring.py [--duration 600] [--warmup 120] [--set KEY=VALUE ...]
        [--ngsim FILE] [--out docs/results/realism/ring.md]

Runs the default scenario (dil, 150 vehicles, the 2 km ring) with ``driver.distracted_fraction
= 0`` and no FCW, traces every vehicle every step, drops the first ``warmup`` seconds (the fleet
starts from rest) and compares with the NGSIM pair file through
:mod:`cosim.experiments.realism` (the same smoothing and filters on both sides). Each ``--set``
variant is run too, so the table shows the model with and without a mechanism (for example
``--set driver.perception_noise=false``).
"""

from __future__ import annotations

import argparse
import tomllib
from pathlib import Path

import pandas as pd

from cosim.engine import Engine
from cosim.experiments.compare import default_ngsim_file
from cosim.experiments.realism import compare, traces_to_frame
from cosim.ngsim.loader import load
from cosim.scenario import apply_overrides, load_scenario, scenario_from_dict, scenario_to_dict


def run(overrides: dict, duration: float, warmup: float) -> pd.DataFrame:
    base = load_scenario(None)
    d = scenario_to_dict(base)
    d = apply_overrides(d, {"driver.distracted_fraction": 0.0, "fcw.algorithm": "none",
                            "duration": duration + warmup, "output.progress": False,
                            **overrides})
    sc = scenario_from_dict(d, base_dir=base.base_dir)
    res = Engine(sc, trace_rows=list(range(sc.fleet.vehicles))).run()
    tr = res.traces
    tr = tr[tr["time"] >= warmup]
    return traces_to_frame(tr, sc.step_length, float(sc.vehicle.length))


def markdown(df: pd.DataFrame) -> str:
    def cell(x):
        return f"{x:.3f}" if isinstance(x, float) else str(x)

    lines = ["| " + " | ".join(df.columns) + " |", "|" + "---|" * len(df.columns)]
    lines += ["| " + " | ".join(cell(x) for x in r) + " |" for r in df.itertuples(index=False)]
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=600.0)
    ap.add_argument("--warmup", type=float, default=120.0)
    ap.add_argument("--set", action="append", default=[], metavar="VARIANT",
                    help="a variant: comma-separated KEY=VALUE (TOML values)")
    ap.add_argument("--ngsim", default=None)
    ap.add_argument("--out", default="docs/results/realism/ring.md")
    a = ap.parse_args()
    ngsim = load(a.ngsim or default_ngsim_file())
    rows = []
    variants = [""] + a.set
    for v in variants:
        ov = {}
        for kv in filter(None, v.split(",")):
            k, val = kv.split("=", 1)
            ov[k] = tomllib.loads(f"x = {val}")["x"]
        df = compare(run(ov, a.duration, a.warmup), ngsim, sim_name=v or "cosim defaults")
        rows.append(df if not rows else df.iloc[1:])
    table = pd.concat(rows, ignore_index=True)
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    text = (f"Ring (dil, 150 vehicles), distraction off, no FCW, {a.duration:g} s after a "
            f"{a.warmup:g} s warm-up, against the NGSIM I-80 pair file; both through the NGSIM "
            "analysis' 0.5 s smoothing (cosim.experiments.realism).\n\n"
            + markdown(table) + "\n")
    out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
