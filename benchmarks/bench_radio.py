"""Benchmark of the V2V radio (cosim.network): cost per SUMO step at 150 and 1,500 vehicles.

Plain numpy truth (vehicles evenly spaced on a ring at 15 m/s, constant density: 150 vehicles
per 2 km), default RadioParams (PER 0.3, 300 m range), step 0.1 s. Prints, per fleet size:
broadcast cost per step (set_truth + env.run, i.e. sending, loss draws, map updates, sampled
metrics), estimate cost per step (every host's estimate of its leader, what FCW calls),
microseconds per vehicle per step and per packet-receiver link, and the 1,500 / 150 ratio
(linear scaling = 1.0 per vehicle), for the compiled backend (default) and the numpy
reference in the same run (ratio); first the lazy reception (the default) against the eager
one, both compiled, whole radio per step. Also the numba kernels' first-call (compile / cache load)
times in a fresh process, and the reference's Verlet-list build, dense vs k-d tree, to justify
``DENSE_MAX_N``. Best of several repeats of the mean over the fastest 90 % of steps (the
machine is shared and noisy; the trimmed steps are preemptions, not rebuilds).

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


STAGES = ("set_truth", "batch", "estimate", "record")


def bench(n: int, steps: int, backend: str, repeats: int = 3,
          reception: str = "eager") -> dict[str, float]:
    """Per-stage us/step of the engine's call pattern: set_truth + env.run (the batch) every
    step, every host's estimate of its leader every step, record_tracking_error once a second
    (10 steps) with that estimate, metrics() once at the end (reported per call)."""
    circ = 2000.0 * n / 150
    truths = [ring(n, circ, k * 0.1) for k in range(steps + 51)]
    hosts = np.arange(n)
    leaders = (hosts + 1) % n
    best = dict.fromkeys(STAGES, np.inf)
    for _ in range(repeats):
        env = simpy.Environment()
        radio = Radio(env, RadioParams(reception=reception), n, np.random.default_rng(0), 4.5,
                      1.8, step=0.1, backend=backend)
        for k in range(50):  # warm-up
            radio.set_truth(k * 0.1, *truths[k])
            env.run(until=(k + 1) * 0.1)
            radio.estimate(hosts, leaders, (k + 1) * 0.1)
        att0 = radio.stats.attempted
        reb0 = radio.rebuilds
        tm = {s: np.zeros(steps) for s in STAGES}
        for i, k in enumerate(range(50, 50 + steps)):
            t = (k + 1) * 0.1
            x, y, v, *_ = truths[k + 1]
            a = time.perf_counter()
            radio.set_truth(k * 0.1, *truths[k])
            b = time.perf_counter()
            env.run(until=t)
            c = time.perf_counter()
            est = radio.estimate(hosts, leaders, t)
            d = time.perf_counter()
            if k % 10 == 0:
                radio.record_tracking_error(t, hosts, leaders, x[leaders], y[leaders],
                                            v[leaders], est=est)
            e = time.perf_counter()
            tm["set_truth"][i] = b - a
            tm["batch"][i] = c - b
            tm["estimate"][i] = d - c
            tm["record"][i] = e - d
        # mean of the fastest 90 % of steps per stage: robust to preemption on a shared
        # machine, and still includes the Verlet rebuilds (about one step in eight) and the
        # sampled metrics (one batch in ten); record is a mean over all steps (1 in 10 calls)
        keep = int(0.9 * steps)
        for s in STAGES:
            # lazy: the batch's cost is bimodal (1 in 10 sampled), so its plain mean is used
            plain = s == "record" or (s == "batch" and reception == "lazy")
            val = tm[s].mean() if plain else np.sort(tm[s])[:keep].mean()
            best[s] = min(best[s], val * 1e6)
        a = time.perf_counter()
        radio.metrics()
        best["metrics_call"] = min(best.get("metrics_call", np.inf),
                                   (time.perf_counter() - a) * 1e6)
        links = (radio.stats.attempted - att0) / steps
        rebuild_every = steps / max(radio.rebuilds - reb0, 1)
    best["total"] = sum(best[s] for s in STAGES)
    return {"n": n, "backend": backend, "reception": reception, **best, "links": links,
            "rebuild_every_steps": rebuild_every}


COLD = r"""
import time, numpy as np, simpy
t0 = time.perf_counter()
from cosim.network import Radio, RadioParams
from cosim.network import _kernels as K
t_imp = time.perf_counter() - t0
n = 20
th = np.arange(n) * 2 * np.pi / n
x, y = 300 * np.cos(th), 300 * np.sin(th)
tr = (x, y, np.full(n, 15.0), np.zeros(n), th + np.pi / 2, np.full(n, 0.05), np.ones(n, bool))
res = {"import": t_imp}
env = simpy.Environment()
r = Radio(env, RadioParams(reception="eager"), n, np.random.default_rng(0))
def clock(name, f, *a):
    t = time.perf_counter(); f(*a); res[name] = time.perf_counter() - t
clock("set_truth (set_truth, build_pairs, range_pairs)", r.set_truth, 0.0, *tr)
clock("batch", env.run, 0.1)
clock("estimate", r.estimate, np.arange(n), (np.arange(n) + 1) % n, 0.1)
e = r.estimate(np.arange(n), (np.arange(n) + 1) % n, 0.1)
clock("tracking_errors", r.record_tracking_error, 0.1, np.arange(n), np.arange(n), x, y,
      tr[2], e)
clock("_extrapolate1 (alone)", K._extrapolate1, 0., 0., 1., 0., 0., 0., 1., False, 0.2)
env = simpy.Environment()
r = Radio(env, RadioParams(metrics_every=1), n, np.random.default_rng(0))
clock("lazy_truth", r.set_truth, 0.0, *tr)
clock("lazy_batch + lazy_sample", env.run, 0.1)
clock("estimate_lazy (lazy_resolve, estimate)", r.estimate, np.arange(n),
      (np.arange(n) + 1) % n, 0.1)
print(repr(res))
"""


def cold_compile() -> dict[str, float]:
    """First-call times in a fresh process: with an empty numba cache (compile) and with the
    cache written by that run (load)."""
    import ast
    import os
    import subprocess
    import sys
    import tempfile

    out = {}
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        for label in ("cold (empty cache)", "cached"):
            r = subprocess.run([sys.executable, "-c", COLD], env=env, capture_output=True,
                               text=True, check=True)
            out[label] = ast.literal_eval(r.stdout.strip().splitlines()[-1])
    return out


def bench_build(n: int, method: str, reps: int = 20) -> float:
    from cosim.network.neighbours import VerletList

    env = simpy.Environment()
    radio = Radio(env, RadioParams(), n, np.random.default_rng(0), backend="numpy")
    radio.set_truth(0.0, *ring(n, 2000.0 * n / 150, 0.0))
    verlet = VerletList(n, 30.0, method)
    best = np.inf
    for _ in range(reps):
        a = time.perf_counter()
        verlet.build(radio.truth, radio.active, radio.params.comm_range)
        best = min(best, time.perf_counter() - a)
    return best * 1e6


def main() -> None:
    print("first calls in a fresh process, s:")
    for label, d in cold_compile().items():
        print(f"  {label}: " + ", ".join(f"{k} {v:.3f}" for k, v in d.items()))
    print("\nVerlet-list build of the numpy reference (best of 20), us:")
    for n in (50, 96, 150, 300):
        print(f"  n={n:5d}  dense {bench_build(n, 'dense'):8.1f}  kdtree "
              f"{bench_build(n, 'kdtree'):8.1f}")
    print("\nlazy vs eager reception (numba), whole radio per SUMO step (set_truth + batch + "
          "estimate of every host's leader + record once a second), us:")
    print(f"  {'n':>5s} {'reception':9s} " + " ".join(f"{s:>10s}" for s in STAGES)
          + f" {'total':>9s} {'us/veh':>7s}")
    lz = {}
    for n, steps in ((150, 1000), (1500, 150)):
        for rec in ("eager", "lazy"):
            r = lz[n, rec] = bench(n, steps, "numba", reception=rec)
            print(f"  {n:5d} {rec:9s} " + " ".join(f"{r[s]:10.1f}" for s in STAGES)
                  + f" {r['total']:9.1f} {r['total'] / n:7.3f}")
        print(f"  n={n}: lazy / eager = {lz[n, 'lazy']['total'] / lz[n, 'eager']['total']:.3f}")
    print(f"  goal (lead's brief): lazy <= 20 us/step at 150: {lz[150, 'lazy']['total']:.1f}; "
          f"lazy scaling per vehicle 1500 / 150 = "
          f"{(lz[1500, 'lazy']['total'] / 1500) / (lz[150, 'lazy']['total'] / 150):.2f}")
    res = {}
    for n, steps in ((150, 600), (1500, 100)):
        for backend in ("numpy", "numba"):
            res[n, backend] = bench(n, steps, backend)
    print("\neager reception, numba vs numpy reference")
    print("per SUMO step (best of 3 runs, each the mean of the fastest 90 % of steps), us:")
    print(f"  {'n':>5s} {'backend':8s} " + " ".join(f"{s:>10s}" for s in STAGES)
          + f" {'total':>9s} {'us/veh':>7s} {'metrics()':>9s}")
    for (n, backend), r in res.items():
        print(f"  {n:5d} {backend:8s} " + " ".join(f"{r[s]:10.1f}" for s in STAGES)
              + f" {r['total']:9.1f} {r['total'] / n:7.3f} {r['metrics_call']:9.1f}")
    for n in (150, 1500):
        a, b = res[n, "numpy"], res[n, "numba"]
        print(f"  n={n}: numba / numpy = {b['total'] / a['total']:.3f} (total); "
              + ", ".join(f"{s} {b[s] / a[s]:.3f}" for s in STAGES)
              + f"; links/step {b['links']:.0f} ({b['batch'] / b['links'] * 1e3:.2f} ns/link),"
              f" Verlet rebuild every {b['rebuild_every_steps']:.1f} steps")
    for backend in ("numpy", "numba"):
        a, b = res[150, backend], res[1500, backend]
        print(f"scaling ({backend}): cost per vehicle at 1500 / at 150 = "
              f"{(b['total'] / 1500) / (a['total'] / 150):.2f} (1.0 = linear); links per "
              f"vehicle {a['links'] / 150:.1f} vs {b['links'] / 1500:.1f}")
    print("budget (issue 4, lead's brief): radio <= ~70 us/step at 150 vehicles (15 % of a "
          f"~480 us/step DIL run): numba total {res[150, 'numba']['total']:.1f} us/step")


if __name__ == "__main__":
    main()
