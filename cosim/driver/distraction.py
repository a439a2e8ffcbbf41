"""Episodic distraction (MODEL.md 4.4): an alternating renewal process per driver.

Each driver alternates attentive periods and eyes-off-road episodes, independently of the
others, in continuous time (event times are kept exactly; the state is read at each step):

- episode length  D = d_min + Exp(mean d_mean - d_min)   (defaults d_min 1 s, d_mean 3 s)
- attentive period A ~ Exp(mean d_mean * (1 - f) / f)     (f = distracted_fraction, 97 s for 3 %)

so the long-run distracted share is E[D] / (E[D] + E[A]) = f. Our choice: MODEL.md only fixes
f = 3 %. Eyes-off-road glances over 2 s are the ones that raise crash risk in naturalistic data
(Klauer et al. 2006, 100-car study); with these defaults 61 % of episodes exceed 2 s and none is
shorter than 1 s. Attentive periods are exponential (memoryless), so nothing is learnt about
the next episode from how long the driver has been attentive.

Every driver starts in the stationary distribution: distracted with probability f; the time
left in the current phase is drawn from the renewal process's equilibrium residual law
(attentive: Exp, by memorylessness; distracted: Uniform(0, d_min) with probability d_min/d_mean,
else d_min + Exp(d_mean - d_min)), so the fleet's distracted share is f from the first step.
f = 0 means never distracted.
"""

from __future__ import annotations

import numpy as np

from cosim.driver.params import DriverParams


class Distraction:
    """Attention state of ``n`` drivers.

    Parameters
    ----------
    n : int
    params : DriverParams
    rng : numpy.random.Generator
        Used only by this process.
    """

    def __init__(self, n: int, params: DriverParams, rng: np.random.Generator):
        self.rng = rng
        self.fraction = float(params.distracted_fraction)
        self.d_min = float(params.distraction_min_duration)
        self.d_mean = float(params.distraction_mean_duration)
        self.a_mean = (
            self.d_mean * (1.0 - self.fraction) / self.fraction if self.fraction > 0 else np.inf
        )
        self.distracted = np.zeros(n, dtype=bool)
        """(n,) bool, eyes off the road now"""
        self.phase_end = np.full(n, np.nan)
        """(n,) s, when the current phase ends; NaN until the row is started"""
        self._unstarted = n > 0

    def _episode(self, size: int) -> np.ndarray:
        return self.d_min + self.rng.exponential(self.d_mean - self.d_min, size)

    def _attentive(self, size: int) -> np.ndarray:
        if self.fraction == 0:
            return np.full(size, np.inf)
        return self.rng.exponential(self.a_mean, size)

    def start_rows(self, rows: np.ndarray, t: float) -> None:
        """Put ``rows`` in the stationary distribution at time ``t`` (s)."""
        rows = np.asarray(rows, dtype=np.intp)
        k = rows.size
        dis = self.rng.random(k) < self.fraction
        left = self._attentive(k)
        nd = int(dis.sum())
        if nd:
            in_min = self.rng.random(nd) < self.d_min / self.d_mean
            res = np.where(
                in_min,
                self.rng.uniform(0.0, self.d_min, nd),
                self.d_min + self.rng.exponential(self.d_mean - self.d_min, nd),
            )
            left[dis] = res
        self.distracted[rows] = dis
        self.phase_end[rows] = t + left

    def restart_rows(self, rows: np.ndarray) -> None:
        """Forget ``rows``: they are started afresh (stationary) at the next :meth:`update`."""
        self.phase_end[rows] = np.nan
        self._unstarted = True

    def end_episode(self, rows: np.ndarray, t: float) -> None:
        """Eyes back on the road at ``t`` for those of ``rows`` that are distracted."""
        rows = np.asarray(rows, dtype=np.intp)
        rows = rows[self.distracted[rows]]
        if rows.size:
            self.distracted[rows] = False
            self.phase_end[rows] = t + self._attentive(rows.size)

    def update(self, t: float) -> np.ndarray:
        """Advance to time ``t`` (s) and return the (n,) bool distracted state (not a copy)."""
        if self._unstarted:
            rows = np.flatnonzero(np.isnan(self.phase_end))
            self.start_rows(rows, t)
            self._unstarted = False
        due = self.phase_end <= t
        while due.any():
            rows = np.flatnonzero(due)
            was = self.distracted[rows]
            dur = np.empty(rows.size)
            nd = int(was.sum())
            dur[was] = self._attentive(nd)
            dur[~was] = self._episode(rows.size - nd)
            self.distracted[rows] = ~was
            self.phase_end[rows] += dur
            due = self.phase_end <= t
        return self.distracted
