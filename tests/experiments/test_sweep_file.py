"""Sweep file parsing and validation (no SUMO)."""

import pytest

from cosim.config import ConfigError
from cosim.experiments.sweep import build_specs, configurations, load_sweep, parse_sweep


def test_grid_times_runs_times_seeds_in_file_order(tmp_path):
    sw = parse_sweep({
        "seeds": [3, 4],
        "set": {"duration": 30.0},
        "grid": {"radio.per": [0.1, 0.5], "fcw": {"algorithm": ["none", "camp"]}},
        "runs": [{"name": "slow", "driver.reaction_time": 2.0}, {"name": "fast",
                                                                "driver": {"reaction_time": 1.0}}],
    })
    confs = configurations(sw)
    assert len(confs) == 2 * 2 * 2 * 2
    names = [c[0] for c in confs]
    assert names[0] == "slow_per-0.1_algorithm-none"
    assert names[-1] == "fast_per-0.5_algorithm-camp"
    name, ov, params = confs[-1]
    assert ov == {"duration": 30.0, "driver.reaction_time": 1.0, "radio.per": 0.5,
                  "fcw.algorithm": "camp", "seed": 4}
    assert dict(params) == {"driver.reaction_time": 1.0, "radio.per": 0.5, "fcw.algorithm": "camp"}
    specs = build_specs(sw, tmp_path)
    assert len({s.out_dir for s in specs}) == 16
    last = specs[-1]
    assert last.scenario.radio.per == 0.5
    assert last.scenario.fcw.algorithm == "camp"
    assert last.scenario.driver.reaction_time == 1.0
    assert last.scenario.seed == 4
    assert last.out_dir == tmp_path / "runs" / "fast_per-0.5_algorithm-camp-seed4"


def test_no_grid_no_runs_is_one_configuration(tmp_path):
    specs = build_specs(parse_sweep({}), tmp_path)
    assert [s.key for s in specs] == ["base-seed1"]


def test_seed_as_grid_key(tmp_path):
    specs = build_specs(parse_sweep({"grid": {"seed": [5, 6]}}), tmp_path)
    assert [s.key for s in specs] == ["base-seed5", "base-seed6"]


@pytest.mark.parametrize(("data", "field"), [
    ({"grdi": {}}, "sweep.grdi"),
    ({"grid": {"radio.per": []}}, "sweep.grid.radio.per"),
    ({"grid": {"radio.per": 0.3}}, "sweep.grid.radio.per"),
    ({"seeds": [1, 1]}, "sweep.seeds"),
    ({"seeds": [1], "grid": {"seed": [2]}}, "sweep.seeds"),
    ({"runs": [{"radio.per": 0.1}], "grid": {"radio.per": [0.2]}}, "sweep.runs[0].radio.per"),
    ({"runs": {"a": 1}}, "sweep.runs"),
    ({"base": "missing.toml"}, "sweep.base"),
])
def test_bad_sweep_structure(data, field, tmp_path):
    with pytest.raises(ConfigError) as err:
        parse_sweep(data, tmp_path)
    assert err.value.field == field


@pytest.mark.parametrize(("grid", "field"), [
    ({"radio.per": [0.3, 1.5]}, "radio.per"),
    ({"radio.pre": [0.3]}, "radio.pre"),
    ({"fcw.algorithm": ["camp", "nope"]}, "fcw.algorithm"),
])
def test_bad_scenario_values_fail_before_any_run(grid, field, tmp_path):
    with pytest.raises(ConfigError) as err:
        build_specs(parse_sweep({"grid": grid}), tmp_path)
    assert err.value.field == field
    assert not (tmp_path / "runs").exists()


def test_load_sweep_file_base_relative_to_file(tmp_path):
    (tmp_path / "sc.toml").write_text('name = "mine"\nduration = 12.0\n')
    (tmp_path / "s.toml").write_text('base = "sc.toml"\n[grid]\n"radio.per" = [0.2]\n')
    sw = load_sweep(tmp_path / "s.toml")
    assert sw.name == "s"
    specs = build_specs(sw, tmp_path / "out")
    assert specs[0].scenario.name == "mine"
    assert specs[0].scenario.duration == 12.0
    with pytest.raises(ConfigError):
        load_sweep(tmp_path / "nope.toml")
    (tmp_path / "bad.toml").write_text("grid = [")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_sweep(tmp_path / "bad.toml")


def test_two_configurations_with_one_directory_are_refused(tmp_path):
    sw = parse_sweep({"runs": [{"name": "a", "radio.per": 0.1}, {"name": "a", "radio.per": 0.2}]})
    with pytest.raises(ConfigError, match="two runs would write"):
        build_specs(sw, tmp_path)


def test_shipped_sweep_examples_load_and_validate(tmp_path):
    """examples/sweep.toml (the format's example) and the sensitivity sweep build and validate
    every run (keys that exist, values in range) without running anything."""
    from pathlib import Path

    examples = Path(__file__).resolve().parents[2] / "examples"
    specs = build_specs(load_sweep(examples / "sweep.toml"), tmp_path / "a")
    assert len(specs) == 3 * 2 * 2 * 2
    fast = [s for s in specs if s.key.startswith("fast-reaction")]
    assert fast and all(s.scenario.driver.reaction_time == 1.0 for s in fast)
    assert {s.scenario.radio.per for s in specs} == {0.1, 0.3, 0.5}
    assert build_specs(load_sweep(examples / "sensitivity_human_factors.toml"), tmp_path / "b")


def test_the_format_docstrings_keys_exist():
    """Every dotted key the sweep docstring names is a scenario field."""
    import re

    from cosim.experiments import sweep
    from cosim.scenario import load_scenario

    keys = set(re.findall(r"``((?:radio|driver|population|fcw|fleet)\.\w+)``", sweep.__doc__))
    keys |= set(re.findall(r'"((?:radio|driver|fleet|fcw)\.\w+)" =', sweep.__doc__))
    assert "driver.distracted_fraction" in keys
    values = {"radio.per": 0.3, "driver.reaction_time": 1.0, "driver.distracted_fraction": 0.03,
              "fleet.vehicles": 150, "fcw.algorithm": "camp"}
    for k in keys:
        load_scenario(None, {k: values[k]})  # ConfigError for a key that does not exist
