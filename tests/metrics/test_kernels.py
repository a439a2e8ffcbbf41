"""Compiled metrics kernels == numpy references (exact counts, identical frames and sums)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cosim.fcw.params import WarningRuleParams
from cosim.metrics import ClassHistogram, HeadwayHistogram, TtcHistogram, WarningLog
from cosim.metrics.kinematics import (
    headway_and_ttc,
    time_headway,
    time_headway_reference,
    ttc,
    ttc_reference,
)
from cosim.metrics.smoothness import Smoothness

_val = st.one_of(st.floats(-10, 300, allow_nan=False),
                 st.sampled_from([0.0, -0.0, np.nan, np.inf, -np.inf, 1e-300]))


@settings(max_examples=150, deadline=None)
@given(st.lists(st.tuples(_val, _val, _val), min_size=0, max_size=30))
def test_headway_and_ttc_kernels_equal_reference(rows):
    gap, v, vl = (np.array(c, dtype=float) for c in zip(*rows)) if rows else (np.zeros(0),) * 3
    np.testing.assert_array_equal(time_headway(gap, v), time_headway_reference(gap, v))
    np.testing.assert_array_equal(ttc(gap, v, vl), ttc_reference(gap, v, vl))
    h, t = headway_and_ttc(gap, v, vl)
    np.testing.assert_array_equal(h, time_headway_reference(gap, v))
    np.testing.assert_array_equal(t, ttc_reference(gap, v, vl))


def test_headway_and_ttc_where_mask_equals_masking_afterwards():
    rng = np.random.default_rng(2)
    gap, v, vl = rng.uniform(-1, 50, 200), rng.uniform(-1, 30, 200), rng.uniform(0, 30, 200)
    on = rng.random(200) < 0.8
    exp_h, exp_t = time_headway_reference(gap, v), ttc_reference(gap, v, vl)
    exp_h[~on] = np.nan
    exp_t[~on] = np.nan
    np.testing.assert_array_equal(time_headway(gap, v, where=on), exp_h)
    np.testing.assert_array_equal(ttc(gap, v, vl, where=on), exp_t)
    for w, eh, et in ((on, exp_h, exp_t),
                      (None, time_headway_reference(gap, v), ttc_reference(gap, v, vl))):
        h, t = headway_and_ttc(gap, v, vl, where=w)
        np.testing.assert_array_equal(h, eh)
        np.testing.assert_array_equal(t, et)
    assert np.isfinite(exp_t).any()
    np.testing.assert_array_equal(time_headway(20.0, np.array([10.0, 5.0]), where=[True, False]),
                                  [2.0, np.nan])


def test_headway_and_ttc_fall_back_for_scalars_and_broadcasting():
    assert time_headway(20.0, 10.0) == 2.0
    np.testing.assert_array_equal(ttc(np.array([20.0, 5.0]), 10.0, 5.0), [4.0, 1.0])
    out = time_headway(np.array([1.0, 2.0]), np.array([1.0, 0.0]))
    out[0] = -5.0  # a fresh array each call (the engine writes into it)
    assert time_headway(np.array([1.0, 2.0]), np.array([1.0, 0.0]))[0] == 1.0


# --------------------------------------------------------------------------------------------
# histograms


@pytest.mark.parametrize("make", [HeadwayHistogram, TtcHistogram,
                                  lambda backend: ClassHistogram(-1.0, 2.0, 0.25,
                                                                 backend=backend)])
def test_histogram_kernel_counts_equal_reference(make):
    rng = np.random.default_rng(0)
    hk, hr = make(backend="numba"), make(backend="numpy")
    for _ in range(200):
        n = int(rng.integers(0, 200))
        v = rng.uniform(-3, 25, n)
        k = rng.random(n)
        v[k < 0.05] = np.nan
        v[(k > 0.05) & (k < 0.07)] = np.inf
        v[(k > 0.07) & (k < 0.08)] = -np.inf
        cls = rng.integers(0, 3, n).astype(rng.choice([np.int8, np.int64]))
        hk.add(v, cls)
        hr.add(v, cls)
    assert hk == hr
    assert hk.total("all") > 10_000
    hk.add([1.0, 2.0], "normal")
    hr.add([1.0, 2.0], "normal")
    hk.add(np.array([0.5, 0.7]), np.array(["aggressive", "conservative"], dtype=object))
    hr.add(np.array([0.5, 0.7]), np.array(["aggressive", "conservative"], dtype=object))
    assert hk == hr
    assert hk.to_dict() == hr.to_dict()


@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_histogram_bad_codes_raise_and_count_nothing(backend):
    h = HeadwayHistogram(backend=backend)
    with pytest.raises(ValueError, match="class codes"):
        h.add(np.array([1.0, 2.0]), np.array([0, 3]))
    with pytest.raises(ValueError, match="class codes"):
        h.add(np.array([1.0, 2.0]), np.array([-1, 0]))
    assert h.total("all") == 0
    h.add(np.array([np.nan]), np.array([7]))  # a NaN value is skipped before its code is read
    assert h.total("all") == 0
    with pytest.raises(ValueError, match="backend"):
        HeadwayHistogram(backend="gpu")


# --------------------------------------------------------------------------------------------
# warning log


def _run_logs(seed: int, rule: WarningRuleParams, steps: int = 400, n: int = 60):
    rng = np.random.default_rng(seed)
    logs = [WarningLog(rule), WarningLog(rule, backend="numpy")]
    t = 0.0
    scale = rng.uniform(0.3, 8.0, n)  # some hosts in conflict, some never
    for _ in range(steps):
        t = round(t + 0.1, 10) if rng.random() < 0.5 else t + 0.1  # exact and drifting clocks
        ttc_all = scale * rng.uniform(0.5, 1.5, n)
        ttc_all[rng.random(n) < 0.4] = np.nan
        collided = np.flatnonzero(rng.random(n) < 0.01).astype(np.int64)
        if rng.random() < 0.5:
            collided = collided.tolist()  # plain lists are accepted too
        for log in logs:
            log.update(t, ttc_all, collided)
        if rng.random() < 0.3:
            k = int(rng.integers(1, 5))
            hosts = rng.integers(0, n, k)
            cls = rng.integers(0, 3, k)
            tv = rng.uniform(0, 5, k)
            tt = ttc_all[hosts]
            for log in logs:
                log.add(t, hosts, "camp", cls, tv, 1.0, tt, 1.2)
    for log in logs:
        log.close(t)
    return logs


@pytest.mark.parametrize("rule", [
    WarningRuleParams(),
    WarningRuleParams(horizon=0.3, ttc_threshold=2.0),
    WarningRuleParams(horizon=3.0, include_warning_instant=False),
])
@pytest.mark.parametrize("seed", [0, 1])
def test_warning_log_kernel_equals_reference(rule, seed):
    fast, ref = _run_logs(seed, rule)
    a, b = fast.frame(), ref.frame()
    pd.testing.assert_frame_equal(a, b)
    assert len(a) > 50
    assert set(a["outcome"].astype(str)) >= {"positive", "false", "collision"}


def test_warning_log_kernel_equals_reference_step_by_step():
    rule = WarningRuleParams(horizon=1.0)
    rng = np.random.default_rng(3)
    logs = [WarningLog(rule), WarningLog(rule, backend="numpy")]
    for step in range(1, 120):
        t = 0.1 * step
        ttc_all = rng.uniform(0.5, 4.0, 20)
        collided = [int(rng.integers(0, 20))] if step % 17 == 0 else ()
        for log in logs:
            log.update(t, ttc_all, collided)
            if step % 3 == 0:
                log.add(t, [step % 20], "x", 1, 1.0, 1.0, ttc_all[step % 20], 1.0)
        assert logs[0].n_open == logs[1].n_open
        np.testing.assert_array_equal(logs[0]._open, logs[1]._open)
        np.testing.assert_array_equal(logs[0]._f, logs[1]._f)


def test_warning_log_kernel_checks_the_ttc_array_covers_the_hosts():
    log = WarningLog()
    log.add(0.0, [5], "camp", 0, 1.0, 1.0, 1.0, 1.0)
    with pytest.raises(IndexError, match="rows"):
        log.update(0.1, np.zeros(3))
    with pytest.raises(ValueError, match="host rows"):
        log.add(0.0, [-1], "camp", 0, 1.0, 1.0, 1.0, 1.0)


# --------------------------------------------------------------------------------------------
# smoothness


@pytest.mark.parametrize("block", [1, 7, 50])
def test_smoothness_kernel_equals_reference(block):
    rng = np.random.default_rng(block)
    n = 80
    cls = rng.integers(0, 3, n).astype(np.int8)
    s_k, s_r = Smoothness(n, 0.1, block), Smoothness(n, 0.1, block, backend="numpy")
    a = rng.normal(0, 1.5, n)
    for step in range(333):
        a = a + rng.normal(0, 0.3, n)
        a[rng.random(n) < 0.02] = rng.uniform(-9, 3)  # abrupt changes
        on = rng.random(n) > 0.05
        for s in (s_k, s_r):
            s.add(a, on, cls)
        if step % 41 == 0:
            # as in the engine: rows re-inserted after being off the road (the reference would
            # also drop the previous step's |a| sample of a row reset while on the road)
            rows = rng.choice(np.flatnonzero(~on), min(4, int((~on).sum())), replace=False)
            for s in (s_k, s_r):
                s.reset(rows)
        if step == 150:
            assert s_k.to_dict() == s_r.to_dict()  # a mid-run report flushes a partial block
    d_k, d_r = s_k.to_dict(), s_r.to_dict()
    assert d_k == d_r
    assert d_k["all"]["samples"] > 20_000
    assert s_k.accel == s_r.accel
    assert s_k.jerk == s_r.jerk
    np.testing.assert_array_equal(s_k.sum_a2, s_r.sum_a2)  # same summation order: bit-equal
    np.testing.assert_array_equal(s_k.sum_j2, s_r.sum_j2)
    np.testing.assert_array_equal(s_k.n_j, s_r.n_j)


def test_smoothness_kernel_rejects_bad_codes():
    s = Smoothness(2, 0.1)
    with pytest.raises(ValueError, match="class codes"):
        s.add(np.zeros(2), np.ones(2, bool), np.array([0, 5]))
    with pytest.raises(ValueError, match="backend"):
        Smoothness(2, 0.1, backend="x")


@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_warning_log_add_validates_and_copies_inputs(backend):
    log = WarningLog(backend=backend)
    with pytest.raises(ValueError, match="class codes"):
        log.add(0.0, [1], "camp", np.array([3]), 1.0, 1.0, 1.0, 1.0)
    assert len(log) == 0
    hosts, cls, x = np.array([1, 2]), np.array([0, 2]), np.array([1.0, np.nan])
    log.add(0.5, hosts, "camp", cls, x, x, x, x)
    hosts[:] = 9
    cls[:] = 1
    x[:] = 7.0
    df = log.frame()
    assert df["host"].tolist() == [1, 2]
    assert df["class"].tolist() == ["aggressive", "conservative"]
    assert df["ttc_true"].iloc[0] == 1.0 and np.isnan(df["ttc_true"].iloc[1])
    assert df["t_min_ttc"].iloc[0] == 0.5 and np.isnan(df["t_min_ttc"].iloc[1])
    for _ in range(100):  # growth past the initial capacity keeps the data
        log.add(1.0, [3], "knipling", 1, 2.0, 2.0, 2.0, 2.0)
    assert len(log.frame()) == 102 and log.n_open == 102
    assert log.frame()["algorithm"].iloc[-1] == "knipling"
