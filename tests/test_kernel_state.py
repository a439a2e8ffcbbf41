"""The fused kernels' arguments are bound by name (cosim.kernel_state): each kernel's parameters
after the step's readings are exactly the fields the engine's providers hand it."""

from __future__ import annotations

import numpy as np
import pytest

from cosim.engine import Engine
from cosim.engine_kernel import dil_step, dil_step_road
from cosim.kernel_state import bind, named, params_of
from cosim.scenario import load_scenario
from cosim.sumo_bridge._road import road_step


def engine(net: str) -> Engine:
    return Engine(load_scenario(overrides={"network.net": net, "duration": 1.0,
                                           "fleet.vehicles": 20, "population.exact_counts": [],
                                           "output.progress": False}))


@pytest.mark.parametrize(("net", "kernel"), [("ring_2km", dil_step),
                                             ("urban_grid", dil_step_road)])
def test_fused_tail_is_the_kernel_signature_by_name(net, kernel):
    eng = engine(net)
    assert eng._dil_step is kernel
    names = params_of(kernel)
    tail = names[names.index("lane_edge"):]
    assert len(eng._fused_tail) == len(tail)
    b, d, dyn = eng.bridge, eng.driver, eng.dyn
    by_name = dict(zip(tail, eng._fused_tail))
    # spot checks: the right object under each name (a reordering would swap them)
    assert by_name["st_pos"] is b.state.pos and by_name["st_speed"] is b.state.speed
    assert by_name["gap"] is b.state.gap and by_name["leader_speed"] is b.state.leader_speed
    assert by_name["speed"] is dyn.speed and by_name["accel"] is dyn.accel
    assert by_name["present"] is eng._present
    assert by_name["last_distracted"] is eng.last_distracted
    assert by_name["f"] is d.kernel_args()[0] and by_name["table"] is d.kernel_args()[-1]
    if eng.road is not None:
        r = eng.road
        assert by_name["r_out_gap"] is r.gap and by_name["r_par"] is r.par
        assert by_name["r_v0_out"] is d.v0 and by_name["r_beta"] is d.beta
        # the road's own block is road_step's signature after the fleet's arguments
        assert tuple(r.kernel_state()) == params_of(road_step)[params_of(road_step).index("beta"):]


def test_bind_names_what_is_missing_and_named_checks_the_count():
    def k(a, b, c):
        return a

    with pytest.raises(KeyError, match=r"\['c'\]"):
        bind(k, {"a": 1, "b": 2}, "a")
    assert bind(k, {"c": 3, "b": 2, "a": 1}, "b") == (2, 3)
    assert named(k, (np.zeros(1), 2), 1)["c"] == 2
    with pytest.raises(ValueError, match="takes 2 arguments"):
        named(k, (1,), 1)


def fcw_engine(**over) -> Engine:
    return Engine(load_scenario(overrides={"duration": 1.0, "fleet.vehicles": 20,
                                           "population.exact_counts": [],
                                           "output.progress": False, "fcw.algorithm": "camp",
                                           **over}))


def test_fcw_step_arguments_are_the_kernel_signature_by_name():
    """The FCW stage binds the fused FCW step's arguments after (t, jlast) by name: they are
    exactly the stage's own fields, the episodes', the drivers' alert state, the fleet's and
    the radio's, and each name holds the right object."""
    from cosim.engine_kernel import fcw_finish, fcw_prepare
    from cosim.fcw.stage import FLEET
    from cosim.network._kernels import estimate_lazy

    eng = fcw_engine()
    fcw = eng.fcw
    step = fcw._step
    assert step is not None  # CAMP is a row algorithm: one fused call
    names = params_of(step)
    assert names[:2] == ("t", "jlast")
    radio_names = tuple(eng.radio.estimate_kernel_state())
    # the radio's block is estimate_lazy's signature between jlast and out
    lazy = params_of(estimate_lazy)
    assert radio_names == lazy[lazy.index("jlast") + 1:lazy.index("out")]
    own = ("par", "min_speed")
    episodes = tuple(fcw.episodes.kernel_state())
    assert names[2:] == (*own, *episodes, "respond", "realert", "b", "f",
                         *FLEET[:6], *radio_names)
    by_name = dict(zip(names[2:], fcw._step_args))
    st, d = eng.bridge.state, eng.driver.kernel_state()
    assert by_name["in_episode"] is fcw.episodes.in_episode
    assert by_name["off_since"] is fcw.episodes.off_since
    assert by_name["threshold"] == fcw.episodes.threshold
    assert by_name["b"] is d["b"] and by_name["f"] is d["f"]
    assert by_name["on"] is eng._on and by_name["leader"] is st.leader
    assert by_name["v"] is eng.dyn.speed and by_name["a"] is eng.dyn.accel
    assert by_name["x"] is st.x and by_name["y"] is st.y
    assert by_name["par"] is fcw.algorithm.bound.scalars
    # jlast and the bound radio block are what the radio's own estimate passes
    args = eng.radio.estimate_kernel_args()
    assert args[0] == eng.radio.last_batch
    assert all(a is b for a, b in zip(args[1:], (by_name[k] for k in radio_names)))
    # the two calls around a user's algorithm: the same fields, split at the algorithm
    p, f = params_of(fcw_prepare), params_of(fcw_finish)
    assert p[:2] == ("t", "jlast") and p[2:] == (*FLEET[:6], *radio_names)
    assert f[:4] == ("hosts", "alert_h", "valid", "t")
    assert f[4:] == ("v", "min_speed", *episodes, "respond", "realert", "b", "f")


def test_fcw_stage_in_shadow_mode_and_on_the_numpy_radio():
    """Without responding drivers the alert state is an empty stand-in; a radio without a
    compiled estimate (eager reception) leaves the stage staged."""
    eng = fcw_engine(**{"fcw.driver_response": False})
    by_name = dict(zip(params_of(eng.fcw._step)[2:], eng.fcw._step_args))
    assert by_name["respond"] is False and by_name["b"].shape == (1, 0)
    eng = fcw_engine(**{"radio.reception": "eager"})
    assert not eng.fcw.compiled and eng.fcw._step is None
