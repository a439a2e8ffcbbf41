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
