"""Cost of one FCW evaluation (all hosts) for each registered algorithm, and of the per-step
metrics updates. Prints microseconds per call and the ratio to a baseline measured in the same
run (one trivial vectorised comparison over the same arrays).

    .venv/bin/python benchmarks/bench_fcw.py [--repeat 7]
"""

from __future__ import annotations

import argparse
import timeit

import numpy as np

from cosim.fcw import registry
from cosim.fcw.params import WarningRuleParams
from cosim.metrics import HeadwayHistogram, WarningLog, time_headway, ttc


def states(n: int, rng: np.random.Generator):
    R = rng.uniform(0.0, 120.0, n)
    vF = rng.uniform(0.0, 30.0, n)
    aF = rng.uniform(-4.0, 2.0, n)
    vL = rng.uniform(0.0, 30.0, n)
    aL = rng.uniform(-4.0, 2.0, n)
    R[rng.random(n) < 0.05] = np.nan  # hosts without a tracked leader
    return R, vF, aF, vL, aL


def best_us(fn, repeat: int) -> float:
    t = timeit.Timer(fn)
    number, _ = t.autorange()
    return min(t.repeat(repeat=repeat, number=number)) / number * 1e6


def bench(n: int, rng: np.random.Generator, repeat: int) -> None:
    X = states(n, rng)
    base = best_us(lambda X=X: X[0] <= 2.0 * X[1], repeat)
    print(f"\nn = {n} hosts; baseline (R <= 2 vF): {base:8.1f} us")
    print(f"{'algorithm':<20}{'us/eval':>10}{'x base':>9}{'alerts %':>10}")
    for name in registry.names():
        algo = registry.get(name)
        us = best_us(lambda algo=algo, X=X: algo.alert(*X), repeat)
        share = 100.0 * np.count_nonzero(algo.alert(*X)) / n
        print(f"{name:<20}{us:>10.1f}{us / base:>9.1f}{share:>10.1f}")
    # per-step metrics
    gap, v, _, vl, _ = X
    cls = rng.integers(0, 3, n)
    hist = HeadwayHistogram()
    us_h = best_us(lambda: hist.add(time_headway(gap, v), cls), repeat)
    us_k = best_us(lambda: (time_headway(gap, v), ttc(gap, v, vl)), repeat)
    log = WarningLog(WarningRuleParams(horizon=6.0))
    k = max(1, n // 50)  # ~2 % of hosts warned in the last 6 s: open windows
    log.add(0.0, rng.integers(0, n, k), "camp", rng.integers(0, 3, k), 2.0, 1.0, 3.0, 1.0)
    ttc_all = ttc(gap, v, vl)
    us_w = best_us(lambda: log.update(1.0, ttc_all, ()), repeat)
    print(f"{'headway+ttc kernels':<20}{us_k:>10.1f}{us_k / base:>9.1f}")
    print(f"{'headway hist add':<20}{us_h:>10.1f}{us_h / base:>9.1f}")
    print(f"{'warning log update':<20}{us_w:>10.1f}{us_w / base:>9.1f}   ({k} open windows)")



def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args()
    rng = np.random.default_rng(1)
    for n in (150, 15_000):
        bench(n, rng, args.repeat)

if __name__ == "__main__":
    main()
