"""The kinematic-response scenario (free flow, following, emergency) shows no pedal limit cycle
and keeps the jerk bound the README states (issue 14 item 6)."""

import numpy as np
import pytest

from cosim.experiments.kinematics import kinematic_scenario, trace_one
from cosim.scenario import load_scenario

pytestmark = pytest.mark.sumo

APPEAR = 26.0  # s, the leader comes into the 150 m view (START_GAP 400 m, 29 m/s vs 15 m/s)


def ringing(overrides=None):
    """Max |jerk| and the number of reversals of strong jerk (|j| > 2 m/s^3) after the leader
    appears and after the emergency, and the max |jerk| inside the emergency."""
    sc = kinematic_scenario(load_scenario(overrides=overrides or {}), "dil")
    tr = trace_one(sc)
    t, a, v = (tr[c].to_numpy() for c in ("time", "accel", "speed"))
    j = np.diff(a) / sc.step_length
    j[(v[1:] < 0.5) | (v[:-1] < 0.5)] = 0.0  # the stop itself (a -> 0 at rest) is not jerk
    tj = t[1:]
    em = tr["state"].to_numpy() == 2
    t_em0, t_em1 = t[em].min(), t[em].max()
    out = {}
    for name, lo, hi in (("following", APPEAR, APPEAR + 20.0),
                         ("after emergency", t_em1 + 0.1, t_em1 + 15.0)):
        jj = j[(tj > lo) & (tj < hi)]
        strong = jj[np.abs(jj) > 2.0]
        out[name] = (float(np.abs(jj).max()), int(np.sum(np.diff(np.sign(strong)) != 0)))
    inside = j[(tj >= t_em0 - 0.3) & (tj <= t_em1 + 0.1)]
    outside = j[(tj < t_em0 - 0.3) | (tj > t_em1 + 0.1)]
    return out, float(np.abs(inside).max()), float(np.abs(outside).max())


def test_no_limit_cycle_and_the_jerk_bound():
    out, em_max, other_max = ringing()
    for name, (_, reversals) in out.items():
        assert reversals <= 2, (name, out)
    assert other_max <= 7.0  # m/s^3 outside an emergency (README, modelling choices)
    assert em_max <= 15.0  # brake build-up 10 m/s^3 plus the throttle's release


def test_the_legacy_loop_rings():
    # the December 2026 loop (pedal units, error by sign, rate 2 /s), noise off: the metric
    # above sees its limit cycle after the leader appears
    out, _, _ = ringing({"driver.pedal_gain": "legacy", "driver.pedal_rate_max": 2.0,
                         "driver.perception_noise": False, "driver.alert_response": "full"})
    assert out["following"][1] >= 5, out
