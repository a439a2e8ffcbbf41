"""Figures of the NGSIM analysis (matplotlib's object API: no pyplot, no GUI backend).

- ``headway_histogram.png``: per-driver mean headway histogram (density) with the fitted gamma
  PDF and the three class bins shaded;
- ``headway_traces.png``: time-headway traces of a few drivers sampled at random (seeded),
  two per class where the class has drivers;
- ``acceleration_ecdf.png``: ECDFs of accelerations and of absolute decelerations per class,
  with the P70-P90 band of each class marked.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from scipy import stats

from cosim.driver.population import CLASSES

from .analysis import Analysis, ecdf

CLASS_COLOURS = {"aggressive": "#d62728", "normal": "#2ca02c", "conservative": "#1f77b4"}


def headway_histogram(res: Analysis, path: Path) -> Path:
    """Per-driver mean headway histogram with the gamma fit and class bins; returns ``path``."""
    x = res.drivers["mean_headway"].to_numpy()
    p = res.params
    hi = float(min(np.percentile(x, 99.5) * 1.1, 15.0))
    fig = Figure(figsize=(7, 4.2), dpi=110)
    ax = fig.add_subplot()
    spans = [(0.0, p.aggressive_below), (p.aggressive_below, p.conservative_above),
             (p.conservative_above, hi)]
    for c, (lo_s, hi_s) in zip(CLASSES, spans):
        ax.axvspan(lo_s, hi_s, color=CLASS_COLOURS[c], alpha=0.08, lw=0)
    ax.hist(x[x <= hi], bins=np.linspace(0, hi, 50), density=True, color="0.55", alpha=0.8,
            label=f"{x.size} drivers")
    grid = np.linspace(1e-3, hi, 400)
    g = res.gamma
    ax.plot(grid, stats.gamma.pdf(grid, g.shape, scale=g.scale), "k-", lw=2,
            label=f"gamma fit k={g.shape:.2f}, theta={g.scale:.3f} s")
    ax.plot(grid, stats.gamma.pdf(grid, 9.15, scale=0.31), "k--", lw=1,
            label="paper k=9.15, theta=0.31 s")
    for c, (lo_s, hi_s), r in zip(CLASSES, spans, res.ratios_fitted):
        ax.text((lo_s + hi_s) / 2, 0.97, f"{c}\n{100 * r:.0f} %", transform=ax.get_xaxis_transform(),
                ha="center", va="top", fontsize=8, color=CLASS_COLOURS[c])
    ax.set_xlim(0, hi)
    ax.set_xlabel(f"mean time headway per driver ({p.headway}), s")
    ax.set_ylabel("density, 1/s")
    ax.legend(loc="center right", fontsize=8)
    ax.set_title(Path(res.source).name, fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    return path


def headway_traces(res: Analysis, path: Path, per_class: int = 2) -> Path:
    """Headway over time of ``per_class`` randomly sampled drivers per class; returns ``path``."""
    rng = np.random.default_rng(res.params.seed)
    fig = Figure(figsize=(7, 4.2), dpi=110)
    ax = fig.add_subplot()
    fr = res.frames
    for c, name in enumerate(CLASSES):
        ids = res.drivers.loc[res.drivers["cls"] == c, "driver"].to_numpy()
        if ids.size == 0:
            continue
        for i, d in enumerate(rng.choice(ids, size=min(per_class, ids.size), replace=False)):
            m = fr["driver"].to_numpy() == d
            t = fr["t"].to_numpy()[m]
            ax.plot(t - t[0], fr["tau"].to_numpy()[m], color=CLASS_COLOURS[name], lw=1.2,
                    ls="-" if i == 0 else "--", label=name if i == 0 else None)
    p = res.params
    for thr in (p.aggressive_below, p.conservative_above):
        ax.axhline(thr, color="0.4", lw=0.8, ls=":")
    ax.set_xlabel("time since the driver's first frame, s")
    ax.set_ylabel(f"time headway ({p.headway}), s")
    top = np.nanmax(fr["tau"].to_numpy()) if np.isfinite(fr["tau"].to_numpy()).any() else 5.0
    ax.set_ylim(0, min(float(top) * 1.05, 10.0))
    ax.legend(fontsize=8)
    ax.set_title("headway traces of sampled drivers (gaps: no leader or v < min_speed)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    return path


def acceleration_ecdf(res: Analysis, path: Path) -> Path:
    """ECDFs of accelerations and absolute decelerations per class; returns ``path``."""
    fig = Figure(figsize=(9, 3.8), dpi=110)
    ax_a, ax_d = fig.subplots(1, 2, sharey=True)
    fr = res.frames
    moving = fr["v"].to_numpy() >= res.params.min_speed
    a = fr["a"].to_numpy()
    cls = fr["cls"].to_numpy()
    for c, st in enumerate(res.classes):
        m = moving & (cls == c) & np.isfinite(a)
        for ax, vals, band in ((ax_a, a[m & (a > 0)], st.alpha), (ax_d, -a[m & (a < 0)], st.beta)):
            if vals.size == 0:
                continue
            xs, f = ecdf(vals)
            ax.plot(xs, f, color=CLASS_COLOURS[st.name], lw=1.5,
                    label=f"{st.name} [{band[0]:.2f}, {band[1]:.2f}]")
            ax.axvspan(band[0], band[1], color=CLASS_COLOURS[st.name], alpha=0.07, lw=0)
    lo, hi = res.params.percentiles
    for ax, lab in ((ax_a, "acceleration a > 0, m/s^2"), (ax_d, "|deceleration|, a < 0, m/s^2")):
        ax.axhline(lo / 100, color="0.4", lw=0.8, ls=":")
        ax.axhline(hi / 100, color="0.4", lw=0.8, ls=":")
        ax.set_xlabel(lab)
        ax.set_xlim(0, 3)
        ax.legend(fontsize=8, title=f"P{lo:g}-P{hi:g}", title_fontsize=8, loc="lower right")
    ax_a.set_ylabel("ECDF")
    fig.tight_layout()
    fig.savefig(path)
    return path


def write_all(res: Analysis, out_dir: Path) -> list[Path]:
    """Write the three figures into ``out_dir``; returns their paths."""
    out_dir = Path(out_dir)
    return [
        headway_histogram(res, out_dir / "headway_histogram.png"),
        headway_traces(res, out_dir / "headway_traces.png"),
        acceleration_ecdf(res, out_dir / "acceleration_ecdf.png"),
    ]
