"""Parameters of the vehicle dynamics model (MODEL.md section 5): one default passenger car.

Every field is SI (m, kg, s, N*m, rad) except engine speeds, which are in rpm (rev/min) because
torque curves and shift schedules are published that way. The defaults describe a generic
front-wheel-drive mid-size car of about 1500 kg with a 2.0 L naturally aspirated petrol engine
(about 200 N*m, 110 kW) and a six-speed automatic. It is representative, not one specific model;
each constant says where its value comes from.

The fleet shares one :class:`VehicleParams`. Lookup tables derived from the fields (per-gear
ratios, the torque table, the shift lines) are computed once in ``__post_init__`` and read through
the property :attr:`VehicleParams.tables`; they are not dataclass fields, so equality, hashing,
``repr`` and TOML round trips ignore them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np

from cosim.config import check, check_range

GRAVITY = 9.80665
"""Standard gravity g, m/s^2 (CGPM 1901 / ISO 80000-3)."""

RPM_PER_RAD_S = 60.0 / (2.0 * math.pi)
"""Conversion factor from rad/s to rev/min."""


@dataclass(frozen=True)
class VehicleParams:
    """A passenger car: body, powertrain, brakes, resistances and tyre-road friction.

    Attributes are documented one by one below (unit and source in each docstring).
    """

    # --- body -------------------------------------------------------------------------------
    length: float = 4.5
    """m, bumper to bumper (mid-size car; the fleet's SUMO vType uses the same length)"""
    width: float = 1.8
    """m, body width without mirrors (mid-size car)"""
    wheelbase: float = 2.7
    """m, L of the bicycle model (mid-size cars: 2.6-2.8 m, e.g. VW Golf VII 2.64 m)"""
    mass: float = 1500.0
    """kg, vehicle mass with driver (the PhysX vehicle SDK default chassis mass, 1500 kg)"""
    rotating_mass_factor: float = 1.08
    """-, delta: effective mass / mass, for the inertia of wheels, driveline and engine. Gillespie
    1992, Fundamentals of Vehicle Dynamics, eq. 2-19: 1 + 0.04 + 0.0025 N^2 = 1.08 for the overall
    ratio N = 4.3 of the default 4th gear; held constant over the gears (see longitudinal.py)"""

    # --- engine -----------------------------------------------------------------------------
    engine_rpm: tuple[float, ...] = (800.0, 1500.0, 2500.0, 3500.0, 4500.0, 5500.0, 6000.0, 6500.0)
    """rpm, grid of the torque curves from idle (first) to redline (last), increasing"""
    engine_torque: tuple[float, ...] = (120.0, 160.0, 185.0, 198.0, 200.0, 185.0, 175.0, 155.0)
    """N*m, full-load torque at ``engine_rpm``: shape of a 2.0 L NA petrol engine, peak 200 N*m at
    4500 rpm, peak power 110 kW at 6000 rpm (our representative curve, not a specific engine)"""
    engine_drag_torque: tuple[float, ...] = (0.0, 21.0, 26.0, 34.0, 42.0, 53.0, 58.0, 65.0)
    """N*m (positive = resisting), closed-throttle torque at ``engine_rpm``: friction mean
    effective pressure 0.97 + 0.15 (N/1000) + 0.05 (N/1000)^2 bar of a 2.0 L engine (Heywood 1988,
    Internal Combustion Engine Fundamentals, ch. 13); zero at idle, where the idle controller holds
    the engine (no pumping losses counted: mild engine braking)"""
    launch_rpm: float = 2500.0
    """rpm, engine speed at full throttle while the torque converter slips (stall speed of a
    passenger-car converter, typically 2000-2800 rpm); at part throttle idle + pedal*(launch - idle)"""

    # --- gearbox and driveline --------------------------------------------------------------
    gear_ratios: tuple[float, ...] = (4.148, 2.370, 1.556, 1.155, 0.859, 0.686)
    """-, forward gear ratios, first to top (Aisin TF-60SN / VW 09G six-speed automatic)"""
    final_drive: float = 3.683
    """-, final drive ratio (passenger cars: 3.2-4.4; a value used with the 09G gearbox)"""
    driveline_efficiency: float = 0.90
    """-, engine-to-wheel efficiency with the converter locked (Gillespie 1992: 0.80-0.95)"""
    wheel_radius: float = 0.31
    """m, dynamic rolling radius of a 205/55 R16 tyre (unloaded radius 0.316 m)"""
    upshift_rpm_light: float = 2200.0
    """rpm, upshift line at closed throttle (economy shift points: 1800-2500 rpm)"""
    upshift_rpm_full: float = 6200.0
    """rpm, upshift line at full throttle (just below the redline)"""
    downshift_rpm_light: float = 1100.0
    """rpm, downshift line at closed throttle (coast-down shifts just above idle)"""
    downshift_rpm_full: float = 3000.0
    """rpm, downshift line at full throttle (kick-down)"""

    # --- brakes -----------------------------------------------------------------------------
    max_brake_torque: float = 1500.0
    """N*m per wheel at pedal -1 (PhysX default kept by the paper; MODEL.md section 5)"""
    braked_wheels: int = 4
    """-, number of braked wheels"""

    # --- resistances and tyre-road friction ---------------------------------------------------
    drag_area: float = 0.65
    """m^2, Cd*A: Cd 0.30 x frontal area 2.17 m^2 (mid-size car; Hucho 1998, Aerodynamics of
    Road Vehicles: Cd 0.28-0.33 for modern saloons)"""
    air_density: float = 1.225
    """kg/m^3, ISA sea level at 15 degC"""
    rolling_resistance: float = 0.012
    """-, rolling resistance coefficient, passenger-car radial tyres on asphalt (Wong 2008,
    Theory of Ground Vehicles: 0.010-0.015), independent of speed"""
    friction_mu: float = 0.8
    """-, tyre-road friction coefficient on dry asphalt as achieved with ABS (Wong 2008: peak
    0.8-0.9; wet asphalt about 0.5, snow 0.2)"""
    driven_axle_load: float = 0.6
    """-, share of the weight on the driven (front) axle, static (front-drive car: 0.58-0.63)"""

    # --- integration ------------------------------------------------------------------------
    max_substep: float = 0.05
    """s, longest integration sub-step: a 0.1 s SUMO step is split into 2 explicit-Euler sub-steps"""

    def __post_init__(self) -> None:
        check_range("length", self.length, 0.5, 30.0)
        check_range("width", self.width, 0.3, 5.0)
        check_range("wheelbase", self.wheelbase, 0.3, 20.0)
        check(self.wheelbase < self.length, "wheelbase", self.wheelbase,
              f"must be shorter than length = {self.length:g} m")
        check_range("mass", self.mass, 1.0, 1e5)
        check_range("rotating_mass_factor", self.rotating_mass_factor, 1.0, 3.0)

        rpm = self.engine_rpm
        check(len(rpm) >= 2 and all(isinstance(x, int | float) for x in rpm)
              and all(b > a for a, b in zip(rpm, rpm[1:])) and rpm[0] > 0,
              "engine_rpm", list(rpm), "must be at least 2 increasing positive engine speeds, rpm")
        for name in ("engine_torque", "engine_drag_torque"):
            tq = getattr(self, name)
            check(len(tq) == len(rpm) and all(isinstance(x, int | float) and x >= 0 for x in tq),
                  name, list(tq), f"must be {len(rpm)} non-negative torques (one per engine_rpm), N*m")
        check(max(self.engine_torque) > 0, "engine_torque", list(self.engine_torque),
              "must have a positive peak, N*m")
        idle, redline = rpm[0], rpm[-1]
        check_range("launch_rpm", self.launch_rpm, idle, redline)

        g = self.gear_ratios
        check(len(g) >= 1 and all(isinstance(x, int | float) and x > 0 for x in g)
              and all(b < a for a, b in zip(g, g[1:])),
              "gear_ratios", list(g), "must be positive ratios, strictly decreasing from first gear")
        check_range("final_drive", self.final_drive, 0.5, 20.0)
        check_range("driveline_efficiency", self.driveline_efficiency, 0.0, 1.0, lo_open=True)
        check_range("wheel_radius", self.wheel_radius, 0.05, 2.0)
        check_range("downshift_rpm_light", self.downshift_rpm_light, idle, redline, lo_open=True)
        check_range("downshift_rpm_full", self.downshift_rpm_full, self.launch_rpm, redline,
                    lo_open=True)
        check_range("upshift_rpm_light", self.upshift_rpm_light, self.downshift_rpm_light, redline,
                    lo_open=True)
        check_range("upshift_rpm_full", self.upshift_rpm_full, self.downshift_rpm_full, redline,
                    lo_open=True)
        # No shift hunting: after an upshift the engine speed must stay above the downshift line,
        # at closed and at full throttle (the lines are linear in the pedal, so in between too).
        step = min((b / a for a, b in zip(g, g[1:])), default=1.0)
        for tag in ("light", "full"):
            up = getattr(self, f"upshift_rpm_{tag}")
            down = getattr(self, f"downshift_rpm_{tag}")
            check(up * step > down, f"upshift_rpm_{tag}", up,
                  f"times the smallest gear step ratio {step:.3f} must exceed downshift_rpm_{tag} = {down:g}"
                  " (else the gearbox hunts)")

        check_range("max_brake_torque", self.max_brake_torque, 0.0, 1e5)
        check(isinstance(self.braked_wheels, int) and 0 <= self.braked_wheels <= 32,
              "braked_wheels", self.braked_wheels, "must be an integer in [0, 32]")
        check_range("drag_area", self.drag_area, 0.0, 50.0)
        check_range("air_density", self.air_density, 0.0, 5.0)
        check_range("rolling_resistance", self.rolling_resistance, 0.0, 0.5)
        check_range("friction_mu", self.friction_mu, 0.0, 2.0, lo_open=True)
        check_range("driven_axle_load", self.driven_axle_load, 0.0, 1.0, lo_open=True)
        check_range("max_substep", self.max_substep, 1e-4, 10.0)
        object.__setattr__(self, "_tables", _derive_tables(self))

    @property
    def tables(self) -> SimpleNamespace:
        """The lookup tables derived from the fields, computed once in ``__post_init__``.

        The same namespace on every call (no copy, no allocation: the dynamics step reads it
        each step), shared by every user of these params; its arrays must not be modified.
        Per-gear tables have gear g at index g (index 0 repeats first gear):

        - ``krpm`` (gears + 1,): engine rpm per m/s of speed;
        - ``gear_tab`` (2, gears + 1): ``krpm`` and wheel force per engine torque per mass,
          1/(kg m);
        - ``grid``, ``drag_tab``, ``span_tab``: the engine-speed grid (rpm, with the fuel-cut
          point 1 % above the redline), the closed-throttle torque and the full-load minus
          closed-throttle torque on it, N*m;
        - ``inv_delta``: 1 / ``rotating_mass_factor``; ``brake_accel``: full-brake deceleration
          from the brake torque, m/s^2; ``aero_accel``: drag per mass and v^2, 1/m;
        - ``line_offset``, ``line_slope`` (3, 1): upshift line, downshift line and engine-speed
          floor, rpm, as offset + slope * throttle;
        - ``level``: (rolling resistance, lower and upper tyre-force limit) per mass on a level
          road, m/s^2;
        - constants ``zero``, ``one``, ``minus_one`` and the gear bounds ``first``, ``top``
          (0-d arrays, which numpy ufuncs take faster than Python floats);
        - ``kernel``: the packed tables of the compiled step, added on first use by
          :mod:`cosim.dynamics.longitudinal` (absent before).
        """
        return self._tables

    @property
    def idle_rpm(self) -> float:
        """rpm, idle speed (first point of ``engine_rpm``)."""
        return self.engine_rpm[0]

    @property
    def redline_rpm(self) -> float:
        """rpm, redline (last point of ``engine_rpm``); fuel cut above it."""
        return self.engine_rpm[-1]

    @property
    def n_gears(self) -> int:
        """Number of forward gears."""
        return len(self.gear_ratios)


def _derive_tables(p: VehicleParams) -> SimpleNamespace:
    """Arrays the kernels index directly; index 0 of the per-gear tables repeats first gear."""
    ratios = np.array((p.gear_ratios[0],) + tuple(p.gear_ratios), dtype=float)
    overall = ratios * p.final_drive
    rpm = np.array(p.engine_rpm, dtype=float)
    full = np.array(p.engine_torque, dtype=float)
    drag = -np.array(p.engine_drag_torque, dtype=float)
    # Fuel cut above the redline: the full-load torque falls to the closed-throttle torque over
    # 1 % of the redline speed (and stays there: np.interp holds the last value).
    cut = rpm[-1] * 1.01
    grid = np.append(rpm, cut)
    drag_tab = np.append(drag, drag[-1])
    span_tab = np.append(full - drag, 0.0)  # full-load minus closed-throttle torque
    m = p.mass
    # Scalars are stored as 0-d arrays: numpy ufuncs take them faster than Python floats.
    return SimpleNamespace(
        krpm=overall * (RPM_PER_RAD_S / p.wheel_radius),  # engine rpm per m/s of speed, per gear
        # rows: engine rpm per m/s; wheel force per engine torque per mass, 1/(kg m)
        gear_tab=np.stack([overall * (RPM_PER_RAD_S / p.wheel_radius),
                           overall * (p.driveline_efficiency / (p.wheel_radius * m))]),
        inv_delta=np.array(1.0 / p.rotating_mass_factor),
        grid=grid,
        drag_tab=drag_tab,
        span_tab=span_tab,
        brake_accel=np.array(p.braked_wheels * p.max_brake_torque / (p.wheel_radius * m)),  # m/s^2
        aero_accel=np.array(0.5 * p.air_density * p.drag_area / m),  # 1/m: drag / (m v^2)
        # shift lines and engine-speed floor, rpm, as offset + slope * throttle (rows)
        line_offset=np.array([[p.upshift_rpm_light], [p.downshift_rpm_light], [rpm[0]]]),
        line_slope=np.array([[p.upshift_rpm_full - p.upshift_rpm_light],
                             [p.downshift_rpm_full - p.downshift_rpm_light],
                             [p.launch_rpm - rpm[0]]]),
        # level road: rolling resistance and tyre-force limits per mass, m/s^2
        level=(np.array(GRAVITY * p.rolling_resistance), np.array(-p.friction_mu * GRAVITY),
               np.array(p.friction_mu * p.driven_axle_load * GRAVITY)),
        zero=np.array(0.0),
        one=np.array(1.0),
        minus_one=np.array(-1.0),
        top=np.array(len(p.gear_ratios), dtype=np.int64),
        first=np.array(1, dtype=np.int64),
    )
