"""Warning episodes: which alerts count as a new warning (the re-warning hold-off).

An algorithm is evaluated every period and its alert may stay on for many evaluations (or
flicker at its threshold as V2V packets are lost). A host is *in a warning episode* from its first
alert until its alert has been off for ``holdoff`` seconds (measured from the first evaluation
with the alert off); only the first alert of an episode is a new warning (one row of
warnings.parquet). With ``holdoff = 0`` every rising edge of the alert is a new warning.

``update`` runs a compiled kernel (:func:`cosim.fcw._kernels.episodes_update_kernel`) by default;
``backend="numpy"`` keeps the numpy reference (same results, tested).
"""

from __future__ import annotations

import numpy as np

from cosim.fcw import _kernels as _k


class AlertEpisodes:
    """Streaming episode bookkeeping for ``n`` hosts (one row per vehicle).

    Parameters
    ----------
    n : int
        number of rows
    holdoff : float, s
        the alert must stay off this long before a new warning is counted
    backend : "numba" or "numpy"
        compiled kernel (default) or the numpy reference
    """

    def __init__(self, n: int, holdoff: float, backend: str = "numba"):
        if holdoff < 0 or not np.isfinite(holdoff):
            raise ValueError(f"holdoff = {holdoff!r} is invalid: must be a number >= 0 (s)")
        if backend not in ("numba", "numpy"):
            raise ValueError(f"backend = {backend!r} is invalid: must be 'numba' or 'numpy'")
        self.holdoff = float(holdoff)
        self._numba = backend == "numba"
        self._threshold = self.holdoff - 1e-9
        self.in_episode = np.zeros(n, dtype=bool)
        """(n,) bool: host is in a warning episode"""
        self.off_since = np.full(n, np.nan)
        """(n,) float, s: time of the first alert-off evaluation in the episode (NaN: alert on)"""

    @property
    def threshold(self) -> float:
        """s: an episode ends once its alert has been off this long (``holdoff`` less 1e-9, so
        that an alert off for exactly ``holdoff`` by the clock ends it despite rounding)."""
        return self._threshold

    def kernel_state(self) -> dict:
        """The state :func:`cosim.fcw._kernels.episodes_update_kernel` takes after the alerts,
        by its parameter names (:mod:`cosim.kernel_state`; the arrays updated in place), for
        callers that run it inside a kernel of their own (the FCW stage's fused step)."""
        return {"in_episode": self.in_episode, "off_since": self.off_since,
                "threshold": self._threshold}

    def update(self, t: float, alert: np.ndarray) -> np.ndarray:
        """Feed the alerts of one evaluation at time ``t`` (s); returns (n,) bool new warnings.

        ``alert`` : (n,) bool (or an integer level: > 0 alerts).
        """
        if self._numba:
            if not (isinstance(alert, np.ndarray) and alert.dtype == np.bool_
                    and alert.shape == self.in_episode.shape):
                alert = np.ascontiguousarray(np.broadcast_to(np.asarray(alert) > 0,
                                                             self.in_episode.shape))
            return _k.episodes_update_kernel(float(t), alert, self.in_episode, self.off_since,
                                             self._threshold)
        return self.update_reference(t, alert)

    def update_reference(self, t: float, alert: np.ndarray) -> np.ndarray:
        """The numpy reference of :meth:`update` (same state, same result)."""
        alert = np.asarray(alert) > 0
        off = self.in_episode & ~alert & np.isnan(self.off_since)
        self.off_since[off] = t
        with np.errstate(invalid="ignore"):
            ended = self.in_episode & (t - self.off_since >= self._threshold)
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
