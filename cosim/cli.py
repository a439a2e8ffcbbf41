"""The ``cosim`` command line. Bad input -> one line on stderr naming the field, exit code 2.

Exit codes: 0 done; 2 bad input (nothing started, nothing written); 3 incomplete: interrupted
by SIGINT/SIGTERM (the runs in flight end at the next step, their outputs marked
``interrupted``), or a run failed (its outputs marked ``failed``), or its outputs could not be
written (nothing replaced).
"""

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

    return run_and_report(args, lambda sc, out: run(sc, out_dir=out, progress=not args.quiet))


def run_and_report(args: argparse.Namespace, run_fn) -> int:
    """Load the scenario from ``args``, check everything (scenario, network, ``--out``) before
    anything is written, take ``--out`` (:class:`cosim.rundir.RunDir`: locked, written
    privately, moved into place at the end), run ``run_fn(scenario, rundir) -> Results``, print
    the summary (and the study table); a stopped run keeps its partial results (exit code 3)."""
    from cosim import stop
    from cosim.engine import RunIncomplete
    from cosim.rundir import RunDir, preflight
    from cosim.scenario import load_scenario

    sc = load_scenario(args.scenario, overrides_from_args(args))
    force = bool(getattr(args, "force", False))
    preflight(sc, args.out, overwrite=force)
    rd = RunDir(args.out, overwrite=force).open()
    for a in rd.abandoned:
        print(f"cosim: {args.out}: removed what a run that died left ({a})", file=sys.stderr)
    try:
        stop.check()  # a signal during the checks: nothing started
        res = run_fn(sc, rd)
    except stop.Interrupted as err:
        print(f"cosim: interrupted ({err.reason}) before the run started; nothing written",
              file=sys.stderr)
        return EXIT_INCOMPLETE
    except RunIncomplete as inc:
        status = inc.results.metadata.get("status", "incomplete")
        t = inc.results.metadata.get("simulated_time_s")
        if inc.kept_previous:
            where = f"nothing simulated; {args.out} still holds the previous finished run"
        else:
            where = f"partial results in {args.out} (status {status!r})"
        print(f"cosim: run {'interrupted' if status == 'interrupted' else 'failed'} at "
              f"t = {t} s ({_cause(inc.cause)}); {where}", file=sys.stderr)
        if not inc.kept_previous:
            _print_summary(inc.results.summary, args.out)
        return EXIT_INCOMPLETE
    except OSError as err:  # the outputs could not be written (full disk, ...)
        print(f"cosim: error: the outputs could not be written into {args.out} ({err}); "
              "nothing was replaced there", file=sys.stderr)
        return EXIT_INCOMPLETE
    finally:
        if rd.work is not None:  # the run never reached its end (e.g. SUMO did not start)
            rd.abort()
    _print_summary(res.summary, args.out)
    if res.summary.get("table"):
        print(res.summary["table"])
    return 0


def _cause(err: BaseException) -> str:
    reason = getattr(err, "reason", None)
    return reason if reason else (str(err).strip().splitlines() or [repr(err)])[-1]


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
    p.add_argument("--force", "--overwrite", action="store_true", dest="force",
                   help="replace a finished run in --out (only once the new run has results)")
    p.set_defaults(func=cmd_run)
    p = sub.add_parser("status", help="what run directories hold: complete, interrupted, "
                                      "failed, running, abandoned")
    p.add_argument("dirs", nargs="+", metavar="DIR",
                   help="a run directory, or a study/sweep/compare directory (its runs/)")
    p.set_defaults(func=cmd_status)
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


def cmd_status(args: argparse.Namespace) -> int:
    """One line per run directory: its state (:func:`cosim.rundir.inspect_run`)."""
    from pathlib import Path

    from cosim.rundir import PRIVATE_TAG, inspect_run

    for d in args.dirs:
        p = Path(d)
        runs = p / "runs"
        if runs.is_dir() and not (p / "metadata.json").exists():
            names = sorted({q.name if not q.name.startswith(".") else
                            q.name[1:].split(PRIVATE_TAG)[0].removesuffix(".lock")
                            for q in runs.iterdir()})
            for name in names:
                print(inspect_run(runs / name).line())
        else:
            print(inspect_run(p).line())
    return 0


def load_plugin(name: str) -> None:
    """Import a plugin by file path or module name (it may register FCW algorithms); it is
    also loaded on the workers of a study or sweep on Dask (:mod:`cosim.plugins`)."""
    from cosim.plugins import load_plugin as load

    load(name)


def main(argv: list[str] | None = None) -> int:
    from cosim import stop

    # SIGINT/SIGTERM: the run stops at its next step, exit 3; the console script (argv None)
    # then ignores them while the interpreter shuts down (its exit code stays the work's)
    with stop.handling_signals(restore=argv is not None):
        parser = build_parser()
        args = parser.parse_args(argv)
        try:
            for plugin in args.plugin:
                load_plugin(plugin)
            code = int(args.func(args) or 0)
            sys.stdout.flush()  # while a signal still means "stop", not "die"
            return code
        except ConfigError as err:
            print(f"cosim: error: {err}", file=sys.stderr)
            return EXIT_BAD_INPUT
        except stop.Interrupted as err:
            print(f"cosim: interrupted ({err.reason})", file=sys.stderr)
            return EXIT_INCOMPLETE
        except KeyboardInterrupt as err:  # a second signal: stop now
            print(f"cosim: stopped at once ({err or 'KeyboardInterrupt'}); what was being "
                  "written was discarded", file=sys.stderr)
            return EXIT_INCOMPLETE


if __name__ == "__main__":
    sys.exit(main())
