"""How real is the simulated traffic? Kinematics and headways against NGSIM I-80, one pipeline.

MODEL.md 4.4 / issue 14: real congested traffic is not smooth (NGSIM I-80's |acceleration| has a
95th percentile around 1.2 m/s^2), and a ring of noiseless drivers is. This module measures both
sides **the same way**: a run's per-step traces of every vehicle become the NGSIM loader's long
frame (:mod:`cosim.ngsim.loader`: driver, leader, frame, y, v, a, y_leader, len_leader), and
both frames go through the NGSIM analysis' own smoothing (:func:`cosim.ngsim.analysis.smooth`:
segments per driver and leader, centred 0.5 s moving average of y, v, a and y_leader) and its
frame filters (a frame counts when the smoothed speed is at least ``min_speed`` = 1 m/s; a
headway needs a leader and a positive spacing). From the smoothed frames:

- ``abs_accel_p50``, ``abs_accel_p95``: percentiles of |a| over the moving frames;
- ``accel_p95``: 95th percentile of the accelerations (a > 0), ``decel_p95`` of |a| of the
  decelerations (a < 0), the quantities of the population analysis (MODEL.md 9);
- ``thw_p50`` and the Kolmogorov-Smirnov distance between the two sides' per-frame net time
  headways (bumper-to-bumper gap over speed, the IDM ``s``: ``headway = "net"``).

Simulated side: ``y`` is each vehicle's odometer (the integral of its speed, so the ring's
wrap-around does not matter), ``y_leader = y + gap + leader length`` (front-to-front, the pair
file's reference), the leader code is the leader's row + 1 (0: none). Rows are sampled every
step (0.1 s, NGSIM's 10 Hz); a vehicle re-inserted after a crash starts a new segment because
its leader or frame sequence changes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from cosim.ngsim.analysis import AnalysisParams, headway, smooth
from cosim.ngsim.loader import FRAME_S


@dataclass(frozen=True)
class Kinematics:
    """Distribution summary of one side (see the module docstring)."""

    source: str
    frames: int
    abs_accel_p50: float
    abs_accel_p95: float
    accel_p95: float
    decel_p95: float
    thw_p50: float


def traces_to_frame(traces: pd.DataFrame, dt: float, length: float) -> pd.DataFrame:
    """The engine's traces (columns time, row, speed, accel, gap, leader) as a loader frame.

    ``dt`` must be the NGSIM frame (0.1 s): the smoothing window is counted in frames.
    """
    if abs(dt - FRAME_S) > 1e-9:
        raise ValueError(f"dt = {dt!r} is invalid: the NGSIM comparison needs 0.1 s steps")
    tr = traces.sort_values(["row", "time"], kind="stable")
    row = tr["row"].to_numpy(np.int64)
    v = tr["speed"].to_numpy(float)
    # odometer per row: cumulative distance, restarting at each row's first sample
    y = np.cumsum(v * dt)
    first = np.r_[True, row[1:] != row[:-1]]
    start = np.maximum.accumulate(np.where(first, np.arange(row.size), 0))
    y = y - y[start] + v[start] * dt
    leader = tr["leader"].to_numpy(float)
    has = np.isfinite(leader) & (leader >= 0)
    gap = tr["gap"].to_numpy(float)
    out = pd.DataFrame({
        "driver": row,
        "leader": np.where(has, leader + 1, 0).astype(np.int64),
        "frame": np.rint(tr["time"].to_numpy(float) / dt).astype(np.int64),
        "y": y,
        "v": v,
        "a": tr["accel"].to_numpy(float),
        "y_leader": np.where(has & np.isfinite(gap), y + gap + length, np.nan),
        "len_leader": np.where(has, length, np.nan),
        "lane": np.nan,
    })
    return out


def kinematics(frame: pd.DataFrame, source: str,
               params: AnalysisParams | None = None) -> tuple[Kinematics, np.ndarray]:
    """Summary of a loader frame after the NGSIM smoothing, and its per-frame net headways."""
    params = params or AnalysisParams(bootstrap=0, headway="net")
    sm = smooth(frame, params)
    v = sm["v"].to_numpy(float)
    a = sm["a"].to_numpy(float)
    moving = np.isfinite(a) & (v >= params.min_speed)
    am = a[moving]
    tau = headway(sm, "net", params.min_speed)
    tau = tau[np.isfinite(tau)]

    def pct(x, q):
        return float(np.percentile(x, q)) if x.size else float("nan")

    k = Kinematics(source=source, frames=int(moving.sum()),
                   abs_accel_p50=pct(np.abs(am), 50), abs_accel_p95=pct(np.abs(am), 95),
                   accel_p95=pct(am[am > 0], 95), decel_p95=pct(-am[am < 0], 95),
                   thw_p50=pct(tau, 50))
    return k, tau


def ks_distance(x: np.ndarray, y: np.ndarray) -> float:
    """Two-sample Kolmogorov-Smirnov distance sup |F_x - F_y|."""
    from scipy import stats

    if x.size == 0 or y.size == 0:
        return float("nan")
    return float(stats.ks_2samp(x, y).statistic)


def compare(sim: pd.DataFrame, ngsim: pd.DataFrame, sim_name: str = "cosim") -> pd.DataFrame:
    """One row per side (NGSIM first) and the headway KS distance, as a table."""
    kn, tn = kinematics(ngsim, "NGSIM I-80")
    ks_, ts = kinematics(sim, sim_name)
    df = pd.DataFrame([kn.__dict__, ks_.__dict__])
    df["thw_ks_to_ngsim"] = [0.0, ks_distance(ts, tn)]
    df["abs_accel_p95_ratio"] = df["abs_accel_p95"] / kn.abs_accel_p95
    return df
