"""``cosim run --gui [--realtime F] [--no-xvfb]`` and ``cosim snapshot --at T --out FILE.png``.

``add_parsers(sub)`` (called by :mod:`cosim.cli.app` after it made the ``run`` parser) adds the
GUI options to ``run`` and registers ``snapshot``.
"""

from __future__ import annotations

import argparse
import sys

from cosim.cli.options import add_run_options, overrides_from_args
from cosim.cli.runs import run_and_report
from cosim.config import ConfigError


def _add_gui_options(p: argparse.ArgumentParser, realtime_default: float) -> None:
    p.add_argument("--realtime", type=float, default=realtime_default, metavar="FACTOR",
                   help=f"x real time in sumo-gui (default {realtime_default:g}; 0 = as fast as possible)")
    p.add_argument("--no-xvfb", action="store_true",
                   help="with no $DISPLAY, fail instead of starting a private Xvfb")


def add_parsers(sub) -> None:
    run = sub.choices.get("run")
    if run is not None:
        run.add_argument("--gui", action="store_true",
                         help="show the run live in sumo-gui (TraCI; same results)")
        _add_gui_options(run, 1.0)
        plain = run.get_default("func")
        run.set_defaults(func=lambda args: cmd_run_gui(args) if args.gui else plain(args))
    p = sub.add_parser("snapshot", help="run to time T and save a sumo-gui screenshot (PNG)")
    add_run_options(p)
    p.add_argument("--at", type=float, required=True, metavar="T", help="simulated time, s")
    p.add_argument("--out", required=True, metavar="FILE.png", help="the screenshot")
    p.add_argument("--window", default="900,900", metavar="W,H", help="window size, px")
    _add_gui_options(p, 0.0)
    p.set_defaults(func=cmd_snapshot)


def _options(args: argparse.Namespace, window=(900, 900)):
    from cosim.gui.view import GuiOptions

    return GuiOptions(realtime=args.realtime, allow_xvfb=not args.no_xvfb, window=window)


def cmd_run_gui(args: argparse.Namespace) -> int:
    from cosim.gui.display import DisplayError
    from cosim.gui.view import run_gui

    try:
        return run_and_report(args, lambda sc, out: run_gui(sc, out_dir=out,
                                                       progress=not args.quiet,
                                                       options=_options(args)))
    except DisplayError as err:
        print(f"cosim: error: {err}", file=sys.stderr)
        return 2


def cmd_snapshot(args: argparse.Namespace) -> int:
    from cosim.engine import RunIncomplete
    from cosim.gui.display import DisplayError
    from cosim.gui.view import snapshot
    from cosim.scenario import load_scenario

    try:
        w, h = (int(x) for x in args.window.split(","))
    except ValueError:
        raise ConfigError("--window", args.window, "W,H in pixels") from None
    sc = load_scenario(args.scenario, overrides_from_args(args))
    try:
        path = snapshot(sc, args.at, args.out, options=_options(args, (w, h)))
    except DisplayError as err:
        print(f"cosim: error: {err}", file=sys.stderr)
        return 2
    except (RunIncomplete, RuntimeError) as err:
        print(f"cosim: snapshot failed: {err}", file=sys.stderr)
        return 3
    print(f"snapshot at t = {args.at:g} s: {path}")
    return 0
