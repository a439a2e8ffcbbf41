"""Build the signalised urban grid: netgenerate -> urban_grid.net.xml.

A 5 x 5 grid of junctions 200 m apart (an 800 m x 800 m district), two lanes per direction,
50 km/h, left turns from the left lane. The 21 junctions with three or four arms are controlled
by fixed-time traffic lights (netconvert's default static programme: two phases of 42 s green
and 3 s yellow, a 90 s cycle, all offsets 0; left turns are permissive, yielding to oncoming
traffic); the four corners are plain priority bends. No U-turns, no
dead ends: a random-walk route can always go on, so every vehicle keeps circulating.

What the network is for: red lights, queues at stop lines, left turns that yield to oncoming
traffic and right-of-way conflicts inside junctions (the dil driver does not perceive them yet,
issue 15; SUMO's own model does in cfm mode).

Run:  python sumo_nets/urban_grid/build.py [OUT_DIR]   (netgenerate from the eclipse-sumo wheel)
writes cosim/data/nets/urban_grid/urban_grid.net.xml (the package data cosim ships), or OUT_DIR.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
NET_DIR = HERE.parents[1] / "cosim" / "data" / "nets" / "urban_grid"  # what cosim ships
JUNCTIONS = 5  # per direction
BLOCK = 200.0  # m between junctions
LANES = 2  # per direction
SPEED_LIMIT = 13.89  # m/s = 50 km/h, the urban limit in most of Europe


def junction_ids() -> tuple[list[str], list[str]]:
    """netgenerate's grid names a junction by column letter and row number (A0 .. E4):
    (signalised: three or four arms, corners: two)."""
    cols = [chr(ord("A") + i) for i in range(JUNCTIONS)]
    ids = [f"{c}{r}" for c in cols for r in range(JUNCTIONS)]
    corner = {f"{c}{r}" for c in (cols[0], cols[-1]) for r in (0, JUNCTIONS - 1)}
    return [j for j in ids if j not in corner], sorted(corner)


def main(out_dir: Path = NET_DIR) -> int:
    """Write the network into ``out_dir`` (default: cosim's package data, :data:`NET_DIR`)."""
    import sumo  # the eclipse-sumo wheel

    netgenerate = Path(sumo.SUMO_HOME) / "bin" / "netgenerate"
    signalised, _ = junction_ids()
    cmd = [
        str(netgenerate),
        "--grid", "true",
        "--grid.number", str(JUNCTIONS),
        "--grid.length", f"{BLOCK:g}",
        "--default.lanenumber", str(LANES),
        "--default.lanewidth", "3.2",
        "--default.speed", f"{SPEED_LIMIT}",
        "--default-junction-type", "priority",
        "--tls.set", ",".join(signalised),
        "--tls.default-type", "static",
        "--no-turnarounds", "true",
        "--offset.disable-normalization", "true",
        "--output-file", str(Path(out_dir) / "urban_grid.net.xml"),
    ]
    return subprocess.call(cmd)


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1]) if len(sys.argv) > 1 else NET_DIR))
