"""Shared helpers of the driver tests: small hand-made populations and a point-mass plant."""

from __future__ import annotations

import numpy as np
import pytest

from cosim.driver.model import DriverModel
from cosim.driver.params import DriverParams
from cosim.driver.population import Population

A_MAX = 3.0  # m/s^2, test vehicle's maximum acceleration
B_MAX = 8.0  # m/s^2, test vehicle's maximum deceleration


def population(cls, tau=None, alpha=2.0, beta=2.0, v0=30.0, s0=2.0) -> Population:
    cls = np.asarray(cls, dtype=np.int8)
    n = cls.size
    if tau is None:
        tau = np.array([1.8, 2.5, 3.3])[cls]
    return Population(
        tau=np.broadcast_to(np.asarray(tau, float), n).copy(),
        cls=cls,
        alpha=np.full(n, alpha),
        beta=np.full(n, beta),
        v0=np.full(n, v0),
        s0=np.full(n, s0),
        delta=4.0,
    )


def model(cls=(1,), params: DriverParams | None = None, seed=0, **pop_kw) -> DriverModel:
    params = params or DriverParams(perception_noise=False, distracted_fraction=0.0)
    return DriverModel(
        population(cls, **pop_kw), params, 0.1, np.random.default_rng(seed), A_MAX, B_MAX
    )


def plant(pedal, v, a, dt=0.1, lag=0.2):
    """Point-mass car: pedal -> acceleration with a first-order lag, small resistance."""
    a_cmd = np.where(pedal > 0, pedal * A_MAX, pedal * B_MAX) - 0.2 - 0.0004 * v * v
    a = a + (a_cmd - a) * dt / lag
    a = np.where((v <= 0.0) & (a < 0.0), 0.0, a)
    v = np.maximum(v + a * dt, 0.0)
    return v, a


@pytest.fixture
def helpers():
    class H:
        pass

    h = H()
    h.population = population
    h.model = model
    h.plant = plant
    h.A_MAX, h.B_MAX = A_MAX, B_MAX
    return h
