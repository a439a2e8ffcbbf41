"""Fixtures of the NGSIM tests: the shipped real data, analysed once per session."""

from __future__ import annotations

from pathlib import Path

import pytest

from cosim.ngsim import analyze
from cosim.ngsim.data import data_dir

COIFMAN = "i80_0400-0415_coifman_li_2017_reextracted.csv.gz"
PAIRS = "i80_cf_pairs_teryzh_reconstructed.csv.gz"
EMD = "i80_0400-0415_emd_cf_pairs_durraniu_metric.csv.gz"
FILES = (COIFMAN, PAIRS, EMD)


@pytest.fixture(scope="session")
def ngsim_dir() -> Path:
    d = data_dir()
    if not all((d / f).is_file() for f in FILES):
        # not a skip: these tests are the acceptance test of the analysis on real data
        pytest.fail(f"NGSIM data not found in {d} (set COSIM_NGSIM_DIR)")
    return d


@pytest.fixture(scope="session", params=FILES, ids=("coifman", "pairs", "emd"))
def analysed(request, ngsim_dir, tmp_path_factory):
    """(file name, AnalysisResult, output dir) for each shipped file, figures included."""
    out = tmp_path_factory.mktemp(request.param.split(".")[0])
    return request.param, analyze(ngsim_dir / request.param, out), out
