"""Statistics of a measured road that a synthesis can reproduce, and their files.

:func:`road_statistics` estimates, from the long sections (tracks) of a grid road:

Displacement PSD (per track and averaged)
    Welch's method, Hann window, 50 % overlap, each track detrended
    (:func:`~stochveh.terrain.road.psd.clean_profile`), one-sided G_d(n) [m^3] over n [cycles/m].
    The averaged PSD is the mean over tracks (the estimator :func:`~.psd.welch_psd` uses).

Transverse coherence for every track spacing
    With the windowed segment spectra X_j(n) of track j (same segments for all tracks),
    the co-spectrum of tracks a spacing b = k dv apart is averaged over every pair with that
    spacing and every segment, and normalised by the mean auto-spectrum:
    ``rho_k(n) = Re <X_j X*_{j+k}> / <|X_j|^2>``. This is the real (coincident) coherence the
    synthesis uses (``S_jl = G_d rho``, :mod:`.synthesis`), not the magnitude-squared
    coherence. The sums over pairs are one FFT along the lateral axis (Wiener-Khinchin),
    so a 341-track Belgian-block patch costs what a few tracks do. On a non-uniform lateral
    axis each distinct spacing is averaged directly. ``rho`` is also given averaged over
    1/3-octave bands (the form the synthesis interpolates: the raw estimate at the Welch
    resolution carries the estimator's scatter).

Marginal distribution
    Mean, rms, skewness and (non-excess) kurtosis of the pooled detrended heights, and the
    empirical quantile function Q(p) at ``quantiles`` probability levels p_i = (i - 0.5) / N of
    the sorted sample (Hazen plotting positions), standardised to zero mean and unit variance.
    A second quantile function is taken of the heights divided by the envelope a(s)
    ("stationarised"): the marginal of the stationary field whose envelope gives the measured
    non-stationarity, which is what a synthesis with sections must use (a mixture of sections
    with different rms alone adds kurtosis); it is taken where a(s) >= 0.05 only (a quiet
    stretch, such as a flat lead-in, would otherwise put an atom at zero into it).

Stationarity
    The road is cut into sections of ``section_length`` (the last one takes the remainder when
    it is at least half a section, otherwise it joins the previous one). Per section: rms of
    the detrended heights (pooled over tracks), and the PSD level ``L_k`` = the mean ratio of
    the section's Welch PSD to the averaged PSD over the 1/3-octave bands both resolve, and
    G_d(n0) of the section = L_k G_d(n0) of the whole road; the coefficient of variation of
    rms_k says how non-stationary the road is. The amplitude envelope a(s) that a synthesis
    imposes is the moving rms over ``envelope_window`` (Hann weights; default a quarter of a
    section) relative to the road's rms (:func:`local_rms_envelope`): finer than the sections,
    so that a change of roughness inside a section (a flat lead-in ending mid-section) is
    followed, not averaged; but the window must stay long against the bump spacing, or the
    division by a(s) would take the bumps' non-Gaussianity out of the stationarised field.
    The exported envelope is that moving rms calibrated per section (:func:`calibrate_envelope`:
    its mean square over every section is the section's measured one, which takes out the
    moving rms's leak into quiet sections); the stationarised quantities use the moving rms.

Trend (optional, ``trend_cutoff``)
    A deterministic large-wavelength part of every track (:func:`trend_of`) and the statistics
    of the residual heights - trend (``residual``, a RoadStatistics of its own).

Files (:func:`export_statistics`, read back by :func:`load_statistics`)
    ``psd.csv`` (n, mean, stationary, one column per track), ``coherence.csv`` (n, then one column per
    spacing), ``coherence_bands.csv`` (1/3-octave centre, one column per spacing),
    ``marginal.csv`` (p, quantile, quantile_stationary; standardised), ``envelope.csv`` (s, a),
    ``sections.csv``
    (start, end, rms, psd_level, gd_n0), with a trend ``trend.csv`` (s, one column per track)
    and the folder ``residual/`` (the same files for the residual), ``statistics.json`` (every scalar, the offsets and
    spacings, units, the source file and its SHA-256, the format version).
"""

from __future__ import annotations

import csv
import hashlib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ...errors import SpecError
from ...folder import atomic_write
from . import iso8608
from .grid import RegularGridRoad
from .psd import clean_profile, fit_iso8608

#: bump when the files change meaning
STATISTICS_FORMAT = 1
STATISTICS_FILE = "statistics.json"
#: envelope level below which a stretch counts as quiet (not used for the stationarised marginal)
ACTIVE_ENVELOPE = 0.05


@dataclass
class RoadStatistics:
    """What :func:`road_statistics` estimates (SI; see the module docstring)."""

    name: str
    source: str  # file the statistics were taken from ("" when unknown)
    source_sha256: str
    length: float  # [m]
    du: float  # [m] sampling step along the road
    offsets: np.ndarray  # lateral positions of the tracks [m]
    n: np.ndarray  # PSD frequencies [cycles/m]
    psd: np.ndarray  # averaged PSD [m^3]
    psd_tracks: np.ndarray  # (n_tracks, n) [m^3]
    spacings: np.ndarray  # track spacings [m] (> 0)
    coherence: np.ndarray  # (n_spacings, n) real coherence [-]
    band_centres: np.ndarray  # 1/3-octave centres [cycles/m]
    coherence_bands: np.ndarray  # (n_spacings, n_bands)
    mean: float
    rms: float  # [m]
    skewness: float
    kurtosis: float
    p: np.ndarray  # probability levels of the quantile function
    quantile: np.ndarray  # standardised quantiles of the pooled heights
    quantile_stationary: np.ndarray  # standardised quantiles of heights / envelope
    section_bounds: np.ndarray  # (n_sections + 1,) stations [m] from the start of the road
    section_rms: np.ndarray  # [m]
    section_level: np.ndarray  # PSD level relative to the whole road [-]
    gd_n0: float  # ISO 8608 fit of the averaged PSD [m^3]
    waviness: float
    road_class: str
    band: tuple[float, float]  # fitted band [cycles/m]
    segment_length: float  # Welch segment [m]
    envelope: np.ndarray = field(repr=False, default=None)  # a(s) at the stations k du [-]
    psd_stationary: np.ndarray = field(repr=False, default=None)  # PSD of the stationarised field [m^3]
    extra: dict = field(default_factory=dict)
    trend: np.ndarray | None = field(repr=False, default=None)  # (n_tracks, n_stations) deterministic part [m]
    residual: "RoadStatistics | None" = field(repr=False, default=None)  # statistics of heights - trend

    @property
    def stationarity_cov(self) -> float:
        """Coefficient of variation of the section rms levels."""
        return float(np.std(self.section_rms) / np.mean(self.section_rms))

    def summary(self) -> dict:
        return {
            "name": self.name, "source": self.source, "length": self.length, "du": self.du,
            "tracks": int(self.offsets.size), "road_class": self.road_class, "gd_n0": self.gd_n0,
            "waviness": self.waviness, "band": list(self.band), "mean": self.mean, "rms": self.rms,
            "skewness": self.skewness, "kurtosis": self.kurtosis, "sections": int(self.section_rms.size),
            "section_length": float(self.section_bounds[1] - self.section_bounds[0]),
            "section_rms_cov": self.stationarity_cov,
        }


# ---------------------------------------------------------------------------------------------
# Estimation
# ---------------------------------------------------------------------------------------------
def _sha256(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _moments(x: np.ndarray) -> tuple[float, float, float, float]:
    m = float(x.mean())
    c = x - m
    m2 = float(np.mean(c * c))
    if m2 <= 0:
        return m, 0.0, 0.0, 3.0
    return m, math.sqrt(m2), float(np.mean(c**3) / m2**1.5), float(np.mean(c**4) / m2**2)


def _segment_spectra(profiles: np.ndarray, nper: int):
    """Windowed segment spectra X (n_seg, n_tracks, n_freq) with Welch's scaling:
    ``mean |X|^2`` is the one-sided density (:func:`scipy.signal.welch`, Hann, 50 % overlap)."""
    from scipy.signal import get_window

    step = max(nper // 2, 1)
    ns = profiles.shape[1]
    starts = list(range(0, ns - nper + 1, step)) or [0]
    win = get_window("hann", nper)
    scale = 1.0 / np.sum(win**2)  # density scaling, fs = 1 (per sample)
    segs = np.stack([profiles[:, s:s + nper] for s in starts])  # (S, N, nper)
    segs = segs - segs.mean(axis=2, keepdims=True)
    x = np.fft.rfft(segs * win, axis=2) * math.sqrt(scale)
    return x


def segment_psd(profiles: np.ndarray, du: float, nper: int) -> np.ndarray:
    """The averaged one-sided Welch PSD [m^3] of ``profiles`` (n_tracks, n_stations), as
    :func:`road_statistics` estimates it (Hann segments of ``nper`` samples, 50 % overlap, each
    segment's mean removed; no detrend here), at the frequencies ``rfftfreq(nper, du)[1:]``.
    The estimate is a quadratic form of the heights, so for a split ``z = T + R`` it is
    ``segment_psd(T) + segment_psd(R)`` plus twice the real cross-spectrum of T and R."""
    x = _segment_spectra(np.atleast_2d(np.asarray(profiles, float)), int(nper))
    g = 2.0 * float(du) * np.mean(np.abs(x) ** 2, axis=(0, 1))
    if int(nper) % 2 == 0:
        g[-1] *= 0.5
    return g[1:]


def _coherence(x: np.ndarray, offsets: np.ndarray):
    """(spacings, rho (n_spacings, n_freq), mean auto-spectrum) from segment spectra ``x``."""
    n_tr = offsets.size
    auto = np.mean(np.abs(x) ** 2, axis=(0, 1))
    dv = np.diff(offsets)
    uniform = n_tr > 1 and np.allclose(dv, dv[0], rtol=1e-6, atol=1e-9)
    if n_tr < 2:
        return np.zeros(0), np.zeros((0, auto.size)), auto
    if uniform:
        # sum_j X_{j+k} X*_j for every lag k: autocorrelation along the lateral axis
        f = np.fft.fft(x, n=2 * n_tr, axis=1)
        r = np.fft.ifft(np.abs(f) ** 2, axis=1)[:, 1:n_tr, :].real  # lags 1..N-1
        counts = (n_tr - np.arange(1, n_tr))[:, None]
        cross = r.mean(axis=0) / counts
        spacings = np.arange(1, n_tr) * float(dv[0])
    else:
        d = np.round(np.abs(offsets[:, None] - offsets[None, :]), 9)
        spacings = np.unique(d[d > 0])
        cross = np.empty((spacings.size, auto.size))
        for i, b in enumerate(spacings):
            jj, ll = np.nonzero(np.triu(d == b))
            cross[i] = np.mean((x[:, jj, :] * np.conj(x[:, ll, :])).real, axis=(0, 1))
    with np.errstate(invalid="ignore", divide="ignore"):
        rho = np.where(auto > 0, cross / auto, 0.0)
    return spacings, rho, auto


def third_octave_bands(n: np.ndarray, n_lo: float, n_hi: float) -> tuple[np.ndarray, np.ndarray]:
    """(centres, band index of every n or -1) for 1/3-octave bands centred at n0 2^(k/3)."""
    k = np.floor(3 * np.log2(np.where(n > 0, n, 1e-300) / iso8608.N0) + 0.5).astype(int)
    inside = (n >= n_lo) & (n <= n_hi) & (n > 0)
    ks = np.unique(k[inside])
    idx = np.full(n.shape, -1)
    for i, kk in enumerate(ks):
        idx[inside & (k == kk)] = i
    return iso8608.N0 * 2.0 ** (ks / 3.0), idx


def band_average(values: np.ndarray, idx: np.ndarray, n_bands: int) -> np.ndarray:
    """Mean of ``values`` (..., n) over each band of ``idx`` (-1: outside)."""
    out = np.empty(values.shape[:-1] + (n_bands,))
    for b in range(n_bands):
        out[..., b] = values[..., idx == b].mean(axis=-1)
    return out


def _sections(length: float, section_length: float) -> np.ndarray:
    n_sec = max(1, int(length // section_length))
    if length - n_sec * section_length >= 0.5 * section_length:
        n_sec += 1
    bounds = np.minimum(np.arange(n_sec + 1) * section_length, length)
    bounds[-1] = length
    return bounds


def local_rms_envelope(profiles: np.ndarray, du: float, window: float) -> np.ndarray:
    """Moving rms of the heights (mean square over tracks, Hann weights over ``window`` [m])
    relative to the road's mean square: a(s), floored at 1e-3."""
    from scipy.signal import fftconvolve, get_window

    ms = np.mean(profiles**2, axis=0)
    nw = max(3, int(round(window / du)) | 1)
    w = get_window("hann", nw + 2)[1:-1]
    w /= w.sum()
    local = fftconvolve(np.pad(ms, nw // 2, mode="reflect"), w, mode="valid")[: ms.size]
    return np.maximum(np.sqrt(np.clip(local, 0.0, None) / ms.mean()), 1e-3)


def calibrate_envelope(env: np.ndarray, profiles: np.ndarray, du: float, bounds: np.ndarray,
                       transition: float, iterations: int = 30) -> np.ndarray:
    """The envelope ``env`` times a per-section factor c_k (blended with a raised cosine over
    ``transition`` [m] centred on each section boundary, :func:`~.synthesis.section_envelope`),
    so that the envelope's mean square over every section is the section's measured mean
    square relative to the road's: ``mean_k (a c)^2 = rms_k^2 / <z^2>`` (rms_k about the
    section mean of each track, as :func:`road_statistics` gives it). A moving rms smears a
    sharp change of roughness over half its window into the quiet side; the factors take that
    leak out section by section. Fixed-point iterations ``c_k <- c_k sqrt(T_k / mean_k (a c)^2)``
    (exact without blending; the blends couple neighbours weakly). Floored at 1e-3 like ``env``."""
    from .synthesis import section_envelope

    s = np.arange(env.size) * du
    ms_road = float(np.mean(profiles**2))
    if not ms_road > 0:
        return env
    masks, target = [], []
    for a, b in zip(bounds[:-1], bounds[1:]):
        sel = (s >= a - 1e-9) & (s <= b + 1e-9)
        chunk = profiles[:, sel]
        masks.append(sel)
        target.append(float(np.mean((chunk - chunk.mean(axis=1, keepdims=True)) ** 2)) / ms_road)
    target = np.array(target)
    c = np.ones(target.size)
    lengths = np.diff(bounds)
    for _ in range(iterations):
        a = env * section_envelope(s, lengths, c**2, 1.0, transition)
        cur = np.array([np.mean(a[sel] ** 2) for sel in masks])
        c = np.where(cur > 0, c * np.sqrt(target / np.where(cur > 0, cur, 1.0)), c)
    return np.maximum(env * section_envelope(s, lengths, c**2, 1.0, transition), 1e-3)


def _quantiles(x: np.ndarray, m: int) -> tuple[np.ndarray, np.ndarray]:
    xs = np.sort((x - x.mean()) / x.std())
    n = xs.size
    p_all = (np.arange(1, n + 1) - 0.5) / n
    if n <= m:
        return p_all, xs
    # keep both extremes exactly; levels uniform in the normal score so the tails keep detail
    from scipy.stats import norm

    z = np.linspace(norm.ppf(p_all[0]), norm.ppf(p_all[-1]), m)
    p = norm.cdf(z)
    p[0], p[-1] = p_all[0], p_all[-1]
    return p, np.interp(p, p_all, xs)


def trend_of(profiles: np.ndarray, du: float, cutoff: float) -> np.ndarray:
    """Deterministic large-wavelength part of each track: the zero-phase Gaussian low-pass
    ``H(n) = exp(-2 pi^2 sigma^2 n^2)`` with ``sigma = sqrt(ln 2) / (2 pi n_c)`` (half power,
    H^2 = 1/2, at the cutoff n_c [cycles/m]; no ringing at steps; edges held)."""
    from scipy.ndimage import gaussian_filter1d

    if not cutoff > 0:
        raise ValueError(f"the trend cutoff must be a positive spatial frequency, got {cutoff}")
    sigma = math.sqrt(math.log(2.0)) / (2.0 * math.pi * cutoff)
    return gaussian_filter1d(profiles, sigma / du, axis=1, mode="nearest", truncate=6.0)


def road_statistics(road: RegularGridRoad, *, offsets=None, segment_length: float | None = None,
                    section_length: float | None = None, envelope_window: float | None = None,
                    quantiles: int = 1001, band: tuple[float, float] = (0.011, 2.83),
                    source: str | Path | None = None, trend_cutoff: float | None = None) -> RoadStatistics:
    """Estimate the statistics of ``road`` (module docstring).

    ``offsets`` [m]: lateral positions of the tracks (default: every long section of the grid);
    ``segment_length`` [m]: Welch segment (default as :func:`~.analyze.analyze_road`: the road
    length, or a quarter of it for roads over 80 m); ``section_length`` [m]: stationarity
    sections (default: a tenth of the length); ``envelope_window`` [m]: width of the moving rms
    that gives the envelope a(s) (default: a quarter of a section). ``trend_cutoff`` [cycles/m]:
    split each track into a deterministic trend (:func:`trend_of`, wavelengths longer than
    about 1 / trend_cutoff: a test track's ramps, grades) and a stochastic residual, whose
    statistics are estimated alike and kept in ``residual`` (the fields of the result stay
    those of the whole heights).
    """
    v = np.asarray(road.v, float) if offsets is None else np.atleast_1d(np.asarray(offsets, float))
    if v.size < 1:
        raise ValueError("no track to analyse")
    ds = float(road.du)
    s = np.arange(road.nu) * ds
    if road.nu < 16:
        raise ValueError(f"a road of {road.nu} cross sections is too short to estimate a spectrum (>= 16)")
    profiles = np.array([clean_profile(road.along(s, off), ds, spike_threshold=0.0, detrend=True) for off in v])
    length = float(road.length)
    seg = float(segment_length or min(length, max(20.0, length / 4)))
    if not seg > 0:
        raise ValueError("the Welch segment length must be positive")
    nper = max(16, min(int(round(seg / ds)), profiles.shape[1]))
    x = _segment_spectra(profiles, nper)
    n = np.fft.rfftfreq(nper, ds)
    psd_tracks = 2.0 * ds * np.mean(np.abs(x) ** 2, axis=0)  # one-sided density [m^3]
    psd_tracks[:, 0] *= 0.5
    if nper % 2 == 0:
        psd_tracks[:, -1] *= 0.5
    spacings, rho, _ = _coherence(x, v)
    n, psd_tracks, rho = n[1:], psd_tracks[:, 1:], rho[:, 1:]
    psd = psd_tracks.mean(axis=0)
    lo = max(band[0], 4.0 / (nper * ds))
    hi = min(band[1], 0.25 / ds)
    if hi <= lo * 2 ** (1 / 3):
        lo, hi = float(n[0]), float(n[-1])
    fit = fit_iso8608(n, psd, band=(lo, hi))
    centres, idx = third_octave_bands(n, float(n[0]), float(n[-1]))
    rho_b = band_average(rho, idx, centres.size) if spacings.size else np.zeros((0, centres.size))
    # sections and their PSD levels
    sec_len = float(section_length or max(length / 10.0, 4 * ds))
    if not sec_len > 0:
        raise ValueError("the section length must be positive")
    bounds = _sections(length, sec_len)
    sec_rms, sec_level = [], []
    for a, b in zip(bounds[:-1], bounds[1:]):
        sel = (s >= a - 1e-9) & (s <= b + 1e-9)
        chunk = profiles[:, sel]
        sec_rms.append(float(np.sqrt(np.mean((chunk - chunk.mean(axis=1, keepdims=True)) ** 2))))
        npc = max(8, min(nper, chunk.shape[1]))
        xc = _segment_spectra(chunk, npc)
        nc = np.fft.rfftfreq(npc, ds)[1:]
        gc = 2.0 * ds * np.mean(np.abs(xc) ** 2, axis=(0, 1))[1:]
        common_lo, common_hi = max(nc[0], n[0]), min(nc[-1], n[-1])
        cb, ci = third_octave_bands(nc, common_lo, common_hi)
        ref = np.interp(np.log(nc), np.log(n), psd)
        if cb.size:
            ratio = band_average(gc / ref, ci, cb.size)
            sec_level.append(float(np.mean(ratio)))
        else:
            sec_level.append(float(np.mean(gc) / np.mean(ref)))
    sec_rms = np.array(sec_rms)
    mean, rms, skew, kurt = _moments(profiles.ravel())
    window = float(envelope_window if envelope_window is not None else 0.25 * sec_len)
    if not window > 0:
        raise ValueError("the envelope window must be positive")
    env_moving = local_rms_envelope(profiles, ds, window)
    env = calibrate_envelope(env_moving, profiles, ds, bounds, 0.5 * window)
    p, q = _quantiles(profiles.ravel(), quantiles)
    # stationarised sample: where the road carries roughness (a quiet stretch, a >= 5 % of the
    # road rms only, would add an atom at zero that no stationary field has)
    active = env_moving >= ACTIVE_ENVELOPE
    _, q_st = _quantiles((profiles[:, active] / env_moving[None, active]).ravel(), quantiles)
    # PSD of the stationary field (heights / envelope on the active stretches, scaled to the
    # road's rms): the target of a synthesis that multiplies by the envelope again
    stat = np.where(active[None, :], profiles / env_moving[None, :], 0.0)
    xs = _segment_spectra(stat, nper)
    psd_st = 2.0 * ds * np.mean(np.abs(xs) ** 2, axis=(0, 1))[1:] / max(float(active.mean()), 1e-12)
    src = str(source) if source else ""
    trend = residual = None
    if trend_cutoff:
        trend = trend_of(profiles, ds, float(trend_cutoff))
        rest = RegularGridRoad((profiles - trend).T.copy() if v.size > 1 else np.repeat((profiles - trend).T, 2, axis=1),
                               0.0, ds, v if v.size > 1 else np.array([v[0], v[0] + 1.0]), name=f"{road.name or 'road'}-residual")
        residual = road_statistics(rest, offsets=v, segment_length=nper * ds, section_length=sec_len,
                                   envelope_window=window, quantiles=quantiles, band=band)
    return RoadStatistics(
        name=road.name or (Path(src).stem if src else "road"), source=src,
        source_sha256=_sha256(source) if source and Path(source).is_file() else "",
        length=length, du=ds, offsets=v, n=n, psd=psd, psd_tracks=psd_tracks, spacings=spacings, coherence=rho,
        band_centres=centres, coherence_bands=rho_b, mean=mean, rms=rms, skewness=skew, kurtosis=kurt, p=p,
        quantile=q, quantile_stationary=q_st, section_bounds=bounds, section_rms=sec_rms,
        section_level=np.array(sec_level), gd_n0=fit.gd_n0, waviness=fit.waviness, road_class=fit.road_class,
        band=fit.band, segment_length=nper * ds, envelope=env, psd_stationary=psd_st,
        extra={"envelope_window": window, **({"trend_cutoff": float(trend_cutoff)} if trend_cutoff else {})},
        trend=trend, residual=residual)


# ---------------------------------------------------------------------------------------------
# Files
# ---------------------------------------------------------------------------------------------
def _csv_text(header: list[str], columns: list[np.ndarray], comment: str) -> str:
    import io

    buf = io.StringIO()
    buf.write(f"# {comment}\n")
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for row in zip(*columns):
        w.writerow([repr(float(v)) for v in row])
    return buf.getvalue()


def _fmt_m(b: float) -> str:
    return f"{b:.6g}"


def export_statistics(stats: RoadStatistics, folder: str | Path) -> list[Path]:
    """Write the statistics files (module docstring) to ``folder``; returns their paths."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    out = []

    def put(name: str, text: str):
        p = folder / name
        atomic_write(p, text, fsync=False)
        out.append(p)

    put("psd.csv", _csv_text(["n_cycles_per_m", "psd_mean_m3", "psd_stationary_m3"] + [f"psd_v{_fmt_m(o)}_m3" for o in stats.offsets],
                             [stats.n, stats.psd, stats.psd_stationary, *stats.psd_tracks],
                             f"displacement PSD G_d(n) of {stats.name} (Welch, Hann, 50 % overlap, "
                             f"segment {stats.segment_length:.6g} m); psd_stationary: of the heights / envelope, scaled to the road rms; "
                             "one column per track at lateral offset v [m]"))
    put("coherence.csv", _csv_text(["n_cycles_per_m"] + [f"rho_b{_fmt_m(b)}_m" for b in stats.spacings],
                                   [stats.n, *stats.coherence],
                                   "real (coincident) coherence Re<X_j X*_l>/<|X|^2> of tracks b [m] apart"))
    put("coherence_bands.csv", _csv_text(["band_centre_cycles_per_m"] + [f"rho_b{_fmt_m(b)}_m" for b in stats.spacings],
                                         [stats.band_centres, *stats.coherence_bands],
                                         "the coherence averaged over 1/3-octave bands"))
    put("marginal.csv", _csv_text(["p", "quantile", "quantile_stationary"], [stats.p, stats.quantile, stats.quantile_stationary],
                                  f"standardised empirical quantile function (mean {stats.mean:.6g} m, rms {stats.rms:.6g} m); "
                                  "quantile_stationary: of the heights divided by the section envelope"))
    b = stats.section_bounds
    put("sections.csv", _csv_text(["start_m", "end_m", "rms_m", "psd_level", "gd_n0_m3"],
                                  [b[:-1], b[1:], stats.section_rms, stats.section_level, stats.section_level * stats.gd_n0],
                                  "stationarity check: rms and PSD level per section (level = mean ratio to the whole-road PSD)"))
    st = np.arange(stats.envelope.size) * stats.du
    put("envelope.csv", _csv_text(["s_m", "envelope"], [st, stats.envelope],
                                  f"amplitude envelope a(s): moving rms over {stats.extra.get('envelope_window', 0.0):.6g} m / road rms"))
    files = ["psd.csv", "coherence.csv", "coherence_bands.csv", "marginal.csv", "sections.csv", "envelope.csv"]
    trend_meta = {}
    if stats.trend is not None and stats.residual is not None:
        put("trend.csv", _csv_text(["s_m"] + [f"trend_v{_fmt_m(o)}_m" for o in stats.offsets], [st, *stats.trend],
                                   f"deterministic trend of each track: Gaussian low-pass, half power at "
                                   f"{stats.extra.get('trend_cutoff', 0.0):.6g} cycles/m; residual/: the statistics of heights - trend"))
        out.extend(export_statistics(stats.residual, folder / "residual"))
        files.append("trend.csv")
        trend_meta = {"trend_cutoff": float(stats.extra.get("trend_cutoff", 0.0)), "residual": "residual"}
    meta = {
        "format": "stochveh road statistics", "version": STATISTICS_FORMAT, "units": "SI (m, cycles/m, m^3)",
        "source_sha256": stats.source_sha256, "offsets": [float(o) for o in stats.offsets],
        "spacings": [float(x) for x in stats.spacings], "segment_length": stats.segment_length,
        "envelope_window": stats.extra.get("envelope_window", 0.0), **stats.summary(), **trend_meta,
        "files": files,
    }
    put(STATISTICS_FILE, json.dumps(meta, indent=1) + "\n")
    return out


def _read_csv(path: Path) -> tuple[list[str], np.ndarray]:
    if not path.is_file():
        raise SpecError(path, "", "a file written by 'stochveh road analyze --export'", "missing")
    rows = [r for r in csv.reader(line for line in path.read_text().splitlines() if not line.startswith("#"))]
    if len(rows) < 2:
        raise SpecError(path, "", "a header and at least one row")
    try:
        data = np.array([[float(v) for v in r] for r in rows[1:]])
    except ValueError as exc:
        raise SpecError(path, "", "numbers", str(exc)) from None
    if data.ndim != 2 or data.shape[1] != len(rows[0]) or not np.all(np.isfinite(data)):
        raise SpecError(path, "", f"{len(rows[0])} finite numbers per row")
    return rows[0], data


def load_statistics(source: str | Path, **kwargs) -> RoadStatistics:
    """Statistics from an exported folder (or its ``statistics.json``), or estimated from a road
    file (.crg/.rdf/profile) with ``kwargs`` of :func:`road_statistics`."""
    path = Path(source)
    if path.is_file() and path.name == STATISTICS_FILE:
        path = path.parent
    if path.is_dir():
        meta_path = path / STATISTICS_FILE
        if not meta_path.is_file():
            raise SpecError(path, STATISTICS_FILE, "a folder written by 'stochveh road analyze --export'", "missing")
        try:
            meta = json.loads(meta_path.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise SpecError(meta_path, "", "JSON", str(exc)) from None
        if not isinstance(meta, dict) or meta.get("format") != "stochveh road statistics":
            raise SpecError(meta_path, "format", "'stochveh road statistics'", meta.get("format") if isinstance(meta, dict) else meta)
        if meta.get("version") != STATISTICS_FORMAT:
            raise SpecError(meta_path, "version", str(STATISTICS_FORMAT), meta.get("version"))
        try:
            _, psd = _read_csv(path / "psd.csv")
            _, coh = _read_csv(path / "coherence.csv")
            _, cohb = _read_csv(path / "coherence_bands.csv")
            _, marg = _read_csv(path / "marginal.csv")
            _, sec = _read_csv(path / "sections.csv")
            _, env = _read_csv(path / "envelope.csv")
            offsets = np.array(meta["offsets"], float)
            spacings = np.array(meta["spacings"], float)
            if psd.shape[1] != 3 + offsets.size or coh.shape[1] != 1 + spacings.size:
                raise SpecError(path, "psd.csv/coherence.csv", "one column per track / spacing of statistics.json")
            trend = residual = None
            extra = {"envelope_window": float(meta.get("envelope_window", 0.0))}
            if meta.get("residual"):
                _, tr = _read_csv(path / "trend.csv")
                if tr.shape[1] != 1 + offsets.size or tr.shape[0] != env.shape[0]:
                    raise SpecError(path / "trend.csv", "", "one column per track and one row per envelope station")
                trend = tr[:, 1:].T.copy()
                residual = load_statistics(path / str(meta["residual"]))
                extra["trend_cutoff"] = float(meta["trend_cutoff"])
            return RoadStatistics(
                name=meta["name"], source=meta["source"], source_sha256=meta.get("source_sha256", ""),
                length=float(meta["length"]), du=float(meta["du"]), offsets=offsets, n=psd[:, 0], psd=psd[:, 1],
                psd_tracks=psd[:, 3:].T.copy(), psd_stationary=psd[:, 2], spacings=spacings, coherence=coh[:, 1:].T.copy(),
                band_centres=cohb[:, 0], coherence_bands=cohb[:, 1:].T.copy(), mean=float(meta["mean"]),
                rms=float(meta["rms"]), skewness=float(meta["skewness"]), kurtosis=float(meta["kurtosis"]),
                p=marg[:, 0], quantile=marg[:, 1], quantile_stationary=marg[:, 2],
                section_bounds=np.concatenate((sec[:1, 0], sec[:, 1])), section_rms=sec[:, 2], section_level=sec[:, 3],
                gd_n0=float(meta["gd_n0"]), waviness=float(meta["waviness"]), road_class=str(meta["road_class"]),
                band=tuple(meta["band"]), segment_length=float(meta["segment_length"]), envelope=env[:, 1],
                extra=extra, trend=trend, residual=residual)
        except KeyError as exc:
            raise SpecError(meta_path, str(exc.args[0]), "a key written by 'stochveh road analyze --export'", "missing") from None
    if path.is_file():
        from .files import load_road

        return road_statistics(load_road(path, repair=True), source=path, **kwargs)
    raise SpecError(path, "", "a road file or a folder written by 'stochveh road analyze --export'", "not found")


def plot_statistics(stats: RoadStatistics, out_dir: str | Path, stem: str | None = None) -> list[Path]:
    """``<stem>_coherence.png`` (band coherence vs n for a few spacings), ``<stem>_marginal.png``
    (quantile function vs the normal) and ``<stem>_sections.png`` (section rms)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from scipy.stats import norm

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    stem = stem or stats.name
    paths = []

    def finish(fig, ax, name: str, xlabel: str, ylabel: str, title: str) -> None:
        """Labels, title and legend; the figure written to ``<stem>_<name>.png`` and closed."""
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.set_title(title)
        ax.legend(fontsize=8)
        fig.tight_layout()
        p = out_dir / f"{stem}_{name}.png"
        fig.savefig(p, dpi=120)
        plt.close(fig)
        paths.append(p)

    if stats.spacings.size:
        fig, ax = plt.subplots(figsize=(7, 4.5))
        pick = np.unique(np.linspace(0, stats.spacings.size - 1, min(6, stats.spacings.size)).round().astype(int))
        for i in pick:
            ax.semilogx(stats.band_centres, stats.coherence_bands[i], marker="o", ms=3, label=f"b = {stats.spacings[i]:.3g} m")
        ax.axhline(0.0, color="0.6", lw=0.6)
        finish(fig, ax, "coherence", "spatial frequency n [cycles/m]", "real coherence rho(n, b) [-]",
               f"{stem}: coherence between tracks b apart (1/3-octave bands)")
    fig, ax = plt.subplots(figsize=(6, 4.5))
    zp = norm.ppf(stats.p)
    ax.plot(zp, stats.quantile, "k", lw=1.2, label=f"measured (skew {stats.skewness:.2f}, kurt {stats.kurtosis:.2f})")
    ax.plot(zp, stats.quantile_stationary, "b--", lw=1.0, label="stationarised (heights / envelope)")
    ax.plot(zp, zp, color="0.6", lw=0.8, label="Gaussian")
    finish(fig, ax, "marginal", "standard normal quantile [-]", "standardised height quantile [-]",
           f"{stem}: marginal distribution")
    fig, ax = plt.subplots(figsize=(7, 3.5))
    b = stats.section_bounds
    ax.stairs(stats.section_rms * 1000.0, b, color="k", label="section rms")
    ax.axhline(stats.rms * 1000.0, color="r", ls="--", lw=0.8, label=f"whole road {stats.rms * 1000:.3g} mm")
    finish(fig, ax, "sections", "station s [m]", "rms height [mm]",
           f"{stem}: stationarity (cov of section rms {stats.stationarity_cov:.2f})")
    return paths


__all__ = ["RoadStatistics", "road_statistics", "export_statistics", "load_statistics", "plot_statistics",
           "local_rms_envelope", "calibrate_envelope", "trend_of", "segment_psd", "third_octave_bands", "band_average", "STATISTICS_FORMAT"]
