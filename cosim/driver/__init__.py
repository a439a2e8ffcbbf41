"""Driver model (MODEL.md sections 3-4): population, IDM, fuzzy-PD pedal controller, delays,
vision, distraction and driving states, over all vehicles at once: one compiled (numba) kernel
call per step, with the numpy reference kept alongside."""

from cosim.driver.model import EMERGENCY, FOLLOWING, FREE_FLOW, STATE_NAMES, DriverModel
from cosim.driver.params import CLASS_NAMES, DriverParams, FuzzyClassParams
from cosim.driver.reference import ReferenceDriverModel

__all__ = [
    "CLASS_NAMES",
    "EMERGENCY",
    "FOLLOWING",
    "FREE_FLOW",
    "STATE_NAMES",
    "DriverModel",
    "DriverParams",
    "FuzzyClassParams",
    "ReferenceDriverModel",
]
