"""Longitudinal vehicle dynamics: signed pedal -> engine / brake torque -> acceleration -> speed.

MODEL.md section 5. All vehicles are advanced at once: every quantity is an ``(n,)`` array, one row
per vehicle, and the fleet shares one :class:`~cosim.dynamics.params.VehicleParams`.

:func:`step` (the hot path, once per SUMO step) is one call of the compiled numba kernel
:func:`cosim.dynamics._kernels.step_kernel`; :func:`step_reference` is the same step in numpy, the
readable specification the kernel is tested against (equal to the last bit on the tests' random
states). :func:`acceleration`, :func:`init_state`, :func:`reset` and :func:`simulate` are not hot
and stay in numpy (``simulate`` runs the kernel).

Equations of one sub-step of length h (per vehicle; g_i = gear, i = i_g * i_final):

- engine speed  n_e = max(v * i / r * 60/(2 pi), n_floor),  n_floor = n_idle + p_thr (n_launch - n_idle)
- engine torque T_e = T_drag(n_e) + p_thr (T_full(n_e) - T_drag(n_e))  (tables, linear interpolation)
- wheel force   F_w = T_e i eta / r - p_brk * N_braked * T_brake / r
- resistances   F_r = m g (c_rr cos(theta) + sin(theta)) + rho/2 Cd A v^2
- no slip       a = (F_w - F_r) / (delta m),  delta = rotating-mass factor
- tyre force    F_x = m a + F_r, clipped to [-mu N, mu N phi_driven]  (N = m g cos(theta))
- if clipped    a = (F_x - F_r) / m   (the wheels slip / ABS: the driveline inertia no longer counts)
- Euler         v <- max(v + a h, 0)  (the gear is picked once per call, before the sub-steps).

Modelling choices (the spec leaves these open):

- Pedal: p in [-1, 1] (values outside are clipped); p_thr = max(p, 0) is the throttle, p_brk =
  max(-p, 0) the brake. Brake force is linear in the pedal; brake torque 1500 N*m per wheel on all
  four wheels, with an ideal (ABS-like) distribution: braking is limited by mu*N of the whole car.
- Traction is limited by mu times the static load of the driven axle (front-wheel drive, 60 %),
  no load transfer. Engine braking is limited by the same clip as braking.
- Engine: full-load and closed-throttle torque curves over rpm (idle to redline), blended linearly
  by the throttle. The closed-throttle (engine-braking) torque is zero at idle, so a released
  pedal does not creep and the engine never drags the car below the speed where the converter
  decouples; above the redline the fuel is cut (closed-throttle torque).
- Torque converter: modelled only as a slipping clutch. Below the speed where the engine would
  fall under n_floor the engine turns at n_floor (idle, or the stall speed at full throttle) and
  delivers its torque there; no torque multiplication, no creep. Driveline efficiency applies in
  both directions of power flow.
- Automatic gearbox: upshift when the engine speed exceeds the upshift line, downshift when it
  falls below the downshift line; both lines are linear in the throttle between their closed-
  and full-throttle values (kick-down included); no upshift while the brake is pressed (lifting
  the foot without braking may upshift, as real boxes do). The gear is chosen once per call
  (per SUMO step, 0.1 s) from the speed at its start and the new pedal, then held over the
  sub-steps: at most one shift per step (a real shift takes 0.2-0.5 s), no torque interruption.
  Parameters are validated so that an upshift never lands below the downshift line (no hunting).
- Rotating masses: one mass factor delta for all gears (1.08, Gillespie's eq. 2-19 at the middle
  gear) while the tyres grip. Gillespie's factor grows to ~1.6 in first gear through the engine
  inertia, but with a torque converter the engine is decoupled at low speed, and a constant
  factor keeps braking in closed form. When the tyre force saturates (wheel spin, ABS) the
  chassis accelerates at (F_x - F_r) / m: friction-limited braking gives mu*g plus the resistances.
- Integration: explicit Euler with ``substeps`` sub-steps per call (default ceil(dt / max_substep),
  2 for a 0.1 s SUMO step); speed is clipped at zero (no rolling backwards). The reported
  acceleration is the one realised in the last sub-step (so it is 0, not the braking force,
  for a car held at rest). Road grade theta is given as rise over run (tan theta), scalar or (n,).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np

from cosim.dynamics._kernels import pack_tables, step_kernel
from cosim.dynamics.params import GRAVITY, VehicleParams

try:  # the compiled routine behind np.interp, without its Python wrapper (~0.5 us per call)
    from numpy._core.multiarray import interp as _interp
except ImportError:  # pragma: no cover - numpy < 2 or a future layout
    try:
        from numpy.core.multiarray import interp as _interp
    except ImportError:
        _interp = np.interp


@dataclass(eq=False)
class DynamicsState:
    """Longitudinal state of a fleet (structure of arrays, one row per vehicle).

    Attributes
    ----------
    speed : (n,) float, m/s
        Speed along the path, never negative.
    accel : (n,) float, m/s^2
        Acceleration realised in the last sub-step (0 for a car held at rest).
    gear : (n,) int64
        Engaged forward gear, 1 .. ``params.n_gears``.
    rpm : (n,) float, rev/min
        Engine speed.
    """

    speed: np.ndarray
    accel: np.ndarray
    gear: np.ndarray
    rpm: np.ndarray

    def __len__(self) -> int:
        return int(self.speed.shape[0])

    def copy(self) -> DynamicsState:
        """A deep copy (new arrays)."""
        return DynamicsState(self.speed.copy(), self.accel.copy(), self.gear.copy(),
                             self.rpm.copy())

    def take(self, rows: np.ndarray) -> DynamicsState:
        """The state of the vehicles at ``rows`` (integer indices or a boolean mask), as a copy."""
        return DynamicsState(self.speed[rows], self.accel[rows], self.gear[rows], self.rpm[rows])


def _pedal_terms(pedal, t):
    """Throttle in [0, 1], brake deceleration (m/s^2, <= 0), shift lines and rpm floor (rpm).

    Returns ``thr, brake, lines`` with ``lines`` of shape (3, n): upshift line, downshift line
    and engine-speed floor.
    """
    thr = np.maximum(pedal, t.zero)
    np.minimum(thr, t.one, out=thr)
    brake = np.minimum(pedal, t.zero)
    np.maximum(brake, t.minus_one, out=brake)
    brake *= t.brake_accel
    lines = t.line_slope * thr
    lines += t.line_offset
    return thr, brake, lines


def _grade_terms(params: VehicleParams, grade):
    """Rolling + grade resistance and the tyre-force limits, all per mass (m/s^2).

    ``grade`` is tan(theta), a scalar or an (n,) array.
    """
    if np.ndim(grade) == 0:
        grade = float(grade)
        if grade == 0.0:
            return params.tables.level
        cos = 1.0 / math.sqrt(1.0 + grade * grade)
    else:
        grade = np.asarray(grade, dtype=float)
        cos = 1.0 / np.sqrt(1.0 + grade * grade)
    sin = grade * cos
    mu = params.friction_mu
    res0 = GRAVITY * (params.rolling_resistance * cos + sin)
    normal = GRAVITY * cos
    return res0, -mu * normal, (mu * params.driven_axle_load) * normal


def _net_accel(v, gt, thr, brake, floor, t, res0, lo, hi, a, w, res):
    """Acceleration (m/s^2) into ``a`` for speeds ``v``.

    ``gt`` is the (2, n) per-vehicle gear table (rpm per m/s, wheel force per engine torque per
    mass); forces are handled per unit mass. ``w`` and ``res`` are (n,) scratch buffers;
    ``w`` ends holding the engine speed in rpm.
    """
    np.multiply(v, gt[0], out=w)
    np.maximum(w, floor, out=w)  # engine rpm
    torque = _interp(w, t.grid, t.span_tab)
    torque *= thr
    torque += _interp(w, t.grid, t.drag_tab)  # engine torque, N*m
    np.multiply(torque, gt[1], out=a)  # driveline force at the wheels / m
    a += brake
    np.multiply(v, v, out=res)
    res *= t.aero_accel
    res += res0  # resistances / m
    a -= res
    a *= t.inv_delta  # acceleration while the tyres grip (rotating masses included)
    a += res  # tyre-road force / m
    np.maximum(a, lo, out=a)
    np.minimum(a, hi, out=a)
    a -= res
    return a


def step_reference(
    state: DynamicsState,
    pedal,
    dt: float,
    params: VehicleParams,
    grade=0.0,
    substeps: int | None = None,
    out: DynamicsState | None = None,
) -> DynamicsState:
    """Advance every vehicle by ``dt`` under a constant pedal: the readable numpy reference.

    Same signature and results as :func:`step` (which runs the compiled kernel
    :func:`cosim.dynamics._kernels.step_kernel`); kept as the specification the kernel is
    tested against. About 60 us per call for 150 vehicles.

    Parameters
    ----------
    state : DynamicsState
        Fleet state at the start of the step (n vehicles). Not modified unless it is ``out``.
    pedal : (n,) float in [-1, 1]
        Signed pedal: > 0 throttle, < 0 brake (-1 full brake); values outside are clipped.
    dt : float, s
        Step length (the SUMO step, typically 0.1 s).
    params : VehicleParams
        The car (shared by the fleet).
    grade : float or (n,) float, -
        Road grade tan(theta), positive uphill.
    substeps : int, optional
        Explicit-Euler sub-steps per call; default ``ceil(dt / params.max_substep)``.
    out : DynamicsState, optional
        Where to write the new state (may be ``state`` itself: in-place update, fewer
        allocations). Its arrays must have the right shapes and dtypes.

    Returns
    -------
    DynamicsState
        The state after ``dt`` (``out`` if given).
    """
    if not dt > 0:
        raise ValueError(f"dt = {dt!r} is invalid: must be > 0 s")
    if substeps is None:
        substeps = max(1, math.ceil(dt / params.max_substep - 1e-9))
    elif substeps < 1:
        raise ValueError(f"substeps = {substeps!r} is invalid: must be an integer >= 1")
    t = params.tables
    h = dt / substeps
    thr, brake, lines = _pedal_terms(pedal, t)
    up, down, floor = lines
    res0, lo, hi = _grade_terms(params, grade)
    if out is None:
        out = DynamicsState(state.speed.astype(float, copy=True), np.empty_like(state.speed,
                            dtype=float), state.gear.copy(), np.empty_like(state.speed, dtype=float))
    elif out is not state:
        np.copyto(out.speed, state.speed)
        np.copyto(out.gear, state.gear)
    v, gear = out.speed, out.gear
    n = v.shape[0]
    a, w, res = np.empty(n), np.empty(n), np.empty(n)
    # The gearbox: at most one shift per call, decided on the speed at the start of the step and
    # the new pedal (wheel-side engine speed, not the slipping floor), then held for the step.
    np.multiply(v, t.krpm[gear], out=w)
    upshift = w > up
    upshift &= brake == t.zero  # no upshift while the brake is pressed
    gear += upshift
    gear -= w < down
    np.maximum(gear, t.first, out=gear)
    np.minimum(gear, t.top, out=gear)
    gt = t.gear_tab.take(gear, axis=1)
    h_arr = np.array(h)
    for _ in range(substeps - 1):
        _net_accel(v, gt, thr, brake, floor, t, res0, lo, hi, a, w, res)
        a *= h_arr
        v += a
        np.maximum(v, t.zero, out=v)
    _net_accel(v, gt, thr, brake, floor, t, res0, lo, hi, a, w, res)
    # realised acceleration of the last sub-step: a car cannot brake below standstill
    np.divide(v, -h_arr, out=out.accel)
    np.maximum(out.accel, a, out=out.accel)
    a *= h_arr
    v += a
    np.maximum(v, t.zero, out=v)
    np.multiply(v, gt[0], out=out.rpm)
    np.maximum(out.rpm, floor, out=out.rpm)
    return out


_F64 = np.dtype(np.float64)
_I64 = np.dtype(np.int64)


def _kernel_tables(params: VehicleParams) -> SimpleNamespace:
    """The packed tables of the compiled kernel, built once per params and kept in
    ``params.tables.kernel``."""
    t = params.tables
    gtab, ttab, btab, coef = pack_tables(t)
    res0, lo, hi = t.level
    kt = SimpleNamespace(
        gtab=gtab, ttab=ttab, btab=btab, coef=coef,
        level=np.array([[float(res0)], [float(lo)], [float(hi)]]),
        substeps=max(1, math.ceil(0.1 / params.max_substep - 1e-9)),  # for the usual dt = 0.1 s
        max_substep=params.max_substep,
        work=np.empty((5, 256)),  # kernel scratch, grown on demand
    )
    t.kernel = kt
    return kt


def _road(params: VehicleParams, grade, n: int) -> np.ndarray:
    """(3, 1) or (3, n) float64: resistance and tyre limits per mass for a non-level grade."""
    res0, lo, hi = _grade_terms(params, grade)
    if np.ndim(res0) == 0:
        return np.array([[float(res0)], [float(lo)], [float(hi)]])
    road = np.empty((3, n))
    road[0], road[1], road[2] = res0, lo, hi  # broadcasts a (1,) grade as well
    return road


def _checked_tables(params: VehicleParams, dt: float) -> SimpleNamespace:
    """The kernel tables of ``params`` (built on first use), after checking ``dt``."""
    if not dt > 0:
        raise ValueError(f"dt = {dt!r} is invalid: must be > 0 s")
    try:
        return params.tables.kernel
    except AttributeError:
        return _kernel_tables(params)


def _default_substeps(kt: SimpleNamespace, dt: float) -> int:
    """Explicit-Euler sub-steps of a ``dt`` step: ceil(dt / max_substep)."""
    return kt.substeps if dt == 0.1 else max(1, math.ceil(dt / kt.max_substep - 1e-9))


def kernel_args(params: VehicleParams, dt: float, n: int) -> tuple:
    """What :func:`step` passes :func:`cosim.dynamics._kernels.step_kernel` after the state
    and the pedal, for ``n`` vehicles on level road and the default sub-steps:
    ``(h, substeps, road, gtab, ttab, btab, coef, work)`` (for callers that run the kernel
    themselves, such as the engine's fused step)."""
    kt = _checked_tables(params, dt)
    substeps = _default_substeps(kt, dt)
    if kt.work.shape[1] < n:
        kt.work = np.empty((5, 2 * n))
    return (dt / substeps, substeps, kt.level, kt.gtab, kt.ttab, kt.btab, kt.coef, kt.work)


def kernel_state(params: VehicleParams, dt: float, n: int, state: DynamicsState) -> dict:
    """The vehicles' state and :func:`kernel_args` by step_kernel's parameter names (all but
    the pedal; :mod:`cosim.kernel_state`)."""
    from cosim.dynamics._kernels import step_kernel
    from cosim.kernel_state import named

    return {"speed": state.speed, "accel": state.accel, "gear": state.gear, "rpm": state.rpm,
            **named(step_kernel, kernel_args(params, dt, n), 5)}


def step(
    state: DynamicsState,
    pedal,
    dt: float,
    params: VehicleParams,
    grade=0.0,
    substeps: int | None = None,
    out: DynamicsState | None = None,
) -> DynamicsState:
    """Advance every vehicle by ``dt`` under a constant pedal (one compiled kernel call).

    Results equal those of :func:`step_reference`, the numpy specification (to a few ulp).

    Parameters
    ----------
    state : DynamicsState
        Fleet state at the start of the step (n vehicles). Not modified unless it is ``out``.
    pedal : (n,) float in [-1, 1]
        Signed pedal: > 0 throttle, < 0 brake (-1 full brake); values outside are clipped.
        A scalar applies to every vehicle.
    dt : float, s
        Step length (the SUMO step, typically 0.1 s).
    params : VehicleParams
        The car (shared by the fleet).
    grade : float or (n,) float, -
        Road grade tan(theta), positive uphill.
    substeps : int, optional
        Explicit-Euler sub-steps per call; default ``ceil(dt / params.max_substep)``.
    out : DynamicsState, optional
        Where to write the new state (may be ``state`` itself: in-place update, no allocation;
        what the engine does). Its arrays must be float64 (gear int64) of length n.

    Returns
    -------
    DynamicsState
        The state after ``dt`` (``out`` if given).
    """
    kt = _checked_tables(params, dt)
    if substeps is None:
        substeps = _default_substeps(kt, dt)
    elif substeps < 1:
        raise ValueError(f"substeps = {substeps!r} is invalid: must be an integer >= 1")
    speed = state.speed
    n = speed.shape[0]
    if out is None:
        out = DynamicsState(speed.astype(_F64, copy=True), np.empty(n), state.gear.astype(_I64),
                            np.empty(n))
    elif out is not state:
        np.copyto(out.speed, speed)
        np.copyto(out.gear, state.gear)
    if type(pedal) is not np.ndarray or pedal.dtype is not _F64 or pedal.ndim != 1:
        # a writable C-contiguous float64 copy: the kernel's one compiled signature
        pedal = np.broadcast_to(np.asarray(pedal, dtype=_F64), (n,)).copy()
    if type(grade) is float or type(grade) is int:
        road = kt.level if grade == 0 else _road(params, grade, n)
    else:
        road = _road(params, grade, n)
    o_speed, o_accel, o_gear, o_rpm = out.speed, out.accel, out.gear, out.rpm
    if not (pedal.shape[0] == n == o_speed.shape[0] == o_accel.shape[0] == o_gear.shape[0]
            == o_rpm.shape[0]):
        raise ValueError(f"pedal and state arrays must all have length {n} (the fleet size)")
    work = kt.work
    if work.shape[1] < n:
        work = kt.work = np.empty((5, 2 * n))
    step_kernel(o_speed, o_accel, o_gear, o_rpm, pedal, dt / substeps, substeps, road,
                kt.gtab, kt.ttab, kt.btab, kt.coef, work)
    return out


def init_state(n: int, speed, params: VehicleParams, pedal: float = 0.0) -> DynamicsState:
    """A fleet of ``n`` vehicles at ``speed`` in the gear the gearbox would hold.

    Parameters
    ----------
    n : int
        Number of vehicles.
    speed : float or (n,) float, m/s
        Initial speeds (>= 0).
    params : VehicleParams
    pedal : float
        Pedal whose shift lines pick the gear: the highest gear whose engine speed is at or above
        the downshift line (first gear when none is). Default 0: the gear a coasting car holds.

    Returns
    -------
    DynamicsState
        accel 0, gear (n,) int64, rpm consistent with speed and gear.
    """
    speed = np.broadcast_to(np.asarray(speed, dtype=float), (n,)).copy()
    if np.any(~(speed >= 0)):
        raise ValueError(f"speed = {speed!r} is invalid: must be >= 0 m/s (and not NaN)")
    t = params.tables
    _, _, (_, down, floor) = _pedal_terms(np.full(n, float(pedal)), t)
    wheel_rpm = speed[:, None] * t.krpm[None, 1:]  # (n, gears), decreasing along the gears
    gear = np.maximum((wheel_rpm >= down[:, None]).sum(axis=1), 1).astype(np.int64)
    rpm = np.maximum(speed * t.krpm[gear], floor)
    return DynamicsState(speed, np.zeros(n), gear, rpm)


def reset(state: DynamicsState, rows, speed, params: VehicleParams, pedal: float = 0.0) -> None:
    """Re-initialise the vehicles at ``rows`` in place (e.g. a crashed car re-inserted).

    Parameters
    ----------
    state : DynamicsState
    rows : (k,) int or (n,) bool
        Vehicles to reset.
    speed : float or (k,) float, m/s
    params : VehicleParams
    pedal : float
        As in :func:`init_state`.
    """
    rows = np.flatnonzero(rows) if np.asarray(rows).dtype == bool else np.asarray(rows, dtype=np.intp)
    fresh = init_state(rows.size, speed, params, pedal)
    state.speed[rows] = fresh.speed
    state.accel[rows] = fresh.accel
    state.gear[rows] = fresh.gear
    state.rpm[rows] = fresh.rpm


def acceleration(speed, gear, pedal, params: VehicleParams, grade=0.0) -> np.ndarray:
    """Instantaneous acceleration for given speeds, gears and pedals (no shift, no integration).

    Parameters
    ----------
    speed : (n,) float, m/s
    gear : (n,) int, 1 .. n_gears
    pedal : (n,) float in [-1, 1]
    params : VehicleParams
    grade : float or (n,) float, tan(theta)

    Returns
    -------
    (n,) float, m/s^2
        The acceleration the forces produce (before the standstill clip: it can be negative at
        speed 0).
    """
    speed, gear, pedal = np.broadcast_arrays(np.asarray(speed, dtype=float),
                                             np.asarray(gear, dtype=np.int64),
                                             np.asarray(pedal, dtype=float))
    speed = speed.ravel()
    gear = gear.ravel()
    pedal = pedal.ravel()
    t = params.tables
    thr, brake, lines = _pedal_terms(pedal, t)
    res0, lo, hi = _grade_terms(params, grade)
    n = speed.shape[0]
    a = np.empty(n)
    _net_accel(speed, t.gear_tab.take(gear, axis=1), thr, brake, lines[2], t, res0, lo, hi, a,
               np.empty(n), np.empty(n))
    return a


def max_acceleration(params: VehicleParams) -> float:
    """Largest full-throttle acceleration on a level dry road, m/s^2 (positive).

    The maximum over speeds from 0 to the redline speed of each gear and over the gears
    (usually first gear at launch, where traction limits it).
    """
    t = params.tables
    speeds, gears = [], []
    for g in range(1, t.top + 1):
        vg = np.linspace(0.0, params.redline_rpm / t.krpm[g], 200)
        speeds.append(vg)
        gears.append(np.full(vg.shape, g))
    v = np.concatenate(speeds)
    return float(np.max(acceleration(v, np.concatenate(gears), np.ones_like(v), params)))


def max_deceleration(params: VehicleParams) -> float:
    """Largest full-brake deceleration on a level dry road at low speed, m/s^2 (positive).

    The smaller of the friction limit and the brake-torque limit, plus rolling resistance
    (aerodynamic drag, which adds at speed, is not counted).
    """
    return float(-acceleration(np.zeros(1), np.ones(1, np.int64), -np.ones(1), params)[0])


def simulate(pedal, dt: float, params: VehicleParams, speed0=0.0, grade=0.0,
             substeps: int | None = None) -> dict[str, np.ndarray]:
    """Run :func:`step` over a pedal time series (for examples, figures and tests).

    Parameters
    ----------
    pedal : (steps,) or (steps, n) float in [-1, 1]
        Pedal during each step.
    dt : float, s
    params : VehicleParams
    speed0 : float or (n,) float, m/s
    grade : float or (n,) float
    substeps : int, optional

    Returns
    -------
    dict
        ``t`` (steps + 1,) s; ``speed``, ``accel``, ``rpm`` float and ``gear`` int, each
        (steps + 1, n); ``distance`` (steps + 1, n) m, trapezoidal integral of the speed.
        Row 0 is the initial state.
    """
    pedal = np.asarray(pedal, dtype=float)
    if pedal.ndim == 1:
        pedal = pedal[:, None]
    steps, n = pedal.shape
    state = init_state(n, speed0, params)
    rec = {k: np.empty((steps + 1, n)) for k in ("speed", "accel", "rpm")}
    rec["gear"] = np.empty((steps + 1, n), dtype=np.int64)

    def store(i: int) -> None:
        rec["speed"][i] = state.speed
        rec["accel"][i] = state.accel
        rec["rpm"][i] = state.rpm
        rec["gear"][i] = state.gear

    store(0)
    for i in range(steps):
        state = step(state, pedal[i], dt, params, grade=grade, substeps=substeps, out=state)
        store(i + 1)
    rec["t"] = np.arange(steps + 1) * dt
    dist = np.zeros((steps + 1, n))
    dist[1:] = np.cumsum(0.5 * (rec["speed"][1:] + rec["speed"][:-1]) * dt, axis=0)
    rec["distance"] = dist
    return rec


def throttle_gain(params: VehicleParams, v_max: float = 70.0, dv: float = 0.5,
                  pedal: float = 0.3, probe: float = 0.6) -> tuple[np.ndarray, np.ndarray]:
    """The throttle's acceleration per unit of pedal over speed: what a driver who knows its car
    expects a throttle movement to do (the driver model's equal-gain pedal loop).

    At each speed of ``0, dv, ..., v_max`` (m/s): the gear the gearbox holds at part throttle
    ``pedal`` (:func:`init_state`), and there the slope (a(probe) - a(0)) / probe (m/s^2 per
    unit of throttle) on a level road: the engine torque is linear in the throttle, so this is
    the throttle's gain until the tyres saturate. Returns (speeds, gains).
    """
    v = np.arange(0.0, v_max + 0.5 * dv, dv)
    gear = init_state(v.size, v, params, pedal=pedal).gear
    a1 = acceleration(v, gear, np.full(v.size, probe), params)
    a0 = acceleration(v, gear, np.zeros(v.size), params)
    return v, (a1 - a0) / probe
