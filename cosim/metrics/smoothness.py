"""Streaming acceleration and jerk statistics per driver class (how smooth the traffic is).

Jerk is the change of a vehicle's acceleration over one step divided by the step, taken only
between consecutive steps in which the vehicle was on the road and not a wreck (a re-inserted
vehicle starts a new series). |a| and |jerk| of every step go into fixed histograms per class,
from which the RMS values, percentiles and shares of abrupt changes in ``to_dict`` come (every
step, not a subsample: abrupt acceleration changes are rare and dominate the RMS jerk).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from cosim.metrics.histogram import CLASSES, ClassHistogram


class Smoothness:
    """Acceleration / jerk statistics of ``n`` rows stepped every ``dt`` s."""

    def __init__(self, n: int, dt: float, every: int = 1):
        self.dt = float(dt)
        self.every = max(1, int(every))  # jerk is computed every step, sampled every k-th
        self._k = 0
        self.prev = np.full(n, np.nan)
        self.accel = ClassHistogram(0.0, 15.0, 0.05)  # |a|, m/s^2
        self.jerk = ClassHistogram(0.0, 100.0, 0.1)  # |jerk|, m/s^3
        self.sum_a2 = np.zeros(len(CLASSES))
        self.sum_j2 = np.zeros(len(CLASSES))
        self.n_a = np.zeros(len(CLASSES), np.int64)
        self.n_j = np.zeros(len(CLASSES), np.int64)

    def add(self, accel: np.ndarray, on: np.ndarray, cls: np.ndarray) -> None:
        """One step: ``accel`` (n,) m/s^2 of every row, ``on`` (n,) bool rows on the road."""
        a = np.where(on, accel, np.nan)
        prev = self.prev
        self.prev = a
        self._k += 1
        if self._k % self.every:
            return
        j = (a - prev) / self.dt
        k = len(CLASSES)
        m = np.isfinite(a)
        self.accel.add(np.abs(a[m]), cls[m])
        self.sum_a2 += np.bincount(cls[m], a[m] ** 2, minlength=k)
        self.n_a += np.bincount(cls[m], minlength=k)
        m = np.isfinite(j)
        self.jerk.add(np.abs(j[m]), cls[m])
        self.sum_j2 += np.bincount(cls[m], j[m] ** 2, minlength=k)
        self.n_j += np.bincount(cls[m], minlength=k)

    def reset(self, rows: np.ndarray) -> None:
        self.prev[rows] = np.nan

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for k, c in enumerate([*CLASSES, "all"]):
            sl = slice(None) if c == "all" else slice(k, k + 1)
            na, nj = int(self.n_a[sl].sum()), int(self.n_j[sl].sum())
            rms_a = float(np.sqrt(self.sum_a2[sl].sum() / na)) if na else None
            rms_j = float(np.sqrt(self.sum_j2[sl].sum() / nj)) if nj else None
            cls_arg = None if c == "all" else c
            out[c] = {
                "samples": nj,
                "rms_accel": rms_a,
                "rms_jerk": rms_j,
                "p95_abs_jerk": _q(self.jerk, 0.95, cls_arg),
                "p99_abs_jerk": _q(self.jerk, 0.99, cls_arg),
                "p95_abs_accel": _q(self.accel, 0.95, cls_arg),
                "p999_abs_jerk": _q(self.jerk, 0.999, cls_arg),
                "share_jerk_above_2": _share_above(self.jerk, 2.0, c),
                "share_jerk_above_5": _share_above(self.jerk, 5.0, c),
            }
        return out


def _q(h: ClassHistogram, q: float, cls: str | None) -> float | None:
    v = h.quantile(q, "all" if cls is None else cls)
    return float(v) if np.isfinite(v) else None


def _share_above(h: ClassHistogram, x: float, cls: str) -> float | None:
    """Share of samples with a value >= x (x on a bin edge), overflow included."""
    row = h._row(cls).astype(float)
    tot = row.sum()
    if tot == 0:
        return None
    k = int(round((x - h.lo) / h.width)) + 1  # column of the first bin at or above x
    return float(row[k:].sum() / tot)
