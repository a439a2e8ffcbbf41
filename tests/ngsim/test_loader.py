"""Loader: formats, units, case-insensitive names, clear errors; all on the shipped real files."""

from __future__ import annotations

import gzip

import numpy as np
import pandas as pd
import pytest

from cosim.ngsim import NgsimError, load
from cosim.ngsim.loader import FT

# the shipped files (also in conftest.py; --import-mode=importlib cannot import conftest)
COIFMAN = "i80_0400-0415_coifman_li_2017_reextracted.csv.gz"
PAIRS = "i80_cf_pairs_teryzh_reconstructed.csv.gz"
EMD = "i80_0400-0415_emd_cf_pairs_durraniu_metric.csv.gz"


@pytest.mark.parametrize(("name", "fmt"), [(COIFMAN, "ngsim"), (PAIRS, "pairs"), (EMD, "emd")])
def test_auto_detects_format_and_gives_si_values(ngsim_dir, name, fmt):
    tr = load(ngsim_dir / name)
    assert tr.attrs["format"] == fmt
    assert set(tr.columns) >= {"driver", "leader", "frame", "y", "v", "a", "y_leader", "len_leader"}
    # SI: freeway speeds below 40 m/s (144 km/h), never negative; accelerations below 1 g
    assert tr["v"].min() >= 0.0
    assert tr["v"].max() < 40.0
    assert np.abs(tr["a"]).max() < 9.81
    assert not tr.duplicated(["driver", "frame"]).any()
    assert (tr.groupby("driver")["frame"].diff().dropna() > 0).all()  # sorted by driver, frame


def test_pair_drivers_are_period_and_follower(ngsim_dir):
    tr = load(ngsim_dir / PAIRS)
    raw = pd.read_csv(ngsim_dir / PAIRS, usecols=["period", "follower_id"])
    assert len(tr.attrs["driver_labels"]) == raw.drop_duplicates().shape[0]


def test_coifman_leader_join_reproduces_derived_spacing(ngsim_dir):
    """Leader Local_Y - own Local_Y (same frame) is the file's derived_Space_Headway, in m."""
    tr = load(ngsim_dir / COIFMAN)
    raw = pd.read_csv(ngsim_dir / COIFMAN).sort_values(["Vehicle_ID", "Frame_ID"], kind="stable")
    spacing = tr["y_leader"].to_numpy() - tr["y"].to_numpy()
    derived = raw["derived_Space_Headway"].to_numpy() * FT
    both = np.isfinite(derived)
    assert both.sum() > 100_000
    np.testing.assert_allclose(spacing[both], derived[both], atol=1e-6)
    # where the file has no derived spacing the leader is absent (0) or outside the file
    assert np.isnan(spacing[~both]).all()


def test_pairs_net_spacing_matches_file_column(ngsim_dir):
    tr = load(ngsim_dir / PAIRS)
    raw = pd.read_csv(ngsim_dir / PAIRS)
    raw["key"] = raw["period"].astype(str) + ":" + raw["follower_id"].astype(str)
    raw = raw.sort_values(["key", "t"], kind="stable")
    net = (tr["y_leader"] - tr["y"] - tr["len_leader"]).to_numpy()
    np.testing.assert_allclose(net, raw["spacing"].to_numpy() * FT, atol=1e-3)


def test_units_option_scales_lengths(ngsim_dir):
    ft = load(ngsim_dir / EMD, units="ft")
    m = load(ngsim_dir / EMD)  # emd's native unit is m
    assert m.attrs["units"] == "m"
    assert ft.attrs["units"] == "ft"
    np.testing.assert_allclose(ft["v"], m["v"] * FT)
    np.testing.assert_allclose(ft["y_leader"], m["y_leader"] * FT)


def test_column_names_are_case_insensitive(ngsim_dir, tmp_path):
    raw = pd.read_csv(ngsim_dir / COIFMAN, nrows=5000)
    upper = tmp_path / "upper.csv"
    raw.rename(columns=str.upper).to_csv(upper, index=False)
    lower = tmp_path / "lower.csv"
    raw.rename(columns=str.lower).to_csv(lower, index=False)
    a, b = load(upper), load(lower)
    assert a.attrs["format"] == b.attrs["format"] == "ngsim"
    pd.testing.assert_frame_equal(a, b)


def test_missing_columns_are_named(ngsim_dir, tmp_path):
    raw = pd.read_csv(ngsim_dir / COIFMAN, nrows=200).drop(columns=["v_Vel", "Preceding"])
    f = tmp_path / "broken.csv"
    raw.to_csv(f, index=False)
    with pytest.raises(NgsimError) as err:
        load(f, fmt="ngsim")
    assert err.value.missing == ("v_vel", "preceding")
    assert "v_vel" in str(err.value)
    assert "preceding" in str(err.value)
    assert "broken.csv" in str(err.value)
    with pytest.raises(NgsimError) as err:
        load(f)  # auto: not recognised, closest format named with its missing columns
    assert "ngsim" in str(err.value)
    assert "v_vel" in str(err.value)


def test_missing_file_and_unknown_format(tmp_path, ngsim_dir):
    with pytest.raises(NgsimError, match="no such file"):
        load(tmp_path / "nope.csv")
    with pytest.raises(NgsimError, match="unknown format 'xyz'"):
        load(ngsim_dir / EMD, fmt="xyz")
    with pytest.raises(NgsimError, match="unknown units"):
        load(ngsim_dir / EMD, units="furlong")


def test_gzip_and_plain_csv_load_alike(ngsim_dir, tmp_path):
    plain = tmp_path / "emd.csv"
    with gzip.open(ngsim_dir / EMD, "rb") as src:
        plain.write_bytes(src.read())
    pd.testing.assert_frame_equal(
        load(plain).reset_index(drop=True), load(ngsim_dir / EMD).reset_index(drop=True)
    )
