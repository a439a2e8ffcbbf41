"""Parameters of cosim.driver (placeholder: the owner of cosim/driver replaces this file)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class DriverParams:
    """Placeholder; every field needs a default, SI units and a source."""
