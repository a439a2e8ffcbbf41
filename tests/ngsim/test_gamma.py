"""Vectorised gamma MLE: agrees with scipy on real data, recovers a known gamma (synthetic)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

from cosim.ngsim.analysis import AnalysisParams, analyze_frame, fit_with_bootstrap, gamma_mle
from cosim.ngsim.loader import load

# the shipped files (also in conftest.py; --import-mode=importlib cannot import conftest)
COIFMAN = "i80_0400-0415_coifman_li_2017_reextracted.csv.gz"
PAIRS = "i80_cf_pairs_teryzh_reconstructed.csv.gz"
EMD = "i80_0400-0415_emd_cf_pairs_durraniu_metric.csv.gz"


@pytest.fixture(scope="module")
def real_means(ngsim_dir):
    """Per-driver mean headways (s) of the Coifman & Li file."""
    res = analyze_frame(load(ngsim_dir / COIFMAN), AnalysisParams(bootstrap=0))
    return res.drivers["mean_headway"].to_numpy()


@pytest.mark.parametrize("name", [COIFMAN, PAIRS])
def test_mle_equals_scipy_fit_on_real_driver_means(ngsim_dir, name):
    res = analyze_frame(load(ngsim_dir / name), AnalysisParams(bootstrap=0))
    x = res.drivers["mean_headway"].to_numpy()
    k, theta, conv = gamma_mle(x)
    k_sp, _, theta_sp = stats.gamma.fit(x, floc=0)
    assert conv
    assert k == pytest.approx(k_sp, rel=1e-3)
    assert theta == pytest.approx(theta_sp, rel=1e-3)
    # and it is the maximum: nudging either parameter lowers the likelihood
    ll = stats.gamma.logpdf(x, k, scale=theta).sum()
    for dk, dt in ((1.01, 1), (0.99, 1), (1, 1.01), (1, 0.99)):
        assert stats.gamma.logpdf(x, k * dk, scale=theta * dt).sum() < ll


def test_vectorised_rows_equal_one_at_a_time(ngsim_dir):
    """Bootstrap resamples fitted as one (B, n) array equal per-resample scipy fits."""
    res = analyze_frame(load(ngsim_dir / PAIRS), AnalysisParams(bootstrap=0))
    x = res.drivers["mean_headway"].to_numpy()
    idx = np.random.default_rng(3).integers(0, x.size, size=(5, x.size))
    kb, tb, conv = gamma_mle(x[idx])
    assert conv.all()
    for row, k, t in zip(idx, kb, tb):
        k_sp, _, t_sp = stats.gamma.fit(x[row], floc=0)
        assert k == pytest.approx(k_sp, rel=1e-3)
        assert t == pytest.approx(t_sp, rel=1e-3)


@pytest.mark.parametrize(("shape", "scale"), [(9.15, 0.31), (2.0, 1.5), (0.7, 3.0)])
def test_recovers_known_gamma(shape, scale):
    """Synthetic check (the only one): 5000 draws from a known gamma.

    Tolerance: 10 % on k and theta, 2 % on the mean. The MLE's standard error for n = 5000 is
    about k*sqrt(2/n) = 2 % of k for large k (less for small k), so 10 % is >= 5 standard errors:
    a correct estimator never fails it with these seeds, a rate/scale mix-up or a moment estimator
    on the wrong statistic does.
    """
    rng = np.random.default_rng(11)
    x = rng.gamma(shape, scale, size=5000)
    k, theta, conv = gamma_mle(x)
    assert conv
    assert k == pytest.approx(shape, rel=0.10)
    assert theta == pytest.approx(scale, rel=0.10)
    assert k * theta == pytest.approx(shape * scale, rel=0.02)
    fit = fit_with_bootstrap(x, AnalysisParams(bootstrap=200), rng)
    assert fit.shape_ci[0] < shape < fit.shape_ci[1]
    assert fit.scale_ci[0] < scale < fit.scale_ci[1]


@settings(max_examples=25, deadline=None)
@given(c=st.floats(0.05, 20.0))
def test_mle_is_scale_equivariant_on_real_data(real_means, c):
    """Fitting c*x gives the same shape and c times the scale (a unit change is a unit change)."""
    k, theta, _ = gamma_mle(real_means)
    kc, thetac, conv = gamma_mle(c * real_means)
    assert conv
    assert kc == pytest.approx(k, rel=1e-8)
    assert thetac == pytest.approx(c * theta, rel=1e-8)


def test_derived_population_samples_with_the_fitted_shares(ngsim_dir):
    """The lead's sampler accepts the derived population and reproduces its class shares."""
    from cosim.driver.population import sample_population
    from cosim.ngsim import analyze

    res = analyze(ngsim_dir / COIFMAN, bootstrap=0)
    pop = sample_population(20_000, res.population, 30.0, np.random.default_rng(1))
    shares = np.bincount(pop.cls, minlength=3) / pop.n
    np.testing.assert_allclose(shares, res.analysis.ratios_fitted, atol=0.015)
    assert np.all(pop.alpha[pop.cls == 0] <= res.population.aggressive.alpha[1])
