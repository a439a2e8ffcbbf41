"""The compiled step (cosim.dynamics.step, numba) against the numpy reference (step_reference)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from cosim.dynamics import VehicleParams, init_state, step
from cosim.dynamics._kernels import _interp_pair, step_kernel
from cosim.dynamics.longitudinal import _kernel_tables, step_reference

PARAMS = VehicleParams()
LOW_MU = VehicleParams(friction_mu=0.2, max_brake_torque=400.0)
# an odd torque grid: uneven spacing, grid points off any bucket edge
ODD = VehicleParams(engine_rpm=(700.0, 1333.3, 1400.0, 3777.7, 6100.0),
                    engine_torque=(100.0, 150.0, 160.0, 190.0, 150.0),
                    engine_drag_torque=(0.0, 20.0, 21.0, 40.0, 60.0),
                    upshift_rpm_full=5800.0, launch_rpm=2400.0)
DT = 0.1
FIELDS = ("speed", "accel", "gear", "rpm")


def assert_same(a, b, rtol=1e-12):
    np.testing.assert_array_equal(a.gear, b.gear)
    for name in ("speed", "accel", "rpm"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=rtol, atol=0.0,
                                   equal_nan=True, err_msg=name)


def random_state(rng, n, p):
    """Speeds from standstill to beyond the top gear's redline, any gear, some exact zeros."""
    v = rng.uniform(0.0, 75.0, n)
    v[rng.random(n) < 0.15] = 0.0
    s = init_state(n, v, p)
    s.gear[:] = rng.integers(1, p.n_gears + 1, n)
    # some rows exactly at a gear's redline speed and at shift-line speeds
    k = max(1, n // 10)
    g = s.gear[:k]
    s.speed[:k] = p.redline_rpm / p.tables.krpm[g]
    return s


def random_pedal(rng, n):
    ped = rng.uniform(-1.3, 1.3, n)
    r = rng.random(n)
    ped[r < 0.1] = 0.0
    ped[(r >= 0.1) & (r < 0.2)] = -1.0  # full brake
    ped[(r >= 0.2) & (r < 0.25)] = 1.0
    return ped


@pytest.mark.parametrize("p", [PARAMS, LOW_MU, ODD], ids=["default", "low_mu", "odd_grid"])
@pytest.mark.parametrize("substeps", [None, 1, 3])
@pytest.mark.parametrize("grade_kind", ["level", "scalar", "rows"])
def test_one_step_equals_reference_on_random_states(p, substeps, grade_kind):
    rng = np.random.default_rng(hash((p.friction_mu, substeps, grade_kind)) % 2**32)
    n = 400
    s = random_state(rng, n, p)
    ped = random_pedal(rng, n)
    grade = {"level": 0.0, "scalar": 0.07, "rows": rng.uniform(-0.15, 0.15, n)}[grade_kind]
    a = step(s, ped, DT, p, grade=grade, substeps=substeps)
    b = step_reference(s, ped, DT, p, grade=grade, substeps=substeps)
    assert_same(a, b)
    # the kernel wrote a new state; the input is untouched
    assert a.speed is not s.speed


def test_multi_step_runs_stay_equal():
    """1,000 steps of a 150-car fleet with random-walk pedals: the two never drift apart."""
    rng = np.random.default_rng(8)
    n = 150
    a = init_state(n, rng.uniform(0.0, 35.0, n), PARAMS)
    b = a.copy()
    ped = rng.uniform(-0.5, 0.5, n)
    shifts = 0
    for k in range(1000):
        ped = np.clip(ped + rng.normal(0.0, 0.05, n), -1.0, 1.0)
        ped[rng.random(n) < 0.02] = 0.0  # pedal switches
        if k % 250 == 0:
            ped[: n // 4] = -1.0  # a full stop for some
        g0 = a.gear.copy()
        step(a, ped, DT, PARAMS, out=a)
        step_reference(b, ped, DT, PARAMS, out=b)
        shifts += int((a.gear != g0).sum())
        assert_same(a, b)
    assert shifts > 100  # the run exercised the gearbox
    assert (a.speed == 0.0).any() or (b.accel < 0).any()


@settings(max_examples=100, deadline=None)
@given(
    n=st.integers(1, 20),
    v=st.lists(st.one_of(st.floats(0.0, 80.0), st.just(0.0)), min_size=20, max_size=20),
    ped=arrays(float, 20, elements=st.one_of(st.floats(-2.0, 2.0), st.sampled_from([-1.0, 0.0, 1.0]))),
    gears=arrays(np.int64, 20, elements=st.integers(1, 6)),
    grade=st.one_of(st.just(0.0), st.floats(-0.2, 0.2), arrays(float, 20, elements=st.floats(-0.2, 0.2))),
    substeps=st.integers(1, 4),
    p=st.sampled_from([PARAMS, LOW_MU, ODD]),
)
def test_equals_reference_property(n, v, ped, gears, grade, substeps, p):
    s = init_state(n, np.array(v[:n]), p)
    s.gear[:] = np.minimum(gears[:n], p.n_gears)
    g = grade[:n] if np.ndim(grade) else grade
    a, b = s.copy(), s.copy()
    for _ in range(3):
        step(a, ped[:n], DT, p, grade=g, substeps=substeps, out=a)
        step_reference(b, ped[:n], DT, p, grade=g, substeps=substeps, out=b)
        assert_same(a, b)


def test_non_finite_inputs_propagate_like_numpy():
    s = init_state(6, 10.0, PARAMS)
    s.speed[:] = [np.nan, np.inf, 0.0, 20.0, 30.0, 1e300]
    ped = np.array([0.3, 0.5, np.nan, -np.inf, np.inf, 0.2])
    with np.errstate(all="ignore"):
        a = step(s, ped, DT, PARAMS)
        b = step_reference(s, ped, DT, PARAMS)
    assert_same(a, b)
    assert np.isnan(a.speed[[0, 2]]).all()


@pytest.mark.parametrize("p", [PARAMS, ODD], ids=["default", "odd_grid"])
def test_interpolation_is_np_interp(p):
    kt = _kernel_tables(p)
    grid = kt.ttab[0]
    t = p.tables
    width = 1.0 / kt.coef[10]
    edges = grid[0] + np.arange(len(kt.btab)) * width
    x = np.concatenate([grid, np.nextafter(grid, -np.inf), np.nextafter(grid, np.inf), edges,
                        np.nextafter(edges, -np.inf), np.linspace(0.0, 8000.0, 4001),
                        [-np.inf, np.inf, 1e300]])
    got = np.array([_interp_pair(xi, kt.ttab, kt.btab, kt.coef[10]) for xi in x])
    np.testing.assert_array_equal(got[:, 0], np.interp(x, t.grid, t.span_tab))
    np.testing.assert_array_equal(got[:, 1], np.interp(x, t.grid, t.drag_tab))
    assert np.isnan(_interp_pair(np.nan, kt.ttab, kt.btab, kt.coef[10])[0])


def test_accepted_inputs_and_one_compiled_signature():
    s = init_state(5, 12.0, PARAMS)
    ref = step_reference(s, np.full(5, 0.375), DT, PARAMS)  # exact in float32
    for ped in (0.375, [0.375] * 5, np.full(5, 0.375, np.float32), np.full(5, 0.375)):
        assert_same(step(s, ped, DT, PARAMS), ref)
    step(s, np.zeros(5), DT, PARAMS, grade=0)
    step(s, np.zeros(5), DT, PARAMS, grade=np.float64(0.03))
    step(s, np.zeros(5), DT, PARAMS, grade=np.zeros(5))
    step(s, np.zeros(5), 0.05, PARAMS, substeps=3)
    assert len(step_kernel.signatures) == 1


def test_bad_state_and_shapes_raise():
    s = init_state(3, 10.0, PARAMS)
    with pytest.raises(ValueError, match="length 3"):
        step(s, np.zeros(4), DT, PARAMS)
    short = init_state(2, 0.0, PARAMS)
    with pytest.raises(ValueError, match="broadcast|length"):
        step(s, np.zeros(3), DT, PARAMS, out=short)
    s.gear[1] = 9
    with pytest.raises(ValueError, match="gear"):
        step(s, np.zeros(3), DT, PARAMS)


def test_in_place_engine_call_matches_reference():
    """The engine's call: step(dyn, pedal, 0.1, params, out=dyn)."""
    rng = np.random.default_rng(5)
    s = random_state(rng, 150, PARAMS)
    r = s.copy()
    ped = random_pedal(rng, 150)
    assert step(s, ped, 0.1, PARAMS, out=s) is s
    step_reference(r, ped, 0.1, PARAMS, out=r)
    assert_same(s, r)
