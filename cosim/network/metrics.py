"""Streaming radio metrics: delivery ratio by distance, inter-reception gaps, tracking error.

All accumulators are fixed-size integer/float histograms updated with ``np.bincount`` per batch,
so the cost does not grow with the run length. :meth:`RadioMetrics.to_dict` gives a JSON-ready
dict (lists and floats; ``None`` where a bin is empty).

With ``reception = "lazy"`` (default) the attempted / delivered totals are over the sampled
batches and the gaps are those of the pairs someone tracks (see :mod:`cosim.network.radio`).
With ``"eager"``: the totals (messages sent, packet-receiver pairs attempted within range,
delivered) are exact;
the per-link histograms (delivery by distance, gaps) are sampled every ``metrics_every``
batches (an unbiased sample in time); the tracking error is scored whenever the engine calls
``record_tracking_error``.

Bin conventions (ours):
- distance bins of width ``distance_bin`` from 0 to ``comm_range``, left-closed;
- inter-reception gap: the time between two consecutive receptions by one host from one sender,
  an integer number of BSM periods; one bin per period from 1 to ``gap_hist_max / period``,
  longer gaps (mostly a sender leaving and re-entering range) counted in ``overflow``;
- tracking error vs age (time since the last reception): bins of one period, left-closed, from
  0 to the track timeout; only valid (non-stale) tracks are scored. The position error is the
  Euclidean distance between estimated and true reference points, the speed error the absolute
  speed difference.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from cosim.network.params import RadioParams


def _ratio(num: np.ndarray, den: np.ndarray) -> list[float | None]:
    return [float(a) / float(b) if b > 0 else None for a, b in zip(num, den)]


class RadioMetrics:
    """Fixed-size accumulators of the radio's run metrics (see the module docstring)."""

    def __init__(self, params: RadioParams):
        self.params = params
        self.n_dist = max(1, math.ceil(params.comm_range / params.distance_bin - 1e-9))
        self.n_gap = max(1, math.floor(params.gap_hist_max / params.period + 1e-9))
        self.n_age = max(1, math.ceil(params.track_timeout / params.period - 1e-9))
        self.inv_bin = 1.0 / params.distance_bin
        self.dist_hist = np.zeros(2 * self.n_dist, dtype=np.int64)  # [2*bin + delivered]
        self.gap_hist = np.zeros(self.n_gap + 2, dtype=np.int64)  # index = gap in periods
        # totals [broadcasts, attempted, delivered] in one array (the compiled kernels update it)
        self.counts = np.zeros(3, dtype=np.int64)
        self.err_count = np.zeros(self.n_age, dtype=np.int64)
        # rows: position sum, sum of squares, max; speed sum, sum of squares, max
        self.err_f = np.zeros((6, self.n_age))
        (self.err_pos_sum, self.err_pos_sq, self.err_pos_max, self.err_speed_sum,
         self.err_speed_sq, self.err_speed_max) = self.err_f

    @property
    def broadcasts(self) -> int:
        """messages sent"""
        return int(self.counts[0])

    @broadcasts.setter
    def broadcasts(self, value: int) -> None:
        self.counts[0] = value

    @property
    def attempted(self) -> int:
        """packet-receiver pairs within range"""
        return int(self.counts[1])

    @attempted.setter
    def attempted(self, value: int) -> None:
        self.counts[1] = value

    @property
    def delivered(self) -> int:
        """packet-receiver pairs delivered"""
        return int(self.counts[2])

    @delivered.setter
    def delivered(self, value: int) -> None:
        self.counts[2] = value

    def add_links(self, d2: np.ndarray, delivered: np.ndarray) -> None:
        """Count attempted links at squared distances ``d2`` (k,) m^2 and which were delivered."""
        db = (np.sqrt(d2) * self.inv_bin).astype(np.intp)
        np.minimum(db, self.n_dist - 1, out=db)
        db <<= 1
        db += delivered
        self.dist_hist += np.bincount(db, minlength=2 * self.n_dist)

    def add_gaps(self, gaps: np.ndarray) -> None:
        """Count inter-reception gaps, (k,) int, in BSM periods (>= 1)."""
        g = np.minimum(gaps, self.n_gap + 1)
        self.gap_hist += np.bincount(g, minlength=self.n_gap + 2)

    def add_errors(self, age: np.ndarray, pos_err: np.ndarray, speed_err: np.ndarray) -> None:
        """Accumulate tracking errors (k,) m and m/s at ages (k,) s (valid tracks only)."""
        if age.size == 0:
            return
        b = np.clip((age / self.params.period).astype(np.intp), 0, self.n_age - 1)
        n = self.n_age
        self.err_count += np.bincount(b, minlength=n)
        self.err_pos_sum += np.bincount(b, weights=pos_err, minlength=n)
        self.err_pos_sq += np.bincount(b, weights=pos_err * pos_err, minlength=n)
        self.err_speed_sum += np.bincount(b, weights=speed_err, minlength=n)
        self.err_speed_sq += np.bincount(b, weights=speed_err * speed_err, minlength=n)
        np.maximum.at(self.err_pos_max, b, pos_err)
        np.maximum.at(self.err_speed_max, b, speed_err)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary of everything accumulated so far."""
        p = self.params
        att = self.dist_hist[0::2] + self.dist_hist[1::2]
        dlv = self.dist_hist[1::2]
        edges = [min(i * p.distance_bin, p.comm_range) for i in range(self.n_dist + 1)]
        gap_counts = self.gap_hist[1 : self.n_gap + 1]
        total_gaps = int(self.gap_hist.sum())
        periods = np.arange(1, self.n_gap + 1)
        cnt = self.err_count
        with np.errstate(invalid="ignore", divide="ignore"):
            pos_mean = self.err_pos_sum / cnt
            pos_rms = np.sqrt(self.err_pos_sq / cnt)
            spd_mean = self.err_speed_sum / cnt
            spd_rms = np.sqrt(self.err_speed_sq / cnt)

        def lst(a: np.ndarray) -> list[float | None]:
            return [float(v) if c > 0 else None for v, c in zip(a, cnt)]

        n_att = int(self.attempted)
        return {
            "totals": {
                "broadcasts": int(self.broadcasts),
                "attempted": n_att,
                "delivered": int(self.delivered),
                "delivery_ratio": float(self.delivered) / n_att if n_att else None,
            },
            "sampled_every_batches": int(p.metrics_every),
            "delivery_by_distance": {
                "bin_edges_m": edges,
                "attempted": att.tolist(),
                "delivered": dlv.tolist(),
                "ratio": _ratio(dlv, att),
            },
            "inter_reception_gap": {
                "gap_s": [float(k * p.period) for k in periods],
                "counts": gap_counts.tolist(),
                "overflow_above_s": float(self.n_gap * p.period),
                "overflow": int(self.gap_hist[self.n_gap + 1]),
                "mean_s_within_hist": (
                    float((gap_counts * periods).sum() * p.period / gap_counts.sum())
                    if gap_counts.sum()
                    else None
                ),
                "total": total_gaps,
            },
            "tracking_error": {
                "age_bin_edges_s": [float(i * p.period) for i in range(self.n_age)]
                + [float(p.track_timeout)],
                "count": cnt.tolist(),
                "position_mean_m": lst(pos_mean),
                "position_rms_m": lst(pos_rms),
                "position_max_m": lst(self.err_pos_max),
                "speed_mean_mps": lst(spd_mean),
                "speed_rms_mps": lst(spd_rms),
                "speed_max_mps": lst(self.err_speed_max),
            },
        }
