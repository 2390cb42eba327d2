"""The study folder's own files, shared by every layer that reads or writes a study folder
(runner, results, analysis, report, uq): atomic writes and the checked manifest ``study.json``.

It sits below all of them (it imports only :mod:`stochveh.errors`), so the report reads a folder
without importing the runner that wrote it.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any

from .errors import SpecError, StoreError


def _umask() -> int:
    """The process's umask (Linux reports it in /proc; elsewhere it is read by setting it)."""
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


_FILE_MODE = 0o666 & ~_umask()


def atomic_write(path: Path, data: str | bytes, fsync: bool = True) -> None:
    """Write ``data`` to a unique temporary name next to ``path`` (fsynced unless ``fsync`` is
    false), then rename it into place: a reader sees the old file or the new one, never a part.
    A failed write removes its temporary file. Text is written as given (no newline translation).
    The file gets the permissions a plain ``open`` would give it (0666 less the umask; the
    temporary file is private until then), so a study folder shared by a team stays readable."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, _FILE_MODE)
        with os.fdopen(fd, "wb" if isinstance(data, bytes) else "w",
                       **({} if isinstance(data, bytes) else {"encoding": "utf-8", "newline": ""})) as fh:
            fh.write(data)
            fh.flush()
            if fsync:
                os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


_MANIFEST_KEYS = {"name": str, "study_hash": str, "n_runs": int, "n_time": int, "channels": list, "factors": list,
                  "output_rate": (int, float), "template": str, "seed": int}


def read_manifest(study_dir: Path | str) -> dict[str, Any]:
    """``study.json`` of a study folder, checked: :class:`SpecError` when the folder is not a study,
    :class:`StoreError` (one line, what to do) when the file is damaged."""
    d = Path(study_dir)
    m = d / "study.json"
    if not d.is_dir():
        raise SpecError(d, "", "a study folder made by `stochveh run` or `stochveh prepare` (no such folder)")
    if not m.exists():
        raise SpecError(d, "", "a study folder made by `stochveh run` or `stochveh prepare` (no study.json)")
    how = f"the results are kept — `stochveh run STUDY --out {d}` (or `stochveh repair {d}`) writes it again"
    try:
        manifest = json.loads(m.read_bytes())
    except (ValueError, OSError) as exc:
        raise StoreError(f"{m}: damaged ({type(exc).__name__}: {' '.join(str(exc).split())[:120]}); {how}") from None
    if not isinstance(manifest, dict):
        raise StoreError(f"{m}: damaged (a JSON {type(manifest).__name__}, not a study manifest); {how}")
    for key, typ in _MANIFEST_KEYS.items():
        v = manifest.get(key)
        if v is None or isinstance(v, bool) or not isinstance(v, typ):
            raise StoreError(f"{m}: damaged (no valid {key!r}); {how}")
    if not all(isinstance(c, dict) and isinstance(c.get("name"), str) for c in manifest["channels"]):
        raise StoreError(f"{m}: damaged (channels without names); {how}")
    return manifest
