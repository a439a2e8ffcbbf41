"""Plain numpy ground truth for the radio tests (no SUMO), served as fixtures."""

from __future__ import annotations

import numpy as np
import pytest


def ring_truth(n: int, circumference: float, t: float, speed: float = 15.0):
    """n vehicles evenly spaced on a circle, counter-clockwise at constant speed.

    Returns x, y, speed, accel, heading, yaw_rate, active, each (n,).
    """
    r = circumference / (2.0 * np.pi)
    th = np.arange(n) * 2.0 * np.pi / n + speed * t / r
    return (
        r * np.cos(th),
        r * np.sin(th),
        np.full(n, speed),
        np.zeros(n),
        th + np.pi / 2.0,
        np.full(n, speed / r),
        np.ones(n, dtype=bool),
    )


def braking_pair(t: float, v0: float = 20.0, decel: float = 4.0, t_brake: float = 1.0,
                 gap: float = 30.0):
    """Leader (row 0) on the x axis braking from t_brake at ``decel`` to a stop; follower
    (row 1) ``gap`` metres behind at constant speed v0 (only its position matters here)."""
    tb = max(t - t_brake, 0.0)
    t_stop = v0 / decel
    tau = min(tb, t_stop)
    v = v0 - decel * tau
    s = v0 * min(t, t_brake) + v0 * tau - 0.5 * decel * tau * tau
    a = -decel if (t >= t_brake and tb < t_stop) else 0.0
    x = np.array([gap + s, v0 * t])
    return (
        x,
        np.zeros(2),
        np.array([v, v0]),
        np.array([a, 0.0]),
        np.zeros(2),
        np.zeros(2),
        np.ones(2, dtype=bool),
    )


@pytest.fixture(name="ring_truth")
def _ring_truth_fixture():
    return ring_truth


@pytest.fixture(name="braking_pair")
def _braking_pair_fixture():
    return braking_pair
