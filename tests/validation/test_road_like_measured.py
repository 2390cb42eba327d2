"""Roads statistically equivalent to a measured one (terrain kind ``like``), on the shared
measured files: over 20 realisations, the mean PSD in every octave band of the fitted range,
skewness and kurtosis, the coherence between tracks and the section rms levels, each against
the statistics of the measurement estimated by the same estimator (docs/roads.md, "From one
measured road to a family").

Tolerances are the issue's (PSD 10 % per octave band, skewness/kurtosis 10 %, coherence 0.05,
section rms 10 %), with these stated rules that the docs explain with their figures: a section
whose measured rms is below 5 % of the road's (a flat lead-in) is compared in absolute terms
(within 5 % of the road rms: a relative error of a zero level is meaningless); the Horstwalde
twist track is validated twice: as a Gaussian stationary family (PSD, coherence) and as its
measured deterministic trend plus synthesised residuals and the trend-residual cross term
(marginal, sections, PSD; its coherence is a known shortfall); the 10 m Belgian-block patch's remaining misses are
strict xfails whose reasons give the cause and the right statistic (the scatter of a
20-realisation mean, the 200-realisation mean, the expected value), and
test_belgian_block_sections_follow_the_estimator_calibrated_expectation /
test_belgian_block_coherence_limits assert what those reasons rest on.
"""

from __future__ import annotations

import numpy as np
import pytest

from stochveh.terrain.road.files import load_road
from stochveh.terrain.road.like import (LikeSpec, calibrate_envelope_for_estimator, lateral_correlation_matrices, make_like,
                                       section_kernel, single_segment_coherence_expectation, single_segment_coherence_target,
                                       trend_at, trend_cross_statistics)
from stochveh.terrain.road.synthesis import fft_period
from stochveh.terrain.road.psd import clean_profile
from stochveh.terrain.road.statistics import export_statistics, load_statistics, road_statistics, segment_psd

from pathlib import Path

ROADS = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "roads"
N_REAL = 20


def _octave_ratios(stats, mean_psd):
    lo, hi = stats.band
    out = {}
    for c in _octave_centres(stats):
        sel = (stats.n >= c / np.sqrt(2)) & (stats.n < c * np.sqrt(2))
        out[round(float(c), 4)] = float(mean_psd[sel].mean() / stats.psd[sel].mean())
    return out


def _octave_centres(stats):
    """Octave band centres 0.1 * 2^k cycles/m inside the fitted range."""
    lo, hi = stats.band
    k = np.arange(np.ceil(np.log2(lo / 0.1)), np.floor(np.log2(hi / 0.1)) + 1)
    return 0.1 * 2.0**k


def _octave_coherence(stats, coh):
    """Coherence averaged over the frequency bins of each octave band of the fitted range."""
    cols = []
    for c in _octave_centres(stats):
        sel = (stats.n >= c / np.sqrt(2)) & (stats.n < c * np.sqrt(2))
        cols.append(coh[:, sel].mean(axis=1))
    return np.array(cols).T


def _family(name, offsets_step=1, spec=None, **kw):
    road = load_road(ROADS / name, repair=True)
    offsets = np.asarray(road.v)[::offsets_step]
    meas = road_statistics(road, offsets=offsets, **kw)
    sec_len = float(meas.section_bounds[1] - meas.section_bounds[0])
    reals = []
    for i in range(N_REAL):
        r = make_like(meas, spec or LikeSpec(), i)  # with the measured trend, if the statistics have one
        reals.append(road_statistics(r, segment_length=meas.segment_length, section_length=sec_len))
    return meas, reals


def _check_psd(meas, reals, tol=0.10, from_band=0.0):
    ratios = {c: v for c, v in _octave_ratios(meas, np.mean([r.psd for r in reals], axis=0)).items() if c >= from_band}
    assert len(ratios) >= 3
    bad = {c: round(v, 3) for c, v in ratios.items() if abs(v - 1) > tol}
    assert not bad, f"octave bands off by more than {tol:.0%}: {bad} (all: {ratios})"


def _check_coherence(meas, reals, tol=0.05):
    m = _octave_coherence(meas, meas.coherence)
    s = _octave_coherence(meas, np.mean([r.coherence for r in reals], axis=0))
    err = np.abs(m - s)
    assert err.max() <= tol, f"coherence error {err.max():.3f} (spacing x band):\n{np.round(err, 3)}"


def _check_marginal(meas, reals, tol=0.10):
    sk = np.mean([r.skewness for r in reals])
    ku = np.mean([r.kurtosis for r in reals])
    assert ku == pytest.approx(meas.kurtosis, rel=tol)
    # skewness within 10 % of the measured value, or of 1 (a kurtosis-scale) when it is ~0
    assert abs(sk - meas.skewness) <= tol * max(abs(meas.skewness), 1.0)


def _check_sections(meas, reals, tol=0.10):
    syn = np.mean([r.section_rms for r in reals], axis=0)
    assert syn.shape == meas.section_rms.shape
    quiet = meas.section_rms < 0.05 * meas.rms
    rel = np.abs(syn[~quiet] / meas.section_rms[~quiet] - 1)
    assert rel.max() <= tol, f"section rms errors {np.round(rel, 3)}"
    assert np.all(np.abs(syn[quiet] - meas.section_rms[quiet]) <= 0.05 * meas.rms)


FAMILIES = {
    # the 2 in course at the defaults (sections of a tenth of its length)
    "rms_course": ("detrended_rms_course_2in.crg", 1, {}, None),
    # every 20th of the 341 long sections (0.2 m apart): 18 tracks, spacings 0.2..3.4 m
    "belgian_block": ("belgian_block.crg", 20, {}, None),
    # every 4th of 45 tracks; 25 m Welch segments; Gaussian, stationary variant (module docstring)
    "horstwalde": ("Horstwalde.crg", 4, {"segment_length": 25.0, "section_length": 10.0},
                   LikeSpec(marginal="gaussian", sections="stationary")),
    # the twist track as its measured trend (half power at the fitted band's lower edge, 4 / 25 m)
    # plus synthesised residuals with the residual's measured statistics and the trend-residual cross term
    "horstwalde_trend": ("Horstwalde.crg", 4, {"segment_length": 25.0, "section_length": 10.0, "trend_cutoff": 0.16},
                         None),
}
_CACHE: dict = {}


def family(key):
    if key not in _CACHE:
        name, step, kw, spec = FAMILIES[key]
        _CACHE[key] = _family(name, offsets_step=step, spec=spec, **kw)
    return _CACHE[key]


def _known(reason):
    return pytest.mark.xfail(strict=True, reason=f"known shortfall, figures in docs/roads.md: {reason}")


# The Belgian-block patch is one 10 m Welch segment: a 20-realisation mean of its estimates
# scatters by sd 0.03-0.06 (PSD octaves), 0.04 (1 m section rms) and up to 0.13 (coherence at the
# widest spacings), measured over 200 realisations (docs/roads.md gives the figures).
@pytest.mark.parametrize("key", [
    "rms_course",
    pytest.param("belgian_block", marks=_known("the 0.4 cycles/m octave comes out 0.883 for seeds 0-19, not a bias: "
                                               "over 200 realisations the octaves are 1.025 / 1.011 / 1.014 and a "
                                               "20-realisation mean scatters by sd 0.068 / 0.046 / 0.058, so an unbiased "
                                               "family meets 10 % in all three octaves with 20 realisations only in "
                                               "some blocks of 20 (6 of the 10 of seeds 0-199)")),
    "horstwalde",
    # with the trend-residual cross term as a Gaussian component (trend_cross_statistics); before it the 0.2 and
    # 0.4 cycles/m octaves came out 0.64 and 0.85
    "horstwalde_trend"])
def test_mean_psd_within_10_percent_in_every_octave_band(key):
    _check_psd(*family(key))


@pytest.mark.parametrize("key", ["rms_course", "belgian_block", "horstwalde_trend"])
def test_skewness_and_kurtosis_within_10_percent(key):
    meas, reals = family(key)
    if key == "rms_course":
        assert meas.skewness > 1.0 and meas.kurtosis > 5.0  # the measured course is strongly non-Gaussian
    _check_marginal(meas, reals)


@pytest.mark.parametrize("key", [
    "rms_course",
    pytest.param("belgian_block", marks=_known("up to 0.133 for seeds 0-19 (3.2 m, 0.8 cycles/m octave; before the "
                                               "single-segment target 0.41); 200-realisation mean: up to 0.147 (3.4 m, "
                                               "1.6 cycles/m), 22 of 51 cells off by more than 3 sd: the target's expected "
                                               "estimates meet the measured octave means within 0.03 for a Gaussian field, "
                                               "the translation and rank steps of the measured marginal move them; and at "
                                               "1.4-3.4 m a 20-realisation mean scatters by sd 0.05-0.12 >= 0.05")),
    "horstwalde",
    # the estimator's ratio bias in the target (estimator_coherence_target); before it 0.083 (4.4 m, 0.8 cycles/m)
    "horstwalde_trend"])
def test_coherence_within_0_05(key):
    _check_coherence(*family(key))


# the Belgian block passes for seeds 0-19 (largest error 9.9 %), but by a small margin: its 1 m sections sit at
# a common factor of about 1.07 that the measured PSD sets (200-realisation mean 6-9 %, sd of a 20-mean 4 %;
# docs/roads.md), so a 20-realisation mean meets 10 % in a few blocks of 20 only
@pytest.mark.parametrize("key", ["rms_course", "belgian_block", "horstwalde_trend"])
def test_section_rms_within_10_percent(key):
    _check_sections(*family(key))


def test_belgian_block_sections_follow_the_estimator_calibrated_expectation():
    """The 1 m sections of the 10 m patch: the envelope calibrated for the estimator (section
    mean removal and record detrend of a(s) y(s), :func:`section_kernel`) gives every section
    the same expected ratio to its measured rms -- the profile over the sections is the measured
    one -- and the 20 realisations' mean squares agree with that expectation within 3 standard
    deviations of a 20-realisation mean. What stays is one common factor (docs/roads.md): the
    spectrum absorbs any common scale of the envelope, so it is set by the measured PSD."""
    meas, reals = family("belgian_block")
    record = int(round(meas.length / meas.du)) + 1
    m = fft_period(record, meas.du, float(meas.n[0]))
    nu = np.arange(1, m // 2 + 1) / (m * meas.du)
    nper = int(round(meas.segment_length / meas.du))
    env, s_nu, _ = calibrate_envelope_for_estimator(meas, nu, nper, meas.du)
    expected_ms = section_kernel(nu, meas.du, record, meas.section_bounds, env) @ s_nu
    ratio = np.sqrt(expected_ms) / meas.section_rms
    assert np.ptp(ratio) / ratio.mean() < 0.01  # flat: the measured profile over the sections
    ms = np.array([r.section_rms for r in reals]) ** 2
    sd20 = ms.std(axis=0, ddof=1) / np.sqrt(ms.shape[0])
    assert np.all(np.abs(ms.mean(axis=0) - expected_ms) <= 3.0 * sd20)


def test_belgian_block_coherence_limits():
    """Why 0.05 cannot be verified on the patch: (i) its single-segment coherence at one
    frequency is no valid correlation of its 18 tracks (the lag average of one vector of Fourier
    coefficients: a negative eigenvalue at most frequencies), so a synthesis can only realise a
    projection of it; (ii) at the widest spacings (one or two track pairs) the mean over 20
    realisations itself scatters by more than 0.05 (sd of one realisation's octave estimate /
    sqrt(20), any family with this estimator's variance). (iii) Inside the fitted band one bin's
    estimate lies outside [-1, 1] (3.4 m, 2.0 cycles/m: -1.64), beyond any correlation. What the family realises instead
    (:func:`single_segment_coherence_target`): a coherence valid at every frequency whose expected
    single-segment estimates (:func:`single_segment_coherence_expectation` of the Welch bins'
    lateral covariances, the window's mixing included) have the measured octave means, for a
    Gaussian field; the translation and rank steps of the synthesis move them (docs/roads.md)."""
    meas, reals = family("belgian_block")
    lam = np.linalg.eigvalsh(lateral_correlation_matrices(meas.coherence, meas.spacings, meas.offsets))[:, 0]
    assert np.mean(lam < -1e-9) > 0.5
    inside = (meas.n >= meas.band[0]) & (meas.n <= meas.band[1])
    assert np.abs(meas.coherence[:, inside]).max() > 1.0
    record = int(round(meas.length / meas.du)) + 1
    m = fft_period(record, meas.du, float(meas.n[0]))
    nu = np.arange(1, m // 2 + 1) / (m * meas.du)
    _, s_nu, kern = calibrate_envelope_for_estimator(meas, nu, int(round(meas.segment_length / meas.du)), meas.du)
    rho = single_segment_coherence_target(meas.n, meas.coherence, meas.spacings, meas.offsets, nu, s_nu, kern, meas.band)
    r = lateral_correlation_matrices(rho, meas.spacings, meas.offsets)
    assert np.linalg.eigvalsh(r)[:, 0].min() > -1e-9
    nt = meas.offsets.size
    octaves = _octave_centres(meas)
    sel = (meas.n >= octaves[0] / np.sqrt(2)) & (meas.n < octaves[-1] * np.sqrt(2))  # the Welch bins of the octaves
    c = ((kern[sel] * s_nu[None, :]) @ r.reshape(nu.size, nt * nt)).reshape(-1, nt, nt)  # their lateral covariances
    dg = np.sqrt(np.einsum("kii->ki", c))
    expected = np.zeros_like(meas.coherence)
    expected[:, sel] = single_segment_coherence_expectation(c / (dg[:, :, None] * dg[:, None, :]), meas.spacings,
                                                            meas.offsets)
    assert np.abs(_octave_coherence(meas, expected) - _octave_coherence(meas, meas.coherence)).max() < 0.03
    coh = np.array([_octave_coherence(meas, r.coherence) for r in reals])
    sd20 = coh.std(axis=0, ddof=1) / np.sqrt(len(reals))
    assert sd20[-1].max() > 0.05


def test_horstwalde_trend_residual_cross_term_is_the_power_a_split_loses():
    """What the trend family's second component rests on: the Welch estimate of the heights
    z = T + R is W(T) + W(R) + 2 Re C(T, R), with the cross-spectrum C taken here by an independent
    estimator (scipy.signal.csd, same window and segments), and that cross term -- the power an
    independently synthesised residual lacks -- is what :func:`trend_cross_statistics` carries in
    the fitted band; it is a large part of the low octaves (docs/roads.md: 40 % and 23 %)."""
    from scipy.signal import csd

    meas, _ = family("horstwalde_trend")
    road = load_road(ROADS / "Horstwalde.crg", repair=True)
    s = np.arange(road.nu) * road.du
    z = np.array([clean_profile(road.along(s, off), road.du, spike_threshold=0.0, detrend=True) for off in meas.offsets])
    nper = int(round(meas.segment_length / meas.du))
    np.testing.assert_allclose(segment_psd(z, meas.du, nper), meas.psd, rtol=1e-10)
    t, r = meas.trend, z - meas.trend
    f, c = csd(t, r, fs=1.0 / meas.du, window="hann", nperseg=nper, noverlap=nper // 2, detrend="constant", axis=-1)
    np.testing.assert_allclose(f[1:], meas.n, rtol=1e-12)
    cross = 2.0 * np.real(c[:, 1:]).mean(axis=0)
    np.testing.assert_allclose(segment_psd(t, meas.du, nper) + segment_psd(r, meas.du, nper) + cross, meas.psd,
                               rtol=1e-9, atol=1e-12 * meas.psd.max())
    part = trend_cross_statistics(meas)
    lo, hi = meas.band
    inside = (meas.n >= lo) & (meas.n <= hi)
    # the component's PSD is the cross term (the residual's W(R) re-detrended: within 1e-3 of the band's power)
    np.testing.assert_allclose(part.psd[inside], np.maximum(cross[inside], 0.0), atol=1e-3 * meas.psd[inside].max())
    assert np.all(part.psd[~inside] <= 1e-12 * part.psd.max() * 1.0001)
    low = inside & (meas.n < 0.2 * np.sqrt(2))
    assert cross[low].mean() > 0.3 * meas.psd[low].mean()


def test_rms_course_marginal_is_not_gaussian_and_matches():
    """The issue's starting point: a synthesis from the measured PSD alone was Gaussian (skewness
    0.0, kurtosis 2.98 against 1.22 / 5.84); the family keeps the measured marginal's tail."""
    meas, reals = family("rms_course")
    q999 = np.mean([np.interp(0.999, r.p, r.quantile) for r in reals])
    assert np.interp(0.999, meas.p, meas.quantile) == pytest.approx(q999, rel=0.10)


def test_trend_is_the_deterministic_part_of_every_realisation(tmp_path):
    """With a trend, a realisation is the measured trend plus the residual synthesised from the
    residual's statistics plus the Gaussian trend-residual cross-term component, from the third
    stream of the seed (exactly), and an exported folder gives the same road."""
    road = load_road(ROADS / "Horstwalde.crg", repair=True)
    meas = road_statistics(road, offsets=np.asarray(road.v)[::8], segment_length=25.0, section_length=10.0,
                           trend_cutoff=0.16)
    assert meas.residual is not None and meas.trend.shape == (meas.offsets.size, road.nu)
    # the trend and the residual add up to the measured heights; the low-pass carries the ramps
    assert np.mean(meas.trend**2) > 0.9 * meas.rms**2
    export_statistics(meas, tmp_path)
    back = load_statistics(tmp_path)
    np.testing.assert_array_equal(back.trend, meas.trend)
    np.testing.assert_array_equal(back.residual.quantile, meas.residual.quantile)
    with_trend = np.asarray(make_like(back, LikeSpec(), 5).z)
    residual = np.asarray(make_like(back.residual, LikeSpec(), 5).z)
    cross = np.asarray(make_like(trend_cross_statistics(back), LikeSpec(marginal="gaussian"),
                                 np.random.SeedSequence(5).spawn(3)[2]).z)
    s = np.arange(with_trend.shape[0]) * meas.du
    np.testing.assert_allclose(with_trend - residual - cross, trend_at(meas, s, meas.offsets), atol=1e-12)
    assert np.std(cross) > 0.1 * np.std(residual)  # the cross term is no negligible part
    # trend = "none" synthesises the whole heights as one stochastic field instead
    assert not np.allclose(np.asarray(make_like(back, LikeSpec(trend="none"), 5).z), with_trend)
    np.testing.assert_array_equal(with_trend, np.asarray(make_like(meas, LikeSpec(), 5).z))


def test_export_round_trip_gives_the_same_family(tmp_path):
    road = load_road(ROADS / "belgian_block.crg", repair=True)
    meas = road_statistics(road, offsets=np.asarray(road.v)[::40], source=ROADS / "belgian_block.crg")
    export_statistics(meas, tmp_path)
    back = load_statistics(tmp_path)
    for name in ("n", "psd", "psd_tracks", "coherence", "coherence_bands", "quantile", "quantile_stationary",
                 "section_rms", "envelope", "offsets", "spacings"):
        np.testing.assert_allclose(getattr(back, name), getattr(meas, name), rtol=1e-15, err_msg=name)
    a = make_like(meas, LikeSpec(), 7)
    b = make_like(back, LikeSpec(), 7)
    np.testing.assert_array_equal(np.asarray(a.z), np.asarray(b.z))
