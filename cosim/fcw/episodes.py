"""Warning episodes: which alerts count as a new warning (the re-warning hold-off).

An algorithm is evaluated every period and its alert may stay on for many evaluations (or
flicker at its threshold as V2V packets are lost). A host is *in a warning episode* from its first
alert until its alert has been off for ``holdoff`` seconds (measured from the first evaluation
with the alert off); only the first alert of an episode is a new warning (one row of
warnings.parquet). With ``holdoff = 0`` every rising edge of the alert is a new warning.
"""

from __future__ import annotations

import numpy as np


class AlertEpisodes:
    """Streaming episode bookkeeping for ``n`` hosts (one row per vehicle).

    Parameters
    ----------
    n : int
        number of rows
    holdoff : float, s
        the alert must stay off this long before a new warning is counted
    """

    def __init__(self, n: int, holdoff: float):
        if holdoff < 0 or not np.isfinite(holdoff):
            raise ValueError(f"holdoff = {holdoff!r} is invalid: must be a number >= 0 (s)")
        self.holdoff = float(holdoff)
        self.in_episode = np.zeros(n, dtype=bool)
        """(n,) bool: host is in a warning episode"""
        self.off_since = np.full(n, np.nan)
        """(n,) float, s: time of the first alert-off evaluation in the episode (NaN: alert on)"""

    def update(self, t: float, alert: np.ndarray) -> np.ndarray:
        """Feed the alerts of one evaluation at time ``t`` (s); returns (n,) bool new warnings."""
        alert = np.asarray(alert) > 0
        off = self.in_episode & ~alert & np.isnan(self.off_since)
        self.off_since[off] = t
        with np.errstate(invalid="ignore"):
            ended = self.in_episode & (t - self.off_since >= self.holdoff - 1e-9)
        self.in_episode &= ~ended
        self.off_since[ended] = np.nan
        new = alert & ~self.in_episode
        self.in_episode |= alert
        self.off_since[alert] = np.nan
        return new

    def reset(self, rows) -> None:
        """Forget the episodes of ``rows`` (a vehicle removed after a crash and re-inserted)."""
        self.in_episode[rows] = False
        self.off_since[rows] = np.nan
