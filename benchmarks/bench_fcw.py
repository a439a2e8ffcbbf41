"""Cost of one FCW evaluation (all hosts) for each registered algorithm, and of the per-step
metrics updates: the compiled kernels (the default) against the numpy references, measured in
the same run. Prints microseconds per call and the ratio reference / kernel.

    .venv/bin/python benchmarks/bench_fcw.py [--repeat 7] [--sizes 150 1500] [--compile]
        [--engine camp --duration 300]

``--compile`` also measures each kernel's cold compile time (first call with an empty numba
cache, in a subprocess) against its cached load and its second call.
``--engine NAME`` runs the real engine (SUMO, dil mode, FCW algorithm NAME) twice on the same
scenario, once with the numpy references swapped in and once with the kernels (the default),
prints the FCW + metrics stages' us/step of both, and checks the two runs' warnings, collisions
and statistics are identical.

The "per step" line adds what the engine's ``_observe`` runs every 0.1 s step with FCW on:
one evaluation of the selected algorithm, the episodes, the warning windows, the smoothness
statistics, headway + TTC, and a tenth of the two histogram adds (sampled once a second).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import timeit

import numpy as np

from cosim.fcw import AlertEpisodes, FcwParams, registry
from cosim.fcw.params import WarningRuleParams
from cosim.metrics import HeadwayHistogram, TtcHistogram, WarningLog
from cosim.metrics.kinematics import time_headway, time_headway_reference, ttc, ttc_reference
from cosim.metrics.smoothness import Smoothness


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


def row(label: str, ref: float, fast: float, extra: str = "") -> None:
    print(f"{label:<28}{ref:>10.1f}{fast:>10.2f}{ref / fast:>9.1f}x  {extra}")


def bench(n: int, rng: np.random.Generator, repeat: int) -> None:
    X = states(n, rng)
    print(f"\nn = {n} rows")
    print(f"{'':<28}{'numpy us':>10}{'kernel us':>10}{'speed-up':>10}")
    per_alg = {}
    for name in registry.names():
        fast = registry.evaluator(FcwParams(algorithm=name))
        ref = registry.evaluator(FcwParams(algorithm=name), backend="numpy")
        if not np.array_equal(fast(*X), ref(*X)):
            raise SystemExit(f"{name}: kernel and reference disagree")
        us_r = best_us(lambda f=ref: f(*X), repeat)
        us_k = best_us(lambda f=fast: f(*X), repeat)
        per_alg[name] = (us_r, us_k)
        share = 100.0 * np.count_nonzero(fast(*X)) / n
        row(f"fcw {name}", us_r, us_k, f"alerts {share:4.1f} %")

    gap, v, a, vl, _ = X
    cls = rng.integers(0, 3, n).astype(np.int8)  # the population's dtype
    on = rng.random(n) > 0.02

    # episodes: a realistic alert pattern (a few % of hosts alerting, changing every step)
    def episodes(backend):
        ep = AlertEpisodes(n, 2.0, backend=backend)
        alerts = [rng.random(n) < 0.03 for _ in range(64)]
        state = {"k": 0}

        def call():
            k = state["k"] = state["k"] + 1
            ep.update(0.1 * k, alerts[k & 63])

        return call

    us = [best_us(episodes(b), repeat) for b in ("numpy", "numba")]
    row("episodes.update", *us)

    # warning windows: windows that stay open (t = 1 s, horizon 600 s), as in a busy run
    for k_open in (max(1, n // 50), max(1, n // 10)):
        logs = []
        for b in ("numpy", "numba"):
            log = WarningLog(WarningRuleParams(horizon=600.0), backend=b)
            log.add(0.0, rng.integers(0, n, k_open), "camp", rng.integers(0, 3, k_open),
                    2.0, 1.0, 3.0, 1.0)
            logs.append(log)
        ttc_all = ttc(gap, v, vl)
        none = np.zeros(0, np.int64)
        us = [best_us(lambda lg=lg, x=ttc_all, c=none: lg.update(1.0, x, c), repeat)
              for lg in logs]
        row(f"warnings.update ({k_open} open)", *us)
        if k_open == max(1, n // 50):
            us_warn = us
    empty = WarningLog()
    us_empty = best_us(lambda: empty.update(1.0, gap, np.zeros(0, np.int64)), repeat)
    print(f"{'warnings.update (0 open)':<28}{us_empty:>20.2f}")

    def adder(backend):
        log = WarningLog(backend=backend)
        rows = np.array([17])
        c = cls[rows]
        x = np.array([2.0])
        return lambda: log.add(1.0, rows, "camp", c, x, x, x, x)

    us_add = [best_us(adder(b), repeat) for b in ("numpy", "numba")]
    row("warnings.add (1 warning)", us_add[0], us_add[1],
        "(numpy: same storage, numpy writes)")

    from cosim.fcw.alerts import host_alerts, host_alerts_reference

    hosts = np.flatnonzero(rng.random(n) < 0.9)
    ah = rng.random(hosts.size) < 0.05
    valid = rng.random(hosts.size) < 0.95
    us_ha = [best_us(lambda f=f: f(n, hosts, ah, valid, v, 2.78), repeat)
             for f in (host_alerts_reference, host_alerts)]
    row("host_alerts (engine glue)", *us_ha)

    def masked_ref():
        h, t_ = time_headway_reference(gap, v), ttc_reference(gap, v, vl)
        h[~on] = np.nan
        t_[~on] = np.nan

    us_km = [best_us(masked_ref, repeat),
             best_us(lambda: (time_headway(gap, v, where=on), ttc(gap, v, vl, where=on)),
                     repeat)]
    row("headway+ttc, masked by on", *us_km)

    def smooth(backend):
        s = Smoothness(n, 0.1, backend=backend)
        return lambda: s.add(a, on, cls)

    us_s = [best_us(smooth(b), repeat) for b in ("numpy", "numba")]
    row("smoothness.add", *us_s)

    us_kin = [best_us(lambda: (time_headway_reference(gap, v), ttc_reference(gap, v, vl)),
                      repeat),
              best_us(lambda: (time_headway(gap, v), ttc(gap, v, vl)), repeat)]
    row("time_headway + ttc", *us_kin)

    thw = time_headway(gap, v)
    tt = ttc(gap, v, vl)

    def hists(backend):
        hh, th = HeadwayHistogram(backend=backend), TtcHistogram(backend=backend)

        def call():  # the engine's pattern
            m = on & np.isfinite(thw)
            hh.add(thw[m], cls[m])
            m = on & np.isfinite(tt)
            th.add(tt[m], cls[m])

        return call

    us_h = [best_us(hists(b), repeat) for b in ("numpy", "numba")]
    row("headway + ttc hist add", *us_h, "(once a second)")

    for name in ("camp", "nhtsa-early", "nhtsa"):
        r, k = per_alg[name]
        tot_r = r + us[0] + us_warn[0] + us_s[0] + us_kin[0] + us_h[0] / 10
        tot_k = k + us[1] + us_warn[1] + us_s[1] + us_kin[1] + us_h[1] / 10
        row(f"per step, {name}", tot_r, tot_k, f"({max(1, n // 50)} open windows)")


COLD = r"""
import json, time
import numpy as np
t0 = time.perf_counter()
from cosim.fcw import AlertEpisodes, FcwParams, registry
from cosim.metrics import HeadwayHistogram, WarningLog
from cosim.metrics.kinematics import time_headway, ttc
from cosim.metrics.smoothness import Smoothness
out = {"import": time.perf_counter() - t0}
n = 150
rng = np.random.default_rng(0)
X = [rng.uniform(0, 50, n) for _ in range(5)]
def timed(label, f):
    t0 = time.perf_counter(); f(); t1 = time.perf_counter(); f(); t2 = time.perf_counter()
    out[label] = (t1 - t0, t2 - t1)
for name in ("camp", "nhtsa-early", "nhtsa", "knipling", "honda", "mazda"):
    g = registry.evaluator(FcwParams(algorithm=name))
    timed(name, lambda g=g: g(*X))
ep = AlertEpisodes(n, 2.0)
timed("episodes", lambda: ep.update(0.0, X[0] < 10))
log = WarningLog(); log.add(0.0, [1, 2], "x", 0, 1.0, 1.0, 1.0, 1.0)
timed("warnings", lambda: log.update(0.1, X[0], np.zeros(0, np.int64)))
s = Smoothness(n, 0.1)
cls = np.zeros(n, np.int8); on = np.ones(n, bool)
timed("smoothness", lambda: s.add(X[0], on, cls))
h = HeadwayHistogram()
timed("histogram", lambda: h.add(X[0], np.zeros(n, np.int64)))
timed("headway+ttc", lambda: (time_headway(X[0], X[1]), ttc(X[0], X[1], X[2])))
print(json.dumps(out))
"""


def compile_times() -> None:
    print("\nkernel first call (s): cold = empty numba cache (compile), cached = from the disk "
          "cache; warm second call (us)")
    res = {}
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        for label in ("cold", "cached"):
            p = subprocess.run([sys.executable, "-c", COLD], env=env, capture_output=True,
                               text=True, check=True)
            res[label] = json.loads(p.stdout.strip().splitlines()[-1])
    print(f"{'import cosim.fcw + metrics':<28}{res['cold']['import']:>8.2f}"
          f"{res['cached']['import']:>8.2f}")
    for key in res["cold"]:
        if key == "import":
            continue
        c, w = res["cold"][key]
        cc, _ = res["cached"][key]
        print(f"{key:<28}{c:>8.2f}{cc:>8.3f}{w * 1e6:>10.1f}")


def engine_run(algorithm: str, duration: float, backend: str, sets: list[str]):
    """One dil run with FCW ``algorithm``; FCW + metrics with ``backend``. (stages, results)."""
    import time
    from collections import defaultdict

    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from bench_modes import cosim_scenario

    import cosim.metrics as cm
    from cosim.engine import Engine
    from cosim.metrics import kinematics

    sc = cosim_scenario(f"dil+{algorithm}", duration, sets)
    eng = Engine(sc, progress=False)
    n = eng.pop.n
    if backend == "numpy":
        # the FCW stage's staged path with the numpy references (cosim.fcw.stage)
        eng.fcw.algorithm = registry.evaluator(sc.fcw, backend="numpy")
        eng.fcw.episodes = AlertEpisodes(n, sc.fcw.holdoff, backend="numpy")
        eng.warnings = eng.fcw.warnings = WarningLog(sc.fcw.warning_rule, backend="numpy")
        eng.fcw.fused = False
        eng.fcw.bind()
        eng.thw_hist = HeadwayHistogram(backend="numpy")
        eng.ttc_hist = TtcHistogram(backend="numpy")
        eng.smooth = Smoothness(n, sc.step_length, backend="numpy")
    acc: dict[str, float] = defaultdict(float)

    def timed(fn, label):
        def f(*a, **kw):
            t0 = time.perf_counter()
            try:
                return fn(*a, **kw)
            finally:
                acc[label] += time.perf_counter() - t0
        return f

    kin = {"time_headway": kinematics.time_headway, "ttc": kinematics.ttc}
    if backend == "numpy":
        kin = {"time_headway": kinematics.time_headway_reference,
               "ttc": kinematics.ttc_reference}
    saved = {k: getattr(cm, k) for k in kin}
    for k, fn in kin.items():
        setattr(cm, k, timed(fn, "time_headway + ttc"))
    eng.fcw.algorithm = timed(eng.fcw.algorithm, "fcw algorithm")
    for obj, name, label in ((eng.fcw.episodes, "update", "episodes.update"),
                             (eng.warnings, "update", "warnings.update"),
                             (eng.warnings, "add", "warnings.add"),
                             (eng.thw_hist, "add", "histograms add"),
                             (eng.ttc_hist, "add", "histograms add"),
                             (eng.smooth, "add", "smoothness.add"),
                             (eng, "_observe", "_observe (all, incl. radio)")):
        setattr(obj, name, timed(getattr(obj, name), label))
    t0 = time.perf_counter()
    try:
        res = eng.run()
    finally:
        for k, fn in saved.items():
            setattr(cm, k, fn)
    wall = time.perf_counter() - t0
    steps = eng.steps_done
    return {k: v / steps * 1e6 for k, v in acc.items()}, res, wall / steps * 1e6


def engine_compare(algorithm: str, duration: float, sets: list[str]) -> None:
    import pandas as pd

    engine_run(algorithm, 5.0, "numba", sets)  # warm the caches / compile
    st_r, res_r, tot_r = engine_run(algorithm, duration, "numpy", sets)
    st_k, res_k, tot_k = engine_run(algorithm, duration, "numba", sets)
    print(f"\nengine, dil + {algorithm}, {duration:.0f} s, {res_k.summary['vehicles']} vehicles: "
          f"us/step (numpy references -> kernels)")
    pieces = 0.0, 0.0
    for label in st_r:
        r, k = st_r[label], st_k.get(label, float("nan"))
        if not label.startswith("_observe"):
            pieces = pieces[0] + r, pieces[1] + k
        row(label, r, k)
    row("FCW + metrics pieces", *pieces)
    row("whole step", tot_r, tot_k)
    pd.testing.assert_frame_equal(res_r.warnings, res_k.warnings)
    pd.testing.assert_frame_equal(res_r.collisions, res_k.collisions)
    for key in ("headway_histogram", "ttc_histogram", "kinematics", "warnings",
                "warnings_positive", "collisions"):
        if res_r.summary.get(key) != res_k.summary.get(key):
            raise SystemExit(f"engine runs differ in summary[{key!r}]")
    print(f"identical results: {len(res_k.warnings)} warnings, {len(res_k.collisions)} "
          "collisions, histograms and kinematics statistics equal")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--sizes", type=int, nargs="+", default=[150, 1500])
    ap.add_argument("--compile", action="store_true", help="also measure cold compile times")
    ap.add_argument("--engine", metavar="ALGORITHM", help="also time a real dil run")
    ap.add_argument("--duration", type=float, default=300.0)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = ap.parse_args()
    rng = np.random.default_rng(1)
    for n in args.sizes:
        bench(n, rng, args.repeat)
    if args.compile:
        compile_times()
    if args.engine:
        engine_compare(args.engine, args.duration, args.set)


if __name__ == "__main__":
    main()
