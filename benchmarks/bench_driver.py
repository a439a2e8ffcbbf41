"""Cost of one DriverModel.step for 150 and 1,500 vehicles (prints us/step).

Run: PYTHONPATH=. .venv/bin/python benchmarks/bench_driver.py

Two scenes: "random" (a jittery platoon redrawn every step: every branch of the kernel random,
the worst case) and "ring" (inputs recorded from a closed loop on a 2 km ring, replayed).
Baselines measured in the same run: the numpy ReferenceDriverModel (the compiled kernel's
ratio against it), one scikit-fuzzy ``compute()`` (what the array FIS replaces, per vehicle)
and ten elementwise numpy operations on (n,) arrays (the floor of any numpy kernel at this
size). Also: the kernels' cold compile time (a fresh dispatcher, no cache), the first call of
this process (a cache load when the on-disk cache is warm), the bare kernel call and
``alert()`` with 10 rows (called every 0.1 s under FCW).
"""

from __future__ import annotations

import time

import numba
import numpy as np

from cosim.driver import _kernels as K
from cosim.driver.fuzzy import build_control_system
from cosim.driver.model import DriverModel
from cosim.driver.params import DriverParams
from cosim.driver.population import PopulationParams, sample_population
from cosim.driver.reference import ReferenceDriverModel


def _scene(n: int, rng: np.random.Generator, steps: int):
    """Pre-drawn inputs: a jittery platoon with some missing leaders (mostly following)."""
    speed = rng.uniform(8.0, 16.0, (steps, n))
    accel = rng.normal(0.0, 0.5, (steps, n))
    gap = rng.uniform(5.0, 200.0, (steps, n))
    leader_speed = speed + rng.normal(0.0, 1.0, (steps, n))
    present = rng.random((steps, n)) > 0.05
    return speed, accel, gap, leader_speed, present


def _ring(n: int, pop, steps: int, warm: int = 1000):
    """Inputs recorded from a closed loop: n point-mass cars on a 2 km ring driven by the
    model from rest (the model is deterministic, so replaying them reproduces the run)."""
    m = DriverModel(pop, DriverParams(), 0.1, np.random.default_rng(2), a_max=3.0, b_max=8.0)
    length = 2000.0
    pos = np.linspace(0.0, length, n, endpoint=False)
    v, a = np.zeros(n), np.zeros(n)
    lead = np.roll(np.arange(n), -1)
    rec = []
    for k in range(warm + steps):
        gap = (pos[lead] - pos) % length - 4.5
        x = [v.copy(), a.copy(), gap, v[lead].copy(), np.ones(n, bool)]
        p = m.step(0.1 * k, *x)
        a_cmd = np.where(p > 0, p * 3.0, p * 8.0) - 0.2 - 0.0004 * v * v
        a = a + (a_cmd - a) * 0.5
        a = np.where((v <= 0.0) & (a < 0.0), 0.0, a)
        v = np.maximum(v + a * 0.1, 0.0)
        pos = (pos + v * 0.1) % length
        rec.append(x)
    return rec


def bench_step(n: int, steps: int = 3000, repeats: int = 3, cls=DriverModel,
               alert_every: int = 200, scene: str = "random") -> float:
    """us per step (+ alert calls) of ``cls``; best of ``repeats``."""
    rng = np.random.default_rng(1)
    pop = sample_population(n, PopulationParams(), 30.0, rng)
    params = DriverParams()
    if scene == "ring":
        rows_k = _ring(n, pop, steps)[-steps:]
    else:
        inputs = _scene(n, rng, steps)
        rows_k = [[x[k] for x in inputs] for k in range(steps)]
    best = np.inf
    alert_rows = np.arange(0, n, max(1, n // 10))[:10]
    for _ in range(repeats):
        model = cls(pop, params, 0.1, np.random.default_rng(2), a_max=3.0, b_max=8.0)
        t0 = time.perf_counter()
        for k in range(steps):
            t = 0.1 * k
            model.step(t, *rows_k[k])
            if k % alert_every == 100 % alert_every:  # alerts: the emergency path is exercised
                model.alert(alert_rows, t)
        best = min(best, (time.perf_counter() - t0) / steps)
    return best * 1e6


def bench_parts(n: int, reps: int = 20000) -> tuple[float, float]:
    """us of the bare kernel call and of alert() with 10 rows (emergency rows skipped)."""
    rng = np.random.default_rng(1)
    pop = sample_population(n, PopulationParams(), 30.0, rng)
    m = DriverModel(pop, DriverParams(), 0.1, np.random.default_rng(2), a_max=3.0, b_max=8.0)
    x = [a[0] for a in _scene(n, rng, 1)]
    m.step(0.0, *x)
    args = m._args
    t0 = time.perf_counter()
    for k in range(reps):
        K.driver_step(0.1 * k, *x, *args)
    kernel = (time.perf_counter() - t0) / reps * 1e6
    rows = np.arange(0, n, max(1, n // 10))[:10]
    t0 = time.perf_counter()
    for k in range(reps):
        m.alert(rows, 0.1 * k)
    alert = (time.perf_counter() - t0) / reps * 1e6
    return kernel, alert


def bench_compile() -> dict[str, tuple[float, float]]:
    """Per kernel: (cold compile s of a fresh uncached dispatcher, first call s of the cached
    dispatcher in this process)."""
    rng = np.random.default_rng(0)
    pop = sample_population(20, PopulationParams(), 30.0, rng)
    out = {}
    t0 = time.perf_counter()
    m = DriverModel(pop, DriverParams(), 0.1, np.random.default_rng(2), a_max=3.0, b_max=8.0)
    x = [a[0] for a in _scene(20, rng, 1)]
    m.step(0.0, *x)
    first_step = time.perf_counter() - t0
    t0 = time.perf_counter()
    m.alert(np.array([1, 2]), 0.0)
    first_alert = time.perf_counter() - t0
    for name, first, call in (
        ("driver_step", first_step, lambda f: f(0.1, *x, *m._args)),
        ("driver_alert", first_alert,
         lambda f: f(np.array([3]), 0.1, m._b, m._f, np.empty(1, np.int64))),
    ):
        fresh = numba.njit(cache=False)(getattr(K, name).py_func)
        t0 = time.perf_counter()
        call(fresh)
        out[name] = (time.perf_counter() - t0, first)
    return out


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
    for name, (cold, first) in bench_compile().items():
        print(f"{name:13s}: cold compile {cold:6.2f} s (fresh dispatcher, no cache); "
              f"first call in this process {first:6.3f} s")
    build_control_system(1)  # warm the caches outside the timings
    sk = bench_skfuzzy()
    print(f"scikit-fuzzy compute(), one sample: {sk:9.1f} us")
    for n in (150, 1500):
        floor = bench_numpy_floor(n)
        us = bench_step(n)
        ref = bench_step(n, steps=1000, cls=ReferenceDriverModel)
        us_fcw = bench_step(n, alert_every=1)
        ref_fcw = bench_step(n, steps=1000, cls=ReferenceDriverModel, alert_every=1)
        kernel, alert = bench_parts(n)
        ring = bench_step(n, scene="ring")
        ring_ref = bench_step(n, steps=1000, cls=ReferenceDriverModel, scene="ring")
        print(
            f"DriverModel.step, {n:5d} vehicles: {us:8.2f} us/step, numpy reference "
            f"{ref:8.1f} us/step: {ref / us:5.1f}x faster "
            f"({floor:.1f} us = ten numpy ops on (n,); "
            f"{n * sk / us:8.0f}x faster than per-vehicle compute())"
        )
        print(
            f"   with alert(10 rows) every step: {us_fcw:8.2f} us/step, reference "
            f"{ref_fcw:8.1f} us/step ({ref_fcw / us_fcw:5.1f}x); bare kernel call "
            f"{kernel:6.2f} us, alert() alone {alert:6.2f} us"
        )
        print(
            f"   ring replay (closed-loop inputs, few branches change): {ring:8.2f} us/step, "
            f"reference {ring_ref:8.1f} us/step ({ring_ref / ring:5.1f}x)"
        )


if __name__ == "__main__":
    main()
