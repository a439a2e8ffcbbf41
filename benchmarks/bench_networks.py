"""dil against cfm on networks with traffic lights, junctions and lane ends (issue 15).

    python benchmarks/bench_networks.py [--duration 300] [--repeat 3] [--vehicles 100]
        [--nets grid6,rilsa1,urban_grid,motorway_ramp]

Per network, in the same invocation and interleaved: plain SUMO, cosim in cfm mode, cosim in
dil mode (the driver perceiving the road), and dil with ``driver.road_perception = false`` (the
road perception's own cost). Distraction off, no FCW. The target: dil within 1.5x of cfm on
grid6 and RiLSA1. The table shows the minimum over the repeats (the runs are deterministic:
noise only adds time) and the ratios; these machines are shared, only ratios mean something.

Two ratios: of whole runs (wall clock, set-up included: the network's tables, SUMO's start,
numba's cache loads) and of the loop alone (``loop``: CPU time of the process over the steps
after the first 10 % of the run, the fleet inserted and every kernel loaded; the steady state,
the stricter of the two since the set-up costs both modes alike).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

from bench_modes import base_scenario, cosim_mode, mode_scenario, plain_sumo  # noqa: E402

from cosim.engine import Engine  # noqa: E402


def loop_time(sc, mode: str) -> float:
    """CPU s per step of ``sc`` in ``mode`` over the steps after the first 10 % of the run."""
    import time

    eng = Engine(mode_scenario(sc, mode), progress=False)
    eng.start()
    try:
        eng.advance(0.1 * sc.duration)
        k0 = eng.steps_done
        t0 = time.process_time()
        eng.advance(sc.duration)
        return (time.process_time() - t0) / max(1, eng.steps_done - k0)
    finally:
        eng.close()


def wheel_nets() -> dict[str, str]:
    """The networks of issue 15: four that ship with SUMO (``sumo:`` paths) and cosim's two."""
    return {"grid6": "sumo:game/grid6/grid6.net.xml", "highway": "sumo:game/highway/highway.net.xml",
            "ramp": "sumo:game/ramp/ramp.net.xml",
            "rilsa1": "sumo:sumolib/scenario/scenarios/RealWorld/RiLSA_example1/rilsa1.net.xml",
            "urban_grid": "urban_grid", "motorway_ramp": "motorway_ramp"}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=300.0)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--vehicles", type=int, default=100)
    ap.add_argument("--nets", default="grid6,rilsa1,urban_grid,motorway_ramp")
    args = ap.parse_args()
    nets = wheel_nets()
    print(f"{args.vehicles} vehicles, {args.duration:.0f} s simulated, min of {args.repeat}")
    print(f"{'network':<14} {'plain us/step':>14} {'cfm':>7} {'dil':>7} {'dil no road':>12} "
          f"{'dil/cfm':>8} {'loop cfm us':>12} {'loop dil us':>12} {'loop dil/cfm':>13}")
    for name in args.nets.split(","):
        sets = [f'network.net="{nets[name]}"', f"fleet.vehicles={args.vehicles}",
                "driver.distracted_fraction=0.0", "population.exact_counts=[]"]
        sc = base_scenario(args.duration, sets)
        sc_off = base_scenario(args.duration, [*sets, "driver.road_perception=false"])
        t = {"plain": [], "cfm": [], "dil": [], "off": [], "lcfm": [], "ldil": []}
        for _ in range(args.repeat):
            t["plain"].append(plain_sumo(sc))
            t["cfm"].append(cosim_mode(sc, "cfm"))
            t["dil"].append(cosim_mode(sc, "dil"))
            t["off"].append(cosim_mode(sc_off, "dil"))
            t["lcfm"].append(loop_time(sc, "cfm"))
            t["ldil"].append(loop_time(sc, "dil"))
        m = {k: min(v) for k, v in t.items()}
        steps = round(args.duration / sc.step_length)
        print(f"{name:<14} {m['plain'] / steps * 1e6:14.0f} {m['cfm'] / m['plain']:7.2f} "
              f"{m['dil'] / m['plain']:7.2f} {m['off'] / m['plain']:12.2f} "
              f"{m['dil'] / m['cfm']:8.2f} {m['lcfm'] * 1e6:12.0f} {m['ldil'] * 1e6:12.0f} "
              f"{m['ldil'] / m['lcfm']:13.2f}", flush=True)


if __name__ == "__main__":
    main()
