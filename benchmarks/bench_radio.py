"""Benchmark of the V2V radio (cosim.network): cost per SUMO step at 150 and 1,500 vehicles.

Plain numpy truth (vehicles evenly spaced on a ring at 15 m/s, constant density: 150 vehicles
per 2 km), default RadioParams (PER 0.3, 300 m range), step 0.1 s. Prints, per fleet size:
broadcast cost per step (set_truth + env.run, i.e. sending, loss draws, map updates, sampled
metrics), estimate cost per step (every host's estimate of its leader, what FCW calls),
microseconds per vehicle per step and per packet-receiver link, and the 1,500 / 150 ratio
(linear scaling = 1.0 per vehicle). Also times the Verlet-list build, dense vs k-d tree, to
justify ``DENSE_MAX_N``. Best of several repeats of the mean over the fastest 80 % of steps (the machine is shared
and noisy; the trimmed steps are preemptions, not rebuilds).

Run: ``PYTHONPATH=. .venv/bin/python benchmarks/bench_radio.py``
"""

from __future__ import annotations

import time

import numpy as np
import simpy

from cosim.network import Radio, RadioParams


def ring(n: int, circ: float, t: float, v: float = 15.0):
    r = circ / (2 * np.pi)
    th = np.arange(n) * 2 * np.pi / n + v * t / r
    return (r * np.cos(th), r * np.sin(th), np.full(n, v), np.zeros(n), th + np.pi / 2,
            np.full(n, v / r), np.ones(n, dtype=bool))


def bench(n: int, steps: int, repeats: int = 3) -> dict[str, float]:
    circ = 2000.0 * n / 150
    truths = [ring(n, circ, k * 0.1) for k in range(steps + 50)]
    hosts = np.arange(n)
    leaders = (hosts + 1) % n
    best_b = best_e = np.inf
    for _ in range(repeats):
        env = simpy.Environment()
        radio = Radio(env, RadioParams(), n, np.random.default_rng(0), 4.5, 1.8)
        for k in range(50):  # warm-up
            radio.set_truth(k * 0.1, *truths[k])
            env.run(until=(k + 1) * 0.1)
        att0 = radio.stats.attempted
        tb = np.empty(steps)
        te = np.empty(steps)
        for i, k in enumerate(range(50, 50 + steps)):
            a = time.perf_counter()
            radio.set_truth(k * 0.1, *truths[k])
            env.run(until=(k + 1) * 0.1)
            b = time.perf_counter()
            radio.estimate(hosts, leaders, (k + 1) * 0.1)
            c = time.perf_counter()
            tb[i] = b - a
            te[i] = c - b
        # mean of the fastest 80 % of steps: robust to preemption on a shared machine, and
        # still includes the Verlet rebuilds (about one step in eight)
        keep = int(0.8 * steps)
        best_b = min(best_b, np.sort(tb)[:keep].mean() * 1e6)
        best_e = min(best_e, np.sort(te)[:keep].mean() * 1e6)
        links = (radio.stats.attempted - att0) / steps
        rebuild_every = steps / max(radio.rebuilds - 1, 1)
    return {"n": n, "broadcast_us": best_b, "estimate_us": best_e, "links": links,
            "rebuild_every_steps": rebuild_every}


def bench_build(n: int, method: str, reps: int = 20) -> float:
    env = simpy.Environment()
    radio = Radio(env, RadioParams(), n, np.random.default_rng(0), neighbour_search=method)
    radio.set_truth(0.0, *ring(n, 2000.0 * n / 150, 0.0))
    best = np.inf
    for _ in range(reps):
        a = time.perf_counter()
        radio._build_neighbours()
        best = min(best, time.perf_counter() - a)
    return best * 1e6


def main() -> None:
    print("Verlet-list build (best of 20), us:")
    for n in (50, 96, 150, 300):
        print(f"  n={n:5d}  dense {bench_build(n, 'dense'):8.1f}  kdtree "
              f"{bench_build(n, 'kdtree'):8.1f}")
    res = [bench(150, 600), bench(1500, 100)]
    print("\nper SUMO step (best of 3), us:")
    for r in res:
        n = r["n"]
        tot = r["broadcast_us"] + r["estimate_us"]
        print(f"  n={n:5d}  broadcast {r['broadcast_us']:8.1f}  estimate(n leaders) "
              f"{r['estimate_us']:7.1f}  total {tot:8.1f}  = {tot / n:.3f} us/vehicle/step;"
              f"  links/step {r['links']:.0f}  ({r['broadcast_us'] / r['links'] * 1e3:.1f} ns"
              f"/link)  Verlet rebuild every {r['rebuild_every_steps']:.1f} steps")
    a, b = res
    per_a = (a["broadcast_us"] + a["estimate_us"]) / a["n"]
    per_b = (b["broadcast_us"] + b["estimate_us"]) / b["n"]
    print(f"\nscaling: cost per vehicle at 1500 / at 150 = {per_b / per_a:.2f} (1.0 = linear); "
          f"links per vehicle {a['links'] / a['n']:.1f} vs {b['links'] / b['n']:.1f}")
    print("reference: SUMO step at 150 vehicles ~230 us (PERFORMANCE.md); radio share "
          f"{(a['broadcast_us'] + a['estimate_us']) / 230:.0%} of it")


if __name__ == "__main__":
    main()
