"""NHTSA's general miss-distance rule against a brute-force simulation of the two-vehicle motion.

The simulation steps both vehicles on a fine time grid (dt = 5 ms) under the NHTSA assumptions
(FCW.md 2): during the delay both keep their accelerations, then the host decelerates at A; the
lead keeps a_L; speeds never go negative. It integrates the speed step by step (trapezoid) and
takes the minimum gap over the grid. It shares no code with the closed-form rule. The two must
agree within 2 mm: the grid samples the minimum within dt/2 of where the closing speed is ~0, so
the sampling error is of order |a_rel| dt^2 (about 1e-4 m here).
"""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from cosim.fcw import algorithms as alg
from cosim.fcw.params import NhtsaParams

G = 9.80665
DT = 0.005
TOL = 2e-3


def brute_min_gap(R, vF, aF, vL, aL, A, params: NhtsaParams):
    """Minimum gap over a fine time grid, by explicit time stepping; (m,) arrays."""
    td = np.where(aF <= -params.braking_decel, params.delay_braking, params.delay)
    n_td = np.rint(td / DT).astype(int)
    assert np.allclose(n_td * DT, td)
    gap = R.astype(float).copy()
    vf, vl = vF.astype(float).copy(), vL.astype(float).copy()
    best = gap.copy()
    k = 0
    while True:
        af = np.where(k < n_td, aF, -A)
        vf_new = np.maximum(vf + af * DT, 0.0)
        vl_new = np.maximum(vl + aL * DT, 0.0)
        gap = gap + 0.5 * (vl + vl_new) * DT - 0.5 * (vf + vf_new) * DT
        vf, vl = vf_new, vl_new
        best = np.minimum(best, gap)
        k += 1
        # once the host has stopped after the delay, the gap can no longer shrink
        if k >= n_td.max() and not np.any(vf > 0.0):
            return best
        if k > 100_000:
            raise RuntimeError("brute-force simulation did not end")


state = st.tuples(
    st.floats(-2.0, 150.0),  # R
    st.floats(0.0, 40.0),  # vF
    st.floats(-8.0, 4.0),  # aF
    st.floats(0.0, 40.0),  # vL
    st.floats(-9.0, 4.0),  # aL
    st.floats(0.25 * G, 0.6 * G),  # A
)


@settings(max_examples=60, deadline=None)
@given(st.lists(state, min_size=1, max_size=24))
def test_miss_distance_matches_brute_force(states):
    R, vF, aF, vL, aL, A = (np.array(c, dtype=float) for c in zip(*states))
    params = NhtsaParams()
    exact = alg.nhtsa_miss_distance(R, vF, aF, vL, aL, params, decel=A)
    brute = brute_min_gap(R, vF, aF, vL, aL, A, params)
    np.testing.assert_allclose(exact, brute, atol=TOL, rtol=0)


def test_miss_distance_matches_brute_force_many_random_states():
    rng = np.random.default_rng(20240601)
    m = 4000
    R = rng.uniform(-2, 150, m)
    vF = rng.uniform(0, 40, m)
    aF = rng.uniform(-8, 4, m)
    vL = rng.uniform(0, 40, m)
    aL = rng.uniform(-9, 4, m)
    # edge cases: stopped vehicles, zero accelerations, equal speeds
    vL[:300] = 0.0
    aL[300:600] = 0.0
    aF[600:900] = 0.0
    vL[900:1100] = vF[900:1100]
    vF[1100:1200] = 0.0
    A = rng.choice([0.32 * G, 0.40 * G, 0.55 * G], m)
    params = NhtsaParams()
    exact = alg.nhtsa_miss_distance(R, vF, aF, vL, aL, params, decel=A)
    brute = brute_min_gap(R, vF, aF, vL, aL, A, params)
    np.testing.assert_allclose(exact, brute, atol=TOL, rtol=0)
    # the sample covers both sides of the alert threshold and predicted contact
    assert (exact < 0).any()
    assert (exact > 10).any()


def test_brute_force_would_catch_a_wrong_rule():
    """Honesty check: a rule that only looks at the final stop (a common shortcut) disagrees
    with the simulation when the lead is faster now but brakes later harder (closest approach
    while both move)."""
    R, vF, aF, vL, aL, A = (np.array([x]) for x in (10.0, 25.0, 0.0, 20.0, -1.0, 0.4 * G))
    params = NhtsaParams()
    brute = brute_min_gap(R, vF, aF, vL, aL, A, params)
    # stop-only shortcut: gap when both have stopped
    td = 1.6
    shortcut = R + vL**2 / (2 * 1.0) - vF * td - vF**2 / (2 * A)
    assert abs(shortcut[0] - brute[0]) > 1.0
    exact = alg.nhtsa_miss_distance(R, vF, aF, vL, aL, params, decel=A)
    assert abs(exact[0] - brute[0]) < TOL
