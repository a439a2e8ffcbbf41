"""Per-vehicle alert flags from the alerts of the evaluated hosts (the engine's glue, fused).

The engine evaluates an algorithm for the equipped hosts that have a tracked leader (a subset
``hosts`` of the vehicle rows) and needs one flag per vehicle row for the episodes and the
drivers. :func:`host_alerts` does the masking (valid estimate, FCW activation speed) and the
scatter in one compiled call; :func:`host_alerts_reference` is the numpy reference (what
``cosim.engine`` did in numpy).
"""

from __future__ import annotations

import numpy as np

from cosim.fcw import _kernels as _k


def host_alerts(n: int, hosts, alert_h, valid, v, min_speed: float) -> np.ndarray:
    """(n,) bool: row ``hosts[q]`` alerts when ``alert_h[q]``, ``valid[q]`` and
    ``v[hosts[q]] >= min_speed``.

    Parameters
    ----------
    n : int                   number of vehicle rows
    hosts : (k,) int          evaluated host rows (distinct, in 0..n-1)
    alert_h : (k,) bool       the algorithm's alerts of those hosts
    valid : (k,) bool         the host's tracked estimate is valid
    v : (n,) float, m/s       speed of every row
    min_speed : float, m/s    FCW activation speed (FcwParams.min_speed)
    """
    hosts = np.ascontiguousarray(hosts, dtype=np.int64)
    v = np.ascontiguousarray(v, dtype=np.float64)
    out = _k.host_alerts_kernel(int(n), hosts, np.ascontiguousarray(alert_h, dtype=bool),
                                np.ascontiguousarray(valid, dtype=bool), v, float(min_speed))
    if out.size != n:
        raise IndexError(f"host rows must be in 0..{min(n, v.size) - 1}")
    return out


def host_alerts_reference(n: int, hosts, alert_h, valid, v, min_speed: float) -> np.ndarray:
    """numpy reference of :func:`host_alerts`."""
    hosts = np.asarray(hosts, dtype=np.int64)
    a = np.asarray(alert_h, bool) & np.asarray(valid, bool) & (np.asarray(v)[hosts] >= min_speed)
    out = np.zeros(n, bool)
    out[hosts] = a
    return out


def rear_range(ex, ey, length, heading, x, y, hosts) -> np.ndarray:
    """(k,) m: straight-line range from host ``hosts[q]``'s front bumper (``x``, ``y`` (n,)) to
    the rear bumper of its target as estimated, ``length`` behind the estimated front bumper
    (``ex``, ``ey``) along the estimated ``heading`` (rad), all (k,). NaN where the estimate is.
    """
    f = np.float64
    return _k.rear_range_kernel(
        np.ascontiguousarray(ex, f), np.ascontiguousarray(ey, f),
        np.ascontiguousarray(length, f), np.ascontiguousarray(heading, f),
        np.ascontiguousarray(x, f), np.ascontiguousarray(y, f),
        np.ascontiguousarray(hosts, np.int64))


def rear_range_reference(ex, ey, length, heading, x, y, hosts) -> np.ndarray:
    """numpy reference of :func:`rear_range` (what ``cosim.engine`` did in numpy)."""
    rx = ex - length * np.cos(heading)
    ry = ey - length * np.sin(heading)
    return np.hypot(rx - x[hosts], ry - y[hosts])
