"""Delay line, moving average and the distraction renewal process."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cosim.driver.delay import DelayLine, MovingAverage
from cosim.driver.distraction import Distraction
from cosim.driver.params import DriverParams


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 20), st.integers(1, 5), st.integers(0, 2**32 - 1))
def test_delay_line_returns_sample_pushed_steps_ago(steps, n, seed):
    x = np.random.default_rng(seed).normal(size=(60, 2, n))
    line = DelayLine(2, n, steps)
    out = np.array([line.step(x[k]) for k in range(60)])
    np.testing.assert_array_equal(out[steps:], x[: 60 - steps])
    np.testing.assert_array_equal(out[:steps], np.broadcast_to(x[0], out[:steps].shape))


def test_delay_line_reset_rows_backfills_with_next_sample():
    line = DelayLine(1, 2, 3)
    for k in range(5):
        line.step(np.array([[k, 10 + k]], float))
    line.reset_rows(np.array([1]))
    out = [line.step(np.array([[k, 10 + k]], float))[0] for k in range(5, 9)]
    np.testing.assert_array_equal([o[0] for o in out], [2, 3, 4, 5])  # row 0 untouched
    np.testing.assert_array_equal([o[1] for o in out], [15, 15, 15, 15])  # row 1 back-filled


def test_moving_average():
    ma = MovingAverage(1, 5)
    x = np.arange(10.0)
    out = np.array([ma.step(np.array([v]))[0] for v in x])
    np.testing.assert_allclose(out[4:], np.convolve(x, np.ones(5) / 5, "valid"))
    np.testing.assert_allclose(out[:4], [(0 * (5 - k - 1) + x[: k + 1].sum()) / 5 for k in range(4)])


def test_distraction_long_run_fraction_is_three_percent():
    n, dt, steps = 500, 0.1, 30_000  # 500 drivers x 50 min
    d = Distraction(n, DriverParams(), np.random.default_rng(7))
    count = 0
    first = None
    for k in range(steps):
        s = d.update(k * dt)
        count += int(s.sum())
        if first is None:
            first = s.mean()
    frac = count / (n * steps)
    assert abs(frac - 0.03) < 0.005  # the requirement: within 0.5 percentage points
    # sharper (fixed seed; across seeds the sd is 0.03 pp): a mean attentive period of
    # d_mean / f instead of d_mean (1 - f) / f would give 2.91 %
    assert abs(frac - 0.03) < 0.0005
    assert abs(first - 0.03) < 0.03  # stationary from the start (binomial noise, n = 500)


def _episodes(p):
    n, dt = 2000, 0.1
    d = Distraction(n, p, np.random.default_rng(3))
    starts = np.full(n, np.nan)
    lengths = []
    share = []
    prev = d.update(0.0).copy()
    for k in range(1, 1500):
        t = k * dt
        s = d.update(t)
        share.append(s.mean())
        on = s & ~prev
        off = ~s & prev
        lengths.extend((t - starts[off])[np.isfinite(starts[off])])
        starts[on] = t
        starts[off] = np.nan
        prev = s.copy()
    return np.array(lengths), share


def test_distraction_episode_lengths_and_stationary_start_exponential():
    # the old law: 1 s + Exp(2 s)
    p = DriverParams(distracted_fraction=0.2, glance_duration="exponential")
    lengths, share = _episodes(p)
    assert abs(lengths.mean() - 3.0) < 0.1  # whole episodes: mean 3 s
    assert lengths.min() >= 1.0 - 1e-9  # and never shorter than 1 s
    assert abs(np.mean(share[:50]) - 0.2) < 0.02  # no start-up transient
    assert abs(np.mean(share) - 0.2) < 0.01


def test_distraction_lognormal_glances_and_stationary_start():
    # the default law: lognormal, median 1.1 s, log-sd 0.58 (mean 1.30 s, 15 % over 2 s);
    # lengths are measured on the 0.1 s step grid, so each is rounded up by up to one step
    p = DriverParams(distracted_fraction=0.2)
    lengths, share = _episodes(p)
    assert abs(np.median(lengths) - 1.1) < 0.1
    assert abs(lengths.mean() - 1.30) < 0.08
    assert abs(np.mean(lengths > 2.05) - 0.15) < 0.02
    # the equilibrium residual start (length-biased lognormal) leaves no start-up transient:
    # a start in plain lognormal episodes would begin near 0.2 * 1.1 / 1.3
    assert abs(np.mean(share[:50]) - 0.2) < 0.02
    assert abs(np.mean(share) - 0.2) < 0.01


def test_zero_fraction_never_distracted_and_end_episode():
    d = Distraction(50, DriverParams(distracted_fraction=0.0), np.random.default_rng(0))
    assert not any(d.update(k * 10.0).any() for k in range(100))
    d = Distraction(50, DriverParams(distracted_fraction=0.5), np.random.default_rng(0))
    s = d.update(0.0)
    rows = np.flatnonzero(s)
    assert rows.size > 0
    d.end_episode(np.arange(50), 0.05)
    assert not d.distracted.any()
    assert np.all(d.phase_end[rows] > 0.05)


@pytest.mark.parametrize("bad", [-0.1, 1.0])
def test_fraction_validated(bad):
    from cosim.config import ConfigError

    with pytest.raises(ConfigError, match="distracted_fraction"):
        DriverParams(distracted_fraction=bad)
