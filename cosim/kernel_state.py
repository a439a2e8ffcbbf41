"""Kernel arguments by name: no argument order is written by hand.

The compiled kernels take flat arrays (numba's dispatch costs ~0.1 us per argument; a named
tuple passed into a kernel measured ~2x the flat call). Each package exposes the arrays its
kernels read as one mapping, keyed by the kernels' own parameter names
(``SumoBridge.kernel_state``, ``DriverModel.kernel_state``, ``dynamics.kernel_state``,
``RoadPerception.kernel_state``), and :func:`bind` lays them out in the order of a kernel's
signature. ``tests/test_kernel_state.py`` checks that each fused kernel's parameters are
exactly the fields the engine hands it.
"""

from __future__ import annotations

import inspect
from collections.abc import Mapping
from functools import cache


@cache
def params_of(kernel) -> tuple[str, ...]:
    """Parameter names of a (numba-compiled or plain) function, in order."""
    fn = getattr(kernel, "py_func", kernel)
    return tuple(inspect.signature(fn).parameters)


def bind(kernel, state: Mapping, first: str, stop: str | None = None) -> tuple:
    """The values of ``state`` for ``kernel``'s parameters from ``first`` on, in its order
    (with ``stop``: up to the parameter before ``stop``).

    Raises KeyError naming every parameter ``state`` does not provide.
    """
    names = params_of(kernel)
    tail = names[names.index(first):names.index(stop) if stop is not None else None]
    missing = [p for p in tail if p not in state]
    if missing:
        raise KeyError(f"{getattr(kernel, '__name__', kernel)} needs {missing}, which the "
                       f"kernel state does not provide")
    return tuple(state[p] for p in tail)


def named(kernel, values, skip: int) -> dict:
    """``values`` (a kernel's trailing arguments, as a provider builds them) keyed by
    ``kernel``'s parameter names after the first ``skip``."""
    names = params_of(kernel)[skip:]
    values = tuple(values)
    if len(names) != len(values):
        raise ValueError(f"{kernel.__name__} takes {len(names)} arguments after {skip}, "
                         f"got {len(values)}")
    return dict(zip(names, values))
