"""The driver model in closed loop with the real vehicle dynamics (cosim.dynamics)."""

from __future__ import annotations

import numpy as np
import pytest

from cosim.driver import EMERGENCY, FOLLOWING, DriverModel, DriverParams
from cosim.driver.idm import equilibrium_gap
from cosim.driver.population import Population

L = pytest.importorskip("cosim.dynamics.longitudinal")
from cosim.dynamics.params import VehicleParams  # noqa: E402

DT = 0.1


def fleet(tau, cls):
    n = len(tau)
    return Population(
        tau=np.array(tau, float), cls=np.array(cls, np.int8), alpha=np.full(n, 2.0),
        beta=np.full(n, 2.0), v0=np.full(n, 30.0), s0=np.full(n, 2.0), delta=4.0,
    )


def test_followers_settle_at_equilibrium_with_real_dynamics():
    vp = VehicleParams()
    tau, cls = [1.8, 2.5, 3.5], [0, 1, 2]
    m = DriverModel(fleet(tau, cls), DriverParams(perception_noise=False, distracted_fraction=0.0), DT,
                    np.random.default_rng(0), L.max_acceleration(vp), L.max_deceleration(vp))
    st = L.init_state(3, 20.0, vp)
    gap, vl = np.full(3, 80.0), 15.0
    for k in range(2500):
        ped = m.step(k * DT, st.speed, st.accel, gap, np.full(3, vl), np.ones(3, bool))
        st = L.step(st, ped, DT, vp, out=st)
        gap += (vl - st.speed) * DT
        assert np.all(gap > 5.0)
    np.testing.assert_allclose(gap, equilibrium_gap(vl, 30.0, np.array(tau), 2.0), rtol=0.01)
    np.testing.assert_allclose(st.speed, vl, atol=0.02)
    assert np.all(m.state == FOLLOWING)


def test_alert_brings_full_braking_and_a_stop():
    vp = VehicleParams()
    b_max = L.max_deceleration(vp)
    m = DriverModel(fleet([2.5], [1]), DriverParams(perception_noise=False, distracted_fraction=0.0,
                                                    alert_response="full"), DT,
                    np.random.default_rng(0), L.max_acceleration(vp), b_max)
    st = L.init_state(1, 25.0, vp)
    decel, gap, states = [], np.array([120.0]), []
    for k in range(400):
        # a stopped car 120 m ahead, alert at 2.0 s
        ped = m.step(k * DT, st.speed, st.accel, gap, np.zeros(1), np.array([True]))
        if k == 20:
            m.alert(np.array([0]), k * DT)
        st = L.step(st, ped, DT, vp, out=st)
        gap -= st.speed * DT
        states.append(m.state[0])
        if 33 <= k < 40:
            assert m.state[0] == EMERGENCY
            decel.append(-st.accel[0])
    assert min(decel[2:]) > 0.9 * b_max  # hard braking: close to the car's limit
    assert states[32] != EMERGENCY
    assert st.speed[0] < 1e-3  # stopped (after creeping up to s0 with anticipation)
    assert m.state[0] != EMERGENCY  # stopped: emergency over
    assert gap[0] > 1.9  # at s0 = 2 m, no contact
