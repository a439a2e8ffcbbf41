"""Parameters of cosim.dynamics (placeholder: the owner of cosim/dynamics replaces this file)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class VehicleParams:
    """Placeholder; every field needs a default, SI units and a source."""
