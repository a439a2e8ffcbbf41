"""``cosim ngsim analyze``: argparse wiring, outputs, exit code 2 with a one-line error."""

from __future__ import annotations

import argparse

import pandas as pd
import pytest

from cosim.ngsim.cli import add_parser, run_analyze

# the shipped files (also in conftest.py; --import-mode=importlib cannot import conftest)
EMD = "i80_0400-0415_emd_cf_pairs_durraniu_metric.csv.gz"
COIFMAN = "i80_0400-0415_coifman_li_2017_reextracted.csv.gz"


def parse(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="cosim")
    add_parser(parser.add_subparsers(dest="command", required=True))
    return parser.parse_args(argv)


def test_analyze_writes_outputs(ngsim_dir, tmp_path, capsys):
    out = tmp_path / "out"
    args = parse(["ngsim", "analyze", str(ngsim_dir / EMD), "--out", str(out), "--bootstrap", "20",
                  "--seed", "3", "--format", "emd", "--units", "m"])
    assert args.func is run_analyze
    assert run_analyze(args) == 0
    assert "drivers: tau ~ Gamma" in capsys.readouterr().out
    assert {p.name for p in out.iterdir()} == {
        "population.toml", "analysis.json", "comparison.md", "headway_histogram.png",
        "headway_traces.png", "acceleration_ecdf.png",
    }


def test_defaults():
    args = parse(["ngsim", "analyze", "f.csv", "--out", "d"])
    assert (args.format, args.units, args.bootstrap, args.seed) == ("auto", None, 200, 0)


@pytest.mark.parametrize("case", ["missing_file", "missing_columns", "wrong_format", "bad_setting"])
def test_bad_input_exit_2_without_traceback(ngsim_dir, tmp_path, capsys, case):
    f = ngsim_dir / COIFMAN
    extra: list[str] = []
    if case == "missing_file":
        f = tmp_path / "absent.csv"
    elif case == "missing_columns":
        f = tmp_path / "cut.csv"
        pd.read_csv(ngsim_dir / COIFMAN, nrows=100).drop(columns=["Local_Y"]).to_csv(f, index=False)
    elif case == "wrong_format":
        extra = ["--format", "pairs"]
    else:
        extra = ["--bootstrap", "-1"]
    code = run_analyze(parse(["ngsim", "analyze", str(f), "--out", str(tmp_path / "o"), *extra]))
    err = capsys.readouterr().err
    assert code == 2
    assert err.startswith("cosim ngsim analyze: error: ")
    assert "Traceback" not in err
    if case == "missing_file":
        assert "absent.csv" in err
        assert "no such file" in err
    if case == "missing_columns":
        assert "local_y" in err
    if case == "wrong_format":
        assert "follower_id" in err  # the pair format's columns are named
    if case == "bad_setting":
        assert "bootstrap" in err


def test_unknown_format_choice_rejected_by_argparse(capsys):
    with pytest.raises(SystemExit) as exc:
        parse(["ngsim", "analyze", "f.csv", "--out", "d", "--format", "xml"])
    assert exc.value.code == 2


def test_a_bare_name_is_a_shipped_extraction(tmp_path, monkeypatch):
    """``cosim ngsim analyze NAME``: a name that is no file here is looked up among the
    extractions cosim ships (package data); an existing file or any path is taken as given."""
    from cosim.ngsim.cli import shipped_or_path
    from cosim.ngsim.data import data_dir

    monkeypatch.chdir(tmp_path)
    assert shipped_or_path(EMD) == data_dir() / EMD
    assert shipped_or_path(EMD).is_file()
    (tmp_path / EMD).write_text("mine")
    assert shipped_or_path(EMD).resolve() == (tmp_path / EMD).resolve()  # the local file wins
    assert shipped_or_path("sub/" + EMD).parts[-2:] == ("sub", EMD)  # a path: as given
    assert shipped_or_path("nothing.csv").name == "nothing.csv"  # left to the loader's error
