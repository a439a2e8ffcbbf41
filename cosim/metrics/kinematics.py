"""Time headway and time-to-collision (MODEL.md section 8), vectorised over vehicles.

Both return NaN where the quantity is undefined, never a sentinel: time headway needs v > 0 and a
finite gap >= 0; TTC additionally needs the follower to be closing (v > v_leader). A negative gap
(overlap at a crash) is undefined too.

``time_headway``, ``ttc`` and ``headway_and_ttc`` run one compiled kernel
(:func:`cosim.metrics._kernels.headway_ttc_kernel`, both in one pass) for 1-D inputs of one
length and fall back to the numpy references (``time_headway_reference``,
``ttc_reference``; same results) for anything else (scalars, broadcasting).
"""

from __future__ import annotations

import numpy as np

from cosim.metrics import _kernels as _k

_F64 = np.float64


_EVERYWHERE = np.ones(0, dtype=bool)


def _where(where, shape) -> np.ndarray | None:
    if where is None:
        return _EVERYWHERE
    w = np.ascontiguousarray(where, dtype=bool)
    return w if w.shape == shape else None


def _compiled(gap, v, v_leader, where) -> tuple[np.ndarray, np.ndarray] | None:
    """(time headway, TTC) from the kernel for 1-D float inputs of one length (``where``
    too), else None (scalars, broadcasting: the references)."""
    if gap.ndim == 1 and v.shape == gap.shape and v_leader.shape == gap.shape:
        w = _where(where, gap.shape)
        if w is not None:
            return _k.headway_ttc_kernel(gap, v, v_leader, w)
    return None


def _masked(out: np.ndarray, where) -> np.ndarray:
    """A reference's ``out`` with NaN where ``where`` is False."""
    if where is not None:
        out[~np.broadcast_to(np.asarray(where, bool), out.shape)] = np.nan
    return out


def time_headway(gap, v, where=None) -> np.ndarray:
    """Time headway tau = s / v (compiled; see :func:`time_headway_reference`).

    gap : (n,) float, m; v : (n,) float, m/s; where : (n,) bool, optional (NaN where False)
    -> (n,) float, s (NaN where undefined), a new array.
    """
    gap = np.ascontiguousarray(gap, dtype=_F64)
    v = np.ascontiguousarray(v, dtype=_F64)
    both = _compiled(gap, v, v, where)  # (the TTC half, not closing, is unused)
    if both is not None:
        return both[0]
    return _masked(time_headway_reference(gap, v), where)


def ttc(gap, v, v_leader, where=None) -> np.ndarray:
    """Time-to-collision s / (v - v_leader) (compiled; see :func:`ttc_reference`).

    gap : (n,) float, m; v, v_leader : (n,) float, m/s; where : (n,) bool, optional (NaN where
    False) -> (n,) float, s (NaN where undefined), a new array.
    """
    gap = np.ascontiguousarray(gap, dtype=_F64)
    v = np.ascontiguousarray(v, dtype=_F64)
    v_leader = np.ascontiguousarray(v_leader, dtype=_F64)
    both = _compiled(gap, v, v_leader, where)
    if both is not None:
        return both[1]
    return _masked(ttc_reference(gap, v, v_leader), where)


def headway_and_ttc(gap, v, v_leader, where=None) -> tuple[np.ndarray, np.ndarray]:
    """``(time_headway(gap, v, where), ttc(gap, v, v_leader, where))`` in one compiled pass.

    Same shapes, units and results as the two functions (new arrays).
    """
    gap = np.ascontiguousarray(gap, dtype=_F64)
    v = np.ascontiguousarray(v, dtype=_F64)
    v_leader = np.ascontiguousarray(v_leader, dtype=_F64)
    both = _compiled(gap, v, v_leader, where)
    if both is not None:
        return both
    return (_masked(time_headway_reference(gap, v), where),
            _masked(ttc_reference(gap, v, v_leader), where))


def time_headway_reference(gap, v) -> np.ndarray:
    """Time headway tau = s / v.

    Parameters
    ----------
    gap : (n,) float, m     bumper-to-bumper gap to the leader (NaN: no leader)
    v : (n,) float, m/s     follower speed

    Returns
    -------
    (n,) float, s; NaN where v <= 0, the gap is negative or not finite.
    """
    gap = np.asarray(gap, dtype=float)
    v = np.asarray(v, dtype=float)
    ok = (v > 0.0) & (gap >= 0.0) & np.isfinite(gap)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        return np.where(ok, gap / np.where(ok, v, 1.0), np.nan)


def ttc_reference(gap, v, v_leader) -> np.ndarray:
    """Time-to-collision TTC = s / (v - v_leader), defined only while closing.

    Parameters
    ----------
    gap : (n,) float, m         bumper-to-bumper gap (NaN: no leader)
    v : (n,) float, m/s         follower speed
    v_leader : (n,) float, m/s  leader speed

    Returns
    -------
    (n,) float, s; NaN where v <= 0, v <= v_leader (not closing), or the gap is negative or not
    finite.
    """
    gap = np.asarray(gap, dtype=float)
    v = np.asarray(v, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        closing = v - np.asarray(v_leader, dtype=float)
        ok = (v > 0.0) & (closing > 0.0) & (gap >= 0.0) & np.isfinite(gap)
        return np.where(ok, gap / np.where(ok, closing, 1.0), np.nan)
