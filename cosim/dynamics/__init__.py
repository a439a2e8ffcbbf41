"""Vehicle dynamics (MODEL.md section 5): pure numpy kernels over the whole fleet, no SUMO.

- :mod:`cosim.dynamics.params`: :class:`VehicleParams`, the car (one per fleet).
- :mod:`cosim.dynamics.longitudinal`: pedal -> powertrain / brakes -> acceleration -> speed.
- :mod:`cosim.dynamics.bicycle`: heading, yaw rate and steering angle from the path curvature.

The modelling choices are listed in the docstrings of those modules.
"""

from cosim.dynamics.bicycle import (
    lateral_acceleration,
    polyline_curvature,
    steering_angle,
    update_heading,
    wrap_angle,
    yaw_rate,
)
from cosim.dynamics.longitudinal import (
    DynamicsState,
    acceleration,
    init_state,
    kernel_args,
    kernel_state,
    max_acceleration,
    max_deceleration,
    reset,
    simulate,
    step,
    step_reference,
    throttle_gain,
)
from cosim.dynamics.params import GRAVITY, VehicleParams

__all__ = [
    "GRAVITY",
    "DynamicsState",
    "VehicleParams",
    "acceleration",
    "init_state",
    "kernel_args",
    "kernel_state",
    "lateral_acceleration",
    "max_acceleration",
    "max_deceleration",
    "throttle_gain",
    "polyline_curvature",
    "reset",
    "simulate",
    "steering_angle",
    "step",
    "step_reference",
    "update_heading",
    "wrap_angle",
    "yaw_rate",
]
