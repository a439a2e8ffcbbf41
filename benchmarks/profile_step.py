"""Where a cosim step's time goes: per-component microseconds per step, for one mode.

    python benchmarks/profile_step.py [--mode dil] [--duration 300] [--set KEY=VALUE ...]

Wraps the engine's and the bridge's stage methods with timers (the wrappers cost ~0.3 us a
call) and prints microseconds per step for each, next to the whole run's microseconds per step.
The first call of each stage (numba's start-up and kernel cache loads, ~0.5 s a process) is
reported apart.
Plain SUMO's step is measured in the same invocation for the ratio. In dil mode the engine runs
its fused kernel (read -> dil_step -> send); ``--staged`` times the stages one by one instead
(pull, driver.step, dynamics.step, push; bridge.read and send are then inside pull and push).
"""

from __future__ import annotations

import argparse
import time
from collections import defaultdict

from bench_modes import cosim_scenario, plain_sumo

from cosim.engine import Engine


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--mode", default="dil", help="cfm, dil, dil+radio, dil+camp, ...")
    ap.add_argument("--duration", type=float, default=300.0)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--staged", action="store_true",
                    help="dil: run the stages one by one (not the fused dil_step kernel)")
    args = ap.parse_args()
    sc = cosim_scenario(args.mode, args.duration, args.set)
    n_steps = int(round(sc.duration / sc.step_length))
    plain = plain_sumo(sc) / n_steps * 1e6

    eng = Engine(sc, progress=False)
    acc: dict[str, float] = defaultdict(float)
    first: dict[str, float] = {}

    def wrap(obj, name: str, label: str) -> None:
        fn = getattr(obj, name)

        def timed(*a, **kw):
            t0 = time.perf_counter()
            try:
                return fn(*a, **kw)
            finally:
                dt = time.perf_counter() - t0
                if label in first:
                    acc[label] += dt
                else:  # the first call loads (or compiles) numba kernels: reported apart
                    first[label] = dt

        setattr(obj, name, timed)

    b = eng.bridge
    wrap(b, "step", "SUMO step + collisions")
    if args.staged:
        eng.fused = False
    wrap(b, "pull", "bridge.pull")
    wrap(b, "push", "bridge.push")
    wrap(b, "read", "bridge.read (libsumo getters)")
    wrap(b, "send", "bridge.send (libsumo setSpeed)")
    wrap(b, "pose", "bridge.pose")
    if eng.sc.mode == "dil":
        wrap(eng.driver, "step", "driver.step")
        wrap(eng, "_dyn_step", "dynamics.step")
        wrap(eng, "_dil_step", "fused dil_step kernel")
        wrap(eng.driver, "prepare", "driver.prepare")
        if eng.road is not None:
            wrap(eng.road, "read_signals", "road.read_signals")
    wrap(eng, "observe", "observe (stats, radio truth, FCW)")
    if eng.radio is not None:
        wrap(eng.radio, "_batch", "radio batch (in env.step)")
        wrap(eng.radio, "set_truth_curvature", "radio.set_truth_curvature")
        wrap(eng.radio, "estimate", "radio.estimate")
    if args.staged:
        eng.fused = False
    if eng.fcw_on:
        import cosim.fcw.stage as stage_module

        wrap(eng.fcw, "evaluate", "FCW stage (all of it)")
        wrap(stage_module, "fcw_prepare", "  fcw_prepare (V2V tracks, ranges)")
        wrap(stage_module, "fcw_finish", "  fcw_finish (alerts, episodes)")
        wrap(eng.warnings, "add", "  warnings.add")
        wrap(eng.fcw, "algorithm", "fcw algorithm")
        wrap(eng.fcw.episodes, "update", "warning episodes")
        if eng.fcw.driver is not None:
            wrap(eng.driver, "accept_alerts", "driver alerts")
    wrap(eng.warnings, "update", "warning near-crash tracking")
    wrap(eng.thw_hist, "add", "headway histogram")
    wrap(eng.ttc_hist, "add", "ttc histogram")
    if eng.smooth is not None:
        wrap(eng.smooth, "add", "smoothness")
    wrap(eng.aftermath, "update", "aftermath.update")
    t0 = time.perf_counter()
    eng.run()
    total = (time.perf_counter() - t0) / n_steps * 1e6
    once = sum(first.values())
    steady = total - once / n_steps * 1e6
    print(f"{args.mode}: {total:.0f} us/step = {total / plain:.2f}x plain SUMO "
          f"({plain:.0f} us/step); first calls {once:.2f} s (numba start-up, cache loads); "
          f"without them {steady:.0f} us/step = {steady / plain:.2f}x")
    for label, s in sorted(acc.items(), key=lambda kv: -kv[1]):
        print(f"  {label:36s} {s / n_steps * 1e6:7.1f} us/step   first call "
              f"{first[label] * 1e3:7.1f} ms")


if __name__ == "__main__":
    main()
