"""The array fuzzy controller against scikit-fuzzy's own compute(), and its shape per class."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cosim.driver.fuzzy import (
    TERMS,
    ArrayFuzzy,
    build_control_system,
    control_curve,
    membership_functions,
)
from cosim.driver.params import CLASS_NAMES, DriverParams, FuzzyClassParams

FULL_SCALE = 2.0  # the output lives on [-1, 1]
TOL = 0.01 * FULL_SCALE  # required: within 1 % of full scale

# scikit-fuzzy 0.5 calls np.maximum with a positional out argument (deprecated in numpy 2.4)
pytestmark = pytest.mark.filterwarnings("ignore:Passing more than 2 positional:DeprecationWarning")


def compute(cls, x):
    sim = build_control_system(cls).simulation()
    out = []
    for v in np.atleast_1d(x):
        sim.input["error"] = float(v)
        sim.compute()
        out.append(sim.output["pedal_rate"])
    return np.array(out)


@pytest.mark.parametrize("cls", [0, 1, 2])
def test_array_fis_equals_skfuzzy_over_whole_range(cls):
    # every 0.025 over [-1, 1] plus off-grid points between universe samples
    x = np.concatenate([np.linspace(-1.0, 1.0, 81), np.random.default_rng(cls).uniform(-1, 1, 40)])
    fis = ArrayFuzzy(np.full(x.size, cls), DriverParams())
    err = np.abs(fis(x.copy()) - compute(cls, x))
    assert err.max() < TOL
    assert err.max() < 1e-4  # in fact much closer: same algorithm, exact centroid


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2), st.floats(-1.0, 1.0))
def test_array_fis_equals_skfuzzy_random_points(cls, x):
    fis = ArrayFuzzy(np.array([cls]), DriverParams())
    assert abs(fis(np.array([x]))[0] - compute(cls, x)[0]) < TOL


def test_inputs_outside_range_are_clipped():
    fis = ArrayFuzzy(np.array([1, 1]), DriverParams())
    np.testing.assert_allclose(fis(np.array([-7.0, 3.0])), fis(np.array([-1.0, 1.0])))


def test_mixed_classes_use_their_own_curves():
    rng = np.random.default_rng(5)
    cls = rng.integers(0, 3, 300)
    e = rng.uniform(-1, 1, 300)
    out = ArrayFuzzy(cls, DriverParams())(e.copy())
    for k in range(3):
        x, u = control_curve(k)
        np.testing.assert_allclose(out[cls == k], np.interp(e[cls == k], x, u), atol=1e-15)


def test_curves_are_the_three_class_curves_concatenated_without_copy():
    params = DriverParams()
    fis = ArrayFuzzy(np.array([0, 1, 2]), params)
    xp, fp = fis.curves
    assert fis.curves[0] is xp and fis.curves[1] is fp  # the same arrays, no copy
    res = params.fuzzy_resolution
    assert xp.shape == fp.shape == (3 * res,)
    for k in range(3):
        x, u = control_curve(k, params)
        np.testing.assert_array_equal(xp[k * res:(k + 1) * res], x + 3.0 * k)
        np.testing.assert_array_equal(fp[k * res:(k + 1) * res], u)
    e = np.array([-0.3, 0.2, 0.9])
    np.testing.assert_array_equal(fis(e.copy()), np.interp(e + fis.offset, xp, fp))


@pytest.mark.parametrize("cls", [0, 1, 2])
def test_curve_monotone_odd_and_bounded(cls):
    x, u = control_curve(cls)
    assert np.all(np.diff(u) >= -1e-12)
    np.testing.assert_allclose(u, -u[::-1], atol=1e-12)
    assert abs(np.interp(0.0, x, u)) < 1e-12
    assert 0.85 < u.max() <= 1.0


def test_aggressive_is_steepest():
    # for every positive error the aggressive driver asks for at least the normal driver's
    # pedal rate, who asks for at least the conservative's; strictly more near zero
    _, ua = control_curve("aggressive")
    _, un = control_curve("normal")
    x, uc = control_curve("conservative")
    pos = x > 0
    assert np.all(ua[pos] >= un[pos] - 1e-12)
    assert np.all(un[pos] >= uc[pos] - 1e-12)
    i = np.searchsorted(x, 0.05)
    assert ua[i] > 1.5 * un[i] > 1.5 * 1.2 * uc[i]


def test_build_control_system_objects_and_cache():
    fs = build_control_system("normal")
    assert fs is build_control_system(1)  # cached
    assert list(fs.error.terms) == list(TERMS)
    assert list(fs.pedal_rate.terms) == list(TERMS)
    assert len(list(fs.system.rules)) == 7
    assert fs.pedal_rate.defuzzify_method == "centroid"
    assert fs.params == DriverParams().fuzzy_normal
    with pytest.raises(ValueError, match="driver class"):
        build_control_system(3)
    with pytest.raises(ValueError, match="reckless"):
        build_control_system("reckless")


def test_membership_functions_partition_unity():
    u = np.linspace(-1, 1, 2001)
    for name in CLASS_NAMES:
        fp = DriverParams().fuzzy_class(CLASS_NAMES.index(name))
        mf = membership_functions(u, fp.input_centers, shoulders=True)
        np.testing.assert_allclose(mf.sum(axis=0), 1.0, atol=1e-9)
        assert (mf > 0).sum(axis=0).max() <= 2  # at most two rules fire at a time


def test_custom_class_params_change_the_curve():
    steep = FuzzyClassParams(input_centers=(0.05, 0.1, 0.2))
    x, u = control_curve(0, steep)
    assert np.interp(0.2, x, u) > np.interp(0.2, *control_curve(0))
