import dataclasses

import numpy as np
import pytest

from cosim.config import ConfigError, from_dict, to_dict
from cosim.dynamics import VehicleParams


def test_defaults_are_valid_and_documented_values():
    p = VehicleParams()
    assert p.max_brake_torque == 1500.0  # per wheel (MODEL.md section 5)
    assert p.braked_wheels == 4
    assert (p.length, p.width) == (4.5, 1.8)
    assert 0 < p.wheelbase < p.length
    assert p.idle_rpm == p.engine_rpm[0] < p.redline_rpm == p.engine_rpm[-1]
    assert p.n_gears == len(p.gear_ratios) == 6


def test_frozen_and_hashable():
    p = VehicleParams()
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.mass = 1.0  # type: ignore[misc]
    assert p == VehicleParams()
    assert hash(p) == hash(VehicleParams())
    assert not {"_tables", "tables"} & {f.name for f in dataclasses.fields(p)}


def test_tables_are_derived_once_and_shared():
    p = VehicleParams()
    t = p.tables
    assert p.tables is t and p.tables.krpm is t.krpm  # the same namespace, no copy
    assert t.krpm.shape == (p.n_gears + 1,) and t.krpm[0] == t.krpm[1]
    np.testing.assert_array_equal(t.gear_tab[0], t.krpm)
    assert int(t.top) == p.n_gears
    assert VehicleParams().tables is not t  # one per params object


def test_toml_round_trip():
    p = VehicleParams(mass=1700.0, friction_mu=0.5)
    data = to_dict(p)
    assert "_tables" not in data
    assert from_dict(VehicleParams, data) == p
    # TOML integers are accepted for float fields and tuples
    q = from_dict(VehicleParams, {"mass": 1600, "engine_rpm": [800, 1500, 2500, 3500, 4500, 5500,
                                                                6000, 6500]})
    assert q.mass == 1600.0
    assert q.engine_rpm[0] == 800.0


@pytest.mark.parametrize(
    ("kwargs", "field", "allowed"),
    [
        ({"mass": -1.0}, "mass", "must be a number in"),
        ({"friction_mu": 0.0}, "friction_mu", "must be a number in (0"),
        ({"engine_rpm": (800.0, 700.0)}, "engine_rpm", "increasing"),
        ({"engine_torque": (1.0, 2.0)}, "engine_torque", "one per engine_rpm"),
        ({"gear_ratios": (2.0, 3.0)}, "gear_ratios", "strictly decreasing"),
        ({"wheelbase": 5.0}, "wheelbase", "shorter than length"),
        ({"launch_rpm": 100.0}, "launch_rpm", "must be a number in"),
        ({"upshift_rpm_light": 1200.0}, "upshift_rpm_light", "hunts"),
        ({"downshift_rpm_full": 2000.0}, "downshift_rpm_full", "must be a number in"),
        ({"braked_wheels": 2.5}, "braked_wheels", "integer"),
        ({"max_substep": 0.0}, "max_substep", "must be a number in"),
    ],
)
def test_invalid_values_name_field_and_rule(kwargs, field, allowed):
    with pytest.raises(ConfigError) as err:
        VehicleParams(**kwargs)
    assert err.value.field == field
    assert allowed in str(err.value)


def test_loader_prefixes_section_in_errors():
    with pytest.raises(ConfigError, match=r"vehicle\.friction_mu"):
        from_dict(VehicleParams, {"friction_mu": -0.2}, "vehicle")
    with pytest.raises(ConfigError, match="unknown key"):
        from_dict(VehicleParams, {"mu": 0.8}, "vehicle")
