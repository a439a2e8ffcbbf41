"""Cost of one vehicle-dynamics step (cosim.dynamics.step) per SUMO step of 0.1 s.

Prints microseconds per call of the compiled step (numba kernel + Python wrapper, in place,
``out=state``: the engine's call) against the numpy reference ``step_reference`` measured in the
same run, for 150, 1,500 and 15,000 vehicles, with two pedal feeds: "smooth" (a random walk, as
the driver model produces: gears and pedal signs change rarely) and "random" (every pedal drawn
anew each step: the branch predictor's worst case); plus the kernel called directly (no wrapper),
1 and 4 sub-steps, and a baseline (one ``np.multiply`` over n floats). Then the compile cost of
the kernel: cold (empty numba cache, in a subprocess) and warm start (cache on disk).
Target: at most 5 us per call for 150 vehicles, wrapper included.

    .venv/bin/python benchmarks/bench_dynamics.py [--repeat 7] [--no-compile]

``--jerk [SECONDS]`` instead runs the engine (dil, distraction off, 150 vehicles on the ring) and
attributes every large |jerk| sample (> 1 m/s^3) to gear shifts, pedal sign changes, launch from
rest or brake/throttle pedal motion, per time window (what drives the kinematics statistics).
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import tempfile
import textwrap
import timeit

import numpy as np

from cosim.dynamics import VehicleParams, init_state, step
from cosim.dynamics._kernels import step_kernel
from cosim.dynamics.longitudinal import _kernel_tables, step_reference

DT = 0.1
SIZES = (150, 1_500, 15_000)


def best_us(fn, repeat: int) -> float:
    t = timeit.Timer(fn)
    number, _ = t.autorange()
    return min(t.repeat(repeat=repeat, number=number)) / number * 1e6


def pedal_feed(rng, n: int, kind: str) -> np.ndarray:
    """(64, n) pedals, cycled through by the benchmark."""
    if kind == "random":
        ped = rng.uniform(-1.0, 1.0, (64, n))
        ped[:, rng.random(n) < 0.2] = 0.0
        return ped
    walk = np.cumsum(rng.normal(0.0, 0.01, (64, n)), axis=0) + rng.uniform(-0.3, 0.5, n)
    return np.clip(walk, -1.0, 1.0)


def bench_feed(n: int, kind: str, params: VehicleParams, repeat: int, rng) -> dict[str, float]:
    """Times of one pedal feed ("smooth" or "random") at n vehicles."""
    pedals = pedal_feed(rng, n, kind)
    state = init_state(n, rng.uniform(0.0, 35.0, n), params)
    kt = _kernel_tables(params)
    k = [0]

    def next_pedal() -> np.ndarray:
        k[0] = (k[0] + 1) & 63
        return pedals[k[0]]

    out = {
        "feed": best_us(next_pedal, repeat),  # the benchmark's own pedal feed
        "kernel": best_us(lambda: step(state, next_pedal(), DT, params, out=state), repeat),
        "ref": best_us(lambda: step_reference(state, next_pedal(), DT, params, out=state), repeat),
    }
    if kind == "smooth":
        work = np.empty((5, n))
        out["direct"] = best_us(lambda: step_kernel(
            state.speed, state.accel, state.gear, state.rpm, next_pedal(), DT / 2, 2, kt.level,
            kt.gtab, kt.ttab, kt.btab, kt.coef, work), repeat)
        out["sub1"] = best_us(lambda: step(state, next_pedal(), DT, params, substeps=1,
                                           out=state), repeat)
        out["sub4"] = best_us(lambda: step(state, next_pedal(), DT, params, substeps=4,
                                           out=state), repeat)
    return out


def bench(n: int, params: VehicleParams, repeat: int) -> dict[str, float]:
    rng = np.random.default_rng(n)
    a = rng.random(n)
    o = np.empty(n)
    out = {"base": best_us(lambda: np.multiply(a, a, out=o), repeat)}
    for kind in ("smooth", "random"):
        out.update({f"{kind}_{k}": v for k, v in bench_feed(n, kind, params, repeat, rng).items()})
    return out


_COMPILE_PROBE = textwrap.dedent("""
    import time
    t0 = time.perf_counter()
    import numpy as np
    from cosim.dynamics import VehicleParams, init_state, step
    t1 = time.perf_counter()
    p = VehicleParams(); s = init_state(150, 10.0, p); ped = np.zeros(150)
    t2 = time.perf_counter()
    step(s, ped, 0.1, p, out=s)
    t3 = time.perf_counter()
    step(s, ped, 0.1, p, out=s)
    t4 = time.perf_counter()
    print(t1 - t0, t3 - t2, t4 - t3)
""")


def compile_times() -> tuple[list[float], list[float]]:
    """(import s, first call s, second call s) with an empty cache, then with the cache filled."""
    with tempfile.TemporaryDirectory(prefix="numba-cache-") as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        runs = []
        for _ in range(2):
            res = subprocess.run([sys.executable, "-c", _COMPILE_PROBE], env=env, check=True,
                                 capture_output=True, text=True)
            runs.append([float(x) for x in res.stdout.split()])
    return runs[0], runs[1]


def main_speed(args) -> None:
    params = VehicleParams()
    default_sub = max(1, math.ceil(DT / params.max_substep - 1e-9))
    res = {n: bench(n, params, args.repeat) for n in SIZES}
    print(f"cosim.dynamics.step (numba kernel) vs step_reference (numpy), dt = {DT} s, default "
          f"{default_sub} sub-steps, in place; best of {args.repeat} repeats, us per call")
    print(f"{'vehicles':>9}{'pedals':>8}{'kernel':>9}{'numpy':>9}{'ratio':>7}{'direct':>8}"
          f"{'1 sub':>8}{'4 sub':>8}{'ns/veh':>8}{'base':>7}")
    for n in SIZES:
        r = res[n]
        for kind in ("smooth", "random"):
            extra = (f"{r['smooth_direct']:>8.2f}{r['smooth_sub1']:>8.2f}{r['smooth_sub4']:>8.2f}" if kind == "smooth"
                     else " " * 24)
            print(f"{n:>9,}{kind:>8}{r[kind + '_kernel']:>9.2f}{r[kind + '_ref']:>9.1f}"
                  f"{r[kind + '_ref'] / r[kind + '_kernel']:>7.1f}{extra}"
                  f"{r[kind + '_kernel'] / n * 1e3:>8.1f}{r['base']:>7.2f}")
    r0 = res[SIZES[0]]
    worst = max(r0["smooth_kernel"], r0["random_kernel"])
    print(f"\n150 vehicles: {r0['smooth_kernel']:.2f} us (smooth pedals), {r0['random_kernel']:.2f} us"
          f" (random pedals), {'meets' if worst <= 5.0 else 'MISSES'} the 5 us target; the "
          f"benchmark's pedal feed costs {r0['smooth_feed']:.2f} us of it; 'direct' = the kernel "
          f"without the wrapper (Python overhead = kernel - direct).")
    if not args.no_compile:
        cold, warm = compile_times()
        print(f"compile: cold (empty cache) import {cold[0]:.2f} s + first call {cold[1]:.2f} s; "
              f"warm start (cache on disk) import {warm[0]:.2f} s + first call {warm[1]:.3f} s; "
              f"the next call {warm[2] * 1e6:.0f} us")


# ----------------------------------------------------------------------------- jerk attribution
def record_run(duration: float):
    """Run the engine (dil) and record pedal, speed, gear and acceleration of every row."""
    from cosim.engine import Engine
    from cosim.scenario import load_scenario

    sc = load_scenario(overrides={"duration": duration, "mode": "dil",
                                  "driver.distracted_fraction": 0.0})
    eng = Engine(sc)
    rec: dict[str, list] = {k: [] for k in ("v0", "p", "gear", "a", "on")}
    inner = eng._dyn_step

    def wrapped(dyn, pedal, dt, params, out=None, **kw):
        rec["v0"].append(dyn.speed.copy())
        rec["p"].append(np.array(pedal, dtype=float))
        res = inner(dyn, pedal, dt, params, out=out, **kw)
        rec["gear"].append(res.gear.copy())
        rec["a"].append(res.accel.copy())
        st = eng.bridge.state
        rec["on"].append(st.active & ~st.wrecked)
        return res

    eng._dyn_step = wrapped
    res = eng.run()
    return eng, res, {k: np.array(v) for k, v in rec.items()}


def attribute_jerk(r: dict[str, np.ndarray], params: VehicleParams, dt: float = DT,
                   windows=((0, 60), (60, 120), (120, None), (0, None))) -> None:
    from cosim.dynamics import acceleration

    a, p, v0, g, on = r["a"], r["p"], r["v0"], r["gear"], r["on"]
    steps = len(a)
    j = np.diff(a, axis=0) / dt  # jerk between step k-1 and k, at index k-1
    ok = on[1:] & on[:-1]
    t = np.arange(1, steps) * dt
    # the jerk of a shift step split into the gear's and the pedal's share, at the step's start
    kk, rows = np.nonzero(ok)
    kk = kk + 1
    v = v0[kk, rows]
    a_new = acceleration(v, g[kk, rows], p[kk, rows], params)
    a_oldgear = acceleration(v, g[kk - 1, rows], p[kk, rows], params)
    a_old = acceleration(v, g[kk - 1, rows], p[kk - 1, rows], params)
    gear_j = np.zeros_like(j)
    ped_j = np.zeros_like(j)
    gear_j[kk - 1, rows] = (a_new - a_oldgear) / dt
    ped_j[kk - 1, rows] = (a_oldgear - a_old) / dt
    shift = g[1:] != g[:-1]
    recent = shift.copy()  # a shift in this step or in the second before
    for d in range(1, int(round(1.0 / dt))):
        recent[d:] |= shift[:-d]
    sgn = np.sign(p)
    psign = sgn[1:] != sgn[:-1]
    launch = v0[1:] < 3.0
    brake = (p[1:] < 0) & (p[:-1] < 0)
    thr = (p[1:] > 0) & (p[:-1] > 0)
    print(f"{'window':>10}{'samples':>9}{'p95':>7}{'p99':>7}{'p99.9':>7}{'>1':>7}"
          f"{'j2 gear':>8}{'j2 ped':>8} | |jerk| > 1 m/s^3 by first matching cause")
    for lo, hi in windows:
        hi_t = t[-1] + dt if hi is None else hi
        w = ok & ((t >= lo) & (t < hi_t))[:, None]
        if not w.any():
            continue
        big = w & (np.abs(j) > 1.0)
        q = np.quantile(np.abs(j[w]), [0.95, 0.99, 0.999])
        j2 = (j[w] ** 2).sum()
        rest = big.copy()
        parts = []
        for name, m in (("shift step", shift & (np.abs(gear_j) > 0.5 * np.abs(j))),
                        ("<1 s after shift", recent), ("pedal sign", psign), ("launch", launch),
                        ("brake moving", brake), ("throttle moving", thr)):
            hit = rest & m
            parts.append(f"{name} {hit.sum()}")
            rest &= ~m
        parts.append(f"other {rest.sum()}")
        label = f"{lo}-{'end' if hi is None else hi}s"
        print(f"{label:>10}{w.sum():>9}{q[0]:>7.3f}{q[1]:>7.3f}{q[2]:>7.2f}{big.sum():>7}"
              f"{(gear_j[w] ** 2).sum() / j2:>8.3f}{(ped_j[w] ** 2).sum() / j2:>8.3f} | "
              + ", ".join(parts))
    w = ok & shift
    print(f"gear shifts: {w.sum()} ({(w & (g[1:] > g[:-1])).sum()} up); |jerk| at the shift "
          f"step median {np.median(np.abs(j[w])):.2f}, p90 {np.quantile(np.abs(j[w]), 0.9):.2f} "
          f"m/s^3")
    print("j2 gear / j2 ped: shares of sum(jerk^2) explained by the gear change alone and by the "
          "pedal change alone (at the step's start speed)")


def main_jerk(args) -> None:
    eng, res, r = record_run(args.jerk)
    kin = res.summary["kinematics"]["all"]
    print(f"engine statistics over {args.jerk:g} s: jerk p95 {kin['p95_abs_jerk']:.3f}, "
          f"p99 {kin['p99_abs_jerk']:.3f}, p99.9 {kin['p999_abs_jerk']:.3f}, rms "
          f"{kin['rms_jerk']:.3f} m/s^3")
    attribute_jerk(r, eng.sc.vehicle, eng.sc.step_length)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--no-compile", action="store_true", help="skip the compile-time probe")
    ap.add_argument("--jerk", type=float, nargs="?", const=300.0, default=None, metavar="SECONDS",
                    help="attribute the large jerk samples of a dil run instead")
    args = ap.parse_args()
    if args.jerk is not None:
        main_jerk(args)
    else:
        main_speed(args)


if __name__ == "__main__":
    main()
