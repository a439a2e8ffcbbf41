"""Streaming log of FCW warnings and their classification (warnings.parquet).

Every new warning (the first alert of a host's warning episode, see :mod:`cosim.fcw.episodes`)
is one row: time, host row (and optional vehicle id), algorithm, driver class, and TTC and time
headway both as seen through V2V (the host's tracked estimate) and in ground truth.

Classification (the near-crash rule of :class:`cosim.fcw.params.WarningRuleParams`): a warning
opens a window [t0, t0 + horizon]; each :meth:`WarningLog.update` folds the host's ground-truth
TTC into the window's minimum and closes windows that expired or whose host collided:

- ``collision``: the host collided within the window (the warning did not avert the crash);
- ``positive``: no collision and min TTC <= ttc_threshold (a conflict that ended as a near-crash);
- ``false``: no collision and the ground-truth TTC stayed above the threshold (or undefined:
  never closing), i.e. no real conflict.

Windows still open when the run ends are closed by :meth:`WarningLog.close` with the same rule on
the data seen so far and flagged ``censored``. Only open windows are touched per step, so the
cost of an update is proportional to the number of warnings in the last ``horizon`` seconds
(nothing at all while no window is open). ``update`` runs a compiled kernel
(:func:`cosim.metrics._kernels.warning_update_kernel`) by default; ``backend="numpy"`` keeps the
numpy reference (same results, tested).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from cosim.fcw.params import WarningRuleParams
from cosim.metrics import _kernels as _k
from cosim.metrics.histogram import CLASSES

OUTCOMES = ("open", "positive", "false", "collision")
"""outcome codes 0..3"""

_EPS = 1e-9


class _Grow:
    """A growable 1-D numpy array (amortised doubling)."""

    def __init__(self, dtype, fill):
        self.a = np.full(64, fill, dtype=dtype)
        self.fill = fill
        self.n = 0

    def extend(self, x) -> None:
        x = np.asarray(x, dtype=self.a.dtype).reshape(-1)
        need = self.n + x.size
        if need > self.a.size:
            new = np.full(max(need, 2 * self.a.size), self.fill, dtype=self.a.dtype)
            new[: self.n] = self.a[: self.n]
            self.a = new
        self.a[self.n: need] = x
        self.n = need

    @property
    def view(self) -> np.ndarray:
        return self.a[: self.n]


class WarningLog:
    """Streaming warning log with near-crash classification.

    Parameters
    ----------
    rule : WarningRuleParams
        horizon, TTC threshold, whether the warning instant counts
    classes : sequence of str
        driver class names for integer class codes
    backend : "numba" or "numpy"
        how ``update`` runs: compiled kernel (default) or the numpy reference
    """

    def __init__(self, rule: WarningRuleParams | None = None,
                 classes: Sequence[str] = CLASSES, backend: str = "numba"):
        if backend not in ("numba", "numpy"):
            raise ValueError(f"backend = {backend!r} is invalid: must be 'numba' or 'numpy'")
        self._numba = backend == "numba"
        self.rule = WarningRuleParams() if rule is None else rule
        self._horizon = float(self.rule.horizon)
        self._thr = float(self.rule.ttc_threshold)
        self._max_host = -1
        self.classes = tuple(classes)
        self._t = _Grow(float, np.nan)
        self._host = _Grow(np.int64, -1)
        self._min = _Grow(float, np.nan)
        self._t_min = _Grow(float, np.nan)
        self._outcome = _Grow(np.int8, 0)
        self._closed_at = _Grow(float, np.nan)
        self._censored = _Grow(bool, False)
        self._static: list[dict[str, np.ndarray]] = []
        self._open = np.zeros(0, dtype=np.int64)

    def __len__(self) -> int:
        return self._t.n

    @property
    def n_open(self) -> int:
        """Number of warnings whose classification window is still open."""
        return int(self._open.size)

    # ---------------------------------------------------------------- streaming
    def add(self, t: float, hosts, algorithm, cls, ttc_v2v, thw_v2v, ttc_true, thw_true,
            host_ids=None) -> np.ndarray:
        """Record new warnings at time ``t`` (s).

        Parameters
        ----------
        hosts : (k,) int             host rows
        algorithm : str or (k,) str  algorithm name(s)
        cls : (k,) int or str        driver class codes (into ``classes``) or names
        ttc_v2v, thw_v2v : (k,) float, s   TTC and time headway from the host's tracked estimate
        ttc_true, thw_true : (k,) float, s ground-truth TTC and time headway (NaN: undefined)
        host_ids : (k,) str, optional      vehicle ids (rows may be reused after re-insertion)

        Returns
        -------
        (k,) int  the warnings' ids (row numbers in :meth:`frame`)
        """
        hosts = np.asarray(hosts, dtype=np.int64).reshape(-1)
        k = hosts.size
        if k == 0:
            return np.zeros(0, dtype=np.int64)
        if hosts.min() < 0:
            raise ValueError(f"host rows must be >= 0, got {hosts.min()}")
        self._max_host = max(self._max_host, int(hosts.max()))

        def col(x, dtype=float):
            return np.broadcast_to(np.asarray(x, dtype=dtype), (k,)).copy()

        ids = np.arange(self._t.n, self._t.n + k)
        ttc_true = col(ttc_true)
        self._t.extend(np.full(k, float(t)))
        self._host.extend(hosts)
        if self.rule.include_warning_instant:
            self._min.extend(ttc_true)
            self._t_min.extend(np.where(np.isnan(ttc_true), np.nan, float(t)))
        else:
            self._min.extend(np.full(k, np.nan))
            self._t_min.extend(np.full(k, np.nan))
        self._outcome.extend(np.zeros(k, dtype=np.int8))
        self._closed_at.extend(np.full(k, np.nan))
        self._censored.extend(np.zeros(k, dtype=bool))
        c = np.asarray(cls)
        if c.dtype.kind in "iu":
            c = np.asarray(self.classes, dtype=object)[np.broadcast_to(c, (k,))]
        self._static.append({
            "algorithm": col(algorithm, object),
            "cls": col(c, object),
            "ttc_v2v": col(ttc_v2v),
            "thw_v2v": col(thw_v2v),
            "ttc_true": ttc_true,
            "thw_true": col(thw_true),
            "host_id": col(host_ids if host_ids is not None else None, object),
        })
        self._open = np.concatenate([self._open, ids])
        return ids

    def update(self, t: float, ttc_true_all, collided_rows=()) -> None:
        """Advance the classification windows to time ``t`` (s).

        Parameters
        ----------
        ttc_true_all : (n,) float, s   ground-truth TTC of every row now (NaN: undefined)
        collided_rows : (m,) int       rows that collided in this step
        """
        o = self._open
        if o.size == 0:
            return
        if not self._numba:
            return self.update_reference(t, ttc_true_all, collided_rows)
        ttc_all = np.ascontiguousarray(ttc_true_all, dtype=np.float64).reshape(-1)
        if ttc_all.size <= self._max_host:
            raise IndexError(f"ttc_true_all has {ttc_all.size} rows, a warning's host is row "
                             f"{self._max_host}")
        if not (isinstance(collided_rows, np.ndarray) and collided_rows.dtype == np.int64
                and collided_rows.ndim == 1):
            collided_rows = np.asarray(collided_rows, dtype=np.int64).reshape(-1)
        keep = _k.warning_update_kernel(
            o, float(t), self._horizon, _EPS, self._thr, ttc_all, collided_rows, self._t.a,
            self._host.a, self._min.a, self._t_min.a, self._outcome.a, self._closed_at.a,
            self._censored.a)
        if keep < o.size:
            self._open = o[:keep]
        return None

    def update_reference(self, t: float, ttc_true_all, collided_rows=()) -> None:
        """The numpy reference of :meth:`update` (same state changes)."""
        if self._open.size == 0:
            return
        o = self._open
        t0 = self._t.a[o]
        hosts = self._host.a[o]
        inside = t0 + self.rule.horizon >= t - _EPS
        later = t > t0 + _EPS
        vals = np.asarray(ttc_true_all, dtype=float)[hosts]
        use = inside & later & ~np.isnan(vals)
        cur = self._min.a[o]
        better = use & (np.isnan(cur) | (vals < cur))
        if better.any():
            self._min.a[o[better]] = vals[better]
            self._t_min.a[o[better]] = t
        collided_rows = np.asarray(collided_rows, dtype=np.int64).reshape(-1)
        hit = inside & (t >= t0 - _EPS) & np.isin(hosts, collided_rows) if collided_rows.size \
            else np.zeros(o.size, dtype=bool)
        expired = t >= t0 + self.rule.horizon - _EPS
        done = hit | expired
        if done.any():
            self._finish(o[done], hit[done], t, censored=False)
            self._open = o[~done]

    def close(self, t: float) -> None:
        """End of run at ``t``: classify the still-open warnings on what was seen (censored)."""
        if self._open.size:
            self._finish(self._open, np.zeros(self._open.size, dtype=bool), t, censored=True)
            self._open = np.zeros(0, dtype=np.int64)

    def _finish(self, ids, collided, t, censored) -> None:
        m = self._min.a[ids]
        with np.errstate(invalid="ignore"):
            conflict = m <= self.rule.ttc_threshold
        out = np.where(collided, 3, np.where(conflict, 1, 2)).astype(np.int8)
        self._outcome.a[ids] = out
        self._closed_at.a[ids] = t
        self._censored.a[ids] = censored

    # ---------------------------------------------------------------- output
    def frame(self) -> pd.DataFrame:
        """All warnings so far, one row each (the content of warnings.parquet).

        Columns: id, time (s), host (row), host_id, algorithm, cls, ttc_v2v, thw_v2v, ttc_true,
        thw_true (s), min_ttc_true (s, over the window), t_min_ttc (s), outcome
        (open/positive/false/collision), positive (bool), collided (bool), censored (bool),
        closed_at (s).
        """
        n = self._t.n
        if self._static:
            st = {key: np.concatenate([s[key] for s in self._static]) for key in self._static[0]}
        else:
            st = {key: np.zeros(0, dtype=float) for key in
                  ("algorithm", "cls", "ttc_v2v", "thw_v2v", "ttc_true", "thw_true", "host_id")}
            st["algorithm"] = st["cls"] = st["host_id"] = np.zeros(0, dtype=object)
        outcome = self._outcome.view
        return pd.DataFrame({
            "id": np.arange(n, dtype=np.int64),
            "time": self._t.view.copy(),
            "host": self._host.view.copy(),
            "host_id": st["host_id"].astype(object),
            "algorithm": pd.Series(st["algorithm"], dtype="string"),
            "cls": pd.Series(st["cls"], dtype="string"),
            "ttc_v2v": st["ttc_v2v"],
            "thw_v2v": st["thw_v2v"],
            "ttc_true": st["ttc_true"],
            "thw_true": st["thw_true"],
            "min_ttc_true": self._min.view.copy(),
            "t_min_ttc": self._t_min.view.copy(),
            "outcome": pd.Categorical.from_codes(outcome, categories=list(OUTCOMES)),
            "positive": outcome == 1,
            "collided": outcome == 3,
            "censored": self._censored.view.copy(),
            "closed_at": self._closed_at.view.copy(),
        })
