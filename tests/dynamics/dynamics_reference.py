"""A scalar, loop-by-loop reference of the longitudinal model, written from the documented equations.

Pure Python (math module, own interpolation, forces in newtons) so that it shares no code with the
vectorised kernel in cosim.dynamics.longitudinal; the property tests compare the two.
"""

from __future__ import annotations

import math

from cosim.dynamics.params import GRAVITY, VehicleParams


def interp(x: float, xs, ys) -> float:
    """Piecewise-linear interpolation, held constant outside [xs[0], xs[-1]]."""
    if x <= xs[0]:
        return float(ys[0])
    if x >= xs[-1]:
        return float(ys[-1])
    for j in range(len(xs) - 1):
        if xs[j] <= x <= xs[j + 1]:
            f = (x - xs[j]) / (xs[j + 1] - xs[j])
            return ys[j] + f * (ys[j + 1] - ys[j])
    raise AssertionError("unreachable")


def engine_torque(rpm: float, thr: float, p: VehicleParams) -> float:
    """Engine torque, N*m: closed-throttle (negative) blended with full load; fuel cut above redline."""
    drag = -interp(rpm, p.engine_rpm, p.engine_drag_torque)
    full = interp(rpm, p.engine_rpm, p.engine_torque)
    red = p.engine_rpm[-1]
    if rpm > red:  # full load falls linearly to the closed-throttle torque over 1 % of the redline
        frac = max(0.0, 1.0 - (rpm - red) / (0.01 * red))
        full = drag + frac * (p.engine_torque[-1] + p.engine_drag_torque[-1])
    return drag + thr * (full - drag)


def wheel_rpm(v: float, gear: int, p: VehicleParams) -> float:
    i = p.gear_ratios[gear - 1] * p.final_drive
    return v * i / p.wheel_radius * 60.0 / (2.0 * math.pi)


def accel(v: float, gear: int, pedal: float, p: VehicleParams, grade: float = 0.0) -> float:
    """Acceleration, m/s^2, before the standstill clip."""
    pc = min(max(pedal, -1.0), 1.0)
    thr, brk = max(pc, 0.0), max(-pc, 0.0)
    idle = p.engine_rpm[0]
    floor = idle + thr * (p.launch_rpm - idle)
    rpm = max(wheel_rpm(v, gear, p), floor)
    i = p.gear_ratios[gear - 1] * p.final_drive
    f_w = (engine_torque(rpm, thr, p) * i * p.driveline_efficiency / p.wheel_radius
           - brk * p.braked_wheels * p.max_brake_torque / p.wheel_radius)
    cos = 1.0 / math.sqrt(1.0 + grade * grade)
    sin = grade * cos
    m = p.mass
    f_r = m * GRAVITY * (p.rolling_resistance * cos + sin) + 0.5 * p.air_density * p.drag_area * v * v
    a_grip = (f_w - f_r) / (p.rotating_mass_factor * m)
    f_x = m * a_grip + f_r
    normal = m * GRAVITY * cos
    f_x = min(max(f_x, -p.friction_mu * normal), p.friction_mu * p.driven_axle_load * normal)
    return (f_x - f_r) / m


def step(v: float, gear: int, pedal: float, dt: float, p: VehicleParams, grade: float = 0.0,
         substeps: int = 2) -> tuple[float, float, int, float]:
    """One call of the model for one vehicle: (speed, accel, gear, rpm)."""
    pc = min(max(pedal, -1.0), 1.0)
    thr, brk = max(pc, 0.0), max(-pc, 0.0)
    up = p.upshift_rpm_light + thr * (p.upshift_rpm_full - p.upshift_rpm_light)
    down = p.downshift_rpm_light + thr * (p.downshift_rpm_full - p.downshift_rpm_light)
    w = wheel_rpm(v, gear, p)
    if w > up and brk == 0.0 and gear < p.n_gears:
        gear += 1
    elif w < down and gear > 1:
        gear -= 1
    h = dt / substeps
    a_real = 0.0
    for _ in range(substeps):
        a = accel(v, gear, pedal, p, grade)
        v_new = max(v + a * h, 0.0)
        a_real = max(a, -v / h)
        v = v_new
    idle = p.engine_rpm[0]
    rpm = max(wheel_rpm(v, gear, p), idle + thr * (p.launch_rpm - idle))
    return v, a_real, gear, rpm
