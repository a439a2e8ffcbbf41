"""Packet loss models: probability that one receiver decodes one packet (pure numpy kernel).

- ``constant``: 1 - PER at every distance within the communication range (MODEL.md 6).
- ``nakagami``: (1 - PER) * P_nak(d), with the Nakagami-m (m = 3) reception probability of
  Killat and Hartenstein (2009), P_nak(d) = exp(-3 u) (1 + 3 u + 4.5 u^2), u = (d / R)^2, R the
  ``fading_range``. PER then acts as a distance-independent loss floor (interference, collisions)
  on top of fading; our choice of how to combine the two.

Beyond ``comm_range`` nothing is received in either model.
"""

from __future__ import annotations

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
