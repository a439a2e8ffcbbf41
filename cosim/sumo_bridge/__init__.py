"""The only package that imports libsumo / traci / sumolib (imported lazily: importing cosim
needs no running SUMO)."""

from cosim.sumo_bridge.aftermath import Aftermath, CrashEvent
from cosim.sumo_bridge.bridge import (
    Collision,
    DriverType,
    SumoBridge,
    sumo_angle_to_heading,
    sumo_version,
)

__all__ = ["Aftermath", "Collision", "CrashEvent", "DriverType", "SumoBridge",
           "sumo_angle_to_heading", "sumo_version"]
