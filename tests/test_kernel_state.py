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
