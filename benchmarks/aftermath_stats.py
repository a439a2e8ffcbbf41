"""Crash-aftermath statistics of one run: fleet on the road over time, removals vs insertion
attempts, delta-v and sliding distances (when the code records them).

    python benchmarks/aftermath_stats.py [--duration 900] [--seed 1] [--set KEY=VALUE ...]
"""
from __future__ import annotations

import argparse
import json
import time

import numpy as np


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--duration", type=float, default=900.0)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--set", action="append", default=[])
    a = p.parse_args()
    import tomllib

    from cosim.engine import Engine
    from cosim.scenario import load_scenario

    ov = {"duration": a.duration, "seed": a.seed}
    for item in a.set:
        k, v = item.split("=", 1)
        ov[k] = tomllib.loads(f"x = {v}")["x"]
    sc = load_scenario(None, ov)
    eng = Engine(sc, progress=False)
    on_road = []
    upd = eng.aftermath.update

    def update(t):
        out = upd(t)
        if abs(t - round(t)) < 1e-6:
            st = eng.bridge.state
            on_road.append((round(t), int(st.active.sum()), int((st.active & ~st.wrecked).sum())))
        return out

    eng.aftermath.update = update
    w0 = time.perf_counter()
    res = eng.run()
    wall = time.perf_counter() - w0
    s = res.summary
    arr = np.array(on_road)
    out = {
        "set": a.set, "duration": a.duration, "wall_s": round(wall, 2),
        "collisions": s["collisions"], "by_cause": s["collisions_by_cause"],
        "removed": s["removed_after_crash"], "reinserted": s["reinserted"],
        "insertion_retries": s.get("insertion_retries"),
        "refused_by_sumo": int(eng.bridge.failed_insertions.sum()),
        "waiting_at_end": s["waiting_for_reinsertion"],
        "insertion_attempts": s.get("insertion_attempts"),
        "pending_end": s["pending_insertion_at_end"],
    }
    for t0 in (90, 300, 600, 900, 1800, 5400):
        m = arr[:, 0] == t0
        if m.any():
            out[f"active_t{t0}"] = int(arr[m, 1][0])
    out["active_min"] = int(arr[:, 1].min())
    out["active_mean"] = round(float(arr[:, 1].mean()), 1)
    out["moving_mean"] = round(float(arr[:, 2].mean()), 1)
    c = res.collisions
    for col in ("collider_delta_v", "victim_delta_v", "collider_slide", "victim_slide",
                "collider_speed", "victim_speed"):
        if col in c.columns and len(c):
            x = c[col].to_numpy(float)
            x = x[np.isfinite(x)]
            if x.size:
                out[col] = {"median": round(float(np.median(x)), 2),
                            "p90": round(float(np.percentile(x, 90)), 2),
                            "max": round(float(x.max()), 2), "n": int(x.size)}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
