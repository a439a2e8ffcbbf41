"""The sending side of the radio: the BSM schedule, the fleet's truth and the senders' buffers.

:class:`Broadcasts` is the state every part of the radio reads (the facade
:class:`cosim.network.radio.Radio`, its reception strategy and the compiled kernels): when each
vehicle sends (phases, slots, batches; the timing rules are in :mod:`cosim.network.radio`),
the truth of the last SUMO step the BSMs are derived from, and per sender a ring buffer of its
last K messages (K = floor(track_timeout / period) + 2, enough that a message still in the
buffer is never older than the timeout). A message is stored as the truth snapshot it was
derived from and that snapshot's time; its fields are extrapolated when read.

Who heard which message is the reception strategy's business (:mod:`cosim.network.reception`).
"""

from __future__ import annotations

import math

import numpy as np

from cosim.network.params import RadioParams

FIELDS = ("x", "y", "speed", "accel", "heading", "yaw_rate")
"""Rows of the (6, n) truth array and of the (6, K, n) message buffer."""


def batches_per_period(period: float, step: float) -> int:
    """Batches per BSM period: 1 when ``step`` is a multiple of the period, period / step when
    it is a divisor (ValueError otherwise)."""
    msg = (
        f"step = {step!r} is invalid: must be a positive multiple or divisor of the BSM "
        f"period ({period:g} s)"
    )
    if not step > 0:
        raise ValueError(msg)
    if step >= period * (1.0 - 1e-9):
        if abs(step / period - round(step / period)) > 1e-6:
            raise ValueError(msg)
        return 1
    if abs(period / step - round(period / step)) <= 1e-6:
        return int(round(period / step))
    raise ValueError(msg)


class Broadcasts:
    """Schedule, truth and message buffers of a fleet of ``n`` rows (see the module docstring).

    Parameters
    ----------
    params : RadioParams
    n : int
        Number of fleet rows.
    t0 : float, s
        Time of slot 0 (the radio's construction time).
    step : float, s
        The engine's step; the batch interval is the period, or ``step`` when it divides it.
    rng : numpy.random.Generator
        Draws the phases (n uniforms on [0, period)).
    length, width : float or (n,) float, m
        Vehicle size, carried in the BSM.
    """

    def __init__(self, params: RadioParams, n: int, t0: float, step: float,
                 rng: np.random.Generator, length: float | np.ndarray,
                 width: float | np.ndarray):
        self.params = params
        self.n = n
        self.t0 = float(t0)
        period = params.period
        self.sub = batches_per_period(period, float(step))
        """batches per period; sender i sends in sub-batch ``sub_index[i]``"""
        self.interval = period / self.sub
        """s: batch interval h"""
        self.K = int(math.floor(params.track_timeout / period + 1e-9)) + 2
        """messages kept per sender"""
        self.phase = rng.uniform(0.0, period, n)
        """s: each sender's offset in the period (slot g is sent at t0 + phase + g period)"""
        # sub-batch in which each sender transmits (0 when one batch per period)
        self.sub_index = np.minimum((self.phase / self.interval).astype(np.int64), self.sub - 1)
        self.length = np.broadcast_to(np.asarray(length, dtype=np.float64), (n,)).copy()
        self.width = np.broadcast_to(np.asarray(width, dtype=np.float64), (n,)).copy()
        # per-sender buffer of the last K messages, (K, n), row = slot mod K: the truth snapshot
        # the message was derived from (fields + its time t_ref) and the slot (-1 = empty)
        self.buf = np.zeros((6, self.K, n))
        self.buf_tref = np.zeros((self.K, n))
        self.buf_slot = np.full((self.K, n), -1, dtype=np.int64)
        # truth of the last SUMO step
        self.t_truth: float | None = None
        self.truth = np.zeros((6, n))
        self.active = np.zeros(n, dtype=bool)
        self.batches = 0
        """batches run so far (batch j runs at t0 + j interval + 1 ns)"""
