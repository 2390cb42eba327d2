"""Statistically equivalent roads: realisations that share a measured road's statistics.

From a :class:`~stochveh.terrain.road.statistics.RoadStatistics` (estimated from a road file or
read from a folder that ``stochveh road analyze --export`` wrote), :func:`make_like` synthesises
grid roads with the spectral representation of :func:`~.synthesis.synthesize_tracks`:

PSD
    The spectrum whose *expected* Welch estimate (the measurement's window, envelope and, for a
    single-segment record, its linear detrend: :func:`welch_kernel`) is the measured one
    (:func:`deconvolve_welch`, Richardson-Lucy), on the synthesis grid; nothing outside the
    measured band [n_1, n_max] unless ``n_min``/``n_max`` narrow it. (Another step du: the
    measured PSD as a table.)

Marginal: translation process (Grigoriu 1984; Yamazaki & Shinozuka 1988)
    ``Y = g(U) = Q(Phi(U))`` with the standardised empirical quantile function Q (linear
    between the exported levels, held at the sample extremes) and a standard Gaussian field U.
    With ``g = sum_k c_k h_k`` in normalised probabilists' Hermite polynomials
    ``h_k = He_k / sqrt(k!)`` (Mehler's formula), the correlation of Y is
    ``rho_Y(r) = sum_{k>=1} c_k^2 r^k / sum_{k>=1} c_k^2`` for a Gaussian correlation r.
    The Gaussian spectra come from the iterative translation approximation of :mod:`.synthesis`
    (K = 60 terms; normalising by the retained sum makes rho_Y(1) = 1 exactly).

Amplitude adjustment (``method = "iaaft"``, the default; Schreiber & Schmitz 1996, 2000)
    The translated field is refined by :func:`~.synthesis.amplitude_adjusted`: a common
    per-frequency scaling of all tracks to the target auto-spectrum (phases and the ratios
    between tracks, hence the coherence, kept) alternating with a rank remap of every track to
    the target marginal, ending on the rank step (exact marginal). A road of at least 4 Welch
    segments as long as the measurement is one period of the synthesis (its frequencies are
    the measurement's k / L). ``method = "translation"``: the earlier final common filter.

Coherence between tracks
    The measured real coherence at the Welch frequencies, deconvolved through the same window
    (:func:`deconvolve_coherence`: the estimate is a ratio of smeared spectra) and linear in
    the spacing (:class:`GridCoherence`); without a deconvolved PSD, the 1/3-octave table
    (:class:`TabulatedCoherence`). Each per-frequency cross-spectral matrix is made positive
    semi-definite by the synthesis. Before the deconvolution, the measured value is moved to the
    ratio-of-means coherence whose ratio estimates have it as their mean (the estimator's
    first-order bias over the synthesised field's effective number of segments,
    :func:`estimator_coherence_target`; records of more than one Welch segment). A record of a
    single segment instead gets a coherence valid at every frequency whose exact expected
    single-segment estimates have the measured octave means (:func:`single_segment_coherence_target`).

Sections (non-stationarity)
    ``sections = "measured"``: the stationary field uses the *stationarised* quantile function,
    deformed (:func:`mixture_corrected_quantiles`) so that the field times the envelope has the
    measured skewness and kurtosis, and is multiplied by the measured, section-calibrated
    envelope a(s) (:func:`~.statistics.calibrate_envelope`), calibrated once more for the
    estimator (:func:`calibrate_envelope_for_estimator`: the expected section rms of the
    detrended, section-centred a y, :func:`section_kernel`, has the measured profile over the
    sections); repeated cyclically when the new road is longer than the measurement;
    normalised to a mean square of 1 over one measured length. ``"stationary"``: no envelope,
    the pooled marginal.

Trend (``trend = "measured"``, when the statistics carry one: ``road analyze --trend-cutoff``)
    The residual's statistics are synthesised as above, the trend-residual cross term of the
    measured PSD (``W(z) - W(T) - W(R)``, :func:`trend_cross_statistics`) as a second,
    independent Gaussian field with the road's coherence and envelope, and the measured
    deterministic trend is added (:func:`trend_at`).

Limits: a realisation cannot carry wavelengths longer than the Welch segment of the
measurement (10 m for the Belgian-block patch: nothing below 0.1 cycles/m is known), nor
coherence at spacings wider than the measured road, nor a marginal beyond its sample extremes.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.stats import norm

from .grid import GridOptions, RegularGridRoad
from .statistics import ACTIVE_ENVELOPE, RoadStatistics, segment_psd
from .synthesis import COHERENCE_PRESETS, TargetPsd, TopographySpec, fft_period, centreline, synthesize_tracks

_K_TERMS = 60
#: iterations of the translation-spectrum correction (:func:`.synthesis._iterate_translation_spectra`)
SPECTRAL_ITERATIONS = 40
#: at most this many amplitude/rank iterations (:func:`.synthesis.amplitude_adjusted`)
IAAFT_ITERATIONS = 20
#: a realisation is one period of the synthesis when it is at least this many Welch segments long
PERIOD_SEGMENTS = 4


class EmpiricalMarginal:
    """Translation model ``g(u) = Q(Phi(u))`` of a standardised empirical quantile function
    (module docstring); same interface as :class:`~.synthesis.HermiteModel`."""

    gaussian = False

    def __init__(self, p, q):
        p = np.asarray(p, float)
        q = np.asarray(q, float)
        if p.ndim != 1 or p.size < 3 or p.size != q.size:
            raise ValueError("a quantile function needs >= 3 matching (p, q) levels")
        if np.any(np.diff(p) <= 0) or p[0] <= 0 or p[-1] >= 1:
            raise ValueError("quantile levels p must increase strictly inside (0, 1)")
        if np.any(np.diff(q) < 0):
            raise ValueError("a quantile function must not decrease")
        self.p, self.q = p, q
        u = np.linspace(-9.0, 9.0, 36001)
        w = norm.pdf(u) * (u[1] - u[0])
        g = np.interp(norm.cdf(u), p, q)
        mean = float(np.sum(w * g))
        sd = float(math.sqrt(np.sum(w * (g - mean) ** 2)))
        if not sd > 0:
            raise ValueError("a constant quantile function has no variance")
        self._mean, self._sd = mean, sd
        gs = (g - mean) / sd
        coef = np.empty(_K_TERMS)
        h_prev, h = np.ones_like(u), u.copy()
        for k in range(1, _K_TERMS + 1):
            coef[k - 1] = float(np.sum(w * gs * h))
            h_prev, h = h, (u * h - math.sqrt(k) * h_prev) / math.sqrt(k + 1)
        a = coef**2
        self._a = a / a.sum()
        # rho_Y tabulated once (the synthesis maps whole correlation functions through it)
        self._r = np.linspace(-1.0, 1.0, 40001)
        rho = np.polynomial.polynomial.polyval(self._r, np.concatenate(([0.0], self._a)))
        self._rho = np.maximum.accumulate(rho)  # monotone (it is on [0, 1]; guard the negative side)

    def transform(self, u: np.ndarray) -> np.ndarray:
        """Standardised heights (zero mean, unit variance) of standard Gaussian values ``u``."""
        return (np.interp(norm.cdf(u), self.p, self.q) - self._mean) / self._sd

    def correlation(self, r):
        """Correlation of Y for Gaussian correlation ``r`` (the Mehler series, tabulated)."""
        x = (np.clip(np.asarray(r, float), -1.0, 1.0) + 1.0) * ((self._r.size - 1) / 2.0)
        i = np.minimum(x.astype(np.int64), self._r.size - 2)  # uniform table: index arithmetic
        t = x - i
        return self._rho[i] * (1.0 - t) + self._rho[i + 1] * t

    def gaussian_correlation(self, rho):
        """Inverse of :meth:`correlation` (rho clipped to the attainable range)."""
        rho = np.clip(np.asarray(rho, float), self._rho[0], 1.0)
        return np.interp(rho, self._rho, self._r)


class TabulatedCoherence:
    """Callable ``rho(n, b)`` from a measured band coherence table (module docstring)."""

    def __init__(self, spacings, centres, table):
        self.spacings = np.asarray(spacings, float)
        self.centres = np.asarray(centres, float)
        self.table = np.clip(np.asarray(table, float), -1.0, 1.0)
        if self.table.shape != (self.spacings.size, self.centres.size) or self.spacings.size == 0:
            raise ValueError("the coherence table needs one row per spacing and one column per band")

    def __call__(self, n, b):
        n = np.asarray(n, float)
        b = abs(float(b))
        if b == 0.0:
            return np.ones_like(n)
        # rho at spacing b on the band centres, then in log n
        sp = np.concatenate(([0.0], self.spacings))
        rows = np.vstack((np.ones(self.centres.size), self.table))
        j = int(np.clip(np.searchsorted(sp, b) - 1, 0, sp.size - 2))
        if b >= sp[-1]:
            at_b = rows[-1]
        else:
            t = (b - sp[j]) / (sp[j + 1] - sp[j])
            at_b = (1 - t) * rows[j] + t * rows[j + 1]
        ln = np.log(np.where(n > 0, n, self.centres[0]))
        return np.interp(ln, np.log(self.centres), at_b)


def welch_kernel(n: np.ndarray, nu: np.ndarray, nper: int, du: float, envelope: np.ndarray | None = None,
                 record: int | None = None) -> np.ndarray:
    """Expected Welch estimate as a linear map of a spectrum on the grid ``nu``.

    For a stationary Gaussian field of one-sided PSD S(nu_j) (piecewise constant over bins of
    width dnu), the Welch estimate with the Hann window w (``nper`` samples, 50 % overlap) has
    the expectation ``E P(n_k) = sum_j K_kj S(nu_j)`` with
    ``K_kj = dnu du (|W(n_k - nu_j)|^2 + |W(n_k + nu_j)|^2) / sum w^2`` and W the DTFT of w.
    With an amplitude envelope a(s), each segment's effective window is w a (its stretch of
    the envelope), and K is averaged over the segments: the envelope's own smearing of the
    spectrum is then part of the map. Returns K (len(n), len(nu)).

    ``record``: the number of samples of the measured record, which the estimator detrends
    (least-squares line) before segmenting. When the record holds a single segment (a 10 m
    patch) that projection P changes the low bins markedly, and K is built from it exactly:
    ``K_kj = dnu du (|F_k(w M P (a e+_j))|^2 + |F_k(w M P (a e-_j))|^2) / sum w^2`` with the
    complex exponentials ``e+-_j(t) = exp(+-2 pi i nu_j t)`` over the record, a the envelope
    (1 without), M the segment's mean removal and F_k the DFT at n_k (the estimator detrends
    the road a y, so P acts after a; without P, M and a this is the formula above). Longer records: the whole-record line is negligible
    against the segment means the estimator removes, and is ignored.
    """
    from scipy.signal import get_window

    w = get_window("hann", nper)
    sw2 = float(np.sum(w**2))
    dnu = float(nu[1] - nu[0])
    if record is not None and record - nper < max(nper // 2, 1) and record >= nper:
        t = np.arange(record) * du
        x = np.vstack((np.ones(record), t - t.mean())).T  # orthogonal columns
        env = np.ones(record) if envelope is None else np.asarray(envelope, float)[:record]
        k = np.rint(np.asarray(n) * nper * du).astype(int)
        out = np.zeros((n.size, nu.size))
        for sign in (1.0, -1.0):
            for c0 in range(0, nu.size, 256):  # blocks of frequencies (memory)
                # the road is a(s) y(s); the estimator detrends that record, then windows it
                e = env[None, :] * np.exp(sign * 2j * np.pi * nu[c0:c0 + 256, None] * t[None, :])
                e -= (e @ x) / np.sum(x * x, axis=0) @ x.T
                seg = e[:, :nper] - e[:, :nper].mean(axis=1, keepdims=True)  # and removes the segment mean
                f = np.fft.fft(seg * w, axis=1)
                out[:, c0:c0 + 256] += (np.abs(f[:, k]) ** 2).T
        return out * (dnu * du / sw2)
    if envelope is None:
        windows = [w]
    else:
        env = np.asarray(envelope, float)
        starts = list(range(0, env.size - nper + 1, max(nper // 2, 1))) or [0]
        windows = [w * env[s0:s0 + nper] if s0 + nper <= env.size else w for s0 in starts]
    # |W(f)|^2 on a fine grid (zero-padded FFT), interpolated at n_k -+ nu_j
    # 64-fold zero padding: |W|^2 is interpolated linearly, and its side lobes are steep (with 8-fold
    # padding the 1.6 cycles/m octave of the 10 m Belgian-block family moved by 3 %)
    pad = 1 << int(math.ceil(math.log2(max(64 * nper, int(8.0 / (dnu * du))))))
    f_grid = np.fft.rfftfreq(pad, du)
    pw = np.mean([np.abs(np.fft.rfft(win, n=pad)) ** 2 for win in windows], axis=0)  # linear in |W|^2
    kern = np.interp(np.abs(n[:, None] - nu[None, :]), f_grid, pw, right=0.0)
    kern += np.interp(n[:, None] + nu[None, :], f_grid, pw, right=0.0)
    return kern * (dnu * du / sw2)


def _dtft(g: np.ndarray, nu: np.ndarray, du: float) -> np.ndarray:
    """``sum_t g_t exp(2 pi i nu t du)`` of a real sequence at the frequencies ``nu`` [cycles/m]:
    one FFT when nu lies on a grid j / (M du) (the synthesis grid), else by blocks."""
    g = np.asarray(g, float)
    if nu.size > 1:
        big_m = int(round(1.0 / ((nu[1] - nu[0]) * du)))
        j = np.rint(nu * big_m * du).astype(np.int64)
        if big_m > 0 and np.allclose(j / (big_m * du), nu, rtol=0.0, atol=1e-9 * abs(nu[-1])):
            fold = np.zeros(big_m)
            np.add.at(fold, np.arange(g.size) % big_m, g)
            return np.conj(np.fft.fft(fold))[j % big_m]
    t = np.arange(g.size) * du
    return np.concatenate([np.exp(2j * np.pi * nu[c0:c0 + 256, None] * t[None, :]) @ g for c0 in range(0, nu.size, 256)])


def section_kernel(nu: np.ndarray, du: float, record: int, bounds: np.ndarray,
                   envelope: np.ndarray | None = None) -> np.ndarray:
    """Expected section mean squares as a linear map of a spectrum on the grid ``nu``.

    The stationarity check (:func:`~.statistics.road_statistics`) detrends each track over the
    record (least-squares line, projection P), cuts it into the sections of ``bounds`` [m]
    (stations k du; both end stations belong to a section) and takes the mean square about
    the section mean (centring C_k). For the field ``a(s) y(s)`` with y stationary of one-sided
    PSD S(nu_j) (bins of width dnu) and a deterministic envelope a, that is
    ``E ms_k = sum_j G_kj S(nu_j)`` with ``G_kj = dnu mean_{t in k} |(C_k P (a e_j))_t|^2`` and
    ``e_j(t) = exp(2 pi i nu_j t)`` over the record. Returns G (n_sections, len(nu)).

    It is what the Welch estimate does not say: a 10 m record resolves 0.1 cycles/m, and where
    inside such a bin the power of a long wave lies decides how much of it a 1 m section's mean
    removes (for a 2.5 m wave 43 %, a 2 m wave 60 %)."""
    t = np.arange(record) * du
    x1 = t - t.mean()  # the detrend's columns 1 and x1 are orthogonal
    a = np.ones(record) if envelope is None else np.asarray(envelope, float)[:record]
    i0 = [int(np.searchsorted(t, lo - 1e-9, side="left")) for lo in bounds[:-1]]
    i1 = [int(np.searchsorted(t, hi + 1e-9, side="right")) for hi in bounds[1:]]
    dnu = float(nu[1] - nu[0]) if nu.size > 1 else 1.0
    # f = a e_j, p = P f = f - b0 - b1 x1 (b_c = <x_c, f> / |x_c|^2); per section k with n_k stations:
    # ms_k = sum_k |p|^2 / n_k - |sum_k p / n_k|^2, every sum a DTFT of a real sequence (no loop over nu)
    b0 = _dtft(a, nu, du) / record
    b1 = _dtft(a * x1, nu, du) / float(np.sum(x1 * x1))
    out = np.empty((len(i0), nu.size))
    for k, (lo, hi) in enumerate(zip(i0, i1)):
        sl = slice(lo, hi)
        nk = float(hi - lo)
        ak, xk = np.zeros(record), np.zeros(record)
        ak[sl] = a[sl]
        xk[sl] = a[sl] * x1[sl]
        f0, f1 = _dtft(ak, nu, du), _dtft(xk, nu, du)  # sum_k f, sum_k x1 f
        s_x, s_xx = float(np.sum(x1[sl])), float(np.sum(x1[sl] ** 2))
        # sum_k |f - b0 - b1 x1|^2
        sq = (float(np.sum(a[sl] ** 2)) - 2.0 * np.real(np.conj(b0) * f0 + np.conj(b1) * f1)
              + np.abs(b0) ** 2 * nk + 2.0 * np.real(np.conj(b0) * b1) * s_x + np.abs(b1) ** 2 * s_xx)
        mean = (f0 - b0 * nk - b1 * s_x) / nk
        out[k] = sq / nk - np.abs(mean) ** 2
    return out * dnu


def deconvolve_welch(n: np.ndarray, measured: np.ndarray, nu: np.ndarray, kernel: np.ndarray,
                     iterations: int = 60) -> np.ndarray:
    """Spectrum S >= 0 on ``nu`` whose expected Welch estimate ``kernel @ S`` is the
    ``measured`` one (Richardson-Lucy iterations, which keep S positive; start: the measured
    spectrum interpolated onto ``nu``)."""
    s = np.interp(nu, n, measured, left=0.0, right=0.0)
    s = np.where((nu >= n[0] - 0.5 * (n[1] - n[0])) & (nu <= n[-1]), np.maximum(s, 0.0), 0.0)
    norm_ = kernel.sum(axis=0)
    live = norm_ > 0
    for _ in range(iterations):
        pred = kernel @ s
        ratio = np.where(pred > 0, measured / np.where(pred > 0, pred, 1.0), 0.0)
        s = np.where(live, s * (kernel.T @ ratio) / np.where(live, norm_, 1.0), 0.0)
    return s


@dataclass
class LikeSpec:
    """How a realisation follows its measurement (SI; ``None``: as measured)."""

    length: float | None = None  # [m]
    du: float | None = None  # [m]
    offsets: np.ndarray | None = None  # lateral track positions [m]
    n_min: float | None = None  # [cycles/m]
    n_max: float | None = None
    marginal: str = "measured"  # measured | gaussian
    coherence: str = "measured"  # measured | LC | HC
    sections: str = "measured"  # measured | stationary
    lead_in: float = 0.0  # [m]
    topography: TopographySpec = field(default_factory=TopographySpec)
    friction: float = 0.8
    interpolation: str = "bilinear"
    deconvolve: bool = True  # undo the Welch window's (and envelope's) smearing of the measured PSD
    method: str = "iaaft"  # iaaft | translation
    trend: str = "measured"  # measured (when the statistics carry one) | none


def section_envelope_like(stats: RoadStatistics, s: np.ndarray) -> np.ndarray:
    """The measured envelope a(s) at stations ``s`` [m] (cyclic beyond the measured length),
    normalised to a mean square of 1 over one measured length."""
    env = np.asarray(stats.envelope, float)
    st = np.arange(env.size) * stats.du
    norm2 = float(np.mean(env**2))
    return np.interp(np.mod(s, stats.length), st, env) / math.sqrt(norm2)


def envelope_at(stats: RoadStatistics, s: np.ndarray, envelope: np.ndarray | None = None) -> np.ndarray:
    """``envelope`` (values at the measured stations k du; default: the exported envelope
    normalised, :func:`section_envelope_like`) at stations ``s`` [m], cyclic beyond the
    measured length."""
    if envelope is None:
        return section_envelope_like(stats, s)
    env = np.asarray(envelope, float)
    return np.interp(np.mod(s, stats.length), np.arange(env.size) * stats.du, env)


def trend_at(stats: RoadStatistics, s: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """The measured trend (nu, n_tracks) at stations ``s`` and lateral ``offsets``: linear
    between the measured tracks and stations, held beyond them (a deterministic feature is not
    repeated; past the measured length the road goes on at the trend's last height)."""
    tr = np.asarray(stats.trend, float)
    st = np.arange(tr.shape[1]) * stats.du
    along = np.array([np.interp(s, st, row) for row in tr])  # (n_measured, nu)
    if stats.offsets.size == 1:
        return np.repeat(along.T, offsets.size, axis=1)
    out = np.empty((s.size, offsets.size))
    for j, off in enumerate(offsets):
        k = int(np.clip(np.searchsorted(stats.offsets, off) - 1, 0, stats.offsets.size - 2))
        t = float(np.clip((off - stats.offsets[k]) / (stats.offsets[k + 1] - stats.offsets[k]), 0.0, 1.0))
        out[:, j] = (1 - t) * along[k] + t * along[k + 1]
    return out


def _quantile_moments(p: np.ndarray, q: np.ndarray) -> tuple[float, float, float, float]:
    """Mean, sd, skewness, kurtosis of the distribution with quantile function (p, q) (linear
    between the levels, held at the end levels), integrated over 20001 uniform levels."""
    u = (np.arange(20001) + 0.5) / 20001
    x = np.interp(u, p, q)
    m = float(x.mean())
    c = x - m
    m2 = float(np.mean(c * c))
    return m, math.sqrt(m2), float(np.mean(c**3) / m2**1.5), float(np.mean(c**4) / m2**2)


def mixture_corrected_quantiles(p: np.ndarray, q: np.ndarray, stats: RoadStatistics, length: float,
                                du: float, envelope: np.ndarray | None = None) -> np.ndarray:
    """The stationarised quantile function deformed so that the realisation ``a(s) Y(s)``
    (envelope a, independent of the stationary field Y) has the measured pooled skewness and
    kurtosis.

    For a scale mixture, ``skew(aY) = skew(Y) E[a^3] / E[a^2]^(3/2)`` and ``kurt(aY) = kurt(Y)
    E[a^4] / E[a^2]^2`` (zero-mean Y), so Y needs ``skew_Y = skew_meas E[a^2]^(3/2) / E[a^3]``
    and ``kurt_Y = kurt_meas E[a^2]^2 / E[a^4]`` (moments of a over the synthesised stations).
    Dividing the measured heights by a smooth envelope does not give such a Y exactly (where a
    follows the roughness late, the quotient is large): this restores the moments. The
    deformation is the sinh-arcsinh map (Jones & Pewsey 2009) ``q' = sinh(delta asinh(q) - eps)``
    of the standardised quantiles (monotone for delta > 0), delta and eps solved for the two
    moments; when no solution exists (kurtosis below 1 + skewness^2) q is returned unchanged.
    ``envelope``: the envelope at the measured stations k du (default: the exported one,
    :func:`section_envelope_like`)."""
    from scipy.optimize import least_squares

    a = envelope_at(stats, np.arange(int(math.ceil(length / du - 1e-9)) + 1) * du, envelope)
    e2, e3, e4 = (float(np.mean(a**k)) for k in (2, 3, 4))
    sk_t = stats.skewness * e2**1.5 / e3
    ku_t = stats.kurtosis * e2**2 / e4
    if not ku_t > 1.0 + sk_t**2 + 0.05:
        return q
    m0, sd0, _, _ = _quantile_moments(p, q)
    qs = (q - m0) / sd0

    def deform(x):
        return np.sinh(x[0] * np.arcsinh(qs) - x[1])

    def res(x):
        _, _, sk, ku = _quantile_moments(p, deform(x))
        return [sk - sk_t, ku - ku_t]

    sol = least_squares(res, [1.0, 0.0], bounds=([0.05, -5.0], [20.0, 5.0]), xtol=1e-12, ftol=1e-12)
    if np.max(np.abs(sol.fun)) > 1e-3:
        return q
    return deform(sol.x)


_TARGET_CACHE: dict = {}
_MIXTURE_CACHE: dict = {}


def _deconvolved_target(stats: RoadStatistics, nu: np.ndarray, nper: int, du: float, with_sections: bool) -> np.ndarray:
    """:func:`deconvolve_welch` of the measured PSD onto ``nu``, memoised per measurement and
    grid (every realisation of a study shares it); with sections, together with the envelope
    calibrated for the estimator (:func:`calibrate_envelope_for_estimator`, in ``memo``)."""
    h = hashlib.sha256()
    for a in (stats.n, stats.psd, nu, *((stats.envelope, stats.section_rms, stats.section_bounds) if with_sections else ())):
        h.update(np.ascontiguousarray(a, dtype=float).tobytes())
    key = (h.hexdigest(), nper, du, with_sections, stats.length)
    if key not in _TARGET_CACHE:
        record = int(round(stats.length / du)) + 1
        memo = {}
        if with_sections:
            env, s_nu, kern = calibrate_envelope_for_estimator(stats, nu, nper, du)
            memo["envelope"] = env
        else:
            kern = welch_kernel(stats.n, nu, nper, du, None, record=record)
            s_nu = deconvolve_welch(stats.n, stats.psd, nu, kern)
        if len(_TARGET_CACHE) > 8:
            _TARGET_CACHE.clear()
        _TARGET_CACHE[key] = (s_nu, kern, memo)
    return _TARGET_CACHE[key]


#: at most this many rounds of the envelope's section calibration (:func:`calibrate_envelope_for_estimator`)
CALIBRATION_ROUNDS = 4


def calibrate_envelope_for_estimator(stats: RoadStatistics, nu: np.ndarray, nper: int, du: float,
                                     rounds: int = CALIBRATION_ROUNDS, tol: float = 5e-3):
    """The measured envelope with per-section factors such that the synthesised road's
    *expected* section rms, as the stationarity check estimates it, has the measured profile
    over the sections; with the deconvolved spectrum for that envelope.

    The exported envelope is calibrated so that its own mean square over every section is the
    section's measured mean square about the section mean (:func:`~.statistics.calibrate_envelope`).
    A synthesised road ``a(s) y(s)`` is estimated differently: its section mean removes the
    long waves of y (on a 1 m section of the Belgian block, with the 0.4-0.5 cycles/m block
    peak, about 40 % of the variance), and the record's linear detrend a little more. Rounds of:
    the deconvolved spectrum S for the current envelope (:func:`welch_kernel`,
    :func:`deconvolve_welch`), the expected section mean squares ``G S``
    (:func:`section_kernel`), and the factors ``c_k <- c_k rms_k / sqrt((G S)_k)`` (blended at the
    boundaries like the export's; the envelope normalised to a mean square of 1, whose common
    scale the spectrum absorbs) until the profile ``sqrt(G S) / rms_k`` is flat within ``tol``
    over the sections that are not quiet (rms >= 5 % of the road's; a quiet one's envelope
    sits at its floor). Sections with zero measured rms keep their factor. Returns (envelope at the record's
    stations, S, Welch kernel)."""
    from .synthesis import section_envelope

    record = int(round(stats.length / du)) + 1
    st = np.arange(record) * du
    env0 = section_envelope_like(stats, st)
    lengths = np.diff(stats.section_bounds)
    transition = 0.5 * float(stats.extra.get("envelope_window", 0.25 * float(lengths[0])))
    target = np.asarray(stats.section_rms, float)
    live = target > 0
    c = np.ones(target.size)
    for _ in range(max(1, rounds)):
        a = np.maximum(env0 * section_envelope(st, lengths, c**2, 1.0, transition), 1e-3)
        a /= math.sqrt(float(np.mean(a**2)))
        kern = welch_kernel(stats.n, nu, nper, du, a, record=record)
        s_nu = deconvolve_welch(stats.n, stats.psd, nu, kern)
        if target.size < 2 or not np.any(live):
            break
        ratio = np.ones(target.size)
        ratio[live] = np.sqrt(np.maximum(section_kernel(nu, du, record, stats.section_bounds, a) @ s_nu, 1e-300))[live] / target[live]
        loud = live & (target >= ACTIVE_ENVELOPE * stats.rms)  # quiet sections (a flat lead-in) sit at the floor
        r = ratio[loud] / np.exp(np.mean(np.log(ratio[loud]))) if np.any(loud) else np.ones(1)
        if np.max(np.abs(r - 1.0)) <= tol:
            break
        c = np.where(live, c / ratio, c)
    return a, s_nu, kern


def lateral_correlation_matrices(rho: np.ndarray, spacings: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Correlation matrices ``R_jl(nu) = rho(nu, |o_j - o_l|)`` (nu.size, N, N) of the tracks at
    ``offsets`` from a coherence tabulated for ``spacings`` (rows of ``rho``; every distance
    between the offsets is one of them). A coherence is realisable by a synthesis of these
    tracks only where every matrix is positive semi-definite; where it is not, the
    synthesis's per-frequency square root clips the negative eigenvalues (which lowers the
    coherence of that frequency)."""
    d = np.abs(offsets[:, None] - offsets[None, :])
    tol = 1e-9 * max(float(spacings[-1]), 1.0)
    idx = np.where(d <= tol, spacings.size, np.minimum(np.searchsorted(spacings, d - tol), spacings.size - 1))
    rows = np.vstack((rho, np.ones((1, rho.shape[1]))))
    return rows[idx].transpose(2, 0, 1)


def deconvolve_coherence(n: np.ndarray, measured: np.ndarray, nu: np.ndarray, spectrum: np.ndarray,
                         kernel: np.ndarray, iterations: int = 40) -> np.ndarray:
    """Coherence rho(nu) in [-1, 1] on ``nu`` whose expected Welch estimate with the auto-spectrum
    ``spectrum`` is the ``measured`` coherence (at the Welch frequencies ``n``).

    The estimate is a ratio of smeared spectra, ``E rho(n_k) = (K (rho S))_k / (K S)_k``
    (:func:`welch_kernel`): where the coherence changes fast and the spectrum is steep, the
    window's leakage from a neighbouring band with other coherence biases it (a 25 m segment of
    the Horstwalde track: 0.15 expected against the 0.48 that a table of the measured values
    would give at 0.16 cycles/m). Van Cittert iterations ``rho <- clip(rho + (rho_meas -
    E rho), -1, 1)`` (the correction interpolated onto ``nu``), from the measured values
    interpolated; rows of ``measured`` are spacings. Returns (n_spacings, nu.size)."""
    ks = kernel @ spectrum
    ok = ks > 0
    out = np.empty((measured.shape[0], nu.size))
    for i, rho_m in enumerate(measured):
        rho = np.clip(np.interp(nu, n, rho_m), -1.0, 1.0)
        for _ in range(iterations):
            pred = np.where(ok, (kernel @ (rho * spectrum)) / np.where(ok, ks, 1.0), rho_m)
            rho = np.clip(rho + np.interp(nu, n, rho_m - pred), -1.0, 1.0)
        out[i] = rho
    return out


#: half-width [Welch bins] of the window power that :func:`segment_power_count` sums over
SEGMENT_POWER_BINS = 40


def segment_power_count(n: np.ndarray, nu: np.ndarray, spectrum: np.ndarray, nper: int, du: float,
                        envelope: np.ndarray | None = None, record: int | None = None) -> np.ndarray | None:
    """Effective number of Welch segments ``(sum_s P_s)^2 / sum_s P_s^2`` at the frequencies ``n``,
    P_s the expected power of segment s of the field ``a(s) y(s)`` (y stationary with the one-sided
    ``spectrum`` on ``nu``, envelope a): the segment's window times its stretch of the envelope,
    as in :func:`welch_kernel`. ``None`` for a record of a single segment: the estimate is then
    one periodogram, with no average over segments for a first-order expansion to hold about."""
    from scipy.signal import get_window

    if record is None or record - nper < max(nper // 2, 1):
        return None
    w = get_window("hann", nper)
    env = np.ones(record) if envelope is None else np.asarray(envelope, float)[:record]
    starts = list(range(0, record - nper + 1, max(nper // 2, 1))) or [0]
    n = np.asarray(n, float)
    dnu = float(nu[1] - nu[0])
    pad = 1 << int(math.ceil(math.log2(max(64 * nper, int(8.0 / (dnu * du))))))
    df = 1.0 / (pad * du)
    # the window's power |W|^2 within SEGMENT_POWER_BINS Welch bins of n_k only (a ratio of
    # segment powers; the full kernel of welch_kernel costs seconds on a 505 m record)
    half = int(math.ceil(SEGMENT_POWER_BINS / (nper * du * dnu)))
    j = np.rint((n - nu[0]) / dnu).astype(np.int64)[:, None] + np.arange(-half, half + 1)[None, :]
    ok = (j >= 0) & (j < nu.size)
    jj = np.clip(j, 0, nu.size - 1)
    near = np.abs(n[:, None] - nu[jj]) / df  # positions on the padded FFT grid
    mirror = (n[:, None] + nu[jj]) / df
    s_band = np.where(ok, spectrum[jj], 0.0)
    p = []
    for s0 in starts:
        pw = np.abs(np.fft.rfft(w * env[s0:s0 + nper], n=pad)) ** 2
        grid = np.arange(pw.size, dtype=float)
        k = np.interp(near, grid, pw, right=0.0) + np.interp(mirror, grid, pw, right=0.0)
        p.append(np.sum(k * s_band, axis=1))
    p = np.array(p)
    sq = np.sum(p**2, axis=0)
    return np.where(sq > 0, np.sum(p, axis=0) ** 2 / np.where(sq > 0, sq, 1.0), 1.0)


def coherence_ratio_bias(rho: np.ndarray, spacings: np.ndarray, offsets: np.ndarray, n_eff: np.ndarray) -> np.ndarray:
    """Bias ``E rho_hat - rho`` of the coherence estimator of :func:`~.statistics.road_statistics`
    (co-spectrum averaged over the track pairs of a spacing, divided by the auto-spectrum averaged
    over all tracks, both summed over the Welch segments) for a Gaussian field of real lateral
    correlation ``R(n)`` (:func:`lateral_correlation_matrices` of ``rho``) and ``n_eff`` effective
    segments, to first order (delta method; complex circular segment spectra X ~ CN(0, P_s R)):
    with the quadratic forms N = X^H A X (A: the pair average of a spacing) and D = X^H B X
    (B = I / n_tracks), ``E[N/D] - E N / E D ~ (tr(A R) tr(B R B R) - tr(A R B R)) / n_eff``.
    One pair: ``-rho (1 - rho^2) / (2 n_eff)``. A ratio of few-segment estimates lies below the
    ratio of their means. Returns (n_spacings, n)."""
    r = lateral_correlation_matrices(rho, spacings, offsets)  # (n, N, N)
    nt = offsets.size
    r2 = r @ r
    tr_r2 = np.einsum("fii->f", r2) / nt**2
    d = np.abs(offsets[:, None] - offsets[None, :])
    out = np.empty_like(np.asarray(rho, float))
    tol = 1e-9 * max(float(spacings[-1]), 1.0)
    for i, b in enumerate(spacings):
        a = np.triu(np.abs(d - b) <= tol, 1).astype(float)
        npairs = a.sum()
        if npairs == 0:
            out[i] = 0.0
            continue
        a = 0.5 * (a + a.T) / npairs
        out[i] = (np.einsum("jl,flj->f", a, r) * tr_r2 - np.einsum("jl,flj->f", a, r2) / nt) / n_eff
    return out


def estimator_coherence_target(rho_meas: np.ndarray, spacings: np.ndarray, offsets: np.ndarray, n_eff: np.ndarray,
                               iterations: int = 8) -> np.ndarray:
    """The ratio-of-means coherence whose estimates have the mean ``rho_meas``: the fixed point
    ``rho = clip(rho_meas - bias(rho), -1, 1)`` of :func:`coherence_ratio_bias`."""
    rho = np.clip(np.asarray(rho_meas, float), -1.0, 1.0)
    for _ in range(iterations):
        rho = np.clip(rho_meas - coherence_ratio_bias(rho, spacings, offsets, n_eff), -1.0, 1.0)
    return rho


def single_segment_coherence_expectation(r: np.ndarray, spacings: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Exact mean of the coherence estimate of :func:`~.statistics.road_statistics` from a single
    Welch segment, for complex circular Gaussian segment spectra ``X ~ CN(0, R)`` of the tracks at
    ``offsets`` (``r``: (n_freq, N, N) real positive semi-definite lateral covariances, e.g.
    :func:`lateral_correlation_matrices`). Returns (n_spacings, n_freq).

    The estimate is ``rho_hat_b = X^H A_b X / (X^H X / N)`` (A_b: the pair average of spacing b,
    symmetrised), so ``E rho_hat_b = tr(A_b M)`` with ``M = N E[X X^H / X^H X]``. In the eigenbasis
    ``R = V diag(lam) V^T`` the coordinates of X are independent with powers ``lam_i w_i``
    (w_i ~ Exp(1)), the off-diagonal terms vanish by phase symmetry, and with
    ``1 / s = int_0^inf exp(-t s) dt``:
    ``M = V diag(mu) V^T``, ``mu_i = N lam_i int_0^inf (1 + t lam_i)^-1 prod_l (1 + t lam_l)^-1 dt``
    (sum_i mu_i = N). The integral is taken in log t (trapezoid on 801 nodes over 19 decades,
    the tail below the first node to first order). This is the single-segment counterpart of
    :func:`coherence_ratio_bias`, whose first-order expansion needs an average over segments:
    a single periodogram's estimate is no valid correlation, and its mean is not the ratio of
    the means."""
    r = np.asarray(r, float)
    nt = r.shape[-1]
    lam, vec = np.linalg.eigh(r)
    lam = np.clip(lam, 0.0, None)
    lmax = np.maximum(lam.max(axis=1, keepdims=True), 1e-300)
    s = np.linspace(math.log(1e-7), math.log(1e12), 801)
    t = np.exp(s)[None, :] / lmax  # (F, T)
    tl = t[:, None, :] * lam[:, :, None]  # (F, N, T)
    prod = np.exp(-np.sum(np.log1p(tl), axis=1))  # (F, T)
    mu = nt * (np.trapezoid(tl / (1.0 + tl) * prod[:, None, :], s, axis=2) + lam * (math.exp(s[0]) / lmax))
    return pair_average((vec * mu[:, None, :]) @ vec.transpose(0, 2, 1), spacings, offsets)


def pair_average(values: np.ndarray, spacings: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """The mean of ``values[..., j, l]`` over the track pairs (j, l) of every spacing (the lag
    average of lateral matrices; inverse of :func:`lateral_correlation_matrices` on Toeplitz
    ones). Returns (n_spacings, ...)."""
    d = np.abs(offsets[:, None] - offsets[None, :])
    tol = 1e-9 * max(float(spacings[-1]), 1.0)
    out = np.zeros((spacings.size,) + values.shape[:-2])
    for i, b in enumerate(spacings):
        a = np.triu(np.abs(d - b) <= tol, 1).astype(float)
        if a.sum() > 0:
            out[i] = np.einsum("jl,...jl->...", (a + a.T) / (2.0 * a.sum()), values)
    return out


def valid_lateral_coherence(rho: np.ndarray, spacings: np.ndarray, offsets: np.ndarray, rounds: int = 8) -> np.ndarray:
    """A coherence ``rho`` (n_spacings, n_freq) made realisable: at every frequency the lateral
    correlation matrix of the tracks (:func:`lateral_correlation_matrices`) positive
    semi-definite. Alternating projections (negative eigenvalues clipped, then the lag average
    :func:`pair_average`), then the exact repair ``R <- (1 - a) R + a I`` with the least a that
    makes the smallest eigenvalue zero (unit diagonal and the lateral homogeneity kept)."""
    rho = np.clip(np.asarray(rho, float), -1.0, 1.0)
    for _ in range(rounds):
        lam, vec = np.linalg.eigh(lateral_correlation_matrices(rho, spacings, offsets))
        if lam[:, 0].min() >= -1e-12:
            break
        rho = pair_average((vec * np.clip(lam, 0.0, None)[:, None, :]) @ vec.transpose(0, 2, 1), spacings, offsets)
    lmin = np.linalg.eigvalsh(lateral_correlation_matrices(rho, spacings, offsets))[:, 0]
    a = np.where(lmin < 0, -lmin / (1.0 - np.minimum(lmin, 0.0)), 0.0)
    return rho * (1.0 - a)[None, :]


#: projected SIRT iterations of :func:`single_segment_coherence_target`
SINGLE_SEGMENT_ITERATIONS = 20


def single_segment_coherence_target(n: np.ndarray, measured: np.ndarray, spacings: np.ndarray, offsets: np.ndarray,
                                    nu: np.ndarray, spectrum: np.ndarray, kernel: np.ndarray, band: tuple[float, float],
                                    iterations: int = SINGLE_SEGMENT_ITERATIONS) -> np.ndarray:
    """Coherence on ``nu`` for a record of a single Welch segment: realisable at every frequency
    (:func:`valid_lateral_coherence`) and such that the *mean of its single-segment estimates*
    (:func:`single_segment_coherence_expectation` of the Welch bins' lateral covariances
    ``sum_j K_kj S_j R(nu_j)``, K the ``kernel``, S the ``spectrum``) has the measured octave-band
    averages (octaves centred on 0.1 * 2^k cycles/m inside the fitted ``band``).

    One periodogram's coherence at a Welch frequency is the lag average of one vector of Fourier
    coefficients: no valid correlation of the tracks at most frequencies, and far outside the
    estimates' means a Gaussian field can have (on the 10 m Belgian-block patch, 3.4 m, 2.0
    cycles/m: -1.64). Neither the per-bin values nor their 1/3-octave averages are attainable
    (least-squares residual 0.13 rms in both); the octave averages are. Projected SIRT
    iterations ``rho <- P(rho + C A^T (y - B E rho_hat))`` with A = B W, W the ratio-of-means
    mixing of the window ``K_kj S_j / sum_j K_kj S_j`` (rows summing to 1), B the octave average,
    C the inverse column sums of A (frequencies without power are left alone), from the measured
    coherence interpolated onto ``nu`` (made valid). Without an octave in ``band``: that start.
    Returns (n_spacings, nu.size)."""
    n = np.asarray(n, float)
    k = np.floor(np.log2(n / 0.1) + 0.5).astype(np.int64)  # octaves about the ISO 8608 n0 = 0.1 cycles/m
    lo, hi = band
    bands = np.arange(math.ceil(math.log2(lo / 0.1) - 1e-9), math.floor(math.log2(hi / 0.1) + 1e-9) + 1)
    b_avg = (k[None, :] == bands[:, None]).astype(float)
    b_avg = b_avg[b_avg.any(axis=1)]
    used = b_avg.any(axis=0)  # the Welch bins of those octaves
    rho = valid_lateral_coherence(np.array([np.interp(nu, n, r) for r in measured]), spacings, offsets)
    if not used.any():
        return rho
    b_avg = b_avg[:, used] / b_avg.sum(axis=1, keepdims=True)
    ks = kernel[used] * spectrum[None, :]
    tot = ks.sum(axis=1)
    a_op = b_avg @ (ks / np.where(tot > 0, tot, 1.0)[:, None])  # rows sum to 1
    col = a_op.sum(axis=0)
    live = col > 1e-6 * col.max()  # frequencies that reach those bins (the others are left as they start)
    a_op = a_op[:, live] / col[None, live]  # SIRT: C A^T R, R = I
    y = measured[:, used] @ b_avg.T
    nt = offsets.size
    fixed = ks[:, ~live] @ lateral_correlation_matrices(rho[:, ~live], spacings, offsets).reshape(-1, nt * nt)
    for _ in range(iterations):
        r = lateral_correlation_matrices(rho[:, live], spacings, offsets).reshape(-1, nt * nt)
        c = (ks[:, live] @ r + fixed).reshape(-1, nt, nt)
        dg = np.sqrt(np.maximum(np.einsum("kii->ki", c), 1e-300))
        c /= dg[:, :, None] * dg[:, None, :]
        err = y - single_segment_coherence_expectation(c, spacings, offsets) @ b_avg.T
        rho[:, live] = valid_lateral_coherence(rho[:, live] + err @ a_op, spacings, offsets)
    return rho


class GridCoherence:
    """Callable ``rho(n, b)`` from a coherence tabulated on a frequency grid for the measured
    spacings: linear in n (held beyond the grid) and in b (rho = 1 at b = 0, held beyond the
    widest spacing)."""

    def __init__(self, nu, spacings, table):
        self.nu, self.spacings, self.table = np.asarray(nu, float), np.asarray(spacings, float), np.asarray(table, float)

    def __call__(self, n, b):
        b = abs(float(b))
        n = np.asarray(n, float)
        if b == 0.0:
            return np.ones_like(n)
        sp = np.concatenate(([0.0], self.spacings))
        rows = np.vstack((np.ones(self.nu.size), self.table))
        if b >= sp[-1]:
            at_b = rows[-1]
        else:
            j = int(np.clip(np.searchsorted(sp, b) - 1, 0, sp.size - 2))
            t = (b - sp[j]) / (sp[j + 1] - sp[j])
            at_b = (1 - t) * rows[j] + t * rows[j + 1]
        return np.interp(n, self.nu, at_b)


def trend_cross_statistics(stats: RoadStatistics) -> RoadStatistics | None:
    """Statistics of the part of the measured PSD that neither the trend nor the residual
    carries: their cross term, as the second, Gaussian component of the stochastic part of a
    family with the measured trend (``None`` when it has no power).

    The Welch estimate is quadratic in the heights: for ``z = T + R`` (trend, residual),
    ``W(z) = W(T) + W(R) + 2 Re C(T, R)``, C the cross-spectrum of the two records (the
    segments' windowed spectra, :func:`~.statistics.segment_psd`). T and R are two filterings
    of the same heights, coherent where the trend's low-pass is neither 0 nor 1, and inside a
    Welch segment that holds a step or a ramp corner the smooth trend and the sharp residual
    are coherent too: on the Horstwalde track 2 Re C is 40 % of W(z) in the 0.2 cycles/m octave
    and 23 % in the 0.4 one. A residual synthesised independently of the (deterministic) trend
    has no such term, so the family ``T + R'`` carries ``W(T) + E W(R')`` only. The missing
    power ``2 Re C = W(z) - W(T) - W(R)`` is a difference of deterministic quantities, all
    estimated by the same estimator (no difference of estimates of independent records): it
    is synthesised as an independent Gaussian field with this PSD (its positive part, inside
    the fitted band; below the band it would be a cancellation of the trend's power) and the
    road's measured coherence and section envelope, because it lives where the trend's ramps
    and the residual's corners meet, not at the residual's corners only. The residual keeps
    its own statistics (PSD, marginal, coherence, envelope)."""
    res = stats.residual
    if res is None or stats.trend is None:
        raise ValueError("the statistics carry no trend")
    nper = int(round(stats.segment_length / stats.du))
    w_t = segment_psd(stats.trend, stats.du, nper)
    if w_t.shape != stats.psd.shape or res.psd.shape != stats.psd.shape:
        raise ValueError("the trend, the residual and the road must share the Welch frequencies")
    lo, hi = stats.band
    tol = 1e-9 * float(stats.n[-1])
    inside = (stats.n >= lo - tol) & (stats.n <= hi + tol)
    cross = np.where(inside, stats.psd - w_t - res.psd, 0.0)
    if not np.any(cross > 0):
        return None
    # the table needs positive values (the deconvolution keeps zeros at zero)
    psd = np.maximum(cross, 1e-12 * float(np.max(cross)))
    return replace(stats, name=f"{stats.name}-trend-residual-cross", psd=psd, trend=None, residual=None)


def make_like(stats: RoadStatistics, spec: LikeSpec, seed) -> RegularGridRoad:
    """A realisation statistically equivalent to ``stats`` (module docstring); deterministic in
    ``(stats, spec, seed)`` (int or SeedSequence)."""
    ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    s_rough, s_topo, s_cross = ss.spawn(3)  # the first two as without the cross term's stream
    if spec.trend not in ("measured", "none"):
        raise ValueError(f"trend must be 'measured' or 'none', got {spec.trend!r}")
    whole = stats
    if spec.trend == "measured" and stats.residual is not None and stats.trend is not None:
        stats = stats.residual  # synthesise the stochastic residual; the cross term and the measured trend are added below
    length = float(spec.length or stats.length)
    du = float(spec.du or stats.du)
    offsets = stats.offsets if spec.offsets is None else np.atleast_1d(np.asarray(spec.offsets, float))
    if offsets.size < 2:
        if offsets.size == 1:  # a single measured track: a 2 m wide road that carries it
            offsets = np.array([offsets[0] - 1.0, offsets[0] + 1.0]) if spec.offsets is None else offsets
        if offsets.size < 2:
            raise ValueError("a grid road needs at least 2 track lines")
    if not (length > 0 and du > 0):
        raise ValueError("length and du must be positive")
    n_lo = float(spec.n_min if spec.n_min is not None else stats.n[0])
    n_hi = float(spec.n_max if spec.n_max is not None else stats.n[-1])
    if not 0 < n_lo < n_hi:
        raise ValueError(f"n_min {n_lo} must be positive and below n_max {n_hi}")
    if spec.coherence == "measured":
        if stats.spacings.size == 0:
            raise ValueError("the measurement has one track: no measured coherence (use LC or HC)")
        coh, lc = TabulatedCoherence(stats.spacings, stats.band_centres, stats.coherence_bands), 0.0
    elif spec.coherence in COHERENCE_PRESETS:
        coh, lc = COHERENCE_PRESETS[spec.coherence]["coherence"], COHERENCE_PRESETS[spec.coherence]["correlation_length"]
    else:
        raise ValueError(f"coherence must be 'measured', 'LC' or 'HC', got {spec.coherence!r}")
    if spec.method not in ("iaaft", "translation"):
        raise ValueError(f"method must be 'iaaft' or 'translation', got {spec.method!r}")
    if spec.sections not in ("measured", "stationary"):
        raise ValueError(f"sections must be 'measured' or 'stationary', got {spec.sections!r}")
    with_sections = spec.sections == "measured" and stats.envelope is not None
    if spec.marginal not in ("measured", "gaussian"):
        raise ValueError(f"marginal must be 'measured' or 'gaussian', got {spec.marginal!r}")
    target = stats.psd
    deconvolve = spec.deconvolve and abs(du - stats.du) <= 1e-9 * stats.du
    if with_sections and not deconvolve:
        # Welch's average over overlapping Hann-windowed segments weights the stretches of a
        # non-stationary record unequally (the rough middle of the 2 in course counts more than
        # its flat ends: +16 % in variance); the synthesis keeps the spectral shape and gives
        # the field the measured variance, so that its own Welch estimate is biased alike.
        var_psd = float(np.trapezoid(stats.psd, stats.n))
        if var_psd > 0:
            target = stats.psd * (stats.rms**2 / var_psd)
    # the target on the synthesis grid: the spectrum whose expected Welch estimate (with the
    # measurement's window and, with sections, its envelope) is the measured one
    ns = int(math.ceil(length / du - 1e-9)) + 1
    m = fft_period(ns, du, n_lo)
    nper = max(16, int(round(stats.segment_length / stats.du)))
    if (spec.method == "iaaft" and (ns - 1) * du * n_lo >= 1.0 - 1e-9 and (deconvolve or ns - 1 < m)
            and (ns - 1) * du >= PERIOD_SEGMENTS * stats.segment_length - 1e-9):
        # one period = the road: the realisation is the whole periodic sample (its marginal and
        # periodogram are the amplitude-adjusted ones, not those of a cut), on the
        # measurement's own frequency grid k / L when the road is as long as the measurement.
        # Not for a road of a few Welch segments: a segment would then see a periodic record
        # (no end jump, no trend to remove) unlike the measured one
        m = ns - 1
    nu = np.arange(m // 2 + 1) * (1.0 / (m * du))
    if deconvolve:
        s_nu, kern, memo = _deconvolved_target(stats, nu[1:], nper, du, with_sections)
        psd = TargetPsd(table=(nu[1:], np.maximum(s_nu, 1e-300)), steps=True)
        if spec.coherence == "measured":
            # the measured coherence as the expected estimate of the same Welch window
            if "coherence" not in memo:
                rho_m = stats.coherence
                n_eff = segment_power_count(stats.n, nu[1:], s_nu, nper, du, memo.get("envelope"),
                                            int(round(stats.length / du)) + 1)
                if n_eff is not None:  # the mean of the ratio estimates, not the ratio of the means (first order)
                    rho_m = estimator_coherence_target(stats.coherence, stats.spacings, stats.offsets, n_eff)
                    memo["coherence"] = deconvolve_coherence(stats.n, rho_m, nu[1:], s_nu, kern)
                else:  # one periodogram: a valid coherence whose single-segment estimates have the measured octave means
                    memo["coherence"] = single_segment_coherence_target(stats.n, rho_m, stats.spacings, stats.offsets,
                                                                        nu[1:], s_nu, kern, stats.band)
            coh = GridCoherence(nu[1:], stats.spacings, memo["coherence"])
    else:
        psd = TargetPsd(table=(stats.n, target), steps=True)
        memo = {}
    envelope = memo.get("envelope") if deconvolve and with_sections else None  # calibrated for the estimator
    marginal = None
    if spec.marginal == "measured":
        q = stats.quantile_stationary if with_sections else stats.quantile
        if with_sections and spec.method == "iaaft":
            key = (hashlib.sha256(np.concatenate((stats.p, q, stats.envelope, [] if envelope is None else envelope))
                                  .tobytes()).hexdigest(), stats.skewness, stats.kurtosis, stats.length, length, du)
            if key not in _MIXTURE_CACHE:
                if len(_MIXTURE_CACHE) > 8:
                    _MIXTURE_CACHE.clear()
                _MIXTURE_CACHE[key] = mixture_corrected_quantiles(stats.p, q, stats, length, du, envelope)
            q = _MIXTURE_CACHE[key]
        marginal = EmpiricalMarginal(stats.p, q)
    z = synthesize_tracks(length, du, psd, offsets, np.random.default_rng(s_rough), coherence_model=coh,
                          correlation_length=lc, n_min=n_lo, n_max=n_hi, marginal=marginal,
                          spectral_iterations=SPECTRAL_ITERATIONS,
                          amplitude_adjust=IAAFT_ITERATIONS if spec.method == "iaaft" else 0,
                          fft_length=m).T.copy()
    s = np.arange(z.shape[0]) * du
    if with_sections:
        z *= envelope_at(stats, s, envelope)[:, None]
    if spec.lead_in > 0:
        ramp = np.clip((s - spec.lead_in) / spec.lead_in, 0.0, 1.0)
        z *= (0.5 - 0.5 * np.cos(np.pi * ramp))[:, None]
    if stats is not whole:
        cross = trend_cross_statistics(whole)
        if cross is not None:  # the trend-residual cross term: an independent Gaussian component
            part = make_like(cross, replace(spec, length=length, du=du, offsets=offsets, marginal="gaussian", trend="none",
                                            topography=TopographySpec()), s_cross)
            z += np.asarray(part.z)[:, np.argsort(np.argsort(offsets))]
        z += trend_at(whole, s, offsets)
    topo = spec.topography
    x = y = zr = None
    if topo.elevation_std > 0 or topo.curvature_std > 0 or topo.heading != 0:
        half = 0.5 * float(offsets[-1] - offsets[0])
        x, y, zr = centreline(length, du, topo, half, s_topo)
        x, y, zr = x[: z.shape[0]], y[: z.shape[0]], zr[: z.shape[0]]
    order = np.argsort(offsets)
    return RegularGridRoad(z[:, order], 0.0, du, offsets[order], x=x, y=y, z_ref=zr, friction=spec.friction,
                           options=GridOptions(interpolation=spec.interpolation), name=f"like-{whole.name}")


__all__ = ["EmpiricalMarginal", "TabulatedCoherence", "LikeSpec", "make_like", "section_envelope_like", "envelope_at", "trend_at",
           "mixture_corrected_quantiles", "deconvolve_coherence", "lateral_correlation_matrices", "GridCoherence", "welch_kernel", "deconvolve_welch",
           "section_kernel", "calibrate_envelope_for_estimator", "trend_cross_statistics",
           "segment_power_count", "coherence_ratio_bias", "estimator_coherence_target",
           "single_segment_coherence_expectation", "pair_average", "valid_lateral_coherence",
           "single_segment_coherence_target"]
