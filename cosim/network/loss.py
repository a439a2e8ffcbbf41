"""Packet loss models: probability that one receiver decodes one packet (pure numpy kernel).

- ``constant``: 1 - PER at every distance within the communication range (MODEL.md 6).
- ``nakagami``: (1 - PER) * P_nak(d), with the Nakagami-m (m = 3) reception probability of
  Killat and Hartenstein (2009), P_nak(d) = exp(-3 u) (1 + 3 u + 4.5 u^2), u = (d / R)^2, R the
  ``fading_range``. PER then acts as a distance-independent loss floor (interference, collisions)
  on top of fading; our choice of how to combine the two.

Beyond ``comm_range`` nothing is received in either model.

:class:`LossDraws` is the eager reception's random stream of losses (the lazy reception's
draws are counter-based: :func:`cosim.network._kernels.link_uniform`).
"""

from __future__ import annotations

import math

import numpy as np

from cosim.network.params import RadioParams


def nakagami_reception(d2: np.ndarray, fading_range: float) -> np.ndarray:
    """Nakagami-m (m = 3) reception probability at squared distance ``d2`` (m^2), (k,) -> (k,)."""
    u = np.asarray(d2, dtype=np.float64) / (fading_range * fading_range)
    return np.exp(-3.0 * u) * (1.0 + 3.0 * u + 4.5 * u * u)


def delivery_probability(d2: np.ndarray, params: RadioParams) -> np.ndarray | float:
    """Probability that a packet reaches a receiver at squared distance ``d2`` (m^2).

    Returns a float (constant model) or a (k,) array (distance-dependent model); 0 beyond range.
    """
    d2 = np.asarray(d2, dtype=np.float64)
    in_range = d2 <= params.comm_range**2
    if params.loss_model == "constant":
        return np.where(in_range, 1.0 - params.per, 0.0)
    return np.where(in_range, (1.0 - params.per) * nakagami_reception(d2, params.fading_range), 0.0)


class LossDraws:
    """The eager reception's loss stream: one byte per link, from an SFC64 generator.

    With the constant model a link is lost when its byte is below floor(256 PER), delivered
    above, and a byte equal to it draws a uniform for the fractional part (after all the bytes
    of the batch, in link order); the nakagami model draws one ``random()`` per link.
    """

    def __init__(self, rng: np.random.Generator, per: float):
        self.rng = rng
        # bytes below lo are lost, above lo delivered, equal: uniform < frac lost
        self.lo = int(math.floor(256.0 * per))
        self.frac = 256.0 * per - self.lo
        self._raw = rng.bit_generator.random_raw
        self._pending_half: np.ndarray | None = None

    def bytes(self, k: int) -> np.ndarray:
        """(k,) uint8, exactly ``self.rng.bytes(k)`` at a fifth of its cost.

        ``Generator.bytes(k)`` consumes ceil(k / 4) 32-bit outputs, little-endian; SFC64 hands
        out each 64-bit output as its low then its high half, keeping the high half for the next
        32-bit request (``random()`` does not touch it). We draw the 64-bit outputs with
        ``random_raw`` and keep the pending half ourselves (only bytes and random() are ever
        drawn from this generator, so its own 32-bit buffer stays empty).
        """
        n32 = (k + 3) >> 2
        pend = self._pending_half
        need = n32 - (0 if pend is None else 1)
        w = self._raw((need + 1) >> 1).astype("<u8", copy=False).view("<u4")
        self._pending_half = w[need:].copy() if need & 1 else None
        w = w[:need] if pend is None else np.concatenate((pend, w[:need]))
        return w.view(np.uint8)[:k]

    def lost(self, k: int) -> np.ndarray:
        """(k,) bool: independent Bernoulli(PER) losses, drawn one byte per link."""
        b = self.bytes(k)
        lost = b < self.lo
        tie = np.flatnonzero(b == self.lo)
        if tie.size:
            lost[tie] = self.rng.random(tie.size) < self.frac
        return lost
