"""Figure of the vehicle dynamics: a full-throttle run from rest followed by a full-brake stop.

Three panels over time (speed, acceleration, gear with engine speed on a second axis) show what
the powertrain model of :mod:`cosim.dynamics` does: traction-limited launch, gear shifts, the fall
of acceleration with speed, and a friction-limited stop. Uses matplotlib's Agg canvas directly
(no global backend switch, no display needed).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from cosim.dynamics.longitudinal import simulate
from cosim.dynamics.params import VehicleParams


def full_throttle_and_brake(params: VehicleParams, throttle_time: float = 30.0,
                            brake_time: float = 10.0, dt: float = 0.1) -> dict[str, np.ndarray]:
    """Time series of one car: pedal +1 for ``throttle_time`` s from rest, then -1 for ``brake_time`` s.

    Returns the record of :func:`cosim.dynamics.simulate` for one vehicle (1-D arrays) plus
    ``pedal`` (per sample; the pedal applied during the step that ends at the sample).
    """
    n_thr = round(throttle_time / dt)
    n_brk = round(brake_time / dt)
    pedal = np.concatenate([np.ones(n_thr), -np.ones(n_brk)])
    rec = {k: v[:, 0] if v.ndim == 2 else v for k, v in simulate(pedal, dt, params).items()}
    rec["pedal"] = np.concatenate([[0.0], pedal])
    return rec


def plot_full_throttle_and_brake(params: VehicleParams, path, throttle_time: float = 30.0,
                                 brake_time: float = 10.0, dt: float = 0.1) -> Path:
    """Write a PNG with speed, acceleration and gear (and rpm) of a full-throttle run and stop.

    Parameters
    ----------
    params : VehicleParams
    path : str or Path
        Output PNG file (parent directories are created).
    throttle_time, brake_time, dt : float, s

    Returns
    -------
    Path
        The written file.
    """
    rec = full_throttle_and_brake(params, throttle_time, brake_time, dt)
    t = rec["t"]
    fig = Figure(figsize=(8.0, 8.0), layout="constrained")
    FigureCanvasAgg(fig)
    ax_v, ax_a, ax_g = fig.subplots(3, 1, sharex=True)
    t_brake = throttle_time

    ax_v.plot(t, rec["speed"] * 3.6, color="C0")
    ax_v.set_ylabel("speed (km/h)")
    reach = np.flatnonzero(rec["speed"] >= 100 / 3.6)
    title = "Full throttle from rest, then full brake"
    if reach.size:
        title += f" (0-100 km/h in {t[reach[0]]:.1f} s)"
    ax_v.set_title(title)

    ax_a.plot(t, rec["accel"], color="C1")
    ax_a.axhline(0.0, color="0.6", lw=0.8)
    ax_a.set_ylabel("acceleration (m/s$^2$)")

    ax_g.step(t, rec["gear"], where="post", color="C2", label="gear")
    ax_g.set_ylabel("gear")
    ax_g.set_yticks(range(1, params.n_gears + 1))
    ax_r = ax_g.twinx()
    ax_r.plot(t, rec["rpm"], color="C3", lw=0.8, alpha=0.7)
    ax_r.set_ylabel("engine speed (rpm)", color="C3")
    ax_g.set_xlabel("time (s)")

    for ax in (ax_v, ax_a, ax_g):
        ax.axvline(t_brake, color="0.3", ls="--", lw=0.8)
        ax.grid(alpha=0.3)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    return path
