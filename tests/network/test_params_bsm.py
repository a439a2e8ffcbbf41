from __future__ import annotations

import numpy as np
import pytest

from cosim.config import ConfigError, from_dict, to_dict
from cosim.network import BSM_DTYPE, RadioParams
from cosim.network.bsm import msg_cnt, sec_mark


def test_defaults_are_the_model_numbers():
    p = RadioParams()
    assert p.period == 0.1
    assert p.per == 0.30
    assert p.comm_range == 300.0
    assert p.estimator == "constant_acceleration"


def test_round_trip_through_dict():
    p = RadioParams(per=0.1, loss_model="nakagami", estimator="constant_speed")
    assert from_dict(RadioParams, to_dict(p)) == p


@pytest.mark.parametrize(
    ("key", "value"),
    [
        ("per", 1.0),
        ("per", -0.1),
        ("period", 0.0),
        ("comm_range", -5.0),
        ("loss_model", "free-space"),
        ("estimator", "kalman"),
        ("track_timeout", 0.05),
        ("metrics_every", 0),
    ],
)
def test_invalid_values_name_the_field(key, value):
    with pytest.raises(ConfigError, match=f"radio.{key}"):
        from_dict(RadioParams, {key: value}, "radio")


def test_unknown_key_rejected():
    with pytest.raises(ConfigError, match="unknown key"):
        from_dict(RadioParams, {"pre": 0.3})


def test_msg_cnt_wraps_at_127():
    assert msg_cnt(np.arange(126, 131)).tolist() == [126, 127, 0, 1, 2]
    assert msg_cnt(np.arange(300)).max() == 127


def test_sec_mark_is_ms_within_minute():
    assert sec_mark(np.array([0.0, 1.234, 59.999, 60.0, 61.5])).tolist() == [
        0, 1234, 59999, 0, 1500]


def test_bsm_dtype_has_core_fields():
    for f in ("id", "msg_cnt", "sec_mark", "time", "x", "y", "speed", "heading", "accel",
              "yaw_rate", "length", "width"):
        assert f in BSM_DTYPE.names
