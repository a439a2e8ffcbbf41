"""The radio in parts (issue 16): the facade picks one reception strategy and delegates to it
(no method reassigned on the instance), and the parts are captured and restored together by
cosim.snapshot (the SimPy process restarted from plain state)."""

from __future__ import annotations

import types

import numpy as np
import pytest
import simpy

from cosim.network import Radio, RadioParams
from cosim.network.radio import RECEPTIONS
from cosim.network.reception import Reception
from cosim.snapshot import capture, restore

OPERATIONS = ("set_truth", "batch", "estimate", "record_tracking_error", "reset_rows")


@pytest.mark.parametrize("reception", ["lazy", "eager"])
@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_one_strategy_per_reception_and_backend(reception, backend):
    radio = Radio(simpy.Environment(), RadioParams(reception=reception), 4,
                  np.random.default_rng(0), backend=backend)
    strategy = type(radio.reception)
    assert strategy is RECEPTIONS[reception, backend]
    assert not [k for k, v in vars(radio).items() if isinstance(v, types.MethodType)]
    for name in OPERATIONS:  # the whole interface is implemented
        assert getattr(strategy, name) is not getattr(Reception, name), name
    fused = reception == "lazy" and backend == "numba"
    assert (radio.estimate_kernel_args() is not None) == fused


@pytest.mark.parametrize("reception", ["lazy", "eager"])
@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_restored_radio_continues_as_the_uninterrupted_one(ring_truth, reception, backend):
    """Capture after 2 s, run 2 s more, restore, restart the process in a fresh environment at
    the snapshot's time: the same 2 s again, the same estimates and metrics."""
    n, dt = 30, 0.1
    params = RadioParams(reception=reception, metrics_every=3)
    env = simpy.Environment()
    radio = Radio(env, params, n, np.random.default_rng(3), step=dt, backend=backend)
    hosts = np.arange(n)
    targets = (hosts + 1) % n

    def steps(env, k0, k1):
        out = []
        for k in range(k0, k1):
            radio.set_truth(k * dt, *ring_truth(n, 1500.0, k * dt))
            env.run(until=(k + 1) * dt)
            est = radio.estimate(hosts, targets, (k + 1) * dt)
            out.append(np.where(est.valid, est.age, np.inf))
            if k == k0 + 7:
                radio.reset_rows([4])
        return np.array(out), radio.metrics()

    steps(env, 0, 20)
    snap = capture(radio)
    first = steps(env, 20, 40)
    restore(radio, snap)
    radio.restart(simpy.Environment(initial_time=20 * dt))
    again = steps(radio.env, 20, 40)
    np.testing.assert_array_equal(first[0], again[0])
    assert first[1] == again[1]
    assert np.isfinite(first[0]).mean() > 0.5
