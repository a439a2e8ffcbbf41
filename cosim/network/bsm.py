"""The Basic Safety Message record (SAE J2735 BSM Part I, "BSMcoreData"), as a numpy dtype.

One record per transmitted message. Field names are ours (snake_case); the J2735 data element
each one stands for, and how we differ from it:

============  =========================  ====================================================
field         J2735 element              here
============  =========================  ====================================================
id            id (TemporaryID, 4 octets) the sender's row index in the fleet arrays
msg_cnt       msgCnt (MsgCount, 0..127)  the sender's slot counter modulo 128 (wraps at 127)
sec_mark      secMark (DSecond, ms)      milliseconds within the minute of ``time``
time          (none; J2735 carries only  s, simulation time of transmission (float64)
              secMark)
x, y          lat, long (+ elev)         m, local Cartesian position of the front bumper
                                         (SUMO's reference point) instead of WGS-84
speed         speed (0.02 m/s units)     m/s
heading       heading (0.0125 deg, from  rad, math convention: from +x counter-clockwise
              north clockwise)
accel         accelSet.long (0.01 m/s^2) m/s^2, longitudinal, negative when braking
yaw_rate      accelSet.yaw (0.01 deg/s)  rad/s, counter-clockwise positive
length, width size (VehicleSize, cm)     m
============  =========================  ====================================================

Values are carried unquantised in SI units (our choice: the J2735 resolutions are far below the
estimation errors studied here). ``msg_cnt`` counts transmission slots, so it also advances over
slots where a removed vehicle sent nothing; J2735 only asks that it increases by one per message
of a stream, and receivers here never rely on it.
"""

from __future__ import annotations

import numpy as np

BSM_DTYPE = np.dtype(
    [
        ("id", np.uint32),
        ("msg_cnt", np.uint8),
        ("sec_mark", np.uint16),
        ("time", np.float64),
        ("x", np.float64),
        ("y", np.float64),
        ("speed", np.float64),
        ("heading", np.float64),
        ("accel", np.float64),
        ("yaw_rate", np.float64),
        ("length", np.float32),
        ("width", np.float32),
    ]
)
"""numpy dtype of one BSM (see the module docstring for the J2735 names)."""

MSG_CNT_MODULO = 128
"""J2735 MsgCount is 0..127 and wraps to 0 after 127."""


def msg_cnt(slot: np.ndarray | int) -> np.ndarray:
    """J2735 msgCnt of a transmission slot counter: ``slot mod 128`` as uint8."""
    return np.asarray(np.mod(slot, MSG_CNT_MODULO), dtype=np.uint8)


def sec_mark(time: np.ndarray | float) -> np.ndarray:
    """J2735 secMark: milliseconds within the minute of ``time`` (s), as uint16 in 0..59999."""
    ms = np.floor(np.asarray(time, dtype=np.float64) * 1000.0 + 1e-6).astype(np.int64)
    return np.mod(ms, 60000).astype(np.uint16)
