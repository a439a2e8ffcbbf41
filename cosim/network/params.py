"""Parameters of cosim.network (placeholder: the owner of cosim/network replaces this file)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class RadioParams:
    """Placeholder; every field needs a default, SI units and a source."""
