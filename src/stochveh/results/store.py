"""results.zarr: one chunk per run, written by the worker that ran it.

Layout (zarr v3, xarray-compatible dimension names):

* ``data``        float64 (run, channel, time), chunk (1, n_channel, n_time), fill NaN
* ``time``        float64 (time) [s]
* ``design``      float64 (run, factor): the values applied (multipliers or SI values; NaN
                  for non-numeric values, whose text is in design.csv)
* ``unit_design`` float64 (run, factor): the unit-hypercube points
* ``applied``     float64 (run, parameter): the SI value each factor's parameter path had in
                  the run (attrs ``parameters``, ``units``, ``factors``); NaN for non-scalar
                  or non-numeric values

Channel names/units and factor names live in the group attributes (and in ``study.json``).
A worker writes its whole run with one chunk write (zarr's local store writes a temporary file
and renames it, so a chunk is either absent or complete); the crc32 of the written block goes
to the catalog so that resume can detect a damaged chunk and run it again. The same checksum,
the run's scalars and wall time also go to ``runs/<id>/done.json`` (:func:`write_done_record`),
so that the catalog can be rebuilt from the folder alone (``stochveh repair``).

Readers never trust a chunk blindly: :func:`open_study` (and with it the report and the exports)
reads the store run by run and checks each done run's chunk against its checksum; a chunk that
is missing, torn or altered makes that run ``damaged`` (not done, named in ``error``) and the
other runs are unaffected. When ``catalog.sqlite`` is missing, empty or damaged, the runs'
status comes from ``done.json`` records instead (:func:`run_table`), without writing anything.

:func:`open_study` returns an ``xarray.Dataset`` with one variable per channel (lazily
indexed: a channel is read when used; :func:`load_channels` reads them all in one pass),
``status`` and ``error`` from the catalog, and the design labelled the way engineers query it:

* coordinates over ``run``: ``run_id``, ``population``, ``sample`` and one per grid key
  (``terrain.class``, ``scenario.speed``, ...). ``population`` and the grid keys are *indexed*,
  so ``ds.sel(population="degraded")`` works (one index at a time:
  ``ds.sel(population="degraded").sel({"terrain.class": "E"})``). A grid key given as
  quantities (``"17 mph"``) holds SI numbers (attrs ``units``) and its text as given in
  ``<key>_label``;
* ``design`` (run, factor): the value each design column had in the run, a *multiplier* of the
  nominal for ``kind = "multiply"`` factors (population scales included) and an SI value for
  ``kind = "absolute"`` ones; ``factor_kind`` (factor) says which. The same split as two
  unambiguous variables: ``multiplier`` (run, factor; NaN for absolute factors) and
  ``parameter_value`` (run, parameter): the SI value applied to each parameter path
  (coordinates ``parameter_factor``, ``parameter_units``);
* attrs ``group_columns``: the columns whose combinations are the study's groups
  (population x grid cell), used by every analysis.
"""

from __future__ import annotations

import json
import os
import zlib
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import StoreError

_ARRAYS: dict[tuple[str, int], Any] = {}

#: codec of the runs' chunks in new stores. Float64 histories barely compress (zstd saved 15 %);
#: what matters is the decoding speed, since every report and export reads every chunk. Blosc's
#: byte shuffle + LZ4 is smaller *and* 4-5 x faster to decode than the zstd of earlier stores
#: (docs/analysis.md, "Store codec"). Stores keep the codec they were made with (it is in
#: ``data/zarr.json``; :func:`chunk_codec` recognises it from a chunk for ``stochveh repair``).
DEFAULT_CODEC = "blosc-lz4"
CODECS = ("blosc-lz4", "zstd")


def data_compressors(codec: str = DEFAULT_CODEC):
    """The zarr compressors of the ``data`` array for ``codec`` (one of :data:`CODECS`)."""
    from zarr.codecs import BloscCodec, ZstdCodec

    if codec == "blosc-lz4":
        return [BloscCodec(cname="lz4", clevel=5, shuffle="shuffle", typesize=8)]
    if codec == "zstd":  # stores written before blosc-lz4 (zarr's default: zstd level 0)
        return [ZstdCodec(level=0, checksum=False)]
    raise StoreError(f"unknown store codec {codec!r} (one of {', '.join(CODECS)})")


def chunk_codec(store: Path) -> str | None:
    """The codec of an existing run chunk of ``store`` (``results.zarr``), read from the chunk's
    first bytes: a zstd frame starts with the magic number 0xFD2FB528, a Blosc buffer with its
    16-byte header (format version 2, compressed size = the file size); None when there is no
    chunk or it is neither (then :data:`DEFAULT_CODEC` applies)."""
    base = Path(store) / "data" / "c"
    if not base.is_dir():
        return None
    for run_dir in base.iterdir():
        chunk = run_dir / "0" / "0"
        try:
            with open(chunk, "rb") as fh:
                head = fh.read(16)
            size = chunk.stat().st_size
        except OSError:
            continue
        if head[:4] == b"\x28\xb5\x2f\xfd":
            return "zstd"
        if len(head) == 16 and head[0] == 2 and int.from_bytes(head[12:16], "little") == size:
            return "blosc-lz4"
    return None


def create_store(path: Path, n_runs: int, channels: list[dict], time: np.ndarray, factor_names: list[str],
                 design: np.ndarray, unit_design: np.ndarray, attrs: dict, applied: dict | None = None,
                 codec: str = DEFAULT_CODEC) -> None:
    """Create the store (coordinator, once). Existing stores are left untouched. ``codec``: the
    compression of the runs' chunks (:data:`CODECS`; :func:`data_compressors`)."""
    import zarr

    path = Path(path)
    if (path / "zarr.json").exists() and (path / "data").exists():
        return
    tmp = path.with_name(path.name + ".partial")
    if tmp.exists():
        import shutil

        shutil.rmtree(tmp)
    root = zarr.open_group(str(tmp), mode="w", zarr_format=3)
    n_ch, n_t = len(channels), int(time.size)
    data = root.create_array("data", shape=(n_runs, n_ch, n_t), chunks=(1, n_ch, n_t), dtype="float64",
                             fill_value=np.nan, dimension_names=("run", "channel", "time"), compressors=data_compressors(codec))
    del data
    t = root.create_array("time", shape=(n_t,), chunks=(max(n_t, 1),), dtype="float64", dimension_names=("time",))
    t[:] = time
    nf = len(factor_names)
    for name, arr in (("design", design), ("unit_design", unit_design)):
        a = root.create_array(name, shape=(n_runs, nf), chunks=(max(n_runs, 1), max(nf, 1)), dtype="float64",
                              fill_value=np.nan, dimension_names=("run", "factor"))
        if n_runs and nf:
            a[:] = arr
    if applied is not None and applied["values"].size:
        vals = np.asarray(applied["values"], dtype=float)
        a = root.create_array("applied", shape=vals.shape, chunks=(max(n_runs, 1), max(vals.shape[1], 1)), dtype="float64",
                              fill_value=np.nan, dimension_names=("run", "parameter"))
        a[:] = vals
        a.attrs.update({"parameters": applied["parameters"], "units": applied["units"], "factors": applied["factors"]})
    root.attrs.update({**attrs, "channels": channels, "factors": factor_names})
    os.replace(tmp, path)


def _data_array(path: Path):
    import zarr

    key = (str(path), os.getpid())
    arr = _ARRAYS.get(key)
    if arr is None:
        arr = zarr.open_array(str(Path(path) / "data"), mode="r+")
        _ARRAYS[key] = arr
    return arr


def safe_file_name(name: str) -> str:
    """``name`` (a channel name, a user's word) made a plain file name: only letters, digits, ``_``,
    ``-`` and inner dots, at most 80 characters; a changed name gets a short hash of the original so
    that two names never meet in one file. Never a path, never hidden."""
    import hashlib
    import re

    text = re.sub(r"[^A-Za-z0-9_.\-]+", "_", str(name)).strip("._-")[:80] or "channel"
    if text != name:
        text += "-" + hashlib.sha1(str(name).encode()).hexdigest()[:6]
    return text


def block_checksum(block: np.ndarray) -> str:
    return f"{zlib.crc32(np.ascontiguousarray(block, dtype=np.float64)):08x}"  # the same bytes, no copy


#: fsync each run's chunk file and done record (``STOCHVEH_FSYNC=1``). Off by default: it costs about
#: 8 ms per file on an ext4 SSD, more than a whole 10 s quarter-car run (benchmarks/durability.py),
#: and it is not needed for consistency — after a power cut a chunk that did not reach the disk fails
#: its checksum and its run is done again. On for slow runs on storage that loses data often.
FSYNC_CHUNKS = os.environ.get("STOCHVEH_FSYNC", "") not in ("", "0")


def write_run(path: Path, index: int, block: np.ndarray) -> str:
    """Write one run's (channel, time) block; returns its checksum."""
    arr = _data_array(Path(path))
    if block.shape != arr.shape[1:]:
        raise StoreError(f"run {index}: block shape {block.shape} does not match the store {arr.shape[1:]}")
    arr[index] = block
    if FSYNC_CHUNKS:
        chunk = Path(path) / "data" / "c" / str(index) / "0" / "0"  # chunks (1, n_channel, n_time)
        fd = os.open(chunk, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
    return block_checksum(block)


def read_run(path: Path, index: int) -> np.ndarray:
    return np.asarray(_data_array(Path(path))[index])


def open_data(path: Path, shape: tuple[int, int, int] | None = None):
    """The store's ``data`` array, read-only; :class:`StoreError` (one line naming the file and what
    to do) when its metadata cannot be read or does not have ``shape``."""
    import zarr

    path = Path(path)
    try:
        arr = zarr.open_array(str(path / "data"), mode="r")
    except Exception as exc:  # noqa: BLE001 - any unreadable metadata is the same storage problem
        raise StoreError(f"{path / 'data' / 'zarr.json'}: the store's metadata cannot be read ({_short(exc)}); the "
                         f"results are kept — `stochveh repair {path.parent}` rewrites it from study.json") from None
    if shape is not None and tuple(arr.shape) != tuple(shape):
        raise StoreError(f"{path / 'data' / 'zarr.json'}: the store's shape {tuple(arr.shape)} is not the study's "
                         f"{tuple(shape)}; `stochveh repair {path.parent}` rewrites it from study.json")
    return arr


def _short(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text[:160]}" if text else type(exc).__name__


def check_block(arr, index: int, checksum: str | None) -> tuple[np.ndarray | None, str]:
    """(block, "") when run ``index``'s chunk reads back with ``checksum``; else (None, reason)."""
    if not checksum:
        return None, "no checksum recorded"
    meta = _direct_meta(arr)
    if meta is not None and len(meta.shape) == 3:  # our layout: decoded here (a torn Blosc chunk is refused, not decoded)
        from .chunkio import ChunkError, read_chunk

        block = np.empty(meta.chunks[1:], dtype=np.float64)
        try:
            read_chunk(meta, (int(index), 0, 0), block)
        except ChunkError as exc:
            return None, f"its results chunk cannot be read ({exc})"
        if block_checksum(block) != checksum:
            return None, "its results chunk fails its checksum (torn, lost or altered)"
        return block, ""
    try:
        block = np.asarray(arr[index])
    except Exception as exc:  # noqa: BLE001 - a torn chunk fails to decompress
        return None, f"its results chunk cannot be read ({_short(exc)})"
    if block_checksum(block) != checksum:
        return None, "its results chunk fails its checksum (torn, lost or altered)"
    return block, ""


def _direct_meta(arr):
    """The :mod:`~stochveh.results.chunkio` metadata of a zarr array opened from a local folder
    (None when it is not the simple layout or not local: then zarr decodes)."""
    from .chunkio import read_meta

    try:
        folder = Path(arr.store_path.store.root) / arr.store_path.path
        return read_meta(folder)
    except Exception:  # noqa: BLE001 - not a local store, odd metadata: zarr reads it
        return None


# -- done records: the catalog's "done" facts, kept with each run ------------------------------
DONE_RECORD = "done.json"


def done_record_path(study_dir: Path, index: int) -> Path:
    return Path(study_dir) / "runs" / f"r{index:06d}" / DONE_RECORD


def write_done_record(study_dir: Path, index: int, record: dict) -> None:
    """``runs/<id>/done.json`` (atomic: a temporary name, then renamed): hash, checksum, scalars, wall
    time, attempts, finish time."""
    path = done_record_path(study_dir, index)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "w") as fh:
        fh.write(json.dumps(record, sort_keys=True))
        if FSYNC_CHUNKS:
            fh.flush()
            os.fsync(fh.fileno())
    os.replace(tmp, path)


def read_done_record(study_dir: Path, index: int) -> dict | None:
    """The run's done record, or None when it is missing or unreadable (then the run is not done)."""
    try:
        rec = json.loads(done_record_path(study_dir, index).read_text())
    except (OSError, ValueError):
        return None
    return rec if isinstance(rec, dict) and isinstance(rec.get("checksum"), str) else None


def catalog_state(study_dir: Path) -> tuple[str, str]:
    """("ok" | "missing" | "empty" | "damaged", detail) of ``catalog.sqlite`` — never creates it."""
    import sqlite3

    from ..runner.catalog import Catalog

    path = Path(study_dir) / "catalog.sqlite"
    if not path.is_file():
        return "missing", "catalog.sqlite is missing"
    if path.stat().st_size == 0:
        return "empty", "catalog.sqlite is empty"
    cat = Catalog(path)
    try:
        n = sum(cat.counts().values())
    except sqlite3.DatabaseError as exc:
        return "damaged", f"catalog.sqlite is damaged ({exc})"
    finally:
        cat.close()
    return ("ok", "") if n else ("empty", "catalog.sqlite has no runs")


def rebuilt_rows(study_dir: Path, n_runs: int, hashes: dict[int, str] | None = None) -> list[dict]:
    """Catalog rows made from the done records: a run whose record names its hash (when ``hashes``
    gives it) and whose chunk passes the recorded crc32 is done, every other run pending."""
    study_dir = Path(study_dir)
    arr = open_data(study_dir / "results.zarr")
    rows = []
    for i in range(n_runs):
        row = {"idx": i, "hash": (hashes or {}).get(i, ""), "status": "pending", "attempts": 0, "started": None,
               "finished": None, "wall": None, "worker": None, "error": None, "scalars": None, "checksum": None}
        rec = read_done_record(study_dir, i)
        if rec is not None and (not hashes or rec.get("hash") == hashes.get(i)):
            block, _ = check_block(arr, i, rec["checksum"])
            if block is not None:
                row.update(status="done", attempts=int(rec.get("attempts", 1)), finished=rec.get("finished"),
                           wall=rec.get("wall"), worker=rec.get("worker"), checksum=rec["checksum"],
                           scalars=json.dumps(rec.get("scalars") or {}), hash=rec.get("hash", row["hash"]))
        rows.append(row)
    return rows


def run_table(study_dir: Path, n_runs: int) -> tuple[list[dict], str]:
    """(catalog rows, note): the catalog's rows, or — when it is missing, empty or damaged — rows
    rebuilt from the done records (read-only) and a note saying so."""
    from ..runner.catalog import Catalog

    study_dir = Path(study_dir)
    state, detail = catalog_state(study_dir)
    if state == "ok":
        cat = Catalog(study_dir / "catalog.sqlite")
        try:
            return cat.rows(), ""
        finally:
            cat.close()
    return rebuilt_rows(study_dir, n_runs), (f"{study_dir}: {detail}; the status shown is rebuilt from the results "
                                             f"(`stochveh repair {study_dir}` writes it back)")


_RESUME_HINT = "; `stochveh resume` runs it again"


def verify_rows(study_dir: Path, rows: list[dict], keep: bool = False) -> dict[int, np.ndarray]:
    """Check the chunk of every done row (run by run); a bad one turns its row ``damaged`` with the
    reason in ``error``. Returns the verified blocks by run index when ``keep``."""
    arr = open_data(Path(study_dir) / "results.zarr")
    blocks = {}
    for row in rows:
        if row["status"] != "done":
            continue
        block, why = check_block(arr, row["idx"], row["checksum"])
        if block is None:
            row["status"] = "damaged"
            row["error"] = f"{why}{_RESUME_HINT}"
        elif keep:
            blocks[row["idx"]] = block
    return blocks


# -- verified-chunk stamps: resume re-reads only chunks that changed since they were verified ---
from .chunks import VERIFIED_STAMPS, chunk_path  # noqa: E402,F401 - re-exported
from .chunks import chunk_stat as _chunk_stat  # noqa: E402


def check_done_chunks(study_dir: Path, arr, rows: list[dict], full: bool = False) -> list[int]:
    """Indices of the done ``rows`` whose chunk fails its checksum (missing, torn or altered).

    A chunk that passed its crc32 once is stamped in ``cache/verified_chunks.json`` with the
    checksum, size and modification time (ns) of its file; later calls re-read only chunks whose
    stamp no longer matches (``full=True`` re-reads every one: ``stochveh run/resume --verify``).
    So a truncated, rewritten or restored chunk is always caught; a corruption that keeps the
    file's size *and* its nanosecond mtime (an in-place write that resets the time) is caught by
    ``--verify``, by the readers (:func:`open_study` checks every chunk it reads: report, exports,
    status) and by ``stochveh repair``."""
    study_dir = Path(study_dir)
    store = study_dir / "results.zarr"
    spath = study_dir / "cache" / VERIFIED_STAMPS
    stamps: dict = {} if full else _read_stamps(spath)
    bad, fresh = [], dict(stamps)  # a run not done keeps its stamp (a stamp only ever matches its own file)
    for r in rows:
        if r["status"] != "done":
            continue
        i, ck = int(r["idx"]), r["checksum"]
        st = _chunk_stat(store, i)
        stamp = [ck, *st] if st is not None and ck else None
        if stamp is not None and stamps.get(str(i)) == stamp:
            continue
        fresh.pop(str(i), None)
        arr = arr if arr is not None else open_data(store)  # ``arr=None``: opened when a chunk must be read
        if check_block(arr, i, ck)[0] is None:
            bad.append(i)
        elif stamp is not None and _chunk_stat(store, i) == st:  # unchanged while it was read
            fresh[str(i)] = stamp
    if fresh != stamps:
        _write_stamps(spath, fresh)
    return bad


def _read_stamps(spath: Path) -> dict:
    """The verified-chunk stamps ({run index: [checksum, size, mtime_ns]}); empty when missing or unreadable."""
    try:
        stamps = json.loads(spath.read_text())
    except (OSError, ValueError):
        return {}
    return stamps if isinstance(stamps, dict) else {}


def _write_stamps(spath: Path, stamps: dict) -> None:
    from ..folder import atomic_write

    try:
        atomic_write(spath, json.dumps(stamps, separators=(",", ":")), fsync=False)
    except OSError:  # a read-only folder: verified again next time
        pass


def stamp_written_chunks(study_dir: Path, indices) -> None:
    """Stamp the chunks the runs ``indices`` just wrote, from their done records: the checksum of
    the block the worker wrote and the chunk file's size and mtime the worker saw right after
    writing it (a chunk changed since then is re-read on the next resume)."""
    study_dir = Path(study_dir)
    spath = study_dir / "cache" / VERIFIED_STAMPS
    stamps = _read_stamps(spath)
    n = len(stamps)
    for i in indices:
        rec = read_done_record(study_dir, int(i))
        chunk = rec.get("chunk") if rec else None
        if isinstance(chunk, list) and len(chunk) == 2:
            stamps[str(int(i))] = [rec["checksum"], *chunk]
    if len(stamps) != n or indices:
        _write_stamps(spath, stamps)


def _read_verified(zpath: Path, rows: list[dict], n_runs: int) -> np.ndarray | None:
    """Every chunk in one read (zarr decodes them concurrently), then each done row checked
    against its checksum exactly as :func:`verify_rows` does (a bad one turns ``damaged``); rows
    of runs that are not done are NaN. ``None`` when the read fails (a torn chunk does not
    decode): the caller then reads run by run, so one bad chunk cannot hide the others.

    A store of the simple layout (:mod:`~stochveh.results.chunkio`) is decoded chunk by chunk
    straight into the result, each chunk checked as it is decoded; others go through zarr."""
    from .chunkio import read_meta, read_runs

    meta = read_meta(zpath / "data")
    if meta is not None and len(meta.shape) == 3 and meta.chunks == (1, *meta.shape[1:]):
        data = np.empty(meta.shape, dtype=np.float64)
        done = np.zeros(meta.shape[0], dtype=bool)
        jobs = []
        for row in rows:
            i = row["idx"]
            if row["status"] != "done" or i >= meta.shape[0]:
                continue
            if not row["checksum"]:
                row["status"] = "damaged"
                row["error"] = "no checksum recorded; `stochveh resume` runs it again"
                continue
            jobs.append((i, row["checksum"]))
            done[i] = True
        bad = read_runs(meta, data, jobs)
        for row in rows:
            why = bad.get(row["idx"]) if row["status"] == "done" else None
            if why:
                row["status"] = "damaged"
                row["error"] = f"{why}; `stochveh resume` runs it again"
        data[~done] = np.nan
        return data
    try:
        data = np.asarray(open_data(zpath)[:], dtype=np.float64)
        if not data.flags.writeable:
            data = data.copy()
    except Exception:  # noqa: BLE001 - read again run by run, naming the bad chunk
        return None
    ok = np.zeros(data.shape[0], dtype=bool)
    for row in rows:
        i = row["idx"]
        if row["status"] != "done" or i >= data.shape[0]:
            continue
        why = "no checksum recorded" if not row["checksum"] else (
            "" if block_checksum(data[i]) == row["checksum"] else "its results chunk fails its checksum (torn, lost or altered)")
        if why:
            row["status"] = "damaged"
            row["error"] = f"{why}; `stochveh resume` runs it again"
        else:
            ok[i] = True
    data[~ok] = np.nan
    return data


class _LazyBulk:
    """The channels of a lazily opened study (:func:`open_study` with ``lazy=True``): every
    done run's chunk verified at open unless its stamp shows it verified and unchanged since;
    the bulk read (and checked again) on the first access to any channel's values."""

    def __init__(self, study_dir: Path, rows: list[dict], n_runs: int, n_channels: int, n_time: int):
        self.study_dir, self.rows = Path(study_dir), rows
        self.shape = (n_runs, n_channels, n_time)
        self._bulk = None
        self.loads = 0
        bad = set(check_done_chunks(self.study_dir, None, [r for r in rows if r["idx"] < n_runs]))
        if bad:
            _, failed = read_blocks(self.study_dir, {r["idx"]: r["checksum"] for r in rows if r["idx"] in bad})
            for row in rows:
                if row["idx"] in bad:
                    row["status"] = "damaged"
                    row["error"] = failed.get(row["idx"], "its results chunk fails its checksum") + _RESUME_HINT

    def get(self) -> np.ndarray:
        if self._bulk is None:
            rows = [dict(r) for r in self.rows]
            self.loads += 1
            bulk = _read_verified(self.study_dir / "results.zarr", rows, self.shape[0])
            if bulk is None:
                bulk = np.full(self.shape, np.nan)
                for i, block in verify_rows(self.study_dir, rows, keep=True).items():
                    if i < self.shape[0]:
                        bulk[i] = block
            status = {r["idx"]: r["status"] for r in self.rows}
            for r in rows:  # a run that was not done (or damaged) at open stays out
                if status.get(r["idx"]) != "done" and r["idx"] < self.shape[0]:
                    bulk[r["idx"]] = np.nan
            self._bulk = bulk
        return self._bulk

    def channel(self, k: int):
        from xarray.backends.common import BackendArray
        from xarray.core import indexing

        bulk, shape = self, (self.shape[0], self.shape[2])

        class _Channel(BackendArray):
            def __init__(self):
                self.shape, self.dtype = shape, np.dtype(np.float64)

            def __getitem__(self, key):
                return indexing.explicit_indexing_adapter(key, self.shape, indexing.IndexingSupport.BASIC,
                                                          lambda k2: bulk.get()[:, k, :][k2])

        return indexing.LazilyIndexedArray(_Channel())


_TIME_AXES: dict[str, np.ndarray] = {}


def time_axis(study_dir: Path | str) -> np.ndarray:
    """The store's time axis [s] (read once per process and study)."""
    try:
        key = f"{Path(study_dir).resolve()}:{os.stat(Path(study_dir) / 'results.zarr' / 'time' / 'zarr.json').st_mtime_ns}"
    except OSError:
        key = str(Path(study_dir).resolve())
    t = _TIME_AXES.get(key)
    if t is None:
        from .chunkio import read_whole

        zpath = Path(study_dir) / "results.zarr" / "time"
        t = read_whole(zpath)
        if t is None:
            import zarr

            t = np.asarray(zarr.open_array(str(zpath), mode="r")[:])
        _TIME_AXES[key] = t = np.asarray(t, dtype=float)
    return t


def run_checksums(study_dir: Path | str) -> dict[int, str]:
    """Every done run's recorded checksum (catalog, or the done records when it is damaged)."""
    import sqlite3

    study_dir = Path(study_dir)
    try:
        con = sqlite3.connect(f"file:{study_dir / 'catalog.sqlite'}?mode=ro", uri=True)
        try:
            return {int(i): str(c) for i, c in con.execute("SELECT idx, checksum FROM runs WHERE status = 'done'") if c}
        finally:
            con.close()
    except sqlite3.Error:
        pass
    out = {}
    for rec in (study_dir / "runs").glob("r*/" + DONE_RECORD):
        try:
            data = json.loads(rec.read_text())
            out[int(rec.parent.name[1:])] = str(data["checksum"])
        except (OSError, ValueError, KeyError, TypeError):
            continue
    return out


def read_blocks(study_dir: Path | str, checksums: dict[int, str | None]) -> tuple[dict[int, np.ndarray], dict[int, str]]:
    """(verified (channel, time) blocks, reasons of the runs whose chunk fails) of the given runs
    and their recorded checksums (:func:`verify_rows`)."""
    rows = [{"idx": int(i), "status": "done", "checksum": ck, "error": ""} for i, ck in checksums.items()]
    blocks = verify_rows(study_dir, rows, keep=True)
    tail = _RESUME_HINT
    return blocks, {r["idx"]: r["error"].removesuffix(tail) for r in rows if r["status"] == "damaged"}


def verify_run(path: Path, index: int, checksum: str | None) -> bool:
    """True when run ``index``'s chunk reads back with the recorded checksum."""
    if not checksum:
        return False
    try:  # through check_block: a torn Blosc chunk is refused, never decoded
        return check_block(open_data(Path(path)), index, checksum)[0] is not None
    except Exception:
        return False


#: xarray's duck-array modules (:func:`lazy_duck_arrays`) and the module that defines each one's array type
_DUCK_MODULES = {"dask": "dask.array", "pint": "pint", "cupy": "cupy", "sparse": "sparse", "cubed": "cubed"}


def lazy_duck_arrays() -> None:
    """Keep xarray from importing dask and pint just to ask whether an array is one of theirs.

    xarray (2026.9) asks ``isinstance(data, dask.array.Array)`` (and pint's ``Quantity``, cupy's,
    sparse's ...) whenever it wraps or converts an array, importing each installed module for
    that -- ``dask.array`` 0.5 s with scipy.fft, ``pint`` 0.4 s -- and imports ``dask`` to ask
    whether an index's values are a dask collection (0.2 s): every report and export paid about
    a second for arrays that are plain numpy. An object can only be an instance of a module's
    type once that module is imported, so the answers are the same when the checks look at
    ``sys.modules`` first: this puts lazy entries in xarray's cache of duck-array modules (the
    real entry is made as soon as the module is imported, or anything but the array type is
    asked) and wraps the collection check the same way. Modules already imported are left as
    they are, and nothing changes when xarray's internals are not the expected ones (then it is
    only slower)."""
    import sys

    try:
        from xarray.namedarray import pycompat, utils
    except ImportError:
        return
    cache = getattr(pycompat, "_cached_duck_array_modules", None)
    real = getattr(pycompat, "DuckArrayModule", None)
    if not isinstance(cache, dict) or real is None:
        return
    check = getattr(utils, "is_dask_collection", None)
    if "dask" not in sys.modules and callable(check) and not getattr(check, "stochveh_lazy", False):
        def is_dask_collection(x, _check=check):  # dask.base's check once dask is imported
            return "dask" in sys.modules and _check(x)

        is_dask_collection.stochveh_lazy = True
        utils.is_dask_collection = is_dask_collection

    class _Lazy:
        def __init__(self, mod: str, where: str):
            self.mod, self.where = mod, where

        def _resolve(self):
            entry = real(self.mod)
            cache[self.mod] = entry
            return entry

        @property
        def type(self):
            if self.where not in sys.modules:
                return ()
            return self._resolve().type

        def __getattr__(self, name):  # module, version, available: the real entry
            if name.startswith("__"):
                raise AttributeError(name)
            return getattr(self._resolve(), name)

    for mod, where in _DUCK_MODULES.items():
        if mod not in cache and mod not in sys.modules:
            cache[mod] = _Lazy(mod, where)


def open_study(path, lazy: bool = False):
    """Open a study folder (or its results.zarr) as an xarray Dataset; see the module docstring.

    Every done run's chunk is read once and checked against its checksum; a run whose chunk is
    missing, torn or altered gets status ``damaged`` (its values NaN, the reason in ``error``).
    ``attrs["notes"]`` says when the status was rebuilt because the catalog is missing or damaged.

    ``lazy=True`` (the report): a chunk verified before and unchanged since (its stamp in
    ``cache/verified_chunks.json`` matches: the resume's rule, :func:`check_done_chunks`) is
    trusted without being read; the others are verified now. The channels are read, all at once
    and checked, only when their values are first asked for.
    """
    import pandas as pd
    import xarray as xr

    path = Path(path)
    study_dir = path.parent if path.name == "results.zarr" else path
    zpath = study_dir / "results.zarr"
    if not (zpath / "zarr.json").exists():
        if not (study_dir / "study.json").exists():
            from ..errors import SpecError

            raise SpecError(study_dir, "", "a study folder made by `stochveh run` or `stochveh prepare` (no study.json)")
        raise StoreError(f"{study_dir}: no results.zarr (`stochveh repair {study_dir}` creates it, then `stochveh resume`)")
    from .chunkio import read_meta, read_whole

    try:
        data_arr = read_meta(zpath / "data")  # our simple layout: read without zarr (chunkio)
    except (OSError, ValueError):
        data_arr = None
    if data_arr is None:
        data_arr = open_data(zpath)  # unreadable metadata of the data array: one line naming its file
    lazy_duck_arrays()
    try:  # the group's attributes and the small arrays (xarray's open_zarr costs 0.25 s more)
        attrs = dict(json.loads((zpath / "zarr.json").read_bytes())["attributes"])
        channels = attrs.pop("channels")
        factors = attrs.pop("factors")
        n_runs = int(data_arr.shape[0])
        small = {}
        for name in ("time", "design", "unit_design"):
            small[name] = read_whole(zpath / name)
            if small[name] is None:
                import zarr

                small[name] = np.asarray(zarr.open_array(str(zpath / name), mode="r")[:])
        time_values, design_values, unit_values = small["time"], small["design"], small["unit_design"]
        if time_values.shape != (data_arr.shape[2],) or design_values.shape != (n_runs, len(factors)) \
                or unit_values.shape != design_values.shape or len(channels) != data_arr.shape[1]:
            raise ValueError("the arrays' shapes do not agree")
    except Exception as exc:  # noqa: BLE001 - unreadable metadata: one line, what to do
        raise StoreError(f"{zpath}: the store's metadata cannot be read ({_short(exc)}); the results are kept — "
                         f"`stochveh repair {study_dir}` rewrites it from study.json") from None
    rows, note = run_table(study_dir, n_runs)
    ds = xr.Dataset(coords={"run": np.arange(n_runs), "time": time_values})
    n_t = time_values.size
    bulk = None if lazy else _read_verified(zpath, rows, n_runs)
    if lazy:  # each channel read on first use (_LazyBulk verified the chunks not stamped)
        loader = _LazyBulk(study_dir, rows, n_runs, len(channels), n_t)
        views = [loader.channel(k) for k in range(len(channels))]
    elif bulk is not None:  # (run, channel, time); each channel a (run, time) view
        views = [bulk[:, k, :] for k in range(len(channels))]
    else:
        blocks = verify_rows(study_dir, rows, keep=True)
        values = np.full((len(channels), n_runs, n_t), np.nan)
        for i, block in blocks.items():  # run by run: one bad chunk cannot hide the others
            if i < n_runs:
                values[:, i, :] = block
        views = [values[k] for k in range(len(channels))]
    for k, ch in enumerate(channels):
        ds[ch["name"]] = xr.Variable(("run", "time"), views[k],
                                     {"units": ch["unit"], "description": ch.get("description", "")})
    ds["design"] = (("run", "factor"), design_values)
    ds["unit_design"] = (("run", "factor"), unit_values)
    ds = ds.assign_coords(factor=np.asarray(factors, dtype=object) if factors else np.zeros(0, dtype=object))
    ds["time"].attrs["units"] = "s"
    status = np.full(n_runs, "pending", dtype=object)
    error = np.full(n_runs, "", dtype=object)
    wall = np.full(n_runs, np.nan)
    scalars: dict[str, np.ndarray] = {}
    for row in rows:
        i = row["idx"]
        if i < n_runs:
            status[i] = row["status"]
            error[i] = row["error"] or ""
            wall[i] = row["wall"] if row["wall"] is not None else np.nan
            if row["status"] == "done" and row["scalars"]:
                for k, v in json.loads(row["scalars"]).items():
                    scalars.setdefault(k, np.full(n_runs, np.nan))[i] = v
    ds["status"] = ("run", status)
    ds["error"] = ("run", error)
    ds["wall_time"] = ("run", wall, {"units": "s"})
    for k, v in scalars.items():
        ds[f"scalar_{k}"] = ("run", v)
    manifest = {}
    if (study_dir / "study.json").exists():
        try:
            manifest = json.loads((study_dir / "study.json").read_text())
        except (OSError, ValueError):
            manifest = {}
    grid_keys = list(manifest.get("grid", {}))
    dcsv = study_dir / "design.csv"
    coords: dict[str, tuple] = {}
    if dcsv.exists():
        try:
            table = pd.read_csv(dcsv, keep_default_na=False, dtype=str)
        except Exception:  # noqa: BLE001 - a damaged design.csv only loses its columns (repair rewrites it)
            table = pd.DataFrame()
        for col in table.columns:
            if col in ("run", "hash") or col in factors:
                continue
            raw_col = table[col].to_numpy()[:n_runs]
            if col == "sample":
                coords[col] = ("run", raw_col.astype(int), {"description": "design row; -1 = the nominal run"})
            elif col in grid_keys:
                si, units = _grid_si(raw_col)
                if si is not None:
                    coords[col] = ("run", si, {"units": units, "description": f"grid condition {col} in SI units"})
                    coords[f"{col}_label"] = ("run", raw_col.astype(object), {"description": f"grid condition {col} as given"})
                else:
                    coords[col] = ("run", _maybe_numeric(raw_col), {"description": f"grid condition {col}"})
            elif col in ("run_id", "population"):
                coords[col] = ("run", raw_col.astype(object))
            else:
                ds[col if col not in ds else f"design_{col}"] = ("run", raw_col.astype(object))
        if "hash" in table.columns:
            ds["hash"] = ("run", table["hash"].to_numpy()[:n_runs].astype(object))
    ds = ds.assign_coords({k: (v[0], v[1], v[2] if len(v) > 2 else {}) for k, v in coords.items()})
    groups = []
    if "population" in ds.coords and (len(manifest.get("populations", [])) > 1 or len(set(ds["population"].values)) > 1):
        groups.append("population")
    groups += [k for k in grid_keys if k in ds.coords]
    for k in (["population"] if "population" in ds.coords else []) + groups:
        if k in ds.coords and k not in ds.indexes:
            ds = ds.set_xindex(k)
    _label_design(ds, zpath, study_dir, manifest, factors, n_runs)
    ds.attrs.update(attrs)
    ds.attrs["group_columns"] = ",".join(dict.fromkeys(groups))
    ds.attrs["study_dir"] = str(study_dir.resolve())
    ds.attrs["verified"] = 1  # channels in memory (or read on first use), every done run's chunk checked (see load_channels)
    if note:
        ds.attrs["notes"] = note
    return ds


_NOT_GROUPS = {"status", "error", "wall_time", "run_id", "sample", "hash", "design", "unit_design", "run"}


def group_columns(ds) -> list[str]:
    """The run variables/coordinates whose combinations are the study's groups (population x
    grid cell): ``attrs["group_columns"]`` (comma-separated, set by :func:`open_study`) when
    present, else ``population`` and any other text/number run variable or coordinate."""
    if "group_columns" in ds.attrs:
        return [c for c in str(ds.attrs["group_columns"]).split(",") if c and c in ds.variables]
    names = list(ds.coords) + list(ds.data_vars)
    return [str(v) for v in names if ds[v].dims == ("run",) and str(v) not in _NOT_GROUPS
            and not str(v).startswith("scalar_") and not str(v).endswith("_label")]


def label_values(ds, col: str) -> np.ndarray:
    """The text of a grouping column as given in the study (``17 mph``, not 7.6): the
    ``<col>_label`` coordinate when the column was converted to SI numbers."""
    lab = f"{col}_label"
    vals = ds[lab].values if lab in ds.variables else ds[col].values
    return np.asarray(np.asarray(vals, dtype=object).astype(str), dtype=str)


def _maybe_numeric(col: np.ndarray) -> np.ndarray:
    try:
        return col.astype(float)
    except ValueError:
        return col.astype(object)


def _grid_si(col: np.ndarray) -> tuple[np.ndarray | None, str]:
    """Quantity strings of one grid key (``"17 mph"``) as SI floats and their SI unit, or
    ``(None, "")`` when the column is not all quantities of one dimension."""
    from ..units import display_unit, is_quantity_text, parse_quantity

    if not len(col) or not all(is_quantity_text(v) for v in col):
        return None, ""
    try:
        parsed = [parse_quantity(str(v)) for v in dict.fromkeys(col)]
    except ValueError:
        return None, ""
    dims = {d for _, d in parsed}
    if len(dims) != 1 or dims == {"dimensionless"}:
        return None, ""
    lookup = {v: parse_quantity(str(v))[0] for v in dict.fromkeys(col)}
    return np.asarray([lookup[v] for v in col], dtype=float), display_unit(dims.pop())


def _label_design(ds, zpath: Path, study_dir: Path, manifest: dict, factors: list[str], n_runs: int) -> None:
    """``factor_kind``, ``multiplier`` and ``parameter_value`` (see the module docstring)."""
    info = {f["name"]: f for f in manifest.get("factors", [])}
    kinds = np.asarray([info.get(f, {}).get("kind", "") for f in factors], dtype=object)
    if factors:
        ds.coords["factor_kind"] = ("factor", kinds, {"description": "multiply: design holds multipliers; absolute: SI values"})
    ds["design"].attrs.update({"description": "per factor: multiplier of the nominal (factor_kind = multiply, population "
                                              "scale included) or SI value (factor_kind = absolute)"})
    ds["unit_design"].attrs.update({"description": "design point in the unit hypercube (before the inverse CDF)"})
    mult = np.where((kinds == "multiply")[None, :], ds["design"].values, np.nan) if factors else ds["design"].values
    ds["multiplier"] = (("run", "factor"), mult, {"units": "1", "description": "multiplier applied to the nominal "
                                                  "(NaN for absolute factors)"})
    applied = _applied_values(zpath, study_dir, manifest, n_runs)
    if applied is not None:
        vals, params, units, owners = applied
        ds["parameter_value"] = (("run", "parameter"), vals, {"description": "SI value of the parameter in the run"})
        ds.coords["parameter"] = ("parameter", np.asarray(params, dtype=object))
        ds.coords["parameter_factor"] = ("parameter", np.asarray(owners, dtype=object))
        ds.coords["parameter_units"] = ("parameter", np.asarray(units, dtype=object))


def _applied_values(zpath: Path, study_dir: Path, manifest: dict, n_runs: int):
    """(values, parameter paths, units, factor names) from the store's ``applied`` array, or
    for stores written before it existed from ``runs/<id>/run.toml``; None without factors."""
    from .chunkio import read_meta, read_whole

    try:
        meta = read_meta(zpath / "applied")
        vals = read_whole(zpath / "applied") if meta is not None else None
        if vals is not None:
            at = meta.attrs
        else:
            import zarr

            arr = zarr.open_array(str(zpath / "applied"), mode="r")
            at, vals = dict(arr.attrs), np.asarray(arr[:], dtype=float)
        return vals, list(at["parameters"]), list(at["units"]), list(at["factors"])
    except Exception:  # noqa: BLE001 - older store: rebuild from the run specs
        pass
    facs = manifest.get("factors", [])
    params = [(p, f["name"]) for f in facs for p in f.get("paths", [])]
    if not params:
        return None
    import tomllib

    vals = np.full((n_runs, len(params)), np.nan)
    for i in range(n_runs):
        p = study_dir / "runs" / f"r{i:06d}" / "run.toml"
        try:
            rs = tomllib.loads(p.read_text())
        except (OSError, ValueError):
            continue
        for j, (path, _) in enumerate(params):
            sec, _, rest = path.partition(".")
            v = rs.get(sec, {}).get(rest) if sec in ("model", "terrain", "scenario") and rest else rs.get("model", {}).get(path)
            if isinstance(v, (int, float)) and not isinstance(v, bool):
                vals[i, j] = float(v)
    return vals, [p for p, _ in params], [""] * len(params), [f for _, f in params]


def load_channels(ds, runs=None):
    """The Dataset with every channel read into memory in one pass over the store's run chunks
    (``ds[channel].values`` on the lazy Dataset reads all chunks once *per channel*). ``runs``
    (run values) restricts the pass to those runs' chunks (others stay NaN). This is the one
    place the report and the exports read the bulk data, so a caller that must verify each
    chunk first (checksums) can wrap or replace it."""
    import xarray as xr

    if ds.attrs.get("verified"):  # open_study read every done run's chunk once, checked (the rest NaN)
        return ds
    study_dir = Path(ds.attrs.get("study_dir", ""))
    zpath = study_dir / "results.zarr"
    names = [v for v in ds.data_vars if ds[v].dims == ("run", "time")]
    if not names or not (zpath / "data").exists():
        return ds
    import zarr

    arr = zarr.open_array(str(zpath / "data"), mode="r")
    order = [c["name"] for c in zarr.open_group(str(zpath), mode="r").attrs.get("channels", [])]
    if runs is None:
        block = np.asarray(arr[:])
    else:
        block = np.full(arr.shape, np.nan)
        for r in np.asarray(runs, dtype=int):
            block[r] = arr[r]
    out = ds.copy()
    for name in names:
        if name in order:
            out[name] = xr.Variable(("run", "time"), block[:, order.index(name), :], attrs=ds[name].attrs)
    return out
