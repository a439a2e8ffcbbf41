"""Parameters of cosim.network: the V2V radio and the receivers' tracking (MODEL.md section 6).

TOML section ``[radio]``; every field has a default, SI units; the source of each number is given
with the field.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from cosim.config import check, check_range


@dataclass(frozen=True)
class RadioParams:
    """V2V broadcast, loss, range and tracking parameters (MODEL.md section 6). SI units."""

    always_on: bool = False
    """run the radio (and report its metrics) even when no FCW algorithm is selected; with an
    FCW algorithm it always runs"""
    period: float = 0.1
    """s: BSM transmission interval (10 Hz; SAE J2945/1 nominal rate, MODEL.md 6)"""
    per: float = 0.30
    """packet error rate, probability in [0, 1): independent Bernoulli loss per packet and
    receiver (the paper's 30 %, MODEL.md 6)"""
    comm_range: float = 300.0
    """m: communication range; receivers farther than this never hear a packet (MODEL.md 6,
    "e.g. 300 m"; DSRC's design range for safety messages is 300 m, SAE J2945/1)"""
    loss_model: Literal["constant", "nakagami"] = "constant"
    """"constant": loss probability ``per`` at every distance within range; "nakagami": in
    addition a distance-dependent reception probability (Nakagami-m fading, m = 3, Killat and
    Hartenstein 2009, EURASIP J. Wireless Commun. Netw. 2009:721301), delivered with probability
    (1 - per) * P_nak(d)"""
    fading_range: float = 300.0
    """m: reference distance R of the Nakagami model, P_nak(d) = exp(-3 (d/R)^2) (1 + 3 (d/R)^2
    + 4.5 (d/R)^4); P_nak(R) = 0.42 (Killat and Hartenstein 2009). Used only by "nakagami"."""
    estimator: Literal["constant_acceleration", "constant_speed"] = "constant_acceleration"
    """how a host extrapolates a tracked vehicle between receptions (MODEL.md 6: constant
    acceleration by default, constant speed as an option)"""
    track_timeout: float = 1.0
    """s: a track whose last reception is older than this is stale and dropped (ours: 10 BSM
    periods; at PER 0.3 ten losses in a row have probability 6e-6)"""
    wrecks_broadcast: bool = True
    """a crashed vehicle's V2V unit keeps sending BSMs while it slides and stands as a wreck
    (MODEL.md 2: it is what lets FCW see a stopped wreck; the unit has power, a crash at these
    speeds does not destroy it). False: wrecks fall silent at the crash (cosim before issue 14),
    and a follower's track of a wreck expires after ``track_timeout``"""
    max_curvature: float = 0.2
    """1/m: bound on the path curvature yaw_rate / speed used for extrapolation (a car's
    minimum turning radius is about 5 m); guards against a noisy yaw rate at crawling speed"""
    distance_bin: float = 25.0
    """m: width of the distance bins of the delivery-ratio metric"""
    metrics_every: int = 10
    """batches: the per-link metrics (delivery ratio by distance, inter-reception gaps) are
    sampled every this many batches (1 = every batch; ours: 10 keeps their cost small and still
    gives millions of samples per run; the totals of sent, attempted and delivered packets are
    always exact)"""
    reception: Literal["lazy", "eager"] = "lazy"
    """how receptions are decided (same law, see :mod:`cosim.network.radio`): "lazy" (default)
    decides the loss of a packet on a link only when someone asks what the host knows of the
    sender (``estimate``, ``record_tracking_error``, ``local_map``, ``last_bsm``) or when a
    sampled metrics batch counts it, from a counter-based random number keyed by (slot, sender,
    host); "eager" decides every packet on every in-range link at its batch (one loss byte per
    link, the stream of rounds 1-5). Ours: lazy costs per queried pair, not per link"""
    gap_hist_max: float = 3.0
    """s: the inter-reception gap histogram has one bin per period up to this; longer gaps
    (mostly a vehicle leaving and re-entering range) are counted as overflow"""

    def __post_init__(self) -> None:
        check_range("period", self.period, 0.0, 10.0, lo_open=True)
        check_range("per", self.per, 0.0, 1.0, hi_open=True)
        check_range("comm_range", self.comm_range, 0.0, 1.0e5, lo_open=True)
        check(
            self.loss_model in ("constant", "nakagami"),
            "loss_model",
            self.loss_model,
            "must be one of 'constant', 'nakagami'",
        )
        check_range("fading_range", self.fading_range, 0.0, 1.0e5, lo_open=True)
        check(
            self.estimator in ("constant_acceleration", "constant_speed"),
            "estimator",
            self.estimator,
            "must be one of 'constant_acceleration', 'constant_speed'",
        )
        check_range("track_timeout", self.track_timeout, 0.0, 3600.0, lo_open=True)
        check(
            self.track_timeout >= self.period,
            "track_timeout",
            self.track_timeout,
            f"must be at least one period ({self.period:g} s)",
        )
        check_range("max_curvature", self.max_curvature, 0.0, 10.0, lo_open=True)
        check_range("distance_bin", self.distance_bin, 0.0, 1.0e5, lo_open=True)
        check(
            isinstance(self.metrics_every, int) and self.metrics_every >= 1,
            "metrics_every",
            self.metrics_every,
            "must be an integer >= 1",
        )
        check(
            self.reception in ("lazy", "eager"),
            "reception",
            self.reception,
            "must be one of 'lazy', 'eager'",
        )
        check_range("gap_hist_max", self.gap_hist_max, 0.0, 3600.0, lo_open=True)
        check(
            self.gap_hist_max >= self.period,
            "gap_hist_max",
            self.gap_hist_max,
            f"must be at least one period ({self.period:g} s)",
        )
