"""Driver model (MODEL.md sections 3-4): population, IDM, fuzzy-PD pedal controller, delays,
vision, distraction and driving states, as numpy kernels over all vehicles."""

from cosim.driver.model import EMERGENCY, FOLLOWING, FREE_FLOW, STATE_NAMES, DriverModel
from cosim.driver.params import CLASS_NAMES, DriverParams, FuzzyClassParams

__all__ = [
    "CLASS_NAMES",
    "EMERGENCY",
    "FOLLOWING",
    "FREE_FLOW",
    "STATE_NAMES",
    "DriverModel",
    "DriverParams",
    "FuzzyClassParams",
]
