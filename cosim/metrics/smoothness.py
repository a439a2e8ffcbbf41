"""Streaming acceleration and jerk statistics per driver class (how smooth the traffic is).

Jerk is the change of a vehicle's acceleration over one step divided by the step, taken only
between consecutive steps in which the vehicle was on the road and not a wreck (a re-inserted
vehicle starts a new series). |a| and |jerk| of every step go into fixed histograms per class,
from which the RMS values, percentiles and shares of abrupt changes in ``to_dict`` come (every
step, not a subsample: abrupt acceleration changes are rare and dominate the RMS jerk). Steps
are buffered and folded into the histograms ``block`` steps at a time (one histogram update per
block instead of per step).

By default ``add`` runs a compiled kernel (:func:`cosim.metrics._kernels.smoothness_add_kernel`)
that counts each step straight into the histograms and block sums (same numbers as the numpy
reference, ``backend="numpy"``, which buffers raw values). One difference, a choice: the kernel
files each step under the class codes passed with that step, while the reference files a whole
block under the codes of its last step; they agree whenever the codes do not change (the
engine passes the population's fixed classes). Likewise for ``reset``: the kernel keeps the
reset rows' |a| sample of the previous step, the reference drops it when the reset falls inside
a block (a side effect of its buffering); they agree when the reset rows were off the road in the
previous step, which is how the engine resets (vehicles re-inserted after a crash).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from cosim.metrics import _kernels as _k
from cosim.metrics.histogram import CLASSES, ClassHistogram

_F8, _B1, _I8 = np.dtype(np.float64), np.dtype(np.bool_), np.dtype(np.int64)


class Smoothness:
    """Acceleration / jerk statistics of ``n`` rows stepped every ``dt`` s.

    Parameters
    ----------
    n : int
        number of rows
    dt : float, s
        step length
    block : int
        steps per fold of the block sums into the totals (the numpy reference also buffers
        ``block`` steps of raw values)
    backend : "numba" or "numpy"
        compiled kernel (default: each step counted straight into the histograms) or the numpy
        reference (steps buffered, folded with ``np.bincount``)
    """

    def __init__(self, n: int, dt: float, block: int = 50, backend: str = "numba"):
        if backend not in ("numba", "numpy"):
            raise ValueError(f"backend = {backend!r} is invalid: must be 'numba' or 'numpy'")
        self._numba = backend == "numba"
        self.dt = float(dt)
        self.prev = np.full(n, np.nan)
        self.accel = ClassHistogram(0.0, 15.0, 0.05, backend=backend)  # |a|, m/s^2
        self.jerk = ClassHistogram(0.0, 100.0, 0.1, backend=backend)  # |jerk|, m/s^3
        self.sum_a2 = np.zeros(len(CLASSES))
        self.sum_j2 = np.zeros(len(CLASSES))
        self.n_a = np.zeros(len(CLASSES), np.int64)
        self.n_j = np.zeros(len(CLASSES), np.int64)
        self._block = int(block)
        self._k = 0
        self._cls: np.ndarray | None = None
        if self._numba:
            # block sums of a^2 and jerk^2 (same summation order as the reference's bincount)
            self._blk_a2 = np.zeros(len(CLASSES))
            self._blk_j2 = np.zeros(len(CLASSES))
        else:
            self._a = np.full((block, n), np.nan)
            self._j = np.full((block, n), np.nan)

    def add(self, accel: np.ndarray, on: np.ndarray, cls: np.ndarray) -> None:
        """One step: ``accel`` (n,) m/s^2 of every row, ``on`` (n,) bool rows on the road,
        ``cls`` (n,) int class codes."""
        if not self._numba:
            return self.add_reference(accel, on, cls)
        if not (type(accel) is np.ndarray and accel.dtype == _F8 and accel.flags.c_contiguous
                and type(on) is np.ndarray and on.dtype == _B1 and on.flags.c_contiguous
                and type(cls) is np.ndarray and cls.dtype == _I8 and cls.flags.c_contiguous):
            accel = np.ascontiguousarray(accel, dtype=np.float64)
            on = np.ascontiguousarray(on, bool)
            cls = np.ascontiguousarray(cls, dtype=np.int64)
        acc_h = self.accel
        jerk_h = self.jerk
        if _k.smoothness_add_kernel(
                accel, on, cls, self.prev, self.dt, acc_h.table, acc_h.lo, acc_h.width,
                jerk_h.table, jerk_h.lo, jerk_h.width, self._blk_a2, self._blk_j2, self.n_a,
                self.n_j) < 0:
            raise ValueError(f"class codes must be in 0..{len(CLASSES) - 1}")
        self._k += 1
        if self._k == self._block:
            self._flush()
        return None

    def add_reference(self, accel: np.ndarray, on: np.ndarray, cls: np.ndarray) -> None:
        """The numpy reference of :meth:`add` (backend ``"numpy"`` only)."""
        a = self._a[self._k]
        np.copyto(a, accel)
        a[~on] = np.nan
        np.subtract(a, self.prev, out=self._j[self._k])
        self.prev = a
        self._cls = cls
        self._k += 1
        if self._k == self._a.shape[0]:
            self._flush()

    def _flush(self) -> None:
        if self._numba:
            if self._k:
                self.sum_a2 += self._blk_a2
                self.sum_j2 += self._blk_j2
                self._blk_a2[:] = 0.0
                self._blk_j2[:] = 0.0
                self._k = 0
            return
        k = self._k
        if k == 0 or self._cls is None:
            return
        cls = np.broadcast_to(self._cls, (k, self._cls.size))
        k_cls = len(CLASSES)
        a = self._a[:k]
        j = self._j[:k] / self.dt
        m = np.isfinite(a)
        self.accel.add(np.abs(a[m]), cls[m])
        self.sum_a2 += np.bincount(cls[m], a[m] ** 2, minlength=k_cls)
        self.n_a += np.bincount(cls[m], minlength=k_cls)
        m = np.isfinite(j)
        self.jerk.add(np.abs(j[m]), cls[m])
        self.sum_j2 += np.bincount(cls[m], j[m] ** 2, minlength=k_cls)
        self.n_j += np.bincount(cls[m], minlength=k_cls)
        self.prev = self._a[k - 1].copy()
        self._k = 0

    def reset(self, rows: np.ndarray) -> None:
        self.prev[rows] = np.nan
        if self._k and not self._numba:
            self._a[self._k - 1, rows] = np.nan  # the next step's jerk starts a new series

    def to_dict(self) -> dict[str, Any]:
        self._flush()
        out: dict[str, Any] = {}
        for k, c in enumerate([*CLASSES, "all"]):
            sl = slice(None) if c == "all" else slice(k, k + 1)
            na, nj = int(self.n_a[sl].sum()), int(self.n_j[sl].sum())
            out[c] = {
                "samples": nj,
                "rms_accel": float(np.sqrt(self.sum_a2[sl].sum() / na)) if na else None,
                "rms_jerk": float(np.sqrt(self.sum_j2[sl].sum() / nj)) if nj else None,
                "p95_abs_jerk": _q(self.jerk, 0.95, c),
                "p99_abs_jerk": _q(self.jerk, 0.99, c),
                "p999_abs_jerk": _q(self.jerk, 0.999, c),
                "p95_abs_accel": _q(self.accel, 0.95, c),
                "share_jerk_above_2": _share_above(self.jerk, 2.0, c),
                "share_jerk_above_5": _share_above(self.jerk, 5.0, c),
            }
        return out


def _q(h: ClassHistogram, q: float, cls: str) -> float | None:
    v = h.quantile(q, cls)
    return float(v) if np.isfinite(v) else None


def _share_above(h: ClassHistogram, x: float, cls: str) -> float | None:
    """Share of samples with a value >= x (x on a bin edge), overflow included."""
    row = h.row(cls).astype(float)
    tot = row.sum()
    if tot == 0:
        return None
    k = int(round((x - h.lo) / h.width)) + 1  # column of the first bin at or above x
    return float(row[k:].sum() / tot)
