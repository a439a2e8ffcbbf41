"""Attribution with physical crashes: a wreck sliding (or pushed) into a vehicle ahead is a
pile-up, whoever drove it; the columns the aftermath adds pass through."""

import numpy as np
import pandas as pd

from cosim.metrics import CAUSES, attribute_collisions


def _events(**cols):
    base = {"collider": [0, 2, 4], "victim": [1, 3, 5],
            "collider_class": ["normal"] * 3, "victim_class": ["normal"] * 3,
            "collider_distracted": [False] * 3, "victim_accel": [0.0] * 3,
            "collider_thw": [3.0] * 3}
    base.update(cols)
    return pd.DataFrame(base)


def test_a_wreck_pushed_into_a_vehicle_is_a_pile_up_not_other():
    # attentive collider, long headway, the victim neither braked nor cut in: before, 'other'
    ev = _events(collider_wrecked=[True, False, False], victim_wrecked=[False, True, False],
                 collider_delta_v=[3.0, 4.0, 5.0])
    out = attribute_collisions(ev)
    assert list(out["cause"]) == ["pile-up", "pile-up", "other"]
    assert list(out["f_pile_up"]) == [True, True, False]
    assert np.allclose(out["collider_delta_v"], [3.0, 4.0, 5.0])  # passed through
    assert set(out["cause"]) - {"other"} <= set(CAUSES)


def test_without_the_column_nothing_changes():
    out = attribute_collisions(_events(victim_wrecked=[False, True, False]))
    assert list(out["cause"]) == ["other", "pile-up", "other"]


def test_crash_rows_have_exactly_the_documented_collision_columns():
    """CrashContext.row (a run with crashes) and COLLISION_COLUMNS (the empty frame of a run
    without) name the same columns in the same order; docs/outputs.md is checked against the
    written files in test_docs."""
    from types import SimpleNamespace

    import numpy as np

    from cosim.metrics.collisions import COLLISION_COLUMNS, AttributionParams, CrashContext

    n = 3
    ctx = CrashContext(n, 0.1, 1.0, AttributionParams(), 1.4)
    collision = SimpleNamespace(collider=0, victim=1, time=5.0, collider_speed=10.0,
                                victim_speed=2.0, lane="e_0", pos=50.0, type="collision")
    ev = SimpleNamespace(collision=collision, pile_up=False, block_until=20.0,
                         collider_wrecked=True, collider_speed_after=4.0,
                         victim_speed_after=6.0, collider_delta_v=6.0, victim_delta_v=4.0,
                         collider_slide=3.0, victim_slide=5.0)
    state = SimpleNamespace(last_lane_change=np.full(n, -np.inf), gap=np.full(n, 10.0))
    speed, accel, cls = np.full(n, 10.0), np.zeros(n), np.zeros(n, np.int64)
    for driver in (None, SimpleNamespace(distracted=np.zeros(n, bool),
                                         emergency=np.zeros(n, bool))):
        last = None if driver is None else np.full(n, -np.inf)
        row = ctx.row(ev, 5.0, 50, state, speed, accel, cls, driver, last)
        assert list(row) == COLLISION_COLUMNS
