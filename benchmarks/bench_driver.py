"""Cost of one DriverModel.step for 150 and 1,500 vehicles (prints us/step).

Run: PYTHONPATH=. .venv/bin/python benchmarks/bench_driver.py
Baselines measured in the same run: one scikit-fuzzy ``compute()`` (what the array FIS
replaces, per vehicle) and ten elementwise numpy operations on (n,) arrays (the floor of any
array kernel at this size).
"""

from __future__ import annotations

import time

import numpy as np

from cosim.driver.fuzzy import build_control_system
from cosim.driver.model import DriverModel
from cosim.driver.params import DriverParams
from cosim.driver.population import PopulationParams, sample_population


def _scene(n: int, rng: np.random.Generator, steps: int):
    """Pre-drawn inputs: a jittery platoon with some missing leaders (mostly following)."""
    speed = rng.uniform(8.0, 16.0, (steps, n))
    accel = rng.normal(0.0, 0.5, (steps, n))
    gap = rng.uniform(5.0, 200.0, (steps, n))
    leader_speed = speed + rng.normal(0.0, 1.0, (steps, n))
    present = rng.random((steps, n)) > 0.05
    return speed, accel, gap, leader_speed, present


def bench_step(n: int, steps: int = 3000, repeats: int = 3) -> float:
    rng = np.random.default_rng(1)
    pop = sample_population(n, PopulationParams(), 30.0, rng)
    params = DriverParams()
    inputs = _scene(n, rng, steps)
    best = np.inf
    for _ in range(repeats):
        model = DriverModel(pop, params, 0.1, np.random.default_rng(2), a_max=3.0, b_max=8.0)
        alert_rows = np.arange(0, n, 37)
        t0 = time.perf_counter()
        for k in range(steps):
            t = 0.1 * k
            model.step(t, *(x[k] for x in inputs))
            if k % 200 == 100:  # a few alerts, so the emergency path is exercised
                model.alert(alert_rows, t)
        best = min(best, (time.perf_counter() - t0) / steps)
    return best * 1e6


def bench_numpy_floor(n: int, reps: int = 20000) -> float:
    a = np.random.default_rng(0).random(n)
    t0 = time.perf_counter()
    for _ in range(reps):
        for _ in range(10):
            b = a + a  # noqa: F841  (allocating, like most kernel operations)
    return (time.perf_counter() - t0) / reps * 1e6


def bench_skfuzzy(reps: int = 200) -> float:
    sim = build_control_system(1).simulation()
    xs = np.random.default_rng(0).uniform(-1, 1, reps)
    t0 = time.perf_counter()
    for x in xs:
        sim.input["error"] = float(x)
        sim.compute()
    return (time.perf_counter() - t0) / reps * 1e6


def main() -> None:
    build_control_system(1)  # warm the caches outside the timings
    sk = bench_skfuzzy()
    print(f"scikit-fuzzy compute(), one sample: {sk:9.1f} us")
    for n in (150, 1500):
        floor = bench_numpy_floor(n)
        us = bench_step(n)
        print(
            f"DriverModel.step, {n:5d} vehicles: {us:9.1f} us/step "
            f"({us / floor:5.1f}x ten numpy ops on (n,) = {floor:.1f} us; "
            f"{n * sk / us:8.0f}x faster than per-vehicle compute())"
        )


if __name__ == "__main__":
    main()
