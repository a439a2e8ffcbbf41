"""Parameters of cosim.fcw (placeholder: the owner of cosim/fcw replaces this file)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class FcwParams:
    """Placeholder; every field needs a default, SI units and a source."""
