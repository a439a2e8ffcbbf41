"""Summary of the issue-14 study: both alert responses side by side, per vehicle-hour rates.

    python examples/human_factors_summary.py GRADED_STUDY FULL_STUDY [--sweep SWEEP] --out FILE

GRADED_STUDY and FULL_STUDY are ``cosim study`` output directories (their ``per_run.csv``);
the no-FCW rows come from GRADED_STUDY (the response does not act without FCW). SWEEP is a
``cosim sweep`` directory of ``examples/sensitivity_human_factors.toml`` (its ``sweep.csv``).
Mean and 95 % t half-width over the seeds; warnings per vehicle-hour = warnings / (vehicles x
simulated hours).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import stats

CAUSES = ("distraction", "leader_hard_braking", "pile_up", "cut_in", "aggressive_driving",
          "other")


def mean_ci(x: pd.Series) -> str:
    x = np.asarray(x, float)
    if x.size < 2:
        return f"{x.mean():.4g}"
    h = stats.t.ppf(0.975, x.size - 1) * x.std(ddof=1) / np.sqrt(x.size)
    return f"{x.mean():.4g} ± {h:.2g}"


def vehicle_hours(study: Path) -> float:
    """Vehicle-hours of one run of the study (from any run's summary)."""
    for s in sorted(study.glob("runs/*/summary.json")):
        j = json.loads(s.read_text())
        return float(j["vehicles"]) * float(j["simulated_time_s"]) / 3600.0
    raise FileNotFoundError(f"no run summary under {study}/runs")


def table(study: Path, response: str, skip_none: bool, vh: float) -> list[dict]:
    path = study / "tables" / "per_run.csv"  # a study directory, or a copy of its tables
    d = pd.read_csv(path if path.is_file() else study / "per_run.csv")
    d = d[d["class"] == "total"]
    rows = []
    for algo, g in d.groupby("algorithm", sort=False):
        if skip_none and algo == "none":
            continue
        w = g.pivot_table(index="seed", columns="metric", values="value")
        row = {"algorithm": algo, "response": "-" if algo == "none" else response,
               "seeds": len(w), "collisions": mean_ci(w["collisions"]),
               "warnings": mean_ci(w["warnings"]),
               "warnings / veh-h": mean_ci(w["warnings"] / vh),
               "positive ratio": mean_ci(
                   (w["positive"] / w["warnings"].where(w["warnings"] > 0)).fillna(0.0))}
        for c in CAUSES:
            key = f"coll_{c}"
            if key in w:
                row[c.replace("_", "-")] = mean_ci(w[key])
        rows.append(row)
    return rows


def markdown(df: pd.DataFrame) -> str:
    lines = ["| " + " | ".join(map(str, df.columns)) + " |", "|" + "---|" * len(df.columns)]
    lines += ["| " + " | ".join(map(str, r)) + " |" for r in df.itertuples(index=False)]
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("graded", type=Path)
    ap.add_argument("full", type=Path)
    ap.add_argument("--sweep", type=Path)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--vehicle-hours", type=float, default=None,
                    help="vehicle-hours of a run (default: from the study's run summaries)")
    a = ap.parse_args()
    vh = a.vehicle_hours or vehicle_hours(a.graded)
    rows = table(a.graded, "graded", False, vh) + table(a.full, "full", True, vh)
    df = pd.DataFrame(rows).fillna("0")
    parts = ["## Crashes and warnings per 90 minutes (150 vehicles, 3 % distraction, PER 0.30)\n",
             f"{vh:g} vehicle-hours a run. Causes: the attributed cause of "
             "each crash (collision attribution, README).\n", markdown(df)]
    if a.sweep is not None:
        s = pd.read_csv(a.sweep / "sweep.csv")
        keep = [c for c in ("config", "fcw.algorithm", "status", "collisions",
                            "collisions_aggressive", "collisions_normal",
                            "collisions_conservative", "warnings", "warnings_positive")
                if c in s.columns]
        parts += ["\n## One-at-a-time sensitivity (30 simulated minutes, seed 1)\n",
                  markdown(s[keep])]
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text("\n".join(parts) + "\n")
    print(a.out.read_text())


if __name__ == "__main__":
    main()
