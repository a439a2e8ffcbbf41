"""Driver population: desired headway, class, comfortable acceleration/deceleration per driver.

MODEL.md section 3. Each driver's desired time headway tau ~ Gamma(shape k = 9.15, scale 0.31 s)
(the paper writes "rate 0.31"; scale reproduces its own class ratios: documented correction).
Class by tau: aggressive tau < 2.0 s, normal 2.0 <= tau <= 3.0 s, conservative tau > 3.0 s.
alpha (comfortable acceleration) and beta (comfortable deceleration) are uniform per class.

Our choices (MODEL.md leaves them open; README "Modelling choices"):
- desired speed v0 = class factor x the network's speed limit (aggressive 1.10, normal 1.00,
  conservative 0.90): aggressive drivers speed, conservative ones stay below the limit;
- minimum gap s0 = 2.0 m for every class (Treiber & Kesting 2013, table 11.2: s0 = 2 m);
- IDM exponent delta = 4 (Treiber et al. 2000).
- exact class counts: when given, tau is sampled from the gamma distribution truncated to each
  class interval (inverse-CDF sampling), so the counts are exact and tau keeps its shape.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from scipy import stats

from cosim.config import ConfigError, check, check_interval, check_range

CLASSES = ("aggressive", "normal", "conservative")
"""Driver classes, in the order of their integer codes 0, 1, 2."""


@dataclass(frozen=True)
class ClassParams:
    """Per-class parameters: uniform ranges of alpha and beta (m/s^2), v0 factor, s0 (m)."""

    alpha: tuple[float, float] = (1.43, 2.59)
    """m/s^2, (low, high) of the uniform comfortable acceleration (IDM alpha) of the class
    (MODEL.md section 3, the paper's NGSIM I-80 table)"""
    beta: tuple[float, float] = (1.43, 2.59)
    """m/s^2, (low, high) of the uniform comfortable deceleration (IDM beta) of the class
    (MODEL.md section 3, the paper's NGSIM I-80 table)"""
    v0_factor: float = 1.0
    """desired speed / speed limit of the class (ours: aggressive 1.10, normal 1.00,
    conservative 0.90; in dil on networks with the road perception, times each lane's limit)"""
    s0: float = 2.0
    """m, IDM minimum gap (Treiber & Kesting 2013, table 11.2: s0 = 2 m)"""

    def __post_init__(self) -> None:
        check_interval("alpha", self.alpha, lo=0.01)
        check_interval("beta", self.beta, lo=0.01)
        check_range("v0_factor", self.v0_factor, 0.1, 3.0)
        check_range("s0", self.s0, 0.0, 20.0)


@dataclass(frozen=True)
class PopulationParams:
    """How the driver population is sampled (MODEL.md section 3). Times in s, m/s^2, m."""

    tau_shape: float = 9.15
    """gamma shape k of the desired time headway (NGSIM I-80 fit, MODEL.md 3)"""
    tau_scale: float = 0.31
    """gamma scale theta, s (the paper's "rate"; see module docstring)"""
    aggressive_below: float = 2.0
    """s: tau below this is aggressive"""
    conservative_above: float = 3.0
    """s: tau above this is conservative"""
    exact_counts: tuple[int, ...] = ()
    """() to sample classes freely, or (aggressive, normal, conservative) counts summing to the fleet"""
    delta: float = 4.0
    """IDM acceleration exponent (Treiber et al. 2000)"""
    aggressive: ClassParams = field(
        default_factory=lambda: ClassParams((1.53, 2.75), (1.52, 2.73), 1.10, 2.0)
    )
    normal: ClassParams = field(
        default_factory=lambda: ClassParams((1.43, 2.59), (1.43, 2.59), 1.00, 2.0)
    )
    conservative: ClassParams = field(
        default_factory=lambda: ClassParams((1.30, 2.41), (1.27, 2.41), 0.90, 2.0)
    )
    source: str = "MODEL.md section 3 (paper's NGSIM I-80 table)"
    """a label of where the numbers come from (kept in scenario.toml; a population written by
    cosim ngsim analyze names the NGSIM file it was fitted to)"""

    def __post_init__(self) -> None:
        check_range("tau_shape", self.tau_shape, 0.0, 1000.0, lo_open=True)
        check_range("tau_scale", self.tau_scale, 0.0, 100.0, lo_open=True)
        check_range("aggressive_below", self.aggressive_below, 0.0, 100.0, lo_open=True)
        check(
            self.conservative_above >= self.aggressive_below,
            "conservative_above",
            self.conservative_above,
            f"must be >= aggressive_below ({self.aggressive_below:g})",
        )
        check(
            len(self.exact_counts) in (0, 3) and all(c >= 0 for c in self.exact_counts),
            "exact_counts",
            list(self.exact_counts),
            "must be [] or three non-negative integers [aggressive, normal, conservative]",
        )
        check_range("delta", self.delta, 1.0, 10.0)

    def class_params(self, code: int) -> ClassParams:
        return (self.aggressive, self.normal, self.conservative)[code]

    def expected_shares(self) -> np.ndarray:
        """Class shares implied by the gamma distribution, (3,)."""
        g = stats.gamma(self.tau_shape, scale=self.tau_scale)
        lo, hi = g.cdf(self.aggressive_below), g.cdf(self.conservative_above)
        return np.array([lo, hi - lo, 1.0 - hi])


@dataclass(frozen=True)
class Population:
    """The sampled drivers, one row each (structure of arrays)."""

    tau: np.ndarray  # (n,) s
    cls: np.ndarray  # (n,) int 0/1/2 = CLASSES
    alpha: np.ndarray  # (n,) m/s^2
    beta: np.ndarray  # (n,) m/s^2
    v0: np.ndarray  # (n,) m/s
    s0: np.ndarray  # (n,) m
    delta: float

    @property
    def n(self) -> int:
        return int(self.tau.size)

    def frame(self) -> pd.DataFrame:
        return pd.DataFrame(
            {
                "driver": np.arange(self.n),
                "class": pd.Categorical.from_codes(self.cls, CLASSES),
                "tau": self.tau,
                "alpha": self.alpha,
                "beta": self.beta,
                "v0": self.v0,
                "s0": self.s0,
            }
        )


def classify(tau: np.ndarray, params: PopulationParams) -> np.ndarray:
    """Class code per tau: 0 aggressive (< 2 s), 1 normal ([2, 3] s), 2 conservative (> 3 s)."""
    tau = np.asarray(tau, dtype=float)
    return np.where(
        tau < params.aggressive_below, 0, np.where(tau > params.conservative_above, 2, 1)
    ).astype(np.int8)


def sample_population(
    n: int, params: PopulationParams, speed_limit: float, rng: np.random.Generator
) -> Population:
    """Sample ``n`` drivers. ``speed_limit`` (m/s) scales the desired speed v0."""
    if n < 1:
        raise ConfigError("fleet.vehicles", n, "must be at least 1")
    g = stats.gamma(params.tau_shape, scale=params.tau_scale)
    if params.exact_counts:
        if sum(params.exact_counts) != n:
            raise ConfigError(
                "population.exact_counts",
                list(params.exact_counts),
                f"must sum to the number of vehicles ({n})",
            )
        edges = g.cdf([0.0, params.aggressive_below, params.conservative_above, np.inf])
        parts = []
        for c, count in enumerate(params.exact_counts):
            u = rng.uniform(edges[c], edges[c + 1], size=count)
            parts.append(g.ppf(u))
        order = rng.permutation(n)  # classes spread over the fleet, not in blocks
        tau = np.clip(np.concatenate(parts), 1e-3, None)[order]
        # the class is the interval sampled from (immune to ppf round-off at the thresholds)
        cls = np.repeat(np.arange(3, dtype=np.int8), params.exact_counts)[order]
    else:
        tau = rng.gamma(params.tau_shape, params.tau_scale, size=n)
        cls = classify(tau, params)
    alpha = np.empty(n)
    beta = np.empty(n)
    v0 = np.empty(n)
    s0 = np.empty(n)
    u_a = rng.uniform(size=n)
    u_b = rng.uniform(size=n)
    for c in range(3):
        cp = params.class_params(c)
        m = cls == c
        alpha[m] = cp.alpha[0] + u_a[m] * (cp.alpha[1] - cp.alpha[0])
        beta[m] = cp.beta[0] + u_b[m] * (cp.beta[1] - cp.beta[0])
        v0[m] = cp.v0_factor * speed_limit
        s0[m] = cp.s0
    return Population(tau=tau, cls=cls, alpha=alpha, beta=beta, v0=v0, s0=s0, delta=params.delta)
