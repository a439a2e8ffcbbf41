"""The crash aftermath's bookkeeping without SUMO (a bridge that is not started): momentum
exchange, chains of wrecks, the slide, the block clock from rest, pile-ups."""

import math

import numpy as np
import pytest

from cosim.sumo_bridge.aftermath import Aftermath, G
from cosim.sumo_bridge.bridge import Collision, SumoBridge


@pytest.fixture
def am(ring_net):
    b = SumoBridge(ring_net, n=4, step_length=0.1, seed=1)
    b.state.active[:] = True
    return Aftermath(b, 2.0, 2.0, 5.0, 60.0, np.random.default_rng(0), restitution=0.1,
                     decel=0.8 * G)


def _c(t, a, b, va, vb):
    return Collision(t, a, b, va, vb, "e0_0", 100.0, "collision")


def test_exchange_conserves_momentum_and_separates_by_restitution(am):
    (ev,) = am.on_collisions([_c(1.0, 0, 1, 20.0, 5.0)], 1.0)
    v1, v2 = ev.collider_speed_after, ev.victim_speed_after
    assert v1 + v2 == pytest.approx(25.0)  # equal masses
    assert v2 - v1 == pytest.approx(0.1 * 15.0)  # e = separation / approach speed
    assert ev.collider_delta_v == pytest.approx(8.25) == ev.victim_delta_v
    assert am.sliding[[0, 1]].all() and not np.isfinite(am.clear_at[[0, 1]]).any()


def test_not_closing_exchanges_nothing(am):
    (ev,) = am.on_collisions([_c(1.0, 0, 1, 5.0, 8.0)], 1.0)  # e.g. a side contact
    assert (ev.collider_speed_after, ev.victim_speed_after) == (5.0, 8.0)
    assert ev.collider_delta_v == 0.0


def test_slide_to_rest_then_the_block_clock_runs(am):
    (ev,) = am.on_collisions([_c(1.0, 0, 1, 10.0, 0.0)], 1.0)
    t, dt, dist = 1.0, 0.1, {0: 0.0, 1: 0.0}
    while am.any_sliding:
        rows, v, a = am.slide(t, dt)
        for r, vr in zip(rows, v):
            dist[int(r)] += vr * dt
        assert np.all(a >= -0.8 * G - 1e-9)
        t = round(t + dt, 10)
    steps = math.ceil(ev.victim_speed_after / (0.8 * G * dt))
    assert t == pytest.approx(1.0 + steps * dt)  # the victim (faster after) stops last
    assert ev.victim_slide == pytest.approx(dist[1]) and ev.collider_slide == pytest.approx(dist[0])
    assert am.clear_at[1] == pytest.approx(t + 2.0)  # block time from rest
    assert ev.block_until == pytest.approx(max(am.clear_at[0], am.clear_at[1]))


def test_a_wreck_pushed_again_restarts_its_clock_and_a_chain_pushes(am):
    am.on_collisions([_c(1.0, 0, 1, 10.0, 0.0)], 1.0)
    for k in range(30):
        am.slide(1.0 + 0.1 * k, 0.1)
    assert not am.any_sliding and np.isfinite(am.clear_at[1])
    # row 2 runs into wreck 0 (a pile-up); wreck 0 then touches wreck 1: pushed too
    (ev,) = am.on_collisions([_c(5.0, 2, 0, 12.0, 0.0)], 5.0, [(0, 1)])
    assert ev.pile_up and not ev.collider_wrecked
    assert ev.wrecks == (2,)
    v0 = am.wreck_speed[0]
    assert am.wreck_speed[0] < am.wreck_speed[1] and am.wreck_speed[1] > 0
    assert am.wreck_speed[0] + am.wreck_speed[1] == pytest.approx(6.6)  # 12 (1.1)/2 shared
    assert v0 > 0 and not np.isfinite(am.clear_at[[0, 1, 2]]).any()  # clocks wait for rest
    # a sliding wreck that hits a moving vehicle is a new crash, its collider a wreck
    (ev2,) = am.on_collisions([_c(5.1, 1, 3, 3.0, 1.0)], 5.1)
    assert ev2.collider_wrecked and ev2.wrecks == (3,)


def test_instant_stop(ring_net):
    b = SumoBridge(ring_net, n=2, step_length=0.1, seed=1)
    a = Aftermath(b, 3.0, 3.0, 5.0, 60.0, np.random.default_rng(0), stop="instant")
    (ev,) = a.on_collisions([_c(2.0, 0, 1, 10.0, 4.0)], 2.0)
    assert (ev.collider_delta_v, ev.victim_delta_v) == (10.0, 4.0)
    assert not a.any_sliding and ev.block_until == pytest.approx(5.0)
