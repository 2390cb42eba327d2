"""First-order bias of the coherence estimator (:func:`stochveh.terrain.road.like.coherence_ratio_bias`)
against a Monte Carlo of the estimator itself on complex Gaussian segment spectra, and the
estimator-target fixed point; the effective segment count of a stationary field; the exact mean
of a single segment's estimate (:func:`stochveh.terrain.road.like.single_segment_coherence_expectation`)."""

from __future__ import annotations

import numpy as np

from stochveh.terrain.road.like import (coherence_ratio_bias, estimator_coherence_target, lateral_correlation_matrices,
                                       segment_power_count, single_segment_coherence_expectation)


def _lateral(offsets, length):
    d = np.abs(offsets[:, None] - offsets[None, :])
    return np.exp(-d / length)  # a valid (positive definite) correlation of the tracks


def _monte_carlo(sigma, offsets, spacings, n_seg, draws, rng):
    """Mean of rho_hat = (pair average of Re X_j X_k*) / (track average of |X|^2), both summed over
    n_seg independent segments, X ~ CN(0, sigma)."""
    nt = offsets.size
    c = np.linalg.cholesky(sigma)
    z = (rng.standard_normal((draws, n_seg, nt)) + 1j * rng.standard_normal((draws, n_seg, nt))) / np.sqrt(2.0)
    x = z @ c.T
    auto = np.mean(np.abs(x) ** 2, axis=2).sum(axis=1)
    out = []
    d = np.abs(offsets[:, None] - offsets[None, :])
    for b in spacings:
        jj, ll = np.nonzero(np.triu(np.isclose(d, b), 1))
        cross = np.mean(np.real(x[:, :, jj] * np.conj(x[:, :, ll])), axis=2).sum(axis=1)
        out.append(np.mean(cross / auto))
    return np.array(out)


def test_first_order_bias_matches_the_estimator_for_a_pair_and_for_several_tracks():
    rng = np.random.default_rng(1)
    # one pair: the closed form -rho (1 - rho^2) / (2 n)
    for rho in (0.3, 0.6, 0.9):
        b = coherence_ratio_bias(np.array([[rho]]), np.array([1.0]), np.array([0.0, 1.0]), np.array([10.0]))
        assert abs(b[0, 0] + rho * (1 - rho**2) / 20.0) < 1e-12
    # five tracks 0.5 m apart, 12 segments: the estimator's mean by Monte Carlo
    offsets = np.arange(5) * 0.5
    spacings = np.arange(1, 5) * 0.5
    sigma = _lateral(offsets, 1.2)
    rho = np.exp(-spacings / 1.2)
    mc = _monte_carlo(sigma, offsets, spacings, 12, 40_000, rng) - rho
    first = coherence_ratio_bias(rho[:, None], spacings, offsets, np.array([12.0]))[:, 0]
    assert np.all(first < 0) and np.all(mc < 0)
    # (Monte Carlo sd of the mean about 1e-3 at the widest spacing; the bias is about 0.01)
    np.testing.assert_allclose(mc, first, rtol=0.2, atol=2.5e-3)


def test_estimator_target_gives_the_measured_mean_of_the_estimates():
    """The fixed point: a field with the returned coherence has estimates whose mean is the given one."""
    rng = np.random.default_rng(2)
    offsets = np.array([0.0, 1.0])
    measured = np.array([[0.5]])
    target = estimator_coherence_target(measured, np.array([1.0]), offsets, np.array([6.0]))
    assert target[0, 0] > measured[0, 0]
    sigma = np.array([[1.0, target[0, 0]], [target[0, 0], 1.0]])
    mc = _monte_carlo(sigma, offsets, np.array([1.0]), 6, 200_000, rng)
    assert abs(mc[0] - measured[0, 0]) < 4e-3


def test_segment_count_of_a_stationary_field_is_the_number_of_segments():
    du, nper, record = 0.1, 200, 2001  # 19 half-overlapping segments
    m = record - 1
    nu = np.arange(1, m // 2 + 1) / (m * du)
    n = np.fft.rfftfreq(nper, du)[1:]
    spectrum = 1e-4 / np.maximum(nu, 0.05) ** 2
    n_eff = segment_power_count(n, nu, spectrum, nper, du, None, record)
    np.testing.assert_allclose(n_eff, 19.0, rtol=1e-9)
    assert segment_power_count(n, nu, spectrum, nper, du, None, nper + 10) is None  # one segment


def test_single_segment_expectation_matches_the_estimator():
    """One segment (one periodogram): the exact closed form against a Monte Carlo of the estimator,
    for a smooth correlation, an oscillating one (a block pattern) and a rank-one one (tracks
    perfectly coherent up to sign: every estimate is the correlation itself)."""
    rng = np.random.default_rng(3)
    offsets = np.arange(6) * 0.4
    spacings = np.arange(1, 6) * 0.4
    rows = np.array([np.exp(-spacings / 0.7), np.exp(-spacings / 2.0) * np.cos(2.2 * spacings),
                     np.cos(np.pi * spacings / 0.4)]).T  # (spacings, 3 "frequencies")
    r = lateral_correlation_matrices(rows, spacings, offsets)
    exact = single_segment_coherence_expectation(r, spacings, offsets)
    np.testing.assert_allclose(exact[:, 2], rows[:, 2], atol=1e-9)  # rank one: no bias
    for f in range(2):
        lam, vec = np.linalg.eigh(r[f])
        assert lam[0] > 0
        mc = _monte_carlo(r[f], offsets, spacings, 1, 100_000, rng)
        # Monte Carlo sd of the mean about 1.5e-3; the bias itself is up to 0.1
        np.testing.assert_allclose(mc, exact[:, f], atol=6e-3)
        assert np.max(np.abs(exact[:, f] - rows[:, f])) > 0.02
