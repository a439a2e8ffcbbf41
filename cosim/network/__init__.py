"""V2V communication: BSM records, the SimPy broadcast process, loss models and tracking.

See :mod:`cosim.network.radio` for the timing and tracking model and MODEL.md section 6.
"""

from cosim.network.bsm import BSM_DTYPE
from cosim.network.estimator import MotionState, extrapolate
from cosim.network.loss import delivery_probability, nakagami_reception
from cosim.network.params import RadioParams
from cosim.network.radio import Radio, TrackEstimate

__all__ = [
    "BSM_DTYPE",
    "MotionState",
    "Radio",
    "RadioParams",
    "TrackEstimate",
    "delivery_probability",
    "extrapolate",
    "nakagami_reception",
]
