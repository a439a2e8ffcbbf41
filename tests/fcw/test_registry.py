"""Registry, scenario parameters and alert episodes."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from cosim.config import ConfigError, from_dict, to_dict
from cosim.fcw import AlertEpisodes, FcwParams, registry
from cosim.fcw import params as p

BUILTINS = {"none", "camp", "camp-alt", "nhtsa", "nhtsa-early", "nhtsa-intermediate",
            "nhtsa-imminent", "knipling", "honda", "mazda"}


def test_builtin_names():
    assert set(registry.names()) >= BUILTINS
    assert list(registry.names()) == sorted(registry.names())


def test_unknown_name_lists_known():
    with pytest.raises(registry.UnknownAlgorithmError) as err:
        registry.get("camp2")
    msg = str(err.value)
    assert "'camp2'" in msg
    for name in BUILTINS:
        assert name in msg


def test_duplicate_refused():
    with pytest.raises(ValueError, match="already registered.*camp"):
        registry.register("camp", lambda *a: None, p.CampParams)


def test_bad_registrations_refused():
    with pytest.raises(TypeError, match="callable"):
        registry.register("x-bad", 3, p.CampParams)
    with pytest.raises(TypeError, match="dataclass"):
        registry.register("x-bad", lambda *a: None, dict)
    with pytest.raises(TypeError, match="default"):
        registry.register("x-bad", lambda *a: None, p.CampParams, default=p.KniplingParams())
    with pytest.raises(ValueError, match="non-empty"):
        registry.register(" ", lambda *a: None, p.CampParams)
    assert "x-bad" not in registry.names()


@dataclass(frozen=True)
class TtcParams:
    ttc_min: float = 3.0  # s


def ttc_rule(R, vF, aF, vL, aL, params):
    closing = np.asarray(vF) - np.asarray(vL)
    with np.errstate(divide="ignore", invalid="ignore"):
        return (closing > 0) & (np.asarray(R) / closing <= params.ttc_min)


def test_user_algorithm_as_documented():
    registry.register("ttc-3s", ttc_rule, TtcParams)
    try:
        fcw = from_dict(FcwParams, {"algorithm": "ttc-3s"})
        f = registry.evaluator(fcw)
        out = f(np.array([29.0, 31.0, np.nan]), np.array([20.0] * 3), 0.0,
                np.array([10.0] * 3), 0.0)
        assert out.tolist() == [True, False, False]
        assert registry.params_for(fcw) == TtcParams()
    finally:
        registry.unregister("ttc-3s")
    # the frozen config does not consult the registry; loading a scenario does
    assert FcwParams(algorithm="ttc-3s").algorithm == "ttc-3s"
    with pytest.raises(ConfigError, match="registered FCW algorithms"):
        registry.check_name("ttc-3s")


def test_fcw_params_toml_tables_keep_setting_defaults():
    fcw = from_dict(FcwParams, {"algorithm": "nhtsa-early", "nhtsa_early": {"delay": 1.2},
                                "camp_alt": {"delay": 1.0}})
    assert registry.params_for(fcw).decel == pytest.approx(0.32 * 9.80665)
    assert registry.params_for(fcw).delay == 1.2
    assert registry.params_for(fcw, "nhtsa-imminent").decel == pytest.approx(0.55 * 9.80665)
    assert fcw.camp_alt.coefficients == "g"
    assert registry.params_for(fcw, "camp").coefficients == "ft"
    # round trip
    assert from_dict(FcwParams, to_dict(fcw)) == fcw


def test_fcw_params_validation():
    from cosim.scenario import load_scenario

    with pytest.raises(ConfigError, match="fcw.algorithm") as err:
        load_scenario(None, {"fcw.algorithm": "nope"})
    assert "nhtsa-early" in str(err.value)
    with pytest.raises(ConfigError, match="fcw.algorithm"):
        from_dict(FcwParams, {"algorithm": ""}, "fcw")
    with pytest.raises(ConfigError, match="period"):
        FcwParams(period=0.0)
    with pytest.raises(ConfigError, match="fcw.nhtsa_early.decel"):
        from_dict(FcwParams, {"nhtsa_early": {"decel": -1.0}}, "fcw")
    with pytest.raises(ConfigError, match="coefficients"):
        from_dict(FcwParams, {"camp": {"coefficients": "si"}})
    with pytest.raises(ConfigError, match="ttc_threshold"):
        p.WarningRuleParams(ttc_threshold=0.0)


def test_evaluator_levels_become_alerts():
    f = registry.evaluator(FcwParams(algorithm="nhtsa"))
    out = f(np.array([1.0, 500.0]), np.array([20.0, 20.0]), 0.0, 0.0, 0.0)
    assert out.dtype == bool
    assert out.tolist() == [True, False]
    f = registry.evaluator(FcwParams())
    assert not f(np.array([0.0]), np.array([30.0]), 0.0, 0.0, 0.0).any()


def test_episodes_holdoff():
    ep = AlertEpisodes(2, holdoff=0.3)
    seq = [  # (alert host0, alert host1)
        (1, 0), (1, 1), (0, 1), (1, 0), (0, 0), (0, 0), (0, 0), (1, 0), (1, 1)]
    new = [ep.update(0.1 * k, np.array(a, bool)).tolist() for k, a in enumerate(seq)]
    # host 0: new at 0; flicker off at 0.2 (< 0.3 s) keeps the episode; off from 0.4, at 0.7
    # it has been off 0.3 s -> episode over, new warning at 0.7
    assert [n[0] for n in new] == [True, False, False, False, False, False, False, True, False]
    # host 1: new at 0.1; off from 0.3; at 0.8 off 0.5 s -> new
    assert [n[1] for n in new] == [False, True, False, False, False, False, False, False, True]


def test_episodes_zero_holdoff_counts_every_rising_edge_and_reset():
    ep = AlertEpisodes(1, holdoff=0.0)
    got = [bool(ep.update(0.1 * k, np.array([a], bool))[0]) for k, a in
           enumerate([1, 1, 0, 1, 1])]
    assert got == [True, False, False, True, False]
    ep.reset([0])
    assert ep.update(0.6, np.array([True]))[0]
    with pytest.raises(ValueError, match="holdoff"):
        AlertEpisodes(1, -1.0)


def test_user_row_algorithm_runs_compiled_and_fused():
    """A row function registered by a user: its loop is the kernel (numpy callers), the same
    row compiles into the engine's fused FCW step, and it equals the vectorised rule."""
    from cosim import engine_kernel as ek

    @registry.row_algorithm({"ttc-row": TtcParams})
    def ttc_row(R, vF, aF, vL, aL, ttc_min):
        closing = vF - vL
        return closing > 0.0 and ttc_min * closing >= R

    algo = registry.register_row("ttc-row", ttc_row)
    try:
        assert algo.params_cls is TtcParams and algo.row is ttc_row
        assert ttc_row.arg_names == ("ttc_min",)
        rng = np.random.default_rng(2)
        X = [rng.uniform(0, 60, 500), rng.uniform(0, 30, 500), rng.uniform(-3, 3, 500),
             rng.uniform(0, 30, 500), rng.uniform(-3, 3, 500)]
        X[0][::50] = np.nan
        got = algo(*X)
        with np.errstate(invalid="ignore"):
            want = np.isfinite(X[0]) & (X[1] - X[3] > 0) & (X[0] <= 3.0 * (X[1] - X[3]))
        np.testing.assert_array_equal(got, want)
        np.testing.assert_array_equal(algo(*X, backend="numpy"), want)  # no reference: the loop
        g = registry.evaluator(FcwParams(algorithm="ttc-row")).bound
        assert g.row is ttc_row.row and g.scalars == (3.0,)
        alerts = ek.fcw_step_for(g.row).py_func.__globals__["_ALERTS"]
        np.testing.assert_array_equal(alerts(*X, g.scalars), want)
    finally:
        registry.unregister("ttc-row")
    with pytest.raises(TypeError, match="RowAlgorithm"):
        registry.register_row("x-bad", ttc_rule)
    assert "x-bad" not in registry.names()


def test_builtins_are_the_rows_of_builtins_py_with_their_tables():
    """Every built-in name comes from a row of cosim/fcw/builtins.py (no other list), and each
    has its [fcw.<name>] table of its params class in FcwParams (what adding one touches)."""
    from cosim.fcw import builtins

    from_rows = {name: cls for row in builtins.ALGORITHMS for name, cls in row.names.items()}
    assert set(from_rows) == BUILTINS
    fcw = FcwParams()
    for name, cls in from_rows.items():
        algo = registry.get(name)
        assert algo.row is not None and algo.params_cls is cls, name
        if name != "none":  # the no-warning baseline has no parameters, hence no table
            assert isinstance(fcw.table_for(name), cls), name
            assert registry.params_for(fcw, name) is fcw.table_for(name)
