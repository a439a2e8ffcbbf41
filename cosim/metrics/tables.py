"""Study-shaped result tables and warning statistics (MODEL.md section 8).

:func:`summary_tables` gives, per driver class (plus a total row), the study's columns:
drivers; collisions total / distracted / leader hard braking (counted by the at-fault driver's
class and the attributed cause, :mod:`cosim.metrics.collisions`; the other causes are extra
columns); warnings total / positive / positive ratio (counted by the host's class; positive as
classified by :class:`cosim.metrics.warning_log.WarningLog`). The positive ratio is
positive / total (NaN without warnings).

:func:`warning_stats` summarises the TTC and time headway at the warnings (V2V and ground truth):
count, median and 90th percentile per algorithm and class; :func:`ecdf` gives the empirical CDF.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd

from cosim.metrics.collisions import CAUSES, ROAD_CAUSES
from cosim.metrics.histogram import CLASSES
from cosim.metrics.warning_log import with_class_column

_CAUSE_COLS = {c: "coll_" + c.replace("-", "_") for c in (*CAUSES, "other")}
_ROAD_CAUSE_COLS = {c: "coll_" + c.replace("-", "_") for c in ROAD_CAUSES}


def _cause_cols(collisions: pd.DataFrame | None) -> dict[str, str]:
    """The cause columns: the road causes too where the collisions carry them (dil on a network
    where the driver perceives the road; the ring's tables keep their columns)."""
    if collisions is not None and "f_red_light_running" in collisions.columns:
        return {**_CAUSE_COLS, **_ROAD_CAUSE_COLS}
    return _CAUSE_COLS


def _n_by_class(n_by_class, classes: Sequence[str]) -> dict[str, int]:
    if isinstance(n_by_class, Mapping):
        return {c: int(n_by_class.get(c, 0)) for c in classes}
    arr = np.asarray(n_by_class).reshape(-1)
    if arr.size != len(classes):
        raise ValueError(f"n_by_class has {arr.size} entries, expected {len(classes)} "
                         f"({', '.join(classes)})")
    return {c: int(x) for c, x in zip(classes, arr)}


def summary_tables(collisions: pd.DataFrame | None, warnings: pd.DataFrame | None,
                   n_by_class, classes: Sequence[str] = CLASSES,
                   title: str | None = None) -> tuple[pd.DataFrame, str]:
    """The study-shaped table per class, as a DataFrame and as plain text for the terminal.

    Parameters
    ----------
    collisions : DataFrame from :func:`attribute_collisions` (columns at_fault_class, cause),
        or None / empty
    warnings : DataFrame from :meth:`WarningLog.frame` (columns class, positive), or None / empty
    n_by_class : mapping class -> number of drivers, or (K,) counts in ``classes`` order
    classes : class names (row order)
    title : first line of the text (default: names the algorithm(s) found in ``warnings``)

    Returns
    -------
    (DataFrame indexed by class with a 'total' row, str)
    Columns: drivers, collisions, distracted, leader_hard_braking, coll_<cause> for every cause,
    warnings, positive, ratio.
    """
    classes = tuple(classes)
    n = _n_by_class(n_by_class, classes)
    cause_cols = _cause_cols(collisions)
    rows = [*classes, "total"]
    df = pd.DataFrame(0, index=pd.Index(rows, name="class"),
                      columns=["drivers", "collisions", "distracted", "leader_hard_braking",
                               *cause_cols.values(), "warnings", "positive"], dtype=np.int64)
    for c in classes:
        df.loc[c, "drivers"] = n[c]
    if collisions is not None and len(collisions):
        cls = collisions["at_fault_class"].astype(str)
        cause = collisions["cause"].astype(str)
        for c in classes:
            m = cls == c
            df.loc[c, "collisions"] = int(m.sum())
            for k, col in cause_cols.items():
                df.loc[c, col] = int((m & (cause == k)).sum())
    warnings = with_class_column(warnings)
    if warnings is not None and len(warnings):
        cls = warnings["class"].astype(str)
        pos = warnings["positive"].to_numpy(dtype=bool)
        for c in classes:
            m = (cls == c).to_numpy()
            df.loc[c, "warnings"] = int(m.sum())
            df.loc[c, "positive"] = int((m & pos).sum())
    df["distracted"] = df["coll_distraction"]
    df["leader_hard_braking"] = df["coll_leader_hard_braking"]
    df.loc["total"] = df.loc[list(classes)].sum()
    # collisions/warnings whose class is not in `classes` still count in the total
    if collisions is not None and len(collisions):
        df.loc["total", "collisions"] = len(collisions)
        cause = collisions["cause"].astype(str)
        for k, col in cause_cols.items():
            df.loc["total", col] = int((cause == k).sum())
        df.loc["total", "distracted"] = df.loc["total", "coll_distraction"]
        df.loc["total", "leader_hard_braking"] = df.loc["total", "coll_leader_hard_braking"]
    if warnings is not None and len(warnings):
        df.loc["total", "warnings"] = len(warnings)
        df.loc["total", "positive"] = int(warnings["positive"].to_numpy(dtype=bool).sum())
    with np.errstate(invalid="ignore", divide="ignore"):
        df["ratio"] = np.where(df["warnings"] > 0, df["positive"] / df["warnings"].where(
            df["warnings"] > 0, 1), np.nan)
    if title is None:
        algos = []
        if warnings is not None and len(warnings):
            algos = sorted(set(warnings["algorithm"].astype(str)))
        title = "FCW: " + (", ".join(algos) if algos else "no warnings")
    return df, render_table(df, title)


def render_table(df: pd.DataFrame, title: str = "") -> str:
    """Plain-text rendering of a :func:`summary_tables` DataFrame (study layout)."""
    head1 = f"{'':<14}{'':>8} | {'collisions':^35} | {'warnings':^28}"
    head2 = (f"{'class':<14}{'drivers':>8} | {'total':>9}{'distracted':>12}{'hard brake':>14} | "
             f"{'total':>9}{'positive':>10}{'ratio':>9}")
    lines = [title] if title else []
    lines += [head1, head2, "-" * len(head2)]
    for name, r in df.iterrows():
        ratio = "-" if not np.isfinite(r["ratio"]) else f"{r['ratio']:.2f}"
        if name == "total":
            lines.append("-" * len(head2))
        lines.append(
            f"{name!s:<14}{int(r['drivers']):>8} | {int(r['collisions']):>9}"
            f"{int(r['distracted']):>12}{int(r['leader_hard_braking']):>14} | "
            f"{int(r['warnings']):>9}{int(r['positive']):>10}{ratio:>9}")
    cols = [c for c in df.columns if c.startswith("coll_")]
    other = df.loc["total", [c for c in cols
                             if c not in ("coll_distraction", "coll_leader_hard_braking")]]
    if other.sum() > 0:
        lines.append("other collision causes (total): " + ", ".join(
            f"{c.removeprefix('coll_').replace('_', '-')} {int(v)}"
            for c, v in other.items() if v > 0))
    return "\n".join(lines)


def table_records(df: pd.DataFrame) -> dict[str, dict[str, Any]]:
    """JSON-ready form of a summary table: {class: {column: value}} (NaN -> None)."""
    out: dict[str, dict[str, Any]] = {}
    for name, r in df.iterrows():
        out[str(name)] = {k: (None if isinstance(v, float) and not np.isfinite(v)
                              else (int(v) if k != "ratio" else float(v)))
                          for k, v in r.items()}
    return out


def ecdf(values) -> tuple[np.ndarray, np.ndarray]:
    """Empirical CDF of the finite values: (sorted x (m,), F (m,) = (1..m)/m)."""
    x = np.sort(np.asarray(values, dtype=float).reshape(-1))
    x = x[np.isfinite(x)]
    return x, np.arange(1, x.size + 1) / max(x.size, 1)


_STAT_COLS = ("ttc_v2v", "thw_v2v", "ttc_true", "thw_true")


def warning_stats(warnings: pd.DataFrame, by: Sequence[str] = ("algorithm", "class")
                  ) -> pd.DataFrame:
    """TTC and time-headway statistics at the warnings, per group and over all classes.

    Returns a DataFrame indexed by ``by`` (the class level also has an 'all' row per algorithm)
    with columns warnings, positive, ratio, and for each of ttc_v2v, thw_v2v, ttc_true, thw_true:
    ``<col>_n`` (finite values), ``<col>_median``, ``<col>_p90`` (s; NaN without values).
    """
    by = list(by)
    cols = ["warnings", "positive", "ratio"] + [
        f"{c}_{s}" for c in _STAT_COLS for s in ("n", "median", "p90")]
    if warnings is None or len(warnings) == 0:
        return pd.DataFrame(columns=cols, index=pd.MultiIndex.from_arrays(
            [[] for _ in by], names=by))
    w = with_class_column(warnings).copy()
    for b in by:
        w[b] = w[b].astype(str)

    def stats(g: pd.DataFrame) -> pd.Series:
        d: dict[str, float] = {
            "warnings": len(g),
            "positive": int(g["positive"].sum()),
        }
        d["ratio"] = d["positive"] / d["warnings"] if d["warnings"] else np.nan
        for c in _STAT_COLS:
            x = g[c].to_numpy(dtype=float)
            x = x[np.isfinite(x)]
            d[f"{c}_n"] = x.size
            d[f"{c}_median"] = float(np.median(x)) if x.size else np.nan
            d[f"{c}_p90"] = float(np.percentile(x, 90)) if x.size else np.nan
        return pd.Series(d)

    parts = []
    for key, g in w.groupby(by, sort=True):
        parts.append((key if isinstance(key, tuple) else (key,), stats(g)))
    if "class" in by and len(by) > 1:
        rest = [b for b in by if b != "class"]
        for key, g in w.groupby(rest, sort=True):
            key = key if isinstance(key, tuple) else (key,)
            full = []
            it = iter(key)
            for b in by:
                full.append("all" if b == "class" else next(it))
            parts.append((tuple(full), stats(g)))
    idx = pd.MultiIndex.from_tuples([k for k, _ in parts], names=by)
    out = pd.DataFrame([s for _, s in parts], index=idx)[cols]
    ints = ["warnings", "positive"] + [f"{c}_n" for c in _STAT_COLS]
    out[ints] = out[ints].astype(np.int64)
    return out.sort_index()
