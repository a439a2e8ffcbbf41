"""Summarise the reaction-time sweep (examples/sensitivity_reaction_time.toml) as markdown.

    python examples/reaction_time_summary.py runs/sensitivity_rt [--out FILE]

Per configuration: crashes per seed, causes summed over the seeds, and for the crashes caused by
a leader's hard braking the at-fault drivers: their desired time gap tau (quantiles), the share
whose tau is below the reaction time of the run, and the share of those crashes made by the ten
most frequent at-fault drivers.
"""

from __future__ import annotations

import argparse
import json
from collections import Counter
from pathlib import Path

import pandas as pd


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("sweep_dir")
    ap.add_argument("--out", default="")
    args = ap.parse_args()
    runs = Path(args.sweep_dir) / "runs"
    groups: dict[str, list[Path]] = {}
    for d in sorted(runs.iterdir()):
        if (d / "summary.json").is_file():
            groups.setdefault(d.name.rsplit("-seed", 1)[0], []).append(d)
    lines = ["| configuration | reaction time, s | crashes per seed | mean | causes (all seeds) | "
             "leader-hard-braking: at-fault tau p10 / p50 / p90, s | tau < reaction time | "
             "by the 10 most frequent drivers | drivers with tau < reaction time (of 150) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for name, dirs in sorted(groups.items(), key=lambda kv: kv[0]):
        per, causes, taus, below, top, fleet_below = [], Counter(), [], [], [], []
        rt = None
        for d in dirs:
            s = json.loads((d / "summary.json").read_text())
            sc = (d / "scenario.toml").read_text()
            rt = next((float(x.split("=")[1]) for x in sc.splitlines()
                       if x.strip().startswith("reaction_time =")), rt)
            per.append(int(s["collisions"]))
            causes.update(s["collisions_by_cause"])
            v = pd.read_parquet(d / "vehicles.parquet").set_index("driver")["tau"]
            fleet_below.append(int((v < rt).sum()))
            c = pd.read_parquet(d / "collisions.parquet")
            if not len(c):
                continue
            lhb = c[c["cause"] == "leader-hard-braking"]["at_fault"]
            if len(lhb):
                t = lhb.map(v)
                taus.extend(t.tolist())
                below.extend((t < rt).tolist())
                vc = lhb.value_counts()
                top.append((int(vc.iloc[:10].sum()), len(lhb)))
        q = pd.Series(taus).quantile([0.1, 0.5, 0.9]).round(2).tolist() if taus else []
        share = f"{100 * sum(below) / len(below):.0f} %" if below else "-"
        tops = f"{100 * sum(a for a, _ in top) / sum(b for _, b in top):.0f} %" if top else "-"
        cause_s = ", ".join(f"{k} {n}" for k, n in causes.most_common()) or "none"
        lines.append(f"| {name} | {rt:g} | {', '.join(map(str, per))} | {sum(per) / len(per):.1f} | "
                     f"{cause_s} | {' / '.join(map(str, q)) or '-'} | {share} | {tops} | "
                     f"{', '.join(map(str, fleet_below))} |")
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        Path(args.out).write_text(text)


if __name__ == "__main__":
    main()
