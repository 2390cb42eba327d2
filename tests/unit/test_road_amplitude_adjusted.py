"""The pieces of the amplitude-adjusted ``like`` synthesis against their defining properties:
the IAAFT refinement (exact marginal, target periodogram, coherent tracks kept coherent), the
section-calibrated envelope (every section's mean square), the scale-mixture moment correction
(Monte Carlo of a Y independent of a), and the detrended single-segment Welch kernel (Monte
Carlo of the estimator it models)."""

from __future__ import annotations

import numpy as np
import pytest

from stochveh.terrain.road.like import mixture_corrected_quantiles, welch_kernel, _quantile_moments
from stochveh.terrain.road.statistics import RoadStatistics, calibrate_envelope, local_rms_envelope
from stochveh.terrain.road.synthesis import amplitude_adjusted, section_envelope


def _field(rng, n_tr=3, m=4096, coherent=0.9):
    """Coherent tracks: a common red-noise part and an independent part, then squared-ish (skewed)."""
    k = np.arange(m // 2 + 1)
    amp = np.where(k > 0, 1.0 / np.maximum(k, 1) ** 1.0, 0.0)
    common = np.fft.irfft(amp * np.exp(2j * np.pi * rng.uniform(size=k.size)), n=m)
    own = np.fft.irfft(amp * np.exp(2j * np.pi * rng.uniform(size=(n_tr, k.size))), n=m, axis=1)
    x = np.sqrt(coherent) * common + np.sqrt(1 - coherent) * own
    return x / x.std(), amp


def test_iaaft_marginal_exact_and_periodogram_close():
    rng = np.random.default_rng(1)
    y0, amp = _field(rng)
    m = y0.shape[1]
    target = np.sort(rng.gamma(2.0, size=m))  # a skewed marginal (skewness sqrt(2))
    # moduli whose periodic signal has the target sample's variance: var = 2 sum_k A_k^2 / m^2
    a = amp * np.sqrt(target.var() * m**2 / (2.0 * np.sum(amp[1:-1] ** 2) + amp[-1] ** 2))
    y = amplitude_adjusted(y0, a, target, 40)
    for row in y:  # ends on the rank step: every track is a permutation of the target sample
        np.testing.assert_array_equal(np.sort(row), target)
    p = np.sqrt(np.mean(np.abs(np.fft.rfft(y - y.mean(axis=1, keepdims=True), axis=1)) ** 2, axis=0))
    band = slice(1, m // 8)  # where the spectrum carries the variance
    rel = np.sum((p[band] - a[band]) ** 2) / np.sum(a[band] ** 2)
    assert rel < 1e-2


def test_iaaft_keeps_identical_tracks_identical_and_coherence():
    rng = np.random.default_rng(2)
    y0, amp = _field(rng, n_tr=2, coherent=1.0)
    np.testing.assert_allclose(y0[0], y0[1])
    target = rng.standard_normal(y0.shape[1]) ** 3  # heavy tails
    y = amplitude_adjusted(y0, amp * 40.0, target, 20)
    np.testing.assert_array_equal(y[0], y[1])
    # partly coherent tracks: the real coherence at low frequencies is about kept
    y0, amp = _field(rng, n_tr=8, coherent=0.6)
    y = amplitude_adjusted(y0, amp * 40.0, np.sort(y0[0]), 20)

    def coh(x):
        f = np.fft.rfft(x, axis=1)[:, 1:200]
        cross = np.mean([np.real(f[i] * np.conj(f[j])) for i in range(8) for j in range(i)], axis=0)
        return cross.sum() / np.mean(np.abs(f) ** 2, axis=0).sum()

    assert coh(y) == pytest.approx(coh(y0), abs=0.05)


def test_calibrated_envelope_gives_every_section_its_mean_square():
    rng = np.random.default_rng(3)
    du, ns = 0.05, 4001
    s = np.arange(ns) * du
    level = np.where(s < 50, 0.0, np.where(s < 120.3, 1.0, 0.1))  # rough stretch ending mid-section
    z = rng.standard_normal((3, ns)) * level
    bounds = np.array([0.0, 40.0, 80.0, 120.0, 160.0, 200.0])
    env = local_rms_envelope(z, du, 10.0)
    cal = calibrate_envelope(env, z, du, bounds, 5.0)
    ms = np.mean(z**2)
    for a, b in zip(bounds[:-1], bounds[1:]):
        sel = (s >= a - 1e-9) & (s <= b + 1e-9)
        chunk = z[:, sel]
        want = np.mean((chunk - chunk.mean(axis=1, keepdims=True)) ** 2) / ms
        if want > 1e-4:
            assert np.mean(cal[sel] ** 2) == pytest.approx(want, rel=2e-3)
    # the moving rms alone leaks into the quiet section after 120.3 m; the calibrated one does not
    late = (s > 121) & (s < 160)
    assert np.mean(cal[late] ** 2) < 0.5 * np.mean(env[late] ** 2)


def test_mixture_correction_gives_the_measured_pooled_moments():
    rng = np.random.default_rng(4)
    from scipy.stats import norm

    p = norm.cdf(np.linspace(-4, 4, 801))
    q = np.interp(p, (np.arange(20000) + 0.5) / 20000, np.sort(rng.gamma(3.0, size=20000)))
    q = (q - q.mean()) / q.std()
    du, length = 0.1, 100.0
    st = np.arange(int(length / du) + 1) * du
    env = 0.3 + 0.7 * (np.sin(2 * np.pi * st / 40.0) > 0)
    stats = RoadStatistics(name="t", source="", source_sha256="", length=length, du=du, offsets=np.zeros(1),
                           n=np.ones(2), psd=np.ones(2), psd_tracks=np.ones((1, 2)), spacings=np.zeros(0),
                           coherence=np.zeros((0, 2)), band_centres=np.ones(1), coherence_bands=np.zeros((0, 1)),
                           mean=0.0, rms=1.0, skewness=0.9, kurtosis=4.5, p=p, quantile=q, quantile_stationary=q,
                           section_bounds=np.array([0.0, length]), section_rms=np.ones(1), section_level=np.ones(1),
                           gd_n0=1.0, waviness=2.0, road_class="A", band=(0.1, 1.0), segment_length=length,
                           envelope=env)
    q2 = mixture_corrected_quantiles(p, q, stats, length, du)
    assert np.all(np.diff(q2) >= 0)
    # Monte Carlo: Y from q2, a from the envelope, independent
    u = rng.uniform(size=400_000)
    y = np.interp(u, p, q2)
    y -= y.mean()
    a = env[rng.integers(0, env.size, size=u.size)]
    x = a * y
    x -= x.mean()
    assert np.mean(x**3) / np.mean(x**2) ** 1.5 == pytest.approx(0.9, abs=0.03)
    assert np.mean(x**4) / np.mean(x**2) ** 2 == pytest.approx(4.5, rel=0.03)
    _, _, sk0, _ = _quantile_moments(p, q)
    assert abs(sk0 - 0.9) > 0.1  # the correction did something


def test_detrended_single_segment_kernel_is_the_expected_estimate():
    """One record = one Hann segment, detrended by a least-squares line as the estimator does:
    the mean of many such estimates of a random-phase signal is K S."""
    from scipy.signal import get_window

    rng = np.random.default_rng(5)
    du, nper = 0.01, 1000
    rec = nper + 1
    m = 2048
    nu = np.arange(1, m // 2 + 1) / (m * du)
    s_nu = np.where((nu > 0.05) & (nu < 3.0), nu**-2.0, 0.0)
    n = np.fft.rfftfreq(nper, du)[1:]
    kern = welch_kernel(n, nu, nper, du, record=rec)
    w = get_window("hann", nper)
    t = np.arange(rec) * du
    dnu = nu[1] - nu[0]
    est = np.zeros(n.size)
    reps = 1000
    coef = np.concatenate(([0.0], np.sqrt(2 * s_nu * dnu) * (m / 2.0)))
    for _ in range(reps):  # sum_j sqrt(2 S_j dnu) cos(2 pi nu_j t + phi_j), by one inverse FFT
        x = np.fft.irfft(coef * np.exp(2j * np.pi * rng.uniform(size=coef.size)), n=m)[:rec]
        x -= np.polyval(np.polyfit(t, x, 1), t)
        seg = x[:nper] - x[:nper].mean()
        est += 2 * du * np.abs(np.fft.rfft(seg * w)[1:]) ** 2 / np.sum(w**2)
    est /= reps
    pred = kern @ s_nu
    sel = slice(0, 20)  # 0.1-2 cycles/m, where the detrend matters most
    np.testing.assert_allclose(est[sel], pred[sel], rtol=0.2)  # one bin: sd ~3 % over 1000 records
    assert np.mean(est[sel] / pred[sel]) == pytest.approx(1.0, abs=0.04)
    # the lowest bin is where the line fit takes power (the kernel without it is 17 % high there)
    assert est[0] / pred[0] == pytest.approx(1.0, abs=0.08)


def test_enveloped_record_kernels_are_the_expected_estimates():
    """The road a(s) y(s) detrended as one record, as the estimator sees a synthesised road:
    the mean of many random-phase records' Welch estimates is K S and their 1 m sections' mean
    squares about the section mean are G S (:func:`section_kernel`), the envelope applied before
    the line fit (applied after it, as the Welch kernel did before, the quiet first section's
    expected mean square is 17 % low)."""
    from scipy.signal import get_window

    from stochveh.terrain.road.like import section_kernel

    rng = np.random.default_rng(11)
    du, nper = 0.01, 1000
    rec = nper + 1
    m = 2048
    t = np.arange(rec) * du
    nu = np.arange(1, m // 2 + 1) / (m * du)
    s_nu = np.where((nu > 0.05) & (nu < 5.0), nu**-2.0, 0.0)
    env = 0.3 + 1.2 * (t > 6.5) + 0.4 * np.sin(np.pi * t / 10.0)  # a rough end and a slow swell
    n = np.fft.rfftfreq(nper, du)[1:]
    bounds = np.arange(11) * 1.0
    kern = welch_kernel(n, nu, nper, du, env, record=rec)
    g = section_kernel(nu, du, rec, bounds, env)
    w = get_window("hann", nper)
    dnu = nu[1] - nu[0]
    masks = [(t >= a - 1e-9) & (t <= b + 1e-9) for a, b in zip(bounds[:-1], bounds[1:])]
    est, ms = np.zeros(n.size), np.zeros(len(masks))
    reps = 1000
    coef = np.concatenate(([0.0], np.sqrt(2 * s_nu * dnu) * (m / 2.0)))
    for _ in range(reps):
        x = env * np.fft.irfft(coef * np.exp(2j * np.pi * rng.uniform(size=coef.size)), n=m)[:rec]
        x -= np.polyval(np.polyfit(t, x, 1), t)
        seg = x[:nper] - x[:nper].mean()
        est += 2 * du * np.abs(np.fft.rfft(seg * w)[1:]) ** 2 / np.sum(w**2)
        ms += [np.mean((x[sel] - x[sel].mean()) ** 2) for sel in masks]
    est /= reps
    ms /= reps
    sel = slice(0, 30)
    assert np.mean(est[sel] / (kern @ s_nu)[sel]) == pytest.approx(1.0, abs=0.04)
    # a section's mean square scatters by ~40 % between records: ~1.3 % over 1000
    np.testing.assert_allclose(ms, g @ s_nu, rtol=0.06)
    # the section mean takes out the long waves: G is well below the envelope's mean square alone
    plain = np.array([np.mean(env[sel] ** 2) for sel in masks]) * np.sum(s_nu * dnu)
    assert np.all(g @ s_nu < 0.8 * plain)


def test_lateral_correlation_matrices_are_the_track_correlations():
    """rho(|o_j - o_l|) for every track pair: a cosine sum (Bochner) is positive semi-definite,
    two wide lags that no correlation of these tracks can have are not."""
    from stochveh.terrain.road.like import lateral_correlation_matrices

    offsets = np.arange(8) * 0.2
    spacings = np.arange(1, 8) * 0.2
    valid = 0.7 * np.cos(2 * np.pi * 0.4 * spacings) + 0.3 * np.exp(-spacings / 0.5)
    bad = valid.copy()
    bad[-2:] = [-0.9, 0.9]
    r = lateral_correlation_matrices(np.stack((valid, bad), axis=1), spacings, offsets)
    assert r.shape == (2, 8, 8)
    np.testing.assert_array_equal(np.diagonal(r, axis1=1, axis2=2), 1.0)
    assert r[0, 0, 3] == valid[2] and r[0, 5, 1] == valid[3]
    lam = np.linalg.eigvalsh(r)[:, 0]
    assert lam[0] > -1e-12 and lam[1] < -0.1
