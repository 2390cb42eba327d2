"""Per-run digests: what the report reads of a run, computed once from the run's results.

A run's time histories are the bulk of a study (512 runs x 10 channels x 30 001 samples is
1.2 GB) and the report needs only a few numbers of each: per-run scalars, window scalars for the
time-resolved sensitivity, rainflow cycles of the fatigue channels and the run at screen
resolution. The run worker computes them from the block it has just written
(:func:`compute_digest`) and stores them next to the run's done record
(``runs/<id>/digest.bin``, written atomically) with the checksum of that block; the report reads
the digests instead of the store (:func:`load_digests`) and computes the digest of any run that
lacks a current one from its chunk (an older study, a digest written with other settings). So
the report's numbers are the same whether the digests come from the workers or not, and a
digest is only used for the block it was computed from.

Contents, per channel ``c`` of a run with ``n`` samples:

* ``scalars`` (c, 8): :data:`METRICS` of the whole history (:func:`reduce_time`'s definitions,
  one compiled pass: min, max, peak, range and last exactly its values, the means, rms and
  standard deviation to rounding);
* ``finite`` (c,): every sample finite;
* ``bmin``/``bmax`` (c, B): each of the ``B`` = :data:`BUCKETS` screen buckets' min and max
  (the buckets of :func:`stochveh.figspec.minmax_decimate`; absent when ``n <= 2 B``: then the
  samples below are the whole history);
* ``samples`` (c, S): the history at the ``S = min(n, 2 B)`` samples :func:`sample_index`
  picks (ensemble mean, standard deviation and percentiles over time are computed there);
* ``windows`` (c, W, 8): the :data:`METRICS` of each window of the time-resolved sensitivity;
* ``cycles/<channel>``: rainflow ``range``, ``mean``, ``count`` of each fatigue channel (the
  channel's own units: with a constant load-to-stress factor f the stress cycles are these
  scaled by f, which is exact for rainflow).

The spec (:func:`digest_spec`) is everything the digest depends on besides the block (bucket
count, windows, fatigue channels, residue treatment); its hash is stored in the file, and a
digest with another hash is recomputed.
"""

from __future__ import annotations

import hashlib
import json
import os
import struct
from pathlib import Path

import numpy as np

#: format of ``digest.bin``; bump it when the contents change
DIGEST_VERSION = 1
#: screen buckets per run (the report's channel figures: 250 min/max pairs per run)
BUCKETS = 250
#: per-run scalars (:func:`stochveh.analysis.reliability.reduce_time`)
METRICS = ("peak", "max", "min", "mean", "rms", "std", "range", "last")
DIGEST_FILE = "digest.bin"
_MAGIC = b"SVDIGEST"


# --------------------------------------------------------------------------------------------
# what the report analyses (shared with analysis/sections so that both pick the same)
# --------------------------------------------------------------------------------------------


def pick_channels(known: list[str], n_time: int, cfg: dict, sub: dict, need_history: bool = False,
                  src="[analysis]") -> list[str]:
    """The channels an analysis section uses: ``sub``'s or ``cfg``'s ``channels`` when given,
    else the study's channels (none without time histories when ``need_history``), at most
    ``max_channels`` (default 4). Unknown names raise :class:`SpecError`."""
    from ..errors import SpecError

    want = sub.get("channels", cfg.get("channels"))
    if want is not None:
        if isinstance(want, str):
            want = [want]
        for c in want:
            if c not in known:
                raise SpecError(src, "channels", f"channels of the study ({', '.join(known)})", c)
        return list(want)
    names = list(known)
    if need_history and n_time <= 2:
        names = []
    return names[: int(cfg.get("max_channels", 4))]


def window_edges(t: np.ndarray, window: float | None = None, n_windows: int = 20) -> np.ndarray:
    """Edges of the time-resolved sensitivity's windows: ``window`` seconds long (the last one
    ends at the last sample), or ``n_windows`` equal windows over the record."""
    from ..errors import SpecError

    t = np.asarray(t, dtype=float)
    if window is not None:
        if not window > 0:
            raise SpecError("<analysis>", "window", "a positive window length [s]", window)
        edges = np.arange(t[0], t[-1] + window * 0.5, window)
        if edges[-1] < t[-1]:
            edges = np.append(edges, t[-1])
        return edges
    if n_windows < 1:
        raise SpecError("<analysis>", "n_windows", "at least one window", n_windows)
    return np.linspace(t[0], t[-1], n_windows + 1)


def window_samples(t: np.ndarray, edges: np.ndarray) -> list[np.ndarray | slice]:
    """The samples of each window of ``edges``: [lo, hi) and the last one closed, [lo, hi]
    (a slice when the window is contiguous). A window without a sample raises SpecError."""
    from ..errors import SpecError

    tv = np.asarray(t)
    out: list[np.ndarray | slice] = []
    ordered = tv.size < 2 or bool(np.all(tv[1:] >= tv[:-1]))
    for w in range(edges.size - 1):
        lo, hi = edges[w], edges[w + 1]
        t1 = hi if w == edges.size - 2 else hi - 1e-12 * max(1.0, abs(hi))
        if ordered:  # the samples lo <= t <= t1 of a sorted axis: one stretch, found by bisection
            a, b = int(np.searchsorted(tv, lo, "left")), int(np.searchsorted(tv, t1, "right"))
            if b <= a:
                raise SpecError("<analysis>", "time", "a window containing at least one sample", (lo, t1))
            out.append(slice(a, b))
            continue
        tm = (tv >= lo) & (tv <= t1)
        if not tm.any():
            raise SpecError("<analysis>", "time", "a window containing at least one sample", (lo, t1))
        on = np.flatnonzero(tm)
        out.append(slice(int(on[0]), int(on[-1]) + 1) if on[-1] - on[0] + 1 == on.size else on)
    return out


def bucket_edges(n: int, buckets: int = BUCKETS) -> np.ndarray | None:
    """Sample edges of the screen buckets (:func:`stochveh.figspec.minmax_decimate`), None when
    the history is short enough to be drawn whole (``n <= 2 buckets``)."""
    if n <= 2 * buckets:
        return None
    return np.linspace(0, n, buckets + 1).astype(int)


def sample_index(n: int, buckets: int = BUCKETS) -> np.ndarray:
    """The samples at which the ensemble mean, standard deviation and percentiles over time are
    computed: every sample of a history of at most ``2 buckets`` samples, else ``2 buckets``
    samples evenly spread over the record (first and last included)."""
    if n <= 2 * buckets:
        return np.arange(n)
    return np.unique(np.linspace(0, n - 1, 2 * buckets).round().astype(np.int64))


def digest_spec(manifest: dict, channel_names: list[str], t: np.ndarray, default_channels=None) -> dict:
    """What a digest depends on besides the run's block: the bucket count, the sensitivity
    windows, the fatigue channels and the residue treatment, from the study's ``[analysis]``
    (and the template's default analysis channels, as the report picks them)."""
    from ..errors import SpecError

    cfg = dict(manifest.get("analysis") or {})
    if "channels" not in cfg and default_channels:
        picked = [c for c in default_channels if c in channel_names]
        if picked:
            cfg["channels"] = picked
    n = int(np.asarray(t).size)
    spec: dict = {"version": DIGEST_VERSION, "buckets": BUCKETS, "n_time": n, "metrics": list(METRICS),
                  "channels": list(channel_names), "windows": None, "fatigue": None}
    sen = cfg.get("sensitivity") if isinstance(cfg.get("sensitivity"), dict) else {}
    if sen.get("time_resolved", True) and n > 20:
        try:
            edges = window_edges(t, sen.get("window"), int(sen.get("n_windows", 20)))
            window_samples(t, edges)
            spec["windows"] = [float(e) for e in edges]
        except (SpecError, TypeError, ValueError):
            spec["windows"] = None  # the report says what is wrong with them
    fat = cfg.get("fatigue") if isinstance(cfg.get("fatigue"), dict) else {}
    if fat.get("enabled", True) and n > 2:
        try:
            names = pick_channels(list(channel_names), n, cfg, fat, need_history=True)
        except SpecError:
            names = []
        spec["fatigue"] = {"channels": names, "repeating": bool(fat.get("repeating", False))}
    return spec


def template_analysis_channels(manifest: dict, tpl=None):
    """The template's default analysis channels: what study.json records (``template_hooks``),
    else what the template says (``tpl``, or the study's template looked up; None when it cannot
    be loaded here). The run workers' digests and the report pick channels with it."""
    hooks = manifest.get("template_hooks")
    if isinstance(hooks, dict):
        return hooks.get("analysis_channels")
    if tpl is None:
        try:  # an older study.json
            from ..vehicles.base import get_template

            tpl = get_template(manifest["template"])
        except Exception:  # noqa: BLE001 - a template that cannot be loaded here has no defaults
            return None
    return getattr(tpl, "analysis_channels", lambda _p: None)(None)


def spec_hash(spec: dict) -> str:
    return hashlib.sha256(json.dumps(spec, sort_keys=True).encode()).hexdigest()[:32]


# --------------------------------------------------------------------------------------------
# computing
# --------------------------------------------------------------------------------------------


def _reduce(x: np.ndarray, axis: int = -1) -> np.ndarray:
    """Every metric of :data:`METRICS` along ``axis`` (last axis of the result), the formulas of
    :func:`stochveh.analysis.reliability.reduce_time`."""
    from .reliability import reduce_time

    with np.errstate(all="ignore"):
        return np.stack([reduce_time(x, m, axis=axis) for m in METRICS], axis=-1)


_KERNEL = None


def _segments_kernel(x, part, edges, stats, bmin, bmax):  # pragma: no cover - compiled
    """Two passes over each row of ``x`` for the whole row and each segment of the partition
    ``part`` (segment s is [part[s], part[s + 1]); they cover the row): the :data:`METRICS` into
    ``stats[row, 0]`` (whole row) and ``stats[row, 1 + s]`` (peak, max, min, mean, rms, std
    (population: the mean first, then the squared deviations), range, last; NaN for a row with
    a non-finite value), and each bucket [edges[b], edges[b + 1])'s min and max into
    ``bmin``/``bmax`` (when ``edges`` has more than one entry) in the first pass."""
    c, n = x.shape
    ns = part.size - 1
    nb = edges.size - 1
    mean_s = np.empty(ns)
    for k in range(c):
        finite = True
        q = 0  # current bucket
        bl = x[k, 0]
        bh = x[k, 0]
        tot = 0.0
        totq = 0.0
        for s in range(ns):
            a, b = part[s], part[s + 1]
            mn = x[k, a]
            mx = x[k, a]
            sm = 0.0
            sq = 0.0
            for i in range(a, b):
                v = x[k, i]
                if not (v - v == 0.0):
                    finite = False
                if v < mn:
                    mn = v
                if v > mx:
                    mx = v
                sm += v
                sq += v * v
                if nb > 0:
                    if i == edges[q + 1]:
                        bmin[k, q] = bl
                        bmax[k, q] = bh
                        q += 1
                        bl = v
                        bh = v
                    if v < bl or v != v:
                        bl = v
                    if v > bh or v != v:
                        bh = v
            m = b - a
            mean_s[s] = sm / m
            stats[k, 1 + s, 1] = mx
            stats[k, 1 + s, 2] = mn
            stats[k, 1 + s, 3] = sm / m
            stats[k, 1 + s, 4] = np.sqrt(sq / m)
            stats[k, 1 + s, 7] = x[k, b - 1]
            tot += sm
            totq += sq
        if nb > 0:
            bmin[k, nb - 1] = bl
            bmax[k, nb - 1] = bh
        mn = stats[k, 1, 2]
        mx = stats[k, 1, 1]
        for s in range(1, ns):
            mn = min(mn, stats[k, 1 + s, 2])
            mx = max(mx, stats[k, 1 + s, 1])
        mean = tot / n
        dv = 0.0
        for s in range(ns):
            dvs = 0.0
            for i in range(part[s], part[s + 1]):
                d = x[k, i] - mean_s[s]
                dvs += d * d
                e = x[k, i] - mean
                dv += e * e
            stats[k, 1 + s, 5] = np.sqrt(dvs / (part[s + 1] - part[s]))
        stats[k, 0, 1] = mx
        stats[k, 0, 2] = mn
        stats[k, 0, 3] = mean
        stats[k, 0, 4] = np.sqrt(totq / n)
        stats[k, 0, 5] = np.sqrt(dv / n)
        stats[k, 0, 7] = x[k, n - 1]
        for s in range(ns + 1):
            stats[k, s, 0] = max(abs(stats[k, s, 1]), abs(stats[k, s, 2]))
            stats[k, s, 6] = stats[k, s, 1] - stats[k, s, 2]
            if not finite:
                for j in range(8):
                    stats[k, s, j] = np.nan


def _kernel():
    """:func:`_segments_kernel` compiled by numba (``@njit(cache=True)``) on the first digest."""
    global _KERNEL
    if _KERNEL is None:
        from numba import njit

        _KERNEL = njit(cache=True)(_segments_kernel)
    return _KERNEL


def compute_digest(block: np.ndarray, t: np.ndarray, spec: dict) -> dict[str, np.ndarray]:
    """The digest of one run's ``block`` (channel, time) under ``spec`` (module docstring).

    For a history longer than ``2 buckets`` samples the scalars and window scalars come from one
    compiled pass per segment (sums in sample order: they agree with numpy's pairwise sums of
    :func:`~stochveh.analysis.reliability.reduce_time` to rounding, about 1e-15 relative; min,
    max, peak, range and last exactly); a shorter one gets reduce_time's own values."""
    from .rainflow import rainflow_cycles

    x = np.ascontiguousarray(block, dtype=np.float64)
    c, n = x.shape
    edges = bucket_edges(n, spec["buckets"])
    wins = window_samples(t, np.asarray(spec["windows"], dtype=float)) if spec.get("windows") else []
    part = [0, n] if not wins else [w.start for w in wins] + [wins[-1].stop] if all(isinstance(w, slice) for w in wins) else None
    if part is not None and wins and (part[0] != 0 or part[-1] != n
                                      or any(w.stop != v.start for w, v in zip(wins[:-1], wins[1:]))):
        part = None  # windows that do not partition the record
    if n > 2 * spec["buckets"] and part is not None:  # long histories: compiled
        e = np.zeros(1, dtype=np.int64) if edges is None else edges.astype(np.int64)
        ns = len(part) - 1
        stats = np.empty((c, ns + 1, len(METRICS)))
        nb = max(e.size - 1, 0)
        bmin, bmax = np.empty((c, nb)), np.empty((c, nb))
        _kernel()(x, np.asarray(part, dtype=np.int64), e, stats, bmin, bmax)
        out: dict[str, np.ndarray] = {"finite": np.isfinite(x).all(axis=1), "scalars": stats[:, 0].copy()}
        if edges is not None:
            out["bmin"], out["bmax"] = bmin, bmax
        if wins:
            out["windows"] = stats[:, 1:].copy()
    else:  # short histories (no numba import for a one-value python study), or a window that is not
        # one stretch of samples: numpy, reduce_time's own values
        out = {"finite": np.isfinite(x).all(axis=1), "scalars": _reduce(x, axis=1)}
        if edges is not None:
            out["bmin"] = np.minimum.reduceat(x, edges[:-1], axis=-1)
            out["bmax"] = np.maximum.reduceat(x, edges[:-1], axis=-1)
        if wins:
            out["windows"] = np.stack([_reduce(x[:, w], axis=1) for w in wins], axis=1)
    out["samples"] = x[:, sample_index(n, spec["buckets"])]
    fat = spec.get("fatigue") or {}
    for ch in fat.get("channels", []):
        k = spec["channels"].index(ch)
        if not out["finite"][k]:
            continue
        cyc = rainflow_cycles(x[k], repeating=fat.get("repeating", False))
        out[f"cycles/{ch}"] = np.stack([cyc.range, cyc.mean, cyc.count])
    return out


# --------------------------------------------------------------------------------------------
# the file: magic, header length, JSON header, then the arrays' bytes (float64 / bool)
# --------------------------------------------------------------------------------------------


def encode(digest: dict[str, np.ndarray], checksum: str, spec_key: str) -> bytes:
    arrays, parts, off = {}, [], 0
    for name, a in digest.items():
        a = np.ascontiguousarray(a)
        arrays[name] = [a.dtype.str, list(a.shape), off]
        parts.append(a.tobytes())
        off += a.nbytes
    head = json.dumps({"checksum": checksum, "spec": spec_key, "arrays": arrays}, separators=(",", ":")).encode()
    return _MAGIC + struct.pack("<Q", len(head)) + head + b"".join(parts)


def decode(raw: bytes) -> tuple[dict, dict[str, np.ndarray]]:
    """(header, arrays) of a digest file; ValueError when it is not one or is cut short."""
    if bytes(raw[:8]) != _MAGIC or len(raw) < 16:
        raise ValueError("not a stochveh digest")
    (hl,) = struct.unpack("<Q", raw[8:16])
    head = json.loads(bytes(raw[16:16 + hl]))
    base = 16 + hl
    out = {}
    for name, (dt, shape, off) in head["arrays"].items():
        dtype = np.dtype(dt)
        count = int(np.prod(shape)) if shape else 1
        if base + off + count * dtype.itemsize > len(raw):
            raise ValueError("digest cut short")
        out[name] = np.frombuffer(raw, dtype=dtype, count=count, offset=base + off).reshape(shape)
    return head, out


def digest_path(study_dir: Path, index: int) -> Path:
    from ..results.store import done_record_path

    return done_record_path(Path(study_dir), index).with_name(DIGEST_FILE)


def write_digest(study_dir: Path, index: int, digest: dict, checksum: str, spec_key: str) -> None:
    from ..folder import atomic_write

    atomic_write(digest_path(study_dir, index), encode(digest, checksum, spec_key), fsync=False)


def _read(path: Path, buffer: list | None):
    """The file's bytes; with ``buffer`` (a list holding one bytearray, replaced by a larger one
    when a file does not fit), read into it and returned as a view: reading 512 digests into one
    buffer touches no fresh memory per file (on this VM each fresh page costs a fault: about 1 s
    of system time for the 512-run study's 150 MB)."""
    if buffer is None:
        return path.read_bytes()
    with open(path, "rb") as fh:
        size = os.fstat(fh.fileno()).st_size
        if not buffer or size > len(buffer[0]):
            buffer[:] = [bytearray(size + size // 4)]
        n = fh.readinto(memoryview(buffer[0])[:size])
    return memoryview(buffer[0])[:n]


def read_digest(study_dir: Path, index: int, checksum: str, spec_key: str, spec: dict | None = None,
                buffer: list | None = None) -> dict[str, np.ndarray] | None:
    """Run ``index``'s digest when it was computed from the block with ``checksum`` under the
    spec ``spec_key`` (and, given ``spec``, holds the arrays it prescribes); None otherwise
    (missing, unreadable, stale, malformed). With ``buffer`` the arrays are views into it, valid
    until the next read into the same buffer."""
    try:
        head, arrays = decode(_read(digest_path(study_dir, index), buffer))
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return None
    if not isinstance(head, dict) or head.get("checksum") != checksum or head.get("spec") != spec_key:
        return None
    if spec is not None and not _well_formed(arrays, spec):
        return None
    return arrays


def _well_formed(a: dict, spec: dict) -> bool:
    c, n, nb = len(spec["channels"]), spec["n_time"], spec["buckets"]
    want = {"finite": ((c,), "b"), "scalars": ((c, len(METRICS)), "f"), "samples": ((c, sample_index(n, nb).size), "f")}
    if bucket_edges(n, nb) is not None:
        want["bmin"] = want["bmax"] = ((c, nb), "f")
    if spec.get("windows"):
        want["windows"] = ((c, len(spec["windows"]) - 1, len(METRICS)), "f")
    for name, (shape, kind) in want.items():
        v = a.get(name)
        if v is None or v.shape != shape or v.dtype.kind != kind:
            return False
    for ch in (spec.get("fatigue") or {}).get("channels", []):
        v = a.get(f"cycles/{ch}")
        k = spec["channels"].index(ch) if ch in spec["channels"] else -1
        if v is None and k >= 0 and a["finite"][k]:
            return False
        if v is not None and (v.ndim != 2 or v.shape[0] != 3 or v.dtype.kind != "f"):
            return False
    return True


def run_digest(study_dir: Path, index: int, block: np.ndarray, checksum: str, manifest: dict, t: np.ndarray,
               default_channels=None) -> None:
    """The worker's step after writing a run: its digest, written next to its done record. A
    digest is a cache: when it cannot be computed or written the report computes it instead."""
    names = [c["name"] for c in manifest.get("channels", [])]
    if len(names) != block.shape[0]:
        return
    spec = digest_spec(manifest, names, t, default_channels)
    try:
        write_digest(study_dir, index, compute_digest(block, t, spec), checksum, spec_hash(spec))
    except (OSError, ValueError):
        pass


# --------------------------------------------------------------------------------------------
# the report's side: every run's digest, stacked
# --------------------------------------------------------------------------------------------


class Digests:
    """Digests of a study's runs, stacked over runs (NaN / False for runs without one).

    ``scalars`` (run, channel, metric), ``finite`` (run, channel), ``bmin``/``bmax`` (run,
    channel, bucket) or None, ``samples`` (run, channel, sample), ``windows`` (run, channel,
    window, metric) or None, ``cycles[channel][run]`` (3, k) arrays or None; each run's
    digest is copied in by :meth:`add`."""

    def __init__(self, spec: dict, t: np.ndarray, n_runs: int):
        self.spec = spec
        names = spec["channels"]
        n = int(np.asarray(t).size)
        self.channels = list(names)
        c = len(names)
        si = sample_index(n, spec["buckets"])
        edges = bucket_edges(n, spec["buckets"])
        self.scalars = np.full((n_runs, c, len(METRICS)), np.nan)
        self.finite = np.zeros((n_runs, c), dtype=bool)
        self.samples = np.full((n_runs, c, si.size), np.nan)
        self.bmin = self.bmax = None
        if edges is not None:
            self.bmin = np.full((n_runs, c, spec["buckets"]), np.nan)
            self.bmax = np.full((n_runs, c, spec["buckets"]), np.nan)
        wins = spec.get("windows")
        self.edges = None if not wins else np.asarray(wins, dtype=float)
        self.windows = None if not wins else np.full((n_runs, c, len(wins) - 1, len(METRICS)), np.nan)
        fat = spec.get("fatigue") or {}
        self.repeating = bool(fat.get("repeating", False))
        self.cycles: dict[str, list] = {ch: [None] * n_runs for ch in fat.get("channels", [])}

    def add(self, i: int, d: dict) -> None:
        """Run ``i``'s digest, copied in (so the file's buffer can go: a report of 512 runs reads
        about 150 MB of digests and keeps only what it uses)."""
        self.scalars[i] = d["scalars"]
        self.finite[i] = d["finite"]
        self.samples[i] = d["samples"]
        if self.bmin is not None:
            self.bmin[i], self.bmax[i] = d["bmin"], d["bmax"]
        if self.windows is not None:
            self.windows[i] = d["windows"]
        for ch in self.cycles:
            c = d.get(f"cycles/{ch}")
            self.cycles[ch][i] = None if c is None else np.array(c)


def load_digests(study_dir: Path | str, ds, default_channels=None, write_missing: bool = True) -> Digests:
    """Every done run's digest (:class:`Digests`); the digest of a done run that has no current
    one is computed from its chunk (verified) and, with ``write_missing``, stored for next time.
    ``ds`` is the study's Dataset (:func:`stochveh.results.store.open_study`, lazy or not): its
    status, checksums and time axis."""
    from ..folder import read_manifest
    from ..results.store import run_checksums

    study_dir = Path(study_dir)
    manifest = read_manifest(study_dir)
    names = [c["name"] for c in manifest.get("channels", [])]
    t = np.asarray(ds["time"].values, dtype=float)
    spec = digest_spec(manifest, names, t, default_channels)
    key = spec_hash(spec)
    status = np.asarray(ds["status"].values)
    sums = run_checksums(study_dir)
    out = Digests(spec, t, int(ds.sizes["run"]))
    missing = []
    buffer: list = []
    for i in np.flatnonzero(status == "done"):
        i = int(i)
        ck = sums.get(i)
        d = read_digest(study_dir, i, ck, key, spec, buffer) if ck else None
        if d is None:
            missing.append(i)
        else:
            out.add(i, d)
    if missing:
        from ..results.store import read_blocks

        blocks, bad = read_blocks(study_dir, {i: sums.get(i) for i in missing})
        for i, why in bad.items():  # damaged since it was verified: out of every statistic, and said so
            ds["status"].values[i] = "damaged"
            ds["error"].values[i] = f"{why}; `stochveh resume` runs it again"
        for i, block in blocks.items():
            d = compute_digest(block, t, spec)
            out.add(i, d)
            if write_missing:
                try:
                    write_digest(study_dir, i, d, sums[i], key)
                except OSError:
                    write_missing = False  # a read-only folder: computed again next time
    return out


def install(ds, dg: Digests) -> None:
    """Inside :func:`~stochveh.analysis.reliability.cached_analysis`: give the analysis the
    runs' scalars, finite flags, window scalars and rainflow cycles from the digests, so that
    nothing reads the channels' histories (the values are those the analysis would compute)."""
    from .reliability import memo_put

    memo_put(ds, ("digests",), None, dg)
    for k, ch in enumerate(dg.channels):
        if ch not in ds.variables:
            continue
        memo_put(ds, ("finite", ch), ch, dg.finite[:, k].copy())
        for j, m in enumerate(METRICS):
            memo_put(ds, ("metric", ch, m), ch, dg.scalars[:, k, j].copy())
        if dg.windows is not None:
            memo_put(ds, ("windows", ch, tuple(float(e) for e in dg.edges)), ch, dg.windows[:, k])
        if ch in dg.cycles:
            memo_put(ds, ("cycles", ch, dg.repeating), ch, dg.cycles[ch])


def screen_view(ds, channel: str, rows: np.ndarray, percentiles=(5.0, 95.0), shown: np.ndarray | None = None,
                digests: Digests | None = None) -> dict:
    """A channel's ensemble at screen resolution over the runs at positions ``rows``:

    * ``t_runs``, ``runs`` -- the runs at positions ``shown`` (default ``rows``), each bucket's
      min and max (:func:`stochveh.figspec.minmax_decimate` with :data:`BUCKETS` buckets);
    * ``t_band``, ``lo``, ``hi`` -- the min-max envelope over the runs, per bucket its lowest
      and highest value (:func:`stochveh.figspec.minmax_band`: the band drawn holds every run);
    * ``t_stats``, ``mean``, ``std`` (ddof = 1; 0 for one run), ``p<q>`` -- ensemble
      statistics over the runs at the :func:`sample_index` samples (2 per bucket);
    * ``n_runs``.

    From the runs' digests when given (or installed on ``ds``), else from the histories; the
    values are the same either way."""
    from .reliability import memo_get
    from .stats import percentiles_of_sorted

    rows = np.asarray(rows, dtype=np.intp)
    shown = rows if shown is None else np.asarray(shown, dtype=np.intp)
    t = np.asarray(ds["time"].values, dtype=float)
    n = t.size
    n_all = int(ds.sizes["run"])
    dg = digests if digests is not None else memo_get(ds, ("digests",))
    t_s = t[sample_index(n)]
    edges = bucket_edges(n)
    t_b = None if edges is None else 0.5 * (t[edges[:-1]] + t[np.minimum(edges[1:], n) - 1])
    if dg is not None and channel in dg.channels and dg.spec["buckets"] == BUCKETS and dg.spec["n_time"] == n:
        k = dg.channels.index(channel)
        smp = dg.samples[:, k]  # (run, sample)
        bmin = None if dg.bmin is None else dg.bmin[:, k]
        bmax = None if dg.bmax is None else dg.bmax[:, k]
    else:  # from the histories: the same arrays for the runs asked for
        need = np.union1d(rows, shown)
        xs = np.asarray(np.asarray(ds[channel].transpose("run", "time").values)[need], dtype=np.float64)
        smp = np.full((n_all, t_s.size), np.nan)
        smp[need] = xs[:, sample_index(n)]
        bmin = bmax = None
        if edges is not None:
            bmin = np.full((n_all, BUCKETS), np.nan)
            bmax = np.full((n_all, BUCKETS), np.nan)
            bmin[need] = np.minimum.reduceat(xs, edges[:-1], axis=-1)
            bmax[need] = np.maximum.reduceat(xs, edges[:-1], axis=-1)
    out: dict = {"n_runs": int(rows.size), "t_stats": t_s}
    sr = smp[rows]
    if bmin is None:  # a short history: the samples are the whole history, drawn as it is
        out["t_runs"] = out["t_band"] = t_s
        out["runs"] = smp[shown]
        lo, hi = (sr.min(axis=0), sr.max(axis=0)) if rows.size else (np.full(t_s.size, np.nan),) * 2
    else:
        out["t_runs"] = np.repeat(t_b, 2)
        out["runs"] = np.stack([bmin[shown], bmax[shown]], axis=-1).reshape(shown.size, -1)
        out["t_band"] = t_b
        lo, hi = (bmin[rows].min(axis=0), bmax[rows].max(axis=0)) if rows.size else (np.full(BUCKETS, np.nan),) * 2
    out["lo"], out["hi"] = lo, hi
    if rows.size:
        out["mean"] = sr.mean(axis=0)
        out["std"] = sr.std(axis=0, ddof=1) if rows.size > 1 else np.zeros(sr.shape[1])
        qs = percentiles_of_sorted(np.sort(sr, axis=0), [float(q) for q in percentiles]) if len(percentiles) else []
    else:
        nan = np.full(t_s.size, np.nan)
        out["mean"], out["std"] = nan, nan
        qs = [nan for _ in percentiles]
    for q, v in zip(percentiles, qs):
        out[f"p{q:g}".replace(".", "_")] = v
    return out
