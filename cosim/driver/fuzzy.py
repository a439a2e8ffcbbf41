"""Mamdani fuzzy pedal controller (MODEL.md 4.2), built with scikit-fuzzy, evaluated as arrays.

One input, the normalised acceleration error e = Delta_a / a_max (Delta_a > 0) or
Delta_a / b_max (Delta_a < 0), clipped to [-1, 1]; one output, the normalised pedal rate
u in [-1, 1] (the driver model multiplies it by ``DriverParams.pedal_rate_max``, 1/s).
Seven terms on each side (NB NM NS ZE PS PM PB), the monotone rule base NB -> NB, ..., PB -> PB,
min implication, max aggregation, centroid defuzzification (scikit-fuzzy's defaults).

Membership functions (our choice; the paper gives no numbers). Triangles whose feet sit on the
neighbouring centres, so the terms form a partition of unity and at most two rules fire at a
time; input NB/PB are shoulders (1 beyond the outer centre). Input centres (PS, PM, PB; the
negative side mirrored), output centres (1/3, 2/3, 1) for every class:

    aggressive    (0.10, 0.25, 0.50)  slope of the control curve at 0 about 3.3, saturates at |e| 0.5
    normal        (0.20, 0.45, 0.80)  slope about 1.7
    conservative  (0.30, 0.65, 1.00)  slope about 1.1, reaches its maximum only at |e| = 1

so the aggressive driver moves the pedal fastest for the same error (the steeper curve of
MODEL.md 4.2). With output centroids the curve peaks at about +-0.89 (centroid of the PB
triangle), not +-1.

Array evaluation: scikit-fuzzy's ``ControlSystemSimulation.compute()`` costs about 2 ms per
sample. Because the system has a single input, its whole behaviour is the control curve
u = f(e). :func:`control_curve` computes it at ``resolution`` points of [-1, 1] with numpy,
following scikit-fuzzy's own steps (membership of each input term, clip the output terms, max,
piecewise-linear centroid on the output universe), and :class:`ArrayFuzzy` evaluates it for
all vehicles with one ``np.interp``. The tests check it against ``compute()``.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import numpy as np

from cosim.driver.params import CLASS_NAMES, DriverParams, FuzzyClassParams

TERMS = ("NB", "NM", "NS", "ZE", "PS", "PM", "PB")
"""The seven linguistic terms, most negative first."""


def _centres(c: tuple[float, float, float]) -> np.ndarray:
    return np.array([-c[2], -c[1], -c[0], 0.0, c[0], c[1], c[2]])


def membership_functions(
    universe: np.ndarray, centres: tuple[float, float, float], shoulders: bool
) -> np.ndarray:
    """Seven triangular membership functions on ``universe``, (7, m).

    ``shoulders``: NB is 1 on [-1, -c_big] and PB on [c_big, 1] (used for the input).
    """
    import skfuzzy as fuzz

    c = _centres(centres)
    lo, hi = float(universe[0]), float(universe[-1])
    out = np.empty((7, universe.size))
    for k in range(7):
        left = c[k - 1] if k > 0 else lo
        right = c[k + 1] if k < 6 else hi
        if shoulders and k == 0:
            out[k] = fuzz.trapmf(universe, [lo, lo, c[0], c[1]])
        elif shoulders and k == 6:
            out[k] = fuzz.trapmf(universe, [c[5], c[6], hi, hi])
        else:
            out[k] = fuzz.trimf(universe, [left, c[k], right])
    return out


@dataclass(frozen=True)
class FuzzySystem:
    """The scikit-fuzzy objects of one class's controller (for plots and the cross-check)."""

    system: Any  # skfuzzy.control.ControlSystem
    error: Any  # skfuzzy.control.Antecedent "error" (normalised acceleration error)
    pedal_rate: Any  # skfuzzy.control.Consequent "pedal_rate" (normalised)
    params: FuzzyClassParams

    def simulation(self) -> Any:
        """A fresh ``ControlSystemSimulation`` (``sim.input['error'] = x; sim.compute()``)."""
        from skfuzzy import control as ctrl

        return ctrl.ControlSystemSimulation(self.system)


def _class_params(cls: int | str, params: DriverParams | FuzzyClassParams | None) -> FuzzyClassParams:
    if isinstance(params, FuzzyClassParams):
        return params
    code = CLASS_NAMES.index(cls) if cls in CLASS_NAMES else cls
    if not (isinstance(code, int | np.integer) and 0 <= code < 3):
        raise ValueError(f"driver class {cls!r} is invalid: must be 0, 1, 2 or one of {CLASS_NAMES}")
    return (params or DriverParams()).fuzzy_class(code)


def build_control_system(
    cls: int | str,
    params: DriverParams | FuzzyClassParams | None = None,
    resolution: int | None = None,
) -> FuzzySystem:
    """Build (once, cached) the scikit-fuzzy controller of driver class ``cls``.

    Parameters
    ----------
    cls : int or str
        0/1/2 or "aggressive"/"normal"/"conservative".
    params : DriverParams or FuzzyClassParams, optional
        Where the membership functions come from (default ``DriverParams()``).
    resolution : int, optional
        Points of both universes on [-1, 1] (default ``DriverParams.fuzzy_resolution``).
    """
    fp = _class_params(cls, params)
    if resolution is None:
        resolution = params.fuzzy_resolution if isinstance(params, DriverParams) else 2001
    return _build(fp, int(resolution))


@functools.lru_cache(maxsize=32)
def _build(fp: FuzzyClassParams, resolution: int) -> FuzzySystem:
    from skfuzzy import control as ctrl

    universe = np.linspace(-1.0, 1.0, resolution)
    error = ctrl.Antecedent(universe, "error")
    pedal = ctrl.Consequent(universe, "pedal_rate", defuzzify_method="centroid")
    mf_in = membership_functions(universe, fp.input_centers, shoulders=True)
    mf_out = membership_functions(universe, fp.output_centers, shoulders=False)
    for k, name in enumerate(TERMS):
        error[name] = mf_in[k]
        pedal[name] = mf_out[k]
    rules = [ctrl.Rule(error[name], pedal[name], label=f"{name}->{name}") for name in TERMS]
    return FuzzySystem(ctrl.ControlSystem(rules), error, pedal, fp)


@functools.lru_cache(maxsize=32)
def _curve(fp: FuzzyClassParams, resolution: int) -> tuple[np.ndarray, np.ndarray]:
    x = np.linspace(-1.0, 1.0, resolution)
    mf_in = membership_functions(x, fp.input_centers, shoulders=True)  # (7, m): firing at x
    mf_out = membership_functions(x, fp.output_centers, shoulders=False)  # (7, m) on y = x
    agg = np.zeros((resolution, resolution))
    tmp = np.empty_like(agg)
    for k in range(7):
        np.minimum(mf_in[k][:, None], mf_out[k][None, :], out=tmp)
        np.maximum(agg, tmp, out=agg)
    # exact centroid of the piecewise-linear aggregate between universe points (as skfuzzy)
    h = np.diff(x)
    y1, y2 = agg[:, :-1], agg[:, 1:]
    area = (h * 0.5 * (y1 + y2)).sum(axis=1)
    moment = (h * (x[:-1] * 0.5 * (y1 + y2) + h * (y1 + 2.0 * y2) / 6.0)).sum(axis=1)
    u = moment / np.fmax(area, np.finfo(float).eps)
    u = 0.5 * (u - u[::-1])  # exactly odd (the system is symmetric): u(0) = 0, no pedal drift
    x.setflags(write=False)
    u.setflags(write=False)
    return x, u


def control_curve(
    cls: int | str,
    params: DriverParams | FuzzyClassParams | None = None,
    resolution: int | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The sampled control curve of class ``cls``: (e, u), each (resolution,), read-only.

    e is the normalised acceleration error on [-1, 1], u the normalised pedal rate.
    """
    fp = _class_params(cls, params)
    if resolution is None:
        resolution = params.fuzzy_resolution if isinstance(params, DriverParams) else 2001
    return _curve(fp, int(resolution))


class ArrayFuzzy:
    """The three class controllers evaluated for all vehicles at once.

    Parameters
    ----------
    cls : (n,) int
        Class code per vehicle (0 aggressive, 1 normal, 2 conservative).
    params : DriverParams
    """

    _OFFSET = 3.0  # class k's curve lives on [3k - 1, 3k + 1] of one concatenated table

    def __init__(self, cls: np.ndarray, params: DriverParams):
        xs, us = [], []
        for k in range(3):
            x, u = control_curve(k, params)
            xs.append(x + self._OFFSET * k)
            us.append(u)
        self._xp = np.concatenate(xs)
        self._fp = np.concatenate(us)
        self.offset = self._OFFSET * np.asarray(cls, dtype=float)

    @property
    def curves(self) -> tuple[np.ndarray, np.ndarray]:
        """The concatenated control curves of the three classes, (xp, fp), each (3 * resolution,).

        Class k's curve (:func:`control_curve`) sits at abscissae ``e + 3 k`` (``e`` in [-1, 1]),
        so ``np.interp(clip(e, -1, 1) + offset, xp, fp)`` is the pedal rate of a vehicle whose
        ``offset`` is 3 times its class code (this is what :meth:`__call__` computes, and the table
        the compiled driver kernel is built from). The arrays themselves, not copies: do not
        modify them.
        """
        return self._xp, self._fp

    def __call__(self, e: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Normalised pedal rate, (n,), for the normalised error ``e`` (n,), clipped to [-1, 1]."""
        z = np.minimum(e, 1.0, out=out)
        np.maximum(z, -1.0, out=z)
        z += self.offset
        return np.interp(z, self._xp, self._fp)

    def set_rows(self, rows: np.ndarray, cls: np.ndarray) -> None:
        """Change the class of ``rows`` (rarely needed: classes are fixed per driver)."""
        self.offset[rows] = self._OFFSET * np.asarray(cls, dtype=float)
