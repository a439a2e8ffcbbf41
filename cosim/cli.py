"""The ``cosim`` command line. Bad input -> one line on stderr naming the field, exit code 2."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from cosim.config import ConfigError

EXIT_BAD_INPUT = 2
EXIT_INCOMPLETE = 3


def _add_run_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", nargs="?", help="scenario TOML (default: the paper's study)")
    p.add_argument("--mode", choices=["dil", "cfm"], help="driver in the loop or SUMO's IDM")
    p.add_argument("--duration", type=float, help="simulated seconds")
    p.add_argument("--vehicles", type=int, help="fleet size")
    p.add_argument("--net", help="a SUMO .net.xml (or a shipped network name)")
    p.add_argument("--seed", type=int, help="random seed (SUMO's and cosim's)")
    p.add_argument("--fcw", help="FCW algorithm: none, camp, nhtsa-early, ...")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="any scenario field, e.g. --set radio.per=0.5 (TOML value syntax)")


def overrides_from_args(args: argparse.Namespace) -> dict[str, Any]:
    import tomllib

    ov: dict[str, Any] = {}
    for key, name in (("mode", "mode"), ("duration", "duration"), ("fleet.vehicles", "vehicles"),
                      ("network.net", "net"), ("seed", "seed"), ("fcw.algorithm", "fcw")):
        value = getattr(args, name, None)
        if value is not None:
            ov[key] = value
    if "fleet.vehicles" in ov:
        # exact class counts belong to a fleet size: a different size samples the classes freely
        ov.setdefault("population.exact_counts", [])
    for item in getattr(args, "set", []) or []:
        if "=" not in item:
            raise ConfigError("--set", item, "must be KEY=VALUE")
        key, raw = item.split("=", 1)
        try:
            value = tomllib.loads(f"v = {raw}")["v"]
        except tomllib.TOMLDecodeError:
            value = raw
        ov[key.strip()] = value
    return ov


def cmd_run(args: argparse.Namespace) -> int:
    from cosim.engine import run

    return run_and_report(args, lambda sc: run(sc, out_dir=args.out, progress=not args.quiet))


def run_and_report(args: argparse.Namespace, run_fn) -> int:
    """Load the scenario from ``args``, run it with ``run_fn(scenario) -> Results``, print the
    summary (and the study table); a stopped run keeps its partial results (exit code 3)."""
    from cosim.engine import RunIncomplete
    from cosim.scenario import load_scenario

    sc = load_scenario(args.scenario, overrides_from_args(args))
    try:
        res = run_fn(sc)
    except RunIncomplete as inc:
        print(f"cosim: run incomplete ({inc.cause!r}); partial results in {args.out}",
              file=sys.stderr)
        _print_summary(inc.results.summary, args.out)
        return EXIT_INCOMPLETE
    _print_summary(res.summary, args.out)
    if res.summary.get("table"):
        print(res.summary["table"])
    return 0


def _print_summary(s: dict[str, Any], out: str) -> None:
    rtf = s.get("real_time_factor")
    print(f"mode {s['mode']}: {s['vehicles']} vehicles, {s['simulated_time_s']:.1f} s simulated "
          f"in {s['wall_time_s']:.2f} s wall ({rtf}x real time); collisions: {s['collisions']} "
          f"{json.dumps(s['collisions_by_class'])}; outputs in {out}")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="cosim", description=__doc__)
    parser.add_argument("--plugin", action="append", default=[], metavar="FILE.py|MODULE",
                        help="import this first (e.g. a module that registers an FCW algorithm)")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("run", help="run one scenario")
    _add_run_options(p)
    p.add_argument("--out", default="runs/latest", help="output directory (default runs/latest)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_run)
    _optional_commands(sub)
    return parser


def cmd_plot(args: argparse.Namespace) -> int:
    """``cosim plot kinematics``: one driver in free flow, following and emergency braking,
    driver in the loop against pure CFM with the same parameters (speed, acceleration, pedal)."""
    from pathlib import Path

    from cosim.experiments.kinematics import kinematic_responses
    from cosim.report.figures import kinematic_response
    from cosim.scenario import load_scenario

    sc = load_scenario(args.scenario, overrides_from_args(args))
    out = Path(args.out)
    traces = kinematic_responses(sc, out / "traces", force=args.force)
    png = out / "kinematic_response.png"
    kinematic_response(traces, png)
    traces.to_csv(out / "kinematic_response.csv", index=False)
    print(f"wrote {png} and {out / 'kinematic_response.csv'}")
    return 0


def _optional_commands(sub) -> None:
    """Sub-commands owned by other packages register themselves here."""
    p = sub.add_parser("plot", help="figures: 'kinematics' = one driver, dil against cfm")
    p.add_argument("what", choices=["kinematics"])
    _add_run_options(p)
    p.add_argument("--out", default="runs/kinematics", help="output directory")
    p.add_argument("--force", action="store_true", help="recompute cached traces")
    p.set_defaults(func=cmd_plot)
    from cosim.experiments.cli import add_parsers as add_experiments
    from cosim.gui.cli import add_parsers as add_gui
    from cosim.ngsim.cli import add_parser as add_ngsim

    add_experiments(sub)
    add_ngsim(sub)
    add_gui(sub)  # after "run": it adds --gui / --realtime to it


def load_plugin(name: str) -> None:
    """Import a plugin by file path or module name (it may register FCW algorithms)."""
    import importlib
    import importlib.util
    from pathlib import Path

    path = Path(name)
    if name.endswith(".py"):
        if not path.is_file():
            raise ConfigError("--plugin", name, "no such file")
        spec = importlib.util.spec_from_file_location(path.stem, path)
        module = importlib.util.module_from_spec(spec)
        sys.modules[path.stem] = module
        spec.loader.exec_module(module)
    else:
        try:
            importlib.import_module(name)
        except ImportError as err:
            raise ConfigError("--plugin", name, f"cannot be imported ({err})") from None


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        for plugin in args.plugin:
            load_plugin(plugin)
        return int(args.func(args) or 0)
    except ConfigError as err:
        print(f"cosim: error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT


if __name__ == "__main__":
    sys.exit(main())
