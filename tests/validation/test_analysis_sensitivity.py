"""Sensitivity measures against analytic values.

* Ishigami (a = 7, b = 0.1, x_i ~ U(-pi, pi)): S1 = (0.3139, 0.4424, 0), ST = (0.5576, 0.4424,
  0.2437) (Sobol' & Levitan 1999; closed forms in ``ishigami_indices``).
* Linear model y = sum c_i x_i with independent x_i: SRC_i = c_i s_i / s_y.
* y = c1 x1 + c2 x2 + e: PCC_1 = c1 s1 / sqrt(c1^2 s1^2 + s_e^2) (x2 partialled out).
* Morris on a linear function in the unit cube: with centred levels a step moves x_i by
  Delta (p - 1)/p and SALib divides the output change by Delta, so every elementary effect is
  c_i (p - 1)/p: mu_i = c_i (p - 1)/p, mu*_i = |mu_i|, sigma_i = 0.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from stochveh.analysis.sensitivity import correlation_indices, morris_indices, sobol_indices
from stochveh.errors import SpecError
from stochveh.uq.salib_designs import morris_design, saltelli_design
from stochveh.vehicles.python_fn.testfunctions import ishigami, ishigami_indices


def _ishigami_vec(u):
    x = -math.pi + 2 * math.pi * u
    return np.sin(x[:, 0]) + 7.0 * np.sin(x[:, 1]) ** 2 + 0.1 * x[:, 2] ** 4 * np.sin(x[:, 0])


def test_vectorised_twin_equals_shipped_function():
    u = np.random.default_rng(0).random((20, 3))
    ref = [ishigami(*(-math.pi + 2 * math.pi * row)) for row in u]
    np.testing.assert_allclose(_ishigami_vec(u), ref, rtol=1e-12)


def test_ishigami_analytic_values():
    ref = ishigami_indices()
    np.testing.assert_allclose(ref["S1"], (0.3139, 0.4424, 0.0), atol=1e-4)
    np.testing.assert_allclose(ref["ST"], (0.5576, 0.4424, 0.2437), atol=1e-4)
    # independent check of V by Monte Carlo (variance of the function)
    u = np.random.default_rng(1).random((400_000, 3))
    assert np.var(_ishigami_vec(u)) == pytest.approx(ref["variance"][0], rel=0.01)


@pytest.mark.parametrize("second_order", [False, True])
def test_ishigami_sobol_indices(second_order):
    n = 2048 if not second_order else 1024
    u = saltelli_design(n, 3, np.random.default_rng(7), calc_second_order=second_order)
    res = sobol_indices(_ishigami_vec(u), 3, ["x1", "x2", "x3"], calc_second_order=second_order, n_boot=50, seed=1)
    ref = ishigami_indices()
    np.testing.assert_allclose(res["S1"].values, ref["S1"], atol=0.05)
    np.testing.assert_allclose(res["ST"].values, ref["ST"], atol=0.05)
    assert np.all(res["ST_conf"].values > 0) and np.all(res["ST_conf"].values < 0.2)
    if second_order:
        # only x1-x3 interact: S13 = V13 / V, the other pairs 0
        s13 = 8 * 0.01 * math.pi**8 / 225 / ishigami_indices()["variance"][0]
        assert res["S2"].sel(factor="x1", factor2="x3").item() == pytest.approx(s13, abs=0.08)
        assert abs(res["S2"].sel(factor="x1", factor2="x2").item()) < 0.08


def test_sobol_refuses_incomplete_design():
    u = saltelli_design(64, 3, np.random.default_rng(0), calc_second_order=False)
    y = _ishigami_vec(u)
    y[17] = np.nan
    with pytest.raises(SpecError, match="complete Saltelli design"):
        sobol_indices(y, 3, calc_second_order=False)
    with pytest.raises(SpecError, match="multiple of"):
        sobol_indices(y[:-1], 3, calc_second_order=False)
    with pytest.raises(SpecError, match="multiple of 8"):
        sobol_indices(np.ones(5 * 63), 3, calc_second_order=True)


def test_linear_model_src_equal_normalised_coefficients():
    rng = np.random.default_rng(3)
    n = 4000
    sd = np.array([1.0, 0.5, 2.0, 0.1])
    c = np.array([1.0, -2.0, 0.5, 3.0])
    X = rng.normal(size=(n, 4)) * sd + np.array([10.0, -3.0, 0.0, 1.0])
    y = X @ c + 4.0
    res = correlation_indices(X, y, measures=("src", "pearson", "pcc"), n_boot=100, seed=0)
    src = res["value"].sel(measure="src").values
    # exact against the sample standard deviations (least squares recovers c exactly)
    np.testing.assert_allclose(src, c * X.std(axis=0) / y.std(), rtol=1e-9)
    # and against the population values within sampling error
    pop = c * sd / math.sqrt(np.sum((c * sd) ** 2))
    np.testing.assert_allclose(src, pop, atol=0.02)
    assert res["r2"].sel(measure="src").item() == pytest.approx(1.0, abs=1e-12)
    assert np.sum(src**2) == pytest.approx(1.0, abs=0.02)
    lo, hi = res["low"].sel(measure="src").values, res["high"].sel(measure="src").values
    assert np.all(lo <= src + 1e-12) and np.all(src <= hi + 1e-12)


def test_partial_correlation_closed_form():
    rng = np.random.default_rng(5)
    n = 20000
    x1, x2, e = rng.normal(size=n), rng.normal(size=n) * 3.0, rng.normal(size=n) * 0.7
    y = 1.5 * x1 + 0.8 * x2 + e
    res = correlation_indices(np.c_[x1, x2], y, measures=("pcc", "pearson", "spearman", "prcc"), n_boot=0)
    pcc1 = 1.5 / math.sqrt(1.5**2 + 0.7**2)
    pear1 = 1.5 / math.sqrt(1.5**2 + (0.8 * 3) ** 2 + 0.7**2)
    assert res["value"].sel(measure="pcc").values[0] == pytest.approx(pcc1, abs=0.01)
    assert res["value"].sel(measure="pearson").values[0] == pytest.approx(pear1, abs=0.015)
    # Spearman of a Gaussian pair: (6/pi) asin(r/2)
    assert res["value"].sel(measure="spearman").values[0] == pytest.approx(6 / math.pi * math.asin(pear1 / 2), abs=0.015)
    assert np.isnan(res["low"].values).all()  # n_boot = 0: no intervals


def test_rank_measures_are_invariant_to_monotone_transforms():
    rng = np.random.default_rng(6)
    X = rng.random((300, 3))
    y = X @ np.array([2.0, -1.0, 0.3]) + 0.05 * rng.normal(size=300)
    a = correlation_indices(X, y, measures=("spearman", "prcc", "srrc"), n_boot=0)
    b = correlation_indices(np.exp(X), np.exp(3 * y), measures=("spearman", "prcc", "srrc"), n_boot=0)
    np.testing.assert_allclose(a["value"].values, b["value"].values, atol=1e-12)


def test_bootstrap_interval_covers_known_correlation():
    # repeated trials: the 90% percentile interval of Pearson r covers the true rho most times
    rho, n, hits, trials = 0.6, 80, 0, 60
    rng = np.random.default_rng(11)
    for k in range(trials):
        x = rng.normal(size=n)
        y = rho * x + math.sqrt(1 - rho**2) * rng.normal(size=n)
        r = correlation_indices(x[:, None], y, measures=("pearson",), n_boot=300, conf=0.9, seed=k)
        hits += int(r["low"].item() <= rho <= r["high"].item())
    assert hits / trials >= 0.78


def test_morris_linear_function_elementary_effects():
    d, p = 4, 4
    c = np.array([2.0, -1.0, 0.0, 0.5])
    u = morris_design(30, d, np.random.default_rng(2), num_levels=p)
    y = u @ c
    res = morris_indices(u, y, num_levels=p, n_boot=100)
    np.testing.assert_allclose(res["mu"].values, c * (p - 1) / p, atol=1e-12)
    np.testing.assert_allclose(res["mu_star"].values, np.abs(c) * (p - 1) / p, atol=1e-12)
    np.testing.assert_allclose(res["sigma"].values, 0.0, atol=1e-12)
    # a failed run drops its whole trajectory
    y2 = y.copy()
    y2[7] = np.nan
    r2 = morris_indices(u, y2, num_levels=p, n_boot=100)
    assert r2.attrs["n_trajectories_dropped"] == 1 and r2.attrs["n_trajectories"] == 29
    assert res.attrs["n"] == 30 * (d + 1) and r2.attrs["n"] == 29 * (d + 1)  # runs used, not trajectories
    np.testing.assert_allclose(r2["mu_star"].values, np.abs(c) * (p - 1) / p, atol=1e-12)


def test_morris_ranks_ishigami_factors():
    # SALib's grid levels (uniform marginals are bounded). With centred levels every step of a
    # U(-pi, pi) factor is exactly pi, the period of sin^2 x2: x2's effects would all vanish
    # (a documented failure mode of one-step screening on periodic responses).
    u = morris_design(60, 3, np.random.default_rng(9), num_levels=4, levels="grid")
    res = morris_indices(u, _ishigami_vec(u), num_levels=4, n_boot=100)
    ms = res["mu_star"].values
    # x3 acts only through its interaction with x1 (sigma large relative to mu*) and x2 dominates mu*
    assert ms[1] > ms[0] and ms[1] > ms[2]
    assert res["sigma"].values[2] > 0.5 * ms[2]
