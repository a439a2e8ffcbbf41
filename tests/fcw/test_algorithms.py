"""FCW algorithms against hand-computed closed forms (FCW.md) and basic properties."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cosim.fcw import algorithms as alg
from cosim.fcw import params as p
from cosim.fcw import registry

G = 9.80665
FT = 0.3048
MPH = 0.44704


def arr(*xs):
    return [np.atleast_1d(np.asarray(x, dtype=float)) for x in xs]


# ------------------------------------------------------------------------------------------
# CAMP, hand-computed (ft/s arithmetic done by hand, then converted)


def camp_rw(R, vF, aF, vL, aL, params=None):
    return alg.camp_warning_range(*arr(R, vF, aF, vL, aL), params or p.CampParams())[0]


def test_camp_lead_stopped():
    # v_Fp = 20, r_d = 41; closing 65.6168 ft/s; d_req = -5.308 - 0.086*65.6168 = -10.95104 ft/s^2
    Dh = 10.95104 * FT  # 3.33788 m/s^2
    assert Dh == pytest.approx(3.33788, abs=1e-5)
    assert camp_rw(80, 20, 0, 0, 0) == pytest.approx(41 + 400 / (2 * Dh), abs=1e-4)
    assert camp_rw(80, 20, 0, 0, 0) == pytest.approx(100.918, abs=1e-3)


def test_camp_lead_slower_constant_speed():
    # moving: d_req = -5.308 + 2.570 - 0.086*(10/0.3048) = -5.55952 ft/s^2
    Dh = 5.55952 * FT
    assert camp_rw(30, 20, 0, 10, 0) == pytest.approx(20.5 + 100 / (2 * Dh), abs=1e-3)
    assert camp_rw(30, 20, 0, 10, 0) == pytest.approx(50.007, abs=1e-3)


def test_camp_lead_braking_speeds_equalise():
    # lead 20 m/s braking 2 m/s^2: v_Lp = 15.9, s_L = 36.7975, r_d = 4.2025, closing 4.1
    # d_req = -5.308 + 0.685*(-2/0.3048) + 2.570 - 0.086*(4.1/0.3048) = -8.38957 ft/s^2
    Dh = 8.38957 * FT  # 2.55714; Dh - DL = 0.55714, t_eq 7.36 s < lead stop 7.95 s
    expect = 4.2025 + 4.1**2 / (2 * (Dh - 2.0))
    assert camp_rw(10, 20, 0, 20, -2) == pytest.approx(expect, abs=1e-3)
    assert expect == pytest.approx(19.289, abs=1e-2)


def test_camp_lead_stops_first():
    # lead 10 m/s braking 4: v_Lp = 1.8, s_L = 12.095, r_d = 28.905, closing 18.2
    # d_req = -5.308 + 0.685*(-4/0.3048) + 2.570 - 0.086*(18.2/0.3048) = -16.86267 ft/s^2
    Dh = 16.86267 * FT  # 5.13974 > DL = 4 but t_eq = 15.97 s > lead stop 0.45 s
    expect = 28.905 + 400 / (2 * Dh) - 1.8**2 / (2 * 4.0)
    assert camp_rw(10, 20, 0, 10, -4) == pytest.approx(expect, abs=1e-3)
    assert expect == pytest.approx(67.412, abs=1e-2)


def test_camp_lead_stops_within_delay():
    # lead 4 m/s braking 4 stops at 1 s (< t_d): s_L = 2, v_Lp = 0 -> stopped-lead branch
    # lead-moving flag is 'now' (moving): d_req = -5.308 + 0.685*(-4/0.3048) + 2.570
    #   - 0.086*(20/0.3048)
    d = -5.308 + 0.685 * (-4 / FT) + 2.570 - 0.086 * (20 / FT)
    Dh = -d * FT
    assert camp_rw(10, 20, 0, 4, -4) == pytest.approx(41 - 2 + 400 / (2 * Dh), abs=1e-6)


def test_camp_not_closing_and_accelerating_lead_cap():
    assert camp_rw(5, 10, 0, 20, 0) == 0.0  # r_d < 0, BOR = 0
    # lead accelerating hard: d_req > 0 -> capped at 0.05 g deceleration
    # vF 20, aF 0; lead 19, +5 m/s^2: v_Lp = 29.25 -> not closing at brake onset -> BOR = 0
    rw = camp_rw(5, 20, 0, 19, 5)
    assert rw == 0.0
    # d_req positive but still closing: lead 10 m/s, +3 m/s^2 (v_Lp 16.15 < 20)
    d = -5.308 + 0.685 * (3 / FT) + 2.570 - 0.086 * ((20 - 16.15) / FT)
    assert d > -0.05 * G / FT  # the cap binds
    s_l = 10 * 2.05 + 1.5 * 2.05**2
    expect = 41 - s_l + (20 - 16.15) ** 2 / (2 * 0.05 * G)
    assert camp_rw(5, 20, 0, 10, 3) == pytest.approx(expect, abs=1e-6)


def test_camp_alternative_coefficients():
    # g/mph set, lead stopped, host 20 m/s: d_req = -0.164 - 0.00368*44.7387 = -0.328638 g
    Dh = (0.164 + 0.00368 * 20 / MPH) * G
    assert Dh == pytest.approx(0.328638 * G, abs=1e-5)
    rw = camp_rw(80, 20, 0, 0, 0, p.CampAltParams())
    assert rw == pytest.approx(41 + 400 / (2 * Dh), abs=1e-4)
    assert rw == pytest.approx(103.057, abs=1e-3)
    alert = registry.get("camp-alt")(*arr([103.0, 103.2], 20, 0, 0, 0))
    assert alert.tolist() == [True, False]


def test_camp_alert_is_range_below_warning_range():
    a = registry.get("camp")(*arr([100.9, 101.0], 20, 0, 0, 0))
    assert a.tolist() == [True, False]


# ------------------------------------------------------------------------------------------
# NHTSA closed forms (host at constant speed during the delay)


def miss(R, vF, aF, vL, aL, A=0.4 * G):
    return alg.nhtsa_miss_distance(*arr(R, vF, aF, vL, aL), p.NhtsaParams(decel=A))[0]


@pytest.mark.parametrize("A", [0.32 * G, 0.40 * G, 0.55 * G])
def test_nhtsa_lead_stopped(A):
    assert miss(80, 25, 0, 0, 0, A) == pytest.approx(80 - 25 * 1.6 - 25**2 / (2 * A), abs=1e-9)


@pytest.mark.parametrize("A", [0.32 * G, 0.55 * G])
def test_nhtsa_lead_slower_constant(A):
    expect = 40 - (25 - 15) * 1.6 - (25 - 15) ** 2 / (2 * A)
    assert miss(40, 25, 0, 15, 0, A) == pytest.approx(expect, abs=1e-9)


def test_nhtsa_lead_braking_speeds_equalise():
    A, vF, vL, DL, R, td = 0.4 * G, 25.0, 20.0, 1.0, 30.0, 1.6
    vL1 = vL - DL * td
    assert (vF - vL1) / (A - DL) <= vL1 / DL
    R1 = R + vL * td - DL * td**2 / 2 - vF * td
    assert miss(R, vF, 0, vL, -DL, A) == pytest.approx(R1 - (vF - vL1) ** 2 / (2 * (A - DL)))


def test_nhtsa_lead_stops_before_host():
    A, vF, vL, DL, R, td = 0.32 * G, 25.0, 15.0, 6.0, 60.0, 1.6
    expect = R + vL**2 / (2 * DL) - vF * td - vF**2 / (2 * A)
    assert miss(R, vF, 0, vL, -DL, A) == pytest.approx(expect, abs=1e-9)


def test_nhtsa_host_braking_uses_short_delay():
    # host braking at 2 m/s^2 (>= 1 m/s^2): t_d = 0.5; lead stopped
    vF, aF, A, R = 20.0, -2.0, 0.4 * G, 60.0
    v1 = vF + aF * 0.5
    expect = R - (vF * 0.5 + 0.5 * aF * 0.25) - v1**2 / (2 * A)
    assert miss(R, vF, aF, 0, 0, A) == pytest.approx(expect, abs=1e-9)
    # below the braking threshold: t_d = 1.6
    v1 = vF - 0.5 * 1.6
    expect = R - (vF * 1.6 - 0.25 * 1.6**2) - v1**2 / (2 * A)
    assert miss(R, vF, -0.5, 0, 0, A) == pytest.approx(expect, abs=1e-9)


def test_nhtsa_faster_lead_that_brakes_harder():
    # lead faster now (opening) but braking at 8 m/s^2: the closest approach comes at the
    # host's stop, after the lead has stopped.
    A, vF, vL, R = 0.4 * G, 20.0, 22.0, 20.0
    expect = R + vL**2 / (2 * 8.0) - 20 * 1.6 - vF**2 / (2 * A)
    assert miss(R, vF, 0, vL, -8, A) == pytest.approx(expect, abs=1e-9)
    # lead faster and steady: the gap only opens; miss distance = R
    assert miss(R, vF, 0, vL, 0, A) == pytest.approx(R)


def test_nhtsa_threshold_and_levels():
    vF, vL = 25.0, 0.0
    th = 2.0 + 0.1 * vF
    # ranges at which each setting's miss distance equals the threshold
    r_at = {A: th + vF * 1.6 + vF**2 / (2 * A) for A in (0.32 * G, 0.40 * G, 0.55 * G)}
    early, inter, imm = (r_at[0.32 * G], r_at[0.40 * G], r_at[0.55 * G])
    assert early > inter > imm
    eps = 1e-6
    R = np.array([early + 1, early - eps, inter - eps, imm - eps])
    lv = registry.get("nhtsa")(*arr(R, vF, 0, vL, 0))
    assert lv.tolist() == [0, 1, 2, 3]
    for name, k in (("nhtsa-early", 1), ("nhtsa-intermediate", 2), ("nhtsa-imminent", 3)):
        assert registry.get(name)(*arr(R, vF, 0, vL, 0)).tolist() == [i >= k for i in range(4)]


# ------------------------------------------------------------------------------------------
# Knipling


def test_knipling_closed_forms():
    kp = p.KniplingParams()
    rw = alg.knipling_warning_range(*arr([50, 50, 50], [20, 20, 30], 0, [0, 10, 0], [0, -3, 0]), kp)
    DF = 0.6 * G
    assert rw[0] == pytest.approx(20 * 2.05 + 400 / (2 * DF))  # stopped lead: 74.9905
    assert rw[0] == pytest.approx(74.9905, abs=1e-3)
    assert rw[1] == pytest.approx(20 * 2.05 + 400 / (2 * DF) - 100 / 6)
    assert rw[2] == 100.0  # clipped
    f = registry.get("knipling")
    assert f(*arr([74.9, 75.1], 20, 0, 0, 0)).tolist() == [True, False]
    # lead slower at constant speed: undefined -> never alerts, even at 1 m
    assert not f(*arr(1.0, 20, 0, 10, 0))[0]
    # lead braking but faster than the host: no alert
    assert not f(*arr(1.0, 10, 0, 20, -3))[0]
    # nearly stopped lead (0.3 m/s < 1 mph) not braking: stopped-lead branch
    assert f(*arr(70.0, 20, 0, 0.3, 0))[0]


# ------------------------------------------------------------------------------------------
# Extras


def test_honda_and_mazda():
    h = registry.get("honda")
    # v_rel = 10: d_w = 28.2
    assert h(*arr([28.1, 28.3, 1.0], [20, 20, 10], 0, [10, 10, 12], 0)).tolist() == [
        True, False, False]
    m = registry.get("mazda")
    v, vrel = 20.0, 10.0
    d = 0.5 * (v**2 / 6 - (v - vrel) ** 2 / 8) + v * 0.1 + vrel * 0.6 + 5
    assert alg.mazda_distance(np.array([20.0]), np.array([10.0]), p.MazdaParams())[0] == (
        pytest.approx(d))
    assert m(*arr([d - 0.01, d + 0.01], 20, 0, 10, 0)).tolist() == [True, False]


def test_none_never_alerts():
    out = registry.get("none")(*arr([0.0, 1.0], 30, 0, 0, 0))
    assert out.dtype == bool
    assert not out.any()


# ------------------------------------------------------------------------------------------
# Properties over every built-in


ALGOS = [n for n in registry.names() if n != "none"]
finite = st.floats(allow_nan=False, allow_infinity=False)
speeds = st.floats(0.0, 40.0)
accels = st.floats(-9.0, 4.0)


@pytest.mark.parametrize("name", ALGOS)
@settings(max_examples=150, deadline=None)
@given(r1=st.floats(-5.0, 200.0), dr=st.floats(0.0, 200.0), vF=speeds, aF=accels, vL=speeds,
       aL=accels)
def test_alert_monotone_in_range(name, r1, dr, vF, aF, vL, aL):
    """A closer lead never lowers the alert (level)."""
    f = registry.get(name)
    out = f(*arr([r1, r1 + dr], vF, aF, vL, aL))
    assert out[0] >= out[1]


@pytest.mark.parametrize("name", registry.names())
def test_nan_inputs_never_alert(name):
    f = registry.get(name)
    nan = np.nan
    R = np.array([nan, 1.0, 1.0, 1.0, 1.0, 1.0])
    vF = np.array([30.0, nan, 30, 30, 30, 30])
    aF = np.array([0.0, 0, nan, 0, 0, 0])
    vL = np.array([0.0, 0, 0, nan, 0, 0])
    aL = np.array([0.0, 0, 0, 0, nan, 0])
    out = f(R, vF, aF, vL, aL)
    assert out.shape == (6,)
    assert not np.any(out[:5])
    if name != "none":
        assert out[5]  # 1 m from a stopped lead at 30 m/s: every algorithm alerts
    # the raw functions handle NaN themselves too
    raw = np.asarray(f.func(R, vF, aF, vL, aL, f.default_params))
    assert not np.any(raw[:5])


@pytest.mark.parametrize("name", ALGOS)
def test_vectorised_equals_rowwise_and_permutation(name):
    rng = np.random.default_rng(3)
    n = 200
    X = [rng.uniform(0, 120, n), rng.uniform(0, 35, n), rng.uniform(-6, 3, n),
         rng.uniform(0, 35, n), rng.uniform(-6, 3, n)]
    f = registry.get(name)
    out = f(*X)
    rows = np.array([f(*[x[i:i + 1] for x in X])[0] for i in range(n)])
    np.testing.assert_array_equal(out, rows)
    perm = rng.permutation(n)
    np.testing.assert_array_equal(f(*[x[perm] for x in X]), out[perm])
    assert 0 < np.count_nonzero(out) < n  # the sample exercises both outcomes
