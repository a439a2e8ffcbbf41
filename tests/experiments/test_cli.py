"""The study / compare / sweep sub-commands (registered on a bare parser as cosim.cli does)."""

import argparse

import pytest

from cosim.config import ConfigError
from cosim.experiments.cli import add_parsers


def parse(argv):
    parser = argparse.ArgumentParser(prog="cosim")
    add_parsers(parser.add_subparsers(dest="command", required=True))
    return parser.parse_args(argv)


def test_commands_are_registered():
    for argv in (["study", "--seeds", "3"], ["compare", "--seed", "4"], ["sweep", "s.toml"]):
        args = parse(argv)
        assert callable(args.func)
    args = parse(["study", "sc.toml", "--duration", "60", "--set", "radio.per=0.5",
                  "--scheduler", "serial"])
    assert args.scenario == "sc.toml"
    assert args.duration == 60.0
    assert args.scheduler == "serial"


@pytest.mark.parametrize(("argv", "field"), [
    (["study", "--seeds", "0"], "--seeds"),
    (["study", "--algorithms", "camp,bogus", "--duration", "5"], "algorithms"),
    (["study", "--set", "radio.per=2.0"], "radio.per"),
    (["compare", "--workers", "0"], "--workers"),
    (["compare", "--ngsim", "/no/such/file.csv"], "ngsim"),
])
def test_bad_input_raises_config_error_before_work(argv, field, tmp_path):
    args = parse([*argv, "--out", str(tmp_path / "out")])
    with pytest.raises(ConfigError) as err:
        args.func(args)
    assert err.value.field == field
    assert not (tmp_path / "out" / "runs").exists()


def test_bad_sweep_file(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text('[grid]\n"radio.per" = []\n')
    args = parse(["sweep", str(f), "--out", str(tmp_path / "out")])
    with pytest.raises(ConfigError, match="non-empty list"):
        args.func(args)


@pytest.mark.sumo
def test_sweep_command_runs_and_reports(tmp_path, capsys):
    f = tmp_path / "s.toml"
    f.write_text('[set]\nduration = 5.0\n"fleet.vehicles" = 20\nmode = "cfm"\n'
                 '[grid]\nseed = [1, 2]\n')
    args = parse(["sweep", str(f), "--out", str(tmp_path / "out"), "--scheduler", "serial",
                  "--quiet"])
    assert args.func(args) == 0
    assert "2 run now" in capsys.readouterr().out
    assert (tmp_path / "out" / "sweep.csv").read_text().count("\n") == 3
    assert args.func(args) == 0
    assert "2 finished before" in capsys.readouterr().out
