"""The engine's fused dil step (cosim.engine_kernel.dil_step) against the staged path."""

import numpy as np
import pytest

from cosim.engine import Engine
from cosim.scenario import load_scenario


def _run(fused: bool, **over):
    sc = load_scenario(overrides={"duration": 120.0, **over})
    eng = Engine(sc, progress=False)
    eng.fused = fused
    return eng, eng.run()


@pytest.mark.parametrize("over", [
    {"driver.distracted_fraction": 0.2},  # crashes, wrecks, re-insertions
    {"fcw.algorithm": "nhtsa-early"},  # alerts into the emergency state
])
def test_fused_step_equals_staged_step(over):
    (e1, r1), (e2, r2) = _run(True, **over), _run(False, **over)
    assert len(r1.collisions) > 0 or len(r1.warnings) > 0  # the run exercises crashes/alerts
    assert r1.collisions.equals(r2.collisions)
    assert r1.warnings.equals(r2.warnings)
    for name in ("speed", "accel", "gear", "rpm"):
        np.testing.assert_array_equal(getattr(e1.dyn, name), getattr(e2.dyn, name))
    for a, b in zip(e1.driver.kernel_args(), e2.driver.kernel_args()):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(e1.last_distracted, e2.last_distracted)
    st1, st2 = e1.bridge.state, e2.bridge.state
    for name in ("pos", "lane", "leader", "gap", "leader_speed", "active", "wrecked", "x", "y"):
        np.testing.assert_array_equal(getattr(st1, name), getattr(st2, name))
    s1, s2 = dict(r1.summary), dict(r2.summary)
    for s in (s1, s2):
        s.pop("wall_time_s")
        s.pop("real_time_factor")
    assert s1 == s2
