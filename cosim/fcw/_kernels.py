"""Compiled (numba) machinery of the FCW algorithms: one row loop for every algorithm, the
warning episodes, the host alerts and the range kernels.

**Row algorithms.** A built-in algorithm is one scalar *row function* (:mod:`cosim.fcw.builtins`)
``row(R, vF, aF, vL, aL, *scalars) -> bool`` (or an integer level, or a float for a range) of
one host with finite inputs and speeds already clamped at 0; :func:`row_algorithm` compiles it
(numba ``njit``, no ``fastmath``: no re-association, no fused multiply-add) and says under
which names and params classes it is registered. :func:`row_loop` is the one kernel loop over
all hosts: a row with a non-finite input gets the fill value (False, 0 or NaN), every other
row ``row(R[i], max(vF[i], 0), aF[i], max(vL[i], 0), aL[i], *scalars)``. It is written once
and *specialised* per row function (:func:`specialise`): numba compiles the row into the loop
(a direct, inlinable call; measured on CAMP: passing the row as a numba first-class function
instead costs 20-60 % more per row, and 0.1-0.4 ms per call at the Python boundary, where the
dispatcher becomes a function pointer; issue 16). The same row is
compiled into the engine's fused FCW step the same way
(:func:`cosim.engine_kernel.fcw_step_for`).

Why specialisations are built as they are: numba's on-disk cache keys a function on its own
bytecode, its source file's time stamp and its closure cells, not on the functions it calls
nor on its globals. A dispatcher in a closure cell carries a per-process id (a recompile in
every process), and a dispatcher passed as an argument is a "dynamic global" (not cacheable at
all). So a specialisation is the template's code with the row as a *global* of its own globals
dict, a qualified name of its own (its own cache file), and one closure cell: a digest of the
row's source file and of this file, so that editing the row recompiles its loops in the next
process.

Kernel contract (every loop): ``R, vF, aF, vL, aL`` are (n,) float64 arrays (same length),
``par`` the tuple of the row's scalars; the output is a new (n,) array.
"""

from __future__ import annotations

import hashlib
import inspect
import math
import types
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numba
import numpy as np

_F64 = np.float64

_jit = numba.njit(cache=True, nogil=True)


# --------------------------------------------------------------------------------------------
# scalar helpers for row functions (np.minimum / np.maximum semantics: NaN propagates)


@numba.njit(cache=True)
def fmin(a, b):
    """np.minimum for two floats (NaN propagates)."""
    if a != a:
        return a
    if b != b:
        return b
    return a if a <= b else b


@numba.njit(cache=True)
def fmax(a, b):
    """np.maximum for two floats (NaN propagates)."""
    if a != a:
        return a
    if b != b:
        return b
    return a if a >= b else b


@numba.njit(cache=True)
def stop_time(v0, a):
    """Time to stop from speed v0 at constant acceleration a (inf if a >= 0)."""
    if a < 0.0:
        return v0 / (-a)
    return math.inf


@numba.njit(cache=True)
def _finite5(r, vf, af, vl, al):
    return (math.isfinite(r) and math.isfinite(vf) and math.isfinite(af)
            and math.isfinite(vl) and math.isfinite(al))


# --------------------------------------------------------------------------------------------
# the row loop and its specialisations


def _build_loop(digest: int):
    def row_loop(R, vF, aF, vL, aL, par):
        """The row function ``_ROW`` over every host: (n,) ``_DTYPE``, ``_FILL`` where an
        input is not finite."""
        n = R.shape[0]
        out = np.full(n, _FILL, _DTYPE)  # noqa: F821 (globals of the specialisation)
        for i in range(n):
            r = R[i]
            vf = vF[i]
            af = aF[i]
            vl = vL[i]
            al = aL[i]
            if _finite5(r, vf, af, vl, al):
                out[i] = _ROW(r, fmax(vf, 0.0), af, fmax(vl, 0.0), al, *par)  # noqa: F821
        if digest < 0:  # never; the digest in the closure is in numba's cache key
            out[:] = _FILL  # noqa: F821
        return out

    return row_loop


_ROW_LOOP = _build_loop(0)


def specialise(template: Callable, tag: str, digest: int, nogil: bool = False, **globs: Any):
    """``numba.njit(cache=True, nogil=nogil)`` of ``template`` (a Python function whose only
    free variable is ``digest``) with ``globs`` added to its globals, ``digest`` in its closure
    and ``<qualname>.<tag>`` as its name (its cache file). ``globs`` are compile-time constants
    (numba freezes globals): row functions, dtypes, other kernels."""
    if template.__code__.co_freevars != ("digest",):
        raise ValueError(f"{template.__qualname__}: the template's only free variable must be "
                         f"'digest', got {template.__code__.co_freevars}")
    g = dict(template.__globals__)
    g.update(globs)
    f = types.FunctionType(template.__code__, g, template.__name__, template.__defaults__,
                           (types.CellType(int(digest)),))
    f.__qualname__ = f"{template.__qualname__}.{tag}"
    f.__module__ = template.__module__
    f.__doc__ = template.__doc__
    return numba.njit(cache=True, nogil=nogil)(f)


def _file_bytes(obj: Any) -> bytes:
    try:
        return Path(inspect.getsourcefile(obj) or "").read_bytes()
    except (OSError, TypeError):  # no source file (an interactive definition): its bytecode
        code = getattr(obj, "__code__", None)
        return b"" if code is None else code.co_code + repr(code.co_consts).encode()


def row_digest(row) -> int:
    """A digest (int64) of the row function's source file and of this file."""
    h = hashlib.sha256(Path(__file__).read_bytes())
    h.update(_file_bytes(getattr(row, "py_func", row)))
    return int.from_bytes(h.digest()[:7], "little")


def row_tag(row) -> str:
    """A name for the row's specialisations (module and function name, as identifiers)."""
    f = getattr(row, "py_func", row)
    return "".join(c if c.isalnum() else "_" for c in f"{f.__module__}__{f.__qualname__}")


_LOOPS: dict[tuple[Any, str], Any] = {}


def row_loop(row, dtype=np.bool_, fill: Any = None):
    """The row loop specialised to ``row`` with output ``dtype`` (memoised):
    ``loop(R, vF, aF, vL, aL, par) -> (n,) dtype``. ``fill`` (default False / 0 / NaN) is the
    value of rows with a non-finite input."""
    dt = np.dtype(dtype)
    key = (row, dt.str)
    loop = _LOOPS.get(key)
    if loop is None:
        if fill is None:
            fill = math.nan if dt.kind == "f" else (False if dt.kind == "b" else 0)
        loop = specialise(_ROW_LOOP, f"{row_tag(row)}__{dt.kind}{dt.itemsize}",
                          row_digest(row), nogil=True, _ROW=row, _DTYPE=dt.type, _FILL=fill)
        _LOOPS[key] = loop
    return loop


def _prepare(R, vF, aF, vL, aL):
    """Contiguous 1-D float64 arrays of one length, and the output shape to restore."""
    xs = [np.ascontiguousarray(x, dtype=_F64) for x in (R, vF, aF, vL, aL)]
    shape = xs[0].shape
    if len(shape) == 1 and all(x.shape == shape for x in xs):
        return xs, None
    b = np.broadcast_arrays(*xs)
    shape = b[0].shape
    return [np.ascontiguousarray(x.reshape(-1)) for x in b], shape


def bind_loop(loop, par: tuple, row=None) -> Callable[..., np.ndarray]:
    """``f(R, vF, aF, vL, aL) -> loop(..., par)`` for any array-likes that broadcast (the
    output has their broadcast shape). ``f.kernel`` is the loop, ``f.scalars`` the tuple
    ``par``, ``f.row`` the row function (what the engine's fused step compiles in)."""

    def f(R, vF, aF, vL, aL):
        asc = np.ascontiguousarray
        R = asc(R, dtype=_F64)
        vF = asc(vF, dtype=_F64)
        aF = asc(aF, dtype=_F64)
        vL = asc(vL, dtype=_F64)
        aL = asc(aL, dtype=_F64)
        n = R.shape
        if len(n) == 1 and vF.shape == n and aF.shape == n and vL.shape == n and aL.shape == n:
            return loop(R, vF, aF, vL, aL, par)
        xs, shape = _prepare(R, vF, aF, vL, aL)
        return loop(*xs, par).reshape(shape)

    f.kernel = loop  # type: ignore[attr-defined]
    f.scalars = par  # type: ignore[attr-defined]
    f.row = row  # type: ignore[attr-defined]
    return f


def scalars_tuple(xs) -> tuple:
    """A row's scalars as the loops take them: a tuple of floats (bools stay bools)."""
    return tuple(bool(x) if isinstance(x, bool | np.bool_) else float(x) for x in xs)


@dataclass(frozen=True, eq=False)
class RowAlgorithm:
    """A row function with what the registry needs to register it (:func:`row_algorithm`)."""

    row: Any
    """the compiled row function ``row(R, vF, aF, vL, aL, *scalars)``"""
    names: dict[str, type]
    """registered name -> its params class (one row may serve several settings)"""
    scalars: Callable[[Any], tuple] | None = None
    """params -> the row's scalars in its argument order; None: the params fields named like
    the row's arguments after the five inputs"""
    output: Any = np.bool_
    """the row's output dtype: bool (an alert) or an integer (an alert level, alerting > 0)"""
    reference: Callable[..., Any] | None = None
    """an independent numpy implementation ``f(R, vF, aF, vL, aL, params)`` (the test oracle,
    ``backend="numpy"``), or None"""
    arg_names: tuple[str, ...] = field(default=(), init=False)

    def __post_init__(self) -> None:
        names = tuple(inspect.signature(self.row.py_func).parameters)[5:]
        object.__setattr__(self, "arg_names", names)

    def scalars_of(self, params: Any) -> tuple:
        """The row's scalars for ``params`` (floats; bools stay bools)."""
        if self.scalars is not None:
            xs = self.scalars(params)
        else:
            xs = [getattr(params, n) for n in self.arg_names]
        return scalars_tuple(xs)

    def loop(self):
        """The row loop with the row's output dtype."""
        return row_loop(self.row, self.output)

    def bind(self, params: Any) -> Callable[..., np.ndarray]:
        """``f(R, vF, aF, vL, aL) -> (n,)`` with ``params`` bound (:func:`bind_loop`)."""
        return bind_loop(self.loop(), self.scalars_of(params), self.row)

    def __call__(self, R, vF, aF, vL, aL, params: Any) -> np.ndarray:
        """Vectorised over hosts, as a numpy algorithm ``f(R, vF, aF, vL, aL, params)``."""
        return self.bind(params)(R, vF, aF, vL, aL)


def compile_row(func: Callable) -> Any:
    """A row function (or a helper of row functions) compiled with numba, not cached itself:
    the loops that call it are cached, keyed on a digest of its file."""
    return numba.njit(nogil=True)(func)


def row_algorithm(names: dict[str, type], *, scalars: Callable[[Any], tuple] | None = None,
              output: Any = np.bool_, reference: Callable[..., Any] | None = None):
    """Decorator: the row function becomes a :class:`RowAlgorithm` registered under ``names``
    (name -> params class) by :func:`cosim.fcw.registry.register_row`. See
    :mod:`cosim.fcw.builtins`."""

    def wrap(func: Callable) -> RowAlgorithm:
        return RowAlgorithm(compile_row(func), dict(names), scalars, output, reference)

    return wrap


# --------------------------------------------------------------------------------------------
# warning episodes (cosim.fcw.episodes.AlertEpisodes.update)


@_jit
def episodes_update_kernel(t, alert, in_episode, off_since, threshold):
    """One evaluation of the hold-off bookkeeping, in place; returns (n,) bool new warnings.

    ``threshold`` = holdoff - 1e-9 (s). Row by row the same steps as the numpy reference.
    """
    n = alert.shape[0]
    new = np.empty(n, np.bool_)
    for i in range(n):
        on = alert[i]
        ep = in_episode[i]
        if ep:
            if not on and off_since[i] != off_since[i]:
                off_since[i] = t
            if t - off_since[i] >= threshold:  # False while off_since is NaN
                ep = False
                off_since[i] = np.nan
        new[i] = on and not ep
        if on:
            ep = True
            off_since[i] = np.nan
        in_episode[i] = ep
    return new


# --------------------------------------------------------------------------------------------
# engine glue: host alerts -> one flag per vehicle row


@_jit
def host_alerts_kernel(n, hosts, alert_h, valid, v, min_speed):
    """(n,) bool: row hosts[q] alerts when alert_h[q] and valid[q] and v[hosts[q]] >= min_speed.

    Returns an empty array if a host row is outside 0..min(n, v.size)-1 (caller raises)."""
    lim = min(n, v.shape[0])
    for q in range(hosts.shape[0]):
        if hosts[q] < 0 or hosts[q] >= lim:
            return np.zeros(0, np.bool_)
    out = np.zeros(n, np.bool_)
    for q in range(hosts.shape[0]):
        h = hosts[q]
        if alert_h[q] and valid[q] and v[h] >= min_speed:
            out[h] = True
    return out


@numba.njit(cache=True)
def rear_range_kernel(ex, ey, length, heading, x, y, hosts):
    """Straight-line range (m) from each host's front bumper to its target's estimated rear."""
    k = hosts.size
    out = np.empty(k)
    for q in range(k):
        h = hosts[q]
        rx = ex[q] - length[q] * math.cos(heading[q])
        ry = ey[q] - length[q] * math.sin(heading[q])
        out[q] = math.hypot(rx - x[h], ry - y[h])
    return out
