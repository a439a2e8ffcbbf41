"""IDM reference acceleration: known answers, Treiber's clamp, monotonicity, vectorisation."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from cosim.driver.idm import equilibrium_gap, idm_acceleration

ONE = np.ones(1)


def a1(v, gap, vl, v0=30.0, tau=1.5, s0=2.0, alpha=1.5, beta=2.0, b_floor=None):
    return float(
        idm_acceleration(
            v * ONE, gap * ONE, vl * ONE, v0 * ONE, tau * ONE, s0 * ONE, alpha * ONE,
            beta * ONE, 4.0, b_floor=b_floor,
        )[0]
    )


def scalar_idm(v, gap, vl, v0, tau, s0, alpha, beta, delta=4.0):
    """Textbook scalar IDM (Treiber & Kesting 2013 eq. 11.3-11.4, clamped dynamic term)."""
    s_star = s0 + max(0.0, v * tau + v * (v - vl) / (2.0 * (alpha * beta) ** 0.5))
    return alpha * (1.0 - (v / v0) ** delta - (s_star / gap) ** 2)


def test_free_road_known_answers():
    assert a1(0.0, np.inf, 0.0) == 1.5  # standing start: alpha
    assert abs(a1(30.0, np.inf, 0.0)) < 1e-12  # at desired speed: zero
    assert np.isclose(a1(15.0, np.inf, 0.0), 1.5 * (1 - 0.5**4))
    assert a1(40.0, np.inf, 0.0) < 0.0  # above desired speed: slows


def test_equilibrium_gap_gives_zero_acceleration():
    for v in (0.0, 5.0, 15.0, 25.0):
        s_e = float(equilibrium_gap(v, 30.0, 1.5, 2.0))
        assert abs(a1(v, s_e, v)) < 1e-12
        assert a1(v, s_e * 1.1, v) > 0.0 > a1(v, s_e * 0.9, v)
    assert float(equilibrium_gap(0.0, 30.0, 1.5, 2.0)) == 2.0  # standstill: s0


def test_hand_computed_value():
    # v 20, leader 15, gap 30: s* = 2 + 20*1.5 + 20*5/(2*sqrt(3)) = 32 + 28.8675
    s_star = 32.0 + 100.0 / (2.0 * np.sqrt(3.0))
    expect = 1.5 * (1.0 - (20.0 / 30.0) ** 4 - (s_star / 30.0) ** 2)
    assert np.isclose(a1(20.0, 30.0, 15.0), expect, rtol=1e-12)


def test_treiber_clamp_no_braking_when_leader_pulls_away():
    # without the clamp, a very fast leader makes s* negative and (s*/s)^2 > 0 brakes
    fast = a1(10.0, 8.0, 60.0)
    assert np.isclose(fast, 1.5 * (1 - (10 / 30) ** 4 - (2.0 / 8.0) ** 2))
    unclamped = 1.5 * (1 - (10 / 30) ** 4 - ((2 + 15 + 10 * -50 / (2 * np.sqrt(3))) / 8) ** 2)
    assert unclamped < fast


def test_overlap_and_floor():
    assert np.isfinite(a1(10.0, 0.0, 10.0))
    assert a1(10.0, 0.0, 10.0, b_floor=8.0) == -8.0
    assert a1(10.0, -3.0, 10.0, b_floor=8.0) == -8.0


speeds = st.floats(0.0, 45.0)
gaps = st.floats(0.05, 500.0)
params = st.tuples(
    st.floats(5.0, 45.0), st.floats(0.5, 4.0), st.floats(0.5, 5.0), st.floats(0.5, 3.0),
    st.floats(0.5, 3.0),
)


@settings(max_examples=200, deadline=None)
@given(speeds, gaps, gaps, speeds, params)
def test_monotone_in_gap(v, g1, g2, vl, p):
    lo, hi = sorted((g1, g2))
    v0, tau, s0, al, be = p
    assert a1(v, lo, vl, v0, tau, s0, al, be, 9.0) <= a1(v, hi, vl, v0, tau, s0, al, be, 9.0)


@settings(max_examples=200, deadline=None)
@given(speeds, gaps, speeds, speeds, params)
def test_monotone_in_leader_speed(v, g, u1, u2, p):
    lo, hi = sorted((u1, u2))
    v0, tau, s0, al, be = p
    assert a1(v, g, lo, v0, tau, s0, al, be, 9.0) <= a1(v, g, hi, v0, tau, s0, al, be, 9.0)


@settings(max_examples=50, deadline=None)
@given(st.integers(1, 40), st.integers(0, 2**32 - 1))
def test_vectorised_equals_scalar_and_permutes(n, seed):
    rng = np.random.default_rng(seed)
    v = rng.uniform(0, 40, n)
    g = rng.uniform(0.5, 300, n)
    vl = rng.uniform(0, 40, n)
    v0 = rng.uniform(10, 40, n)
    tau = rng.uniform(0.5, 4, n)
    s0 = rng.uniform(1, 4, n)
    al = rng.uniform(1, 3, n)
    be = rng.uniform(1, 3, n)
    out = idm_acceleration(v, g, vl, v0, tau, s0, al, be, 4.0)
    ref = [scalar_idm(*x) for x in zip(v, g, vl, v0, tau, s0, al, be)]
    np.testing.assert_allclose(out, ref, rtol=1e-12, atol=1e-12)
    perm = rng.permutation(n)
    args = [x[perm] for x in (v, g, vl, v0, tau, s0, al, be)]
    np.testing.assert_array_equal(idm_acceleration(*args, 4.0), out[perm])
