"""Aggregation over seeds, per-run tables, KS distance, kinematics statistics (no SUMO)."""

import math

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

from cosim.experiments.compare import kinematics_stats, ks_histogram, warning_rates
from cosim.experiments.study import aggregate, mean_ci, run_table
from cosim.metrics import HeadwayHistogram


def test_mean_ci_matches_scipy_t_interval():
    x = [3.0, 5.0, 4.0, 8.0]
    n, m, sd, lo, hi = mean_ci(x)
    ref = stats.t.interval(0.95, len(x) - 1, loc=np.mean(x), scale=stats.sem(x))
    assert n == 4
    assert m == pytest.approx(5.0)
    assert sd == pytest.approx(np.std(x, ddof=1))
    assert (lo, hi) == pytest.approx(ref)


def test_mean_ci_one_value_and_nan():
    assert mean_ci([2.0])[:2] == (1, 2.0)
    assert math.isnan(mean_ci([2.0])[3])
    n, m, *_ = mean_ci([1.0, np.nan, 3.0])
    assert (n, m) == (2, 2.0)
    assert mean_ci([])[0] == 0


def test_aggregate_groups_over_seeds():
    per_run = pd.DataFrame([("camp", s, "normal", "collisions", v) for s, v in ((1, 2.0), (2, 4.0))]
                           + [("none", 1, "normal", "collisions", 7.0)],
                           columns=["algorithm", "seed", "class", "metric", "value"])
    agg = aggregate(per_run).set_index(["algorithm", "class", "metric"])
    assert agg.loc[("camp", "normal", "collisions"), "mean"] == 3.0
    assert agg.loc[("camp", "normal", "collisions"), "n"] == 2
    assert math.isnan(agg.loc[("none", "normal", "collisions"), "ci_low"])


def test_run_table_uses_attribution_and_falls_back_without_it():
    col = pd.DataFrame({"collider_class": ["aggressive", "normal"], "pile_up": [False, True],
                        "at_fault_class": ["aggressive", "conservative"],
                        "cause": ["distraction", "pile-up"]})
    warn = pd.DataFrame({"class": ["normal", "normal", "aggressive"],
                         "positive": [True, False, False], "algorithm": ["camp"] * 3})
    counts = {"aggressive": 1, "normal": 2, "conservative": 3}
    t = run_table(col, warn, counts)
    # warnings.parquet of runs written before issue 16 named the column "cls"
    pd.testing.assert_frame_equal(run_table(col, warn.rename(columns={"class": "cls"}), counts), t)
    assert t.loc["aggressive", "coll_distraction"] == 1
    assert t.loc["conservative", "coll_pile_up"] == 1
    assert t.loc["normal", "warnings"] == 2
    assert t.loc["normal", "ratio"] == 0.5
    assert t.loc["total", "drivers"] == 6
    old = col.drop(columns=["at_fault_class", "cause"])
    t2 = run_table(old, pd.DataFrame(), counts)
    assert t2.loc["normal", "coll_pile_up"] == 1
    assert t2.loc["aggressive", "coll_other"] == 1
    assert t2.loc["total", "warnings"] == 0


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(0.0, 9.99), min_size=5, max_size=200),
       st.lists(st.floats(0.0, 9.99), min_size=5, max_size=200))
def test_ks_histogram_bounds_exact_ks(a, b):
    h = HeadwayHistogram()
    h.add(np.array(a), np.zeros(len(a), int))
    d = ks_histogram(h, np.array(b))
    exact = stats.ks_2samp(a, b, method="asymp").statistic
    assert d <= exact + 1e-12
    # off by at most the largest one-bin mass of either sample
    w = h.width
    ha = np.histogram(a, bins=h.edges)[0].max() / len(a)
    hb = np.histogram(b, bins=np.arange(0, 10 + w / 2, w))[0].max() / len(b)
    assert exact - d <= ha + hb + 1e-12


def test_ks_histogram_identical_and_disjoint():
    x = np.arange(0.025, 5, 0.05)
    h = HeadwayHistogram()
    h.add(x, np.zeros(x.size, int))
    assert ks_histogram(h, x) == pytest.approx(0.0, abs=1e-12)
    assert ks_histogram(h, x + 5.0) == pytest.approx(1.0)


def test_kinematics_stats_known_jerk():
    dt = 0.1
    t = np.arange(0, 10, dt)
    a = 0.5 * t  # jerk 0.5 m/s^3
    rows = []
    for r in (0, 1):
        rows.append(pd.DataFrame({"time": t, "row": r, "speed": 10.0, "accel": a}))
    tr = pd.concat(rows, ignore_index=True).sample(frac=1.0, random_state=1)  # order-free
    s = kinematics_stats(tr, dt)
    assert s["jerk_rms"] == pytest.approx(0.5)
    assert s["jerk_abs_max"] == pytest.approx(0.5)
    assert s["jerk_share_above_limit"] == 0.0
    assert s["samples"] == 2 * t.size
    # a gap in one vehicle's trace is not a jerk; standstill samples are left out
    gap = tr[~((tr["row"] == 0) & (tr["time"].between(4.05, 5.95)))].copy()
    gap.loc[(gap["row"] == 0) & (gap["time"] > 5.99), "accel"] += 100.0
    assert kinematics_stats(gap, dt)["jerk_abs_max"] == pytest.approx(0.5)
    slow = tr.assign(speed=0.0)
    assert kinematics_stats(slow, dt)["samples"] == 0


def test_warning_rates():
    w = pd.DataFrame({"outcome": ["false", "positive", "false", "collision"]})
    r = warning_rates(w, vehicles=10, sim_time=1800.0)
    assert r["warnings"] == 4
    assert r["false_warnings"] == 2
    assert r["false_share"] == 0.5
    assert r["false_per_vehicle_hour"] == pytest.approx(2 / 5)
    assert math.isnan(warning_rates(pd.DataFrame(), 10, 100.0)["false_share"])
