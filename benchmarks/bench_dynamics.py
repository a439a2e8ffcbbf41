"""Cost of one vehicle-dynamics step (cosim.dynamics.step) per SUMO step of 0.1 s.

Prints microseconds per step for 150, 1,500 and 15,000 vehicles with the default sub-steps
(2 for dt = 0.1 s), in place (``out=state``, what the engine should use) and allocating a new
state, plus 1 and 4 sub-steps; the ratio to 150 vehicles (linear growth would be 10x and 100x);
and a baseline measured in the same run (one ``np.multiply`` over n floats) to put the numbers in
proportion on a noisy machine. Target: at most 50 us per step for 150 vehicles, sub-steps included.

    .venv/bin/python benchmarks/bench_dynamics.py [--repeat 7]
"""

from __future__ import annotations

import argparse
import math
import timeit

import numpy as np

from cosim.dynamics import VehicleParams, init_state, step

DT = 0.1
SIZES = (150, 1_500, 15_000)


def best_us(fn, repeat: int) -> float:
    t = timeit.Timer(fn)
    number, _ = t.autorange()
    return min(t.repeat(repeat=repeat, number=number)) / number * 1e6


def bench(n: int, params: VehicleParams, repeat: int) -> dict[str, float]:
    rng = np.random.default_rng(n)
    state = init_state(n, rng.uniform(0.0, 35.0, n), params)
    # a mix of throttle, coasting and braking; the pedals change every step, as in the engine
    pedals = rng.uniform(-1.0, 1.0, (64, n))
    pedals[:, rng.random(n) < 0.2] = 0.0
    k = [0]

    def next_pedal() -> np.ndarray:
        k[0] = (k[0] + 1) & 63
        return pedals[k[0]]

    a = rng.random(n)
    o = np.empty(n)
    return {
        "base": best_us(lambda: np.multiply(a, a, out=o), repeat),
        "pedal": best_us(next_pedal, repeat),  # overhead of the benchmark's own pedal feed
        "inplace": best_us(lambda: step(state, next_pedal(), DT, params, out=state), repeat),
        "alloc": best_us(lambda: step(state, next_pedal(), DT, params), repeat),
        "sub1": best_us(lambda: step(state, next_pedal(), DT, params, substeps=1, out=state),
                        repeat),
        "sub4": best_us(lambda: step(state, next_pedal(), DT, params, substeps=4, out=state),
                        repeat),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args()
    params = VehicleParams()
    default_sub = max(1, math.ceil(DT / params.max_substep - 1e-9))
    res = {n: bench(n, params, args.repeat) for n in SIZES}
    r0 = res[SIZES[0]]
    print(f"cosim.dynamics.step, dt = {DT} s, default {default_sub} sub-steps; "
          f"times are the best of {args.repeat} repeats, us per SUMO step")
    print(f"{'vehicles':>9}{'in place':>10}{'x 150':>7}{'alloc':>9}{'1 sub':>9}{'4 sub':>9}"
          f"{'ns/veh':>8}{'x base':>8}{'base':>7}")
    for n in SIZES:
        r = res[n]
        print(f"{n:>9,}{r['inplace']:>10.1f}{r['inplace'] / r0['inplace']:>7.1f}"
              f"{r['alloc']:>9.1f}{r['sub1']:>9.1f}{r['sub4']:>9.1f}"
              f"{r['inplace'] / n * 1e3:>8.1f}{r['inplace'] / r['base']:>8.0f}{r['base']:>7.2f}")
    ok = r0["inplace"] <= 50.0
    print(f"\n150 vehicles, in place, {default_sub} sub-steps: {r0['inplace']:.1f} us "
          f"({'meets' if ok else 'MISSES'} the 50 us target); the pedal feed costs "
          f"{r0['pedal']:.2f} us of it. 'x base': step time / one np.multiply over n floats.")


if __name__ == "__main__":
    main()
