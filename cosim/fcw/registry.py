"""Registry of FCW algorithms: name -> (pure function, params class, default params).

Built-in names: ``none``, ``camp``, ``camp-alt``, ``nhtsa`` (the three settings as a level 0-3),
``nhtsa-early``, ``nhtsa-intermediate``, ``nhtsa-imminent``, ``knipling``, ``honda``, ``mazda``.

Adding an algorithm of your own (before the scenario is loaded, e.g. in the module that runs it)::

    from dataclasses import dataclass
    import numpy as np
    from cosim.fcw import registry

    @dataclass(frozen=True)
    class TtcParams:
        ttc_min: float = 3.0   # s

    def ttc_rule(R, vF, aF, vL, aL, params):
        closing = np.asarray(vF) - np.asarray(vL)
        with np.errstate(divide="ignore", invalid="ignore"):
            return (closing > 0) & (np.asarray(R) / closing <= params.ttc_min)

    registry.register("ttc-3s", ttc_rule, TtcParams)
    # scenario: [fcw] algorithm = "ttc-3s"

The function must be pure and vectorised: ``f(R, vF, aF, vL, aL, params) -> (n,) bool or int``
(an integer output is an alert level; a row alerts when its output is > 0). Rows with a
non-finite input (no tracked leader) never alert: :meth:`Algorithm.__call__` masks them, so a
user function need not handle NaN itself.

Compiled kernels: the built-in algorithms also carry a compiled (numba) kernel
(:mod:`cosim.fcw._kernels`), used by default (``backend="auto"``); ``backend="numpy"`` runs the
numpy reference function instead (same results; tests assert it). A user algorithm may pass
``kernel=`` to :func:`register`: a binder ``kernel(params) -> g(R, vF, aF, vL, aL)`` returning
what ``func`` returns but with NaN rows already 0/False (the registry does not mask a kernel's
output). Without it, the numpy function is used.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from cosim.config import ConfigError
from cosim.fcw import _kernels as _k
from cosim.fcw import algorithms as _alg
from cosim.fcw import params as _p


class UnknownAlgorithmError(KeyError):
    """An FCW algorithm name is not registered (the message lists the known names)."""

    def __str__(self) -> str:  # KeyError quotes its message; show it plainly
        return str(self.args[0])


@dataclass(frozen=True)
class Algorithm:
    """A registered FCW algorithm."""

    name: str
    func: Callable[..., Any]
    params_cls: type
    default_params: Any
    kernel: Callable[[Any], Callable[..., np.ndarray]] | None = None
    """binder ``kernel(params) -> g(R, vF, aF, vL, aL)`` of a compiled implementation, or None"""

    def bind(self, params: Any = None, backend: str = "auto") -> Callable[..., np.ndarray]:
        """``g(R, vF, aF, vL, aL) -> (n,)`` output (as :meth:`__call__`) with ``params`` bound.

        ``backend``: ``"auto"`` (the compiled kernel when the algorithm has one, else numpy),
        ``"numba"`` (the kernel; ValueError if there is none) or ``"numpy"`` (the reference).
        """
        p = self.default_params if params is None else params
        if backend not in ("auto", "numba", "numpy"):
            raise ValueError(f"backend = {backend!r} is invalid: must be 'auto', 'numba' or 'numpy'")
        if backend == "numba" and self.kernel is None:
            raise ValueError(f"FCW algorithm {self.name!r} has no compiled kernel")
        if backend != "numpy" and self.kernel is not None:
            return self.kernel(p)

        def g(R, vF, aF, vL, aL):
            return self._reference(R, vF, aF, vL, aL, p)

        return g

    def __call__(self, R, vF, aF, vL, aL, params: Any = None, backend: str = "auto") -> np.ndarray:
        """Evaluate for all hosts; (n,) bool or integer level, 0/False for invalid rows.

        ``backend`` as in :meth:`bind` (default: the compiled kernel when there is one).
        """
        if backend != "numpy" and self.kernel is not None:
            return self.bind(params, backend)(R, vF, aF, vL, aL)
        if backend == "numba":
            raise ValueError(f"FCW algorithm {self.name!r} has no compiled kernel")
        return self._reference(R, vF, aF, vL, aL, self.default_params if params is None else params)

    def _reference(self, R, vF, aF, vL, aL, p: Any) -> np.ndarray:
        """The numpy function, NaN rows masked."""
        arrays = [np.asarray(x, dtype=float) for x in (R, vF, aF, vL, aL)]
        valid = np.isfinite(arrays[0])
        for x in arrays[1:]:
            valid = valid & np.isfinite(x)
        with np.errstate(invalid="ignore", divide="ignore"):
            out = np.asarray(self.func(*arrays, p))
        if out.dtype == bool:
            return out & valid
        return np.where(valid, out, 0).astype(out.dtype, copy=False)

    def alert(self, R, vF, aF, vL, aL, params: Any = None, backend: str = "auto") -> np.ndarray:
        """(n,) bool: output > 0 (a level counts as an alert when it is at least 1)."""
        out = np.asarray(self(R, vF, aF, vL, aL, params, backend))
        return out if out.dtype == bool else out > 0


_REGISTRY: dict[str, Algorithm] = {}


def names() -> tuple[str, ...]:
    """The registered algorithm names, sorted."""
    return tuple(sorted(_REGISTRY))


def register(
    name: str,
    func: Callable[..., Any],
    params_cls: type,
    *,
    default: Any = None,
    kernel: Callable[[Any], Callable[..., np.ndarray]] | None = None,
) -> Algorithm:
    """Register ``func`` under ``name`` with its frozen params dataclass ``params_cls``.

    ``default`` is the params instance used when none is given (default ``params_cls()``).
    ``kernel`` (optional): a binder ``kernel(params) -> g(R, vF, aF, vL, aL)``, a faster
    implementation with the same results as ``func`` (NaN rows already False/0), used by default.
    Raises ValueError for a duplicate or empty name, TypeError for a non-callable function or a
    params class that is not a dataclass.
    """
    if not isinstance(name, str) or not name.strip():
        raise ValueError(f"FCW algorithm name must be a non-empty string, got {name!r}")
    if name in _REGISTRY:
        raise ValueError(
            f"FCW algorithm {name!r} is already registered; registered: {', '.join(names())}"
        )
    if not callable(func):
        raise TypeError(f"FCW algorithm {name!r}: func must be callable, got {func!r}")
    if not (isinstance(params_cls, type) and dataclasses.is_dataclass(params_cls)):
        raise TypeError(f"FCW algorithm {name!r}: params_cls must be a dataclass, got {params_cls!r}")
    default_params = params_cls() if default is None else default
    if not isinstance(default_params, params_cls):
        raise TypeError(
            f"FCW algorithm {name!r}: default must be a {params_cls.__name__}, got {default!r}"
        )
    if kernel is not None and not callable(kernel):
        raise TypeError(f"FCW algorithm {name!r}: kernel must be callable, got {kernel!r}")
    algo = Algorithm(name, func, params_cls, default_params, kernel)
    _REGISTRY[name] = algo
    return algo


def unregister(name: str) -> None:
    """Remove a registered algorithm (for tests and interactive use)."""
    get(name)
    del _REGISTRY[name]


def get(name: str) -> Algorithm:
    """The algorithm registered under ``name``; UnknownAlgorithmError lists the known names."""
    try:
        return _REGISTRY[name]
    except (KeyError, TypeError):
        raise UnknownAlgorithmError(
            f"unknown FCW algorithm {name!r}; registered: {', '.join(names())}"
        ) from None


def check_name(name: str, field: str = "fcw.algorithm") -> None:
    """ConfigError (``field``, the name, the registered names) unless ``name`` is registered:
    the scenario's check of its FCW algorithm (:func:`cosim.scenario.scenario_from_dict`)."""
    known = names()
    if not isinstance(name, str) or name not in _REGISTRY:
        raise ConfigError(field, name,
                          "must be one of the registered FCW algorithms: " + ", ".join(known))


def params_for(fcw: _p.FcwParams, name: str | None = None) -> Any:
    """The params instance of algorithm ``name`` (default: the one ``fcw`` selects): its
    ``[fcw.<name>]`` table for a built-in, else the params given at registration."""
    name = fcw.algorithm if name is None else name
    algo = get(name)
    table = fcw.table_for(name)
    return table if isinstance(table, algo.params_cls) else algo.default_params


def evaluator(fcw: _p.FcwParams, backend: str = "auto") -> Callable[..., np.ndarray]:
    """The selected algorithm of ``fcw`` bound to its params: ``f(R, vF, aF, vL, aL) -> (n,) bool``.

    The result is the alert flag (a level output counts when > 0), a new array per call.
    ``backend`` as in :meth:`Algorithm.bind` (default: the compiled kernel when there is one).
    """
    algo = get(fcw.algorithm)
    params = params_for(fcw)
    g = algo.bind(params, backend)

    def evaluate(R, vF, aF, vL, aL) -> np.ndarray:
        out = g(R, vF, aF, vL, aL)
        return out if out.dtype == bool else np.asarray(out) > 0

    evaluate.__name__ = f"fcw_{fcw.algorithm.replace('-', '_')}"
    evaluate.bound = g  # type: ignore[attr-defined]  # its .kernel/.scalars: the compiled twin
    return evaluate


def _register_builtins() -> None:
    register("none", _alg.no_warning, _p.NoneParams, kernel=_k.bind_none)
    register("camp", _alg.camp, _p.CampParams, kernel=_k.bind_camp)
    register("camp-alt", _alg.camp, _p.CampAltParams, kernel=_k.bind_camp)
    register("nhtsa", _alg.nhtsa_level, _p.NhtsaLevelsParams, kernel=_k.bind_nhtsa_level)
    register("nhtsa-early", _alg.nhtsa, _p.NhtsaEarlyParams, kernel=_k.bind_nhtsa)
    register("nhtsa-intermediate", _alg.nhtsa, _p.NhtsaIntermediateParams, kernel=_k.bind_nhtsa)
    register("nhtsa-imminent", _alg.nhtsa, _p.NhtsaImminentParams, kernel=_k.bind_nhtsa)
    register("knipling", _alg.knipling, _p.KniplingParams, kernel=_k.bind_knipling)
    register("honda", _alg.honda, _p.HondaParams, kernel=_k.bind_honda)
    register("mazda", _alg.mazda, _p.MazdaParams, kernel=_k.bind_mazda)


_register_builtins()
