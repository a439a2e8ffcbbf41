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
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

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

    def __call__(self, R, vF, aF, vL, aL, params: Any = None) -> np.ndarray:
        """Evaluate for all hosts; (n,) bool or integer level, 0/False for invalid rows."""
        p = self.default_params if params is None else params
        arrays = [np.asarray(x, dtype=float) for x in (R, vF, aF, vL, aL)]
        valid = np.isfinite(arrays[0])
        for x in arrays[1:]:
            valid = valid & np.isfinite(x)
        with np.errstate(invalid="ignore", divide="ignore"):
            out = np.asarray(self.func(*arrays, p))
        if out.dtype == bool:
            return out & valid
        return np.where(valid, out, 0).astype(out.dtype, copy=False)

    def alert(self, R, vF, aF, vL, aL, params: Any = None) -> np.ndarray:
        """(n,) bool: output > 0 (a level counts as an alert when it is at least 1)."""
        return np.asarray(self(R, vF, aF, vL, aL, params)) > 0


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
) -> Algorithm:
    """Register ``func`` under ``name`` with its frozen params dataclass ``params_cls``.

    ``default`` is the params instance used when none is given (default ``params_cls()``).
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
    algo = Algorithm(name, func, params_cls, default_params)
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


def evaluator(fcw: _p.FcwParams) -> Callable[..., np.ndarray]:
    """The selected algorithm of ``fcw`` bound to its params: ``f(R, vF, aF, vL, aL) -> (n,) bool``.

    The result is the alert flag (a level output counts when > 0).
    """
    algo = get(fcw.algorithm)
    params = fcw.params_for(fcw.algorithm)

    def evaluate(R, vF, aF, vL, aL) -> np.ndarray:
        return algo.alert(R, vF, aF, vL, aL, params)

    evaluate.__name__ = f"fcw_{fcw.algorithm.replace('-', '_')}"
    return evaluate


def _register_builtins() -> None:
    register("none", _alg.no_warning, _p.NoneParams)
    register("camp", _alg.camp, _p.CampParams)
    register("camp-alt", _alg.camp, _p.CampAltParams)
    register("nhtsa", _alg.nhtsa_level, _p.NhtsaLevelsParams)
    register("nhtsa-early", _alg.nhtsa, _p.NhtsaEarlyParams)
    register("nhtsa-intermediate", _alg.nhtsa, _p.NhtsaIntermediateParams)
    register("nhtsa-imminent", _alg.nhtsa, _p.NhtsaImminentParams)
    register("knipling", _alg.knipling, _p.KniplingParams)
    register("honda", _alg.honda, _p.HondaParams)
    register("mazda", _alg.mazda, _p.MazdaParams)


_register_builtins()
