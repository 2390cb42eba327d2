"""Direct reads of the store's arrays: the zarr v3 layout stochveh writes, decoded by numcodecs.

Every report, export and status reads every run's chunk. Through zarr-python that costs about
three times the decoding itself (its asynchronous pipeline, a copy of each chunk into the
result, a copy of the result) plus 0.25 s to import zarr. The arrays stochveh writes have one
simple layout -- float64, a regular chunk grid, the default chunk keys with ``/``, the ``bytes``
codec (little endian) followed by at most one compressor, ``zstd`` (stores before Blosc) or
``blosc`` -- so this module reads such an array's ``zarr.json`` itself and decodes each chunk file
with numcodecs straight into its place in the result, in a few threads (numcodecs and
``zlib.crc32`` release the GIL). Anything else (other codecs, sharding, other data types) is not
read here: :func:`read_meta` returns None and the caller uses zarr.

A Blosc chunk is checked before it is decoded: its 16-byte header must give the file's size as
the compressed size and the chunk's size as the decoded size. c-blosc trusts that header (a
torn chunk makes it read past the end of the buffer: a crash, not an error), so a chunk that
fails the check is reported as unreadable and never decoded.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np


@dataclass(frozen=True)
class ArrayMeta:
    """The parts of an array's ``zarr.json`` that this module reads."""

    path: Path
    shape: tuple[int, ...]
    chunks: tuple[int, ...]
    codec: str | None  # "zstd", "blosc" or None (bytes only)
    fill: float
    attrs: dict

    @property
    def chunk_nbytes(self) -> int:
        return int(np.prod(self.chunks)) * 8

    def chunk_file(self, index: tuple[int, ...]) -> Path:
        return self.path.joinpath("c", *(str(int(i)) for i in index))


def read_meta(array_dir: Path) -> ArrayMeta | None:
    """The array's metadata when it has the simple layout (module docstring), None otherwise.
    An unreadable ``zarr.json`` raises (OSError, ValueError) as for zarr."""
    array_dir = Path(array_dir)
    meta = json.loads((array_dir / "zarr.json").read_bytes())
    try:
        if meta.get("zarr_format") != 3 or meta.get("node_type") != "array" or meta.get("data_type") != "float64":
            return None
        if meta.get("storage_transformers") or meta["chunk_grid"]["name"] != "regular":
            return None
        key = meta["chunk_key_encoding"]
        if key["name"] != "default" or key.get("configuration", {}).get("separator", "/") != "/":
            return None
        shape = tuple(int(s) for s in meta["shape"])
        chunks = tuple(int(c) for c in meta["chunk_grid"]["configuration"]["chunk_shape"])
        codecs = meta["codecs"]
        if len(shape) != len(chunks) or not codecs or codecs[0].get("name") != "bytes" or len(codecs) > 2:
            return None
        if codecs[0].get("configuration", {}).get("endian", "little") != "little":
            return None
        codec = None
        if len(codecs) == 2:
            codec = codecs[1].get("name")
            if codec not in ("zstd", "blosc"):
                return None
            if codec == "zstd" and codecs[1].get("configuration", {}).get("checksum"):
                return None
        fill = meta.get("fill_value", 0.0)
        fill = {"NaN": math.nan, "Infinity": math.inf, "-Infinity": -math.inf}.get(fill, fill)
        if not isinstance(fill, (int, float)) or isinstance(fill, bool):
            return None
        return ArrayMeta(array_dir, shape, chunks, codec, float(fill), dict(meta.get("attributes") or {}))
    except (KeyError, TypeError, AttributeError, ValueError):
        return None


class ChunkError(Exception):
    """A chunk file that cannot be decoded (torn, truncated, not this array's codec)."""


def blosc_header_problem(buf: bytes | memoryview, nbytes: int) -> str:
    """Why a Blosc buffer must not be decoded into ``nbytes`` bytes ('' when its header agrees)."""
    if len(buf) < 16:
        return f"{len(buf)} bytes, shorter than a Blosc header"
    head = bytes(buf[:16])
    got_n = int.from_bytes(head[4:8], "little")
    got_c = int.from_bytes(head[12:16], "little")
    if head[0] not in (1, 2):
        return f"Blosc format version {head[0]} in the header"
    if got_n != nbytes:
        return f"the Blosc header holds {got_n} bytes, the chunk has {nbytes}"
    if got_c != len(buf):
        return f"the Blosc header gives {got_c} compressed bytes, the file has {len(buf)} (torn or truncated)"
    return ""


def decode_into(meta: ArrayMeta, buf: bytes, out: np.ndarray) -> None:
    """Decode one chunk file's bytes into ``out`` (a C-contiguous float64 array of the chunk's
    shape); :class:`ChunkError` when it cannot be decoded."""
    nbytes = meta.chunk_nbytes
    dest = out.reshape(-1).view(np.uint8)
    try:
        if meta.codec is None:
            if len(buf) != nbytes:
                raise ChunkError(f"{len(buf)} bytes for a chunk of {nbytes}")
            dest[:] = np.frombuffer(buf, dtype=np.uint8)
        elif meta.codec == "blosc":
            why = blosc_header_problem(buf, nbytes)
            if why:
                raise ChunkError(why)
            from numcodecs import blosc

            blosc.decompress(buf, dest)
        else:
            from numcodecs import Zstd

            res = Zstd().decode(buf, out=dest)
            if np.asarray(res).nbytes != nbytes:
                raise ChunkError(f"the zstd frame holds {np.asarray(res).nbytes} bytes, the chunk has {nbytes}")
    except ChunkError:
        raise
    except Exception as exc:  # noqa: BLE001 - numcodecs raises RuntimeError/ValueError for a bad frame
        raise ChunkError(f"{type(exc).__name__}: {' '.join(str(exc).split())[:160]}") from None


def read_chunk(meta: ArrayMeta, index: tuple[int, ...], out: np.ndarray) -> bool:
    """Read chunk ``index`` into ``out``; False (``out`` filled with the fill value) when the
    chunk file does not exist; :class:`ChunkError` when it cannot be decoded."""
    try:
        with open(meta.chunk_file(index), "rb") as fh:
            buf = fh.read()
    except FileNotFoundError:
        out[...] = meta.fill
        return False
    except OSError as exc:
        raise ChunkError(f"{type(exc).__name__}: {exc.strerror or exc}") from None
    decode_into(meta, buf, out)
    return True


def read_whole(array_dir: Path) -> np.ndarray | None:
    """A small array read whole (every chunk), or None when it does not have the simple layout
    (or a chunk cannot be decoded): then read it with zarr."""
    meta = read_meta(array_dir)
    if meta is None:
        return None
    out = np.empty(meta.shape, dtype=np.float64)
    grid = [range(math.ceil(s / c)) if c else range(0) for s, c in zip(meta.shape, meta.chunks)]
    block = np.empty(meta.chunks, dtype=np.float64)
    import itertools

    try:
        for idx in itertools.product(*grid):
            read_chunk(meta, idx, block)
            sl = tuple(slice(i * c, min((i + 1) * c, s)) for i, c, s in zip(idx, meta.chunks, meta.shape))
            out[sl] = block[tuple(slice(0, x.stop - x.start) for x in sl)]
    except ChunkError:
        return None
    return out


def read_runs(meta: ArrayMeta, out: np.ndarray, jobs, threads: int | None = None) -> dict[int, str]:
    """Decode the run chunks ``jobs`` (``[(run index, expected crc32 text)]``) of a run-chunked
    array (chunks ``(1, *shape[1:])``) into ``out[run]``, checking each block's crc32 as it is
    decoded. Returns ``{run: reason}`` for the runs whose chunk is missing, cannot be decoded or
    fails its checksum (their rows are NaN); the other rows hold the runs' blocks."""
    import zlib
    from concurrent.futures import ThreadPoolExecutor

    def one(job):
        i, checksum = job
        row = out[i]
        try:
            present = read_chunk(meta, (i,) + (0,) * (len(meta.shape) - 1), row)
        except ChunkError as exc:
            row[...] = np.nan
            return i, f"its results chunk cannot be read ({exc})"
        if not present:
            row[...] = np.nan
            return i, "its results chunk fails its checksum (torn, lost or altered)"
        if f"{zlib.crc32(row):08x}" != checksum:
            row[...] = np.nan
            return i, "its results chunk fails its checksum (torn, lost or altered)"
        return i, ""

    jobs = list(jobs)
    n = threads if threads is not None else min(4, os.cpu_count() or 1)
    if n <= 1 or len(jobs) < 8:
        results = [one(j) for j in jobs]
    else:
        with ThreadPoolExecutor(max_workers=n) as pool:
            results = list(pool.map(one, jobs, chunksize=max(1, len(jobs) // (4 * n))))
    return {i: why for i, why in results if why}
