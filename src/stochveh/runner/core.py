"""Prepare, execute and resume a study folder.

``prepare_study`` writes (atomically, each file to a temporary name then renamed): ``study.toml``
(copy), ``design.csv``, ``runs/<id>/run.toml`` (the resolved run spec with its SHA-256),
``catalog.sqlite`` rows and an empty ``results.zarr``; ``study.json`` (the manifest) last.
``execute`` runs every run that is not done (a done run whose chunk fails its checksum is run
again), in any executor; workers write their own results and status. Running the same study into
the same folder again resumes; a different study into an existing folder is refused.
"""

from __future__ import annotations

import csv
import errno
import io
import json
import math
import os
import re
import signal
import socket
import sqlite3
import sys
import threading
import time
import traceback
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .. import __version__
from ..errors import SimulationDiverged, SpecError, StochvehError, StoreError
from ..params import ParameterTree
from ..spec.common import cli_value_text
from ..spec.study import RunSpec, StudySpec, load_study
from ..folder import atomic_write, read_manifest  # noqa: F401  (re-exported: runner API)
from .catalog import Catalog
from .folder import RunSummary, StudyLock, os_error_text  # noqa: F401 - re-exported


@dataclass
class StudyRun:
    """A prepared study folder."""

    dir: Path
    manifest: dict[str, Any]
    spec: StudySpec | None = None
    notes: list[str] = field(default_factory=list)

    @property
    def catalog(self) -> Catalog:
        return Catalog(self.dir / "catalog.sqlite")

    @property
    def n_runs(self) -> int:
        return int(self.manifest["n_runs"])


# ---------------------------------------------------------------------------------------------
def default_out(spec: StudySpec) -> Path:
    return Path("studies") / spec.name


def _channels(spec: StudySpec) -> list[dict]:
    from ..spec.study import resolve_template

    tpl = resolve_template(spec.template, spec.file)
    chans = tpl.channels(spec.model_tree)
    if spec.raw.outputs.channels:
        keep = set(spec.raw.outputs.channels)
        chans = [c for c in chans if c.name in keep]
    return [{"name": c.name, "unit": c.unit, "description": c.description} for c in chans]


def _template_hooks(spec: StudySpec) -> dict:
    """What the report needs from the template, recorded in study.json so that a report does not
    import the template (for the quarter car that is numba and scipy.linalg, 0.2 s): whether it
    adds report sections of its own, and its default analysis channels."""
    from ..spec.study import resolve_template

    tpl = resolve_template(spec.template, spec.file)
    pick = getattr(tpl, "analysis_channels", None)
    return {"report_sections": hasattr(tpl, "report_sections"), "analysis_channels": pick(None) if pick else None}


def _n_time(runs: list[RunSpec]) -> tuple[int, float]:
    n, rate = 1, 0.0
    for rs in runs:
        dur = float(rs.scenario.get("duration", 0.0))
        r = float(rs.scenario.get("output_rate", 0.0))
        if r > 0:
            rate = r if rate == 0 else rate
            if abs(r - rate) > 1e-9 * rate:
                raise SpecError("<study>", "scenario.output_rate", "one output rate for all runs of a study", r)
            n = max(n, int(round(dur * r)) + 1)
    return n, rate


def _design_csv(spec: StudySpec, runs: list[RunSpec]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    cond = list(spec.raw.grid)
    names = [c.name for c in spec.columns]
    w.writerow(["run", "run_id", "population", "sample", *cond, *names, "hash"])
    for rs in runs:
        w.writerow([rs.index, rs.run_id, rs.population, rs.sample, *[rs.conditions[k] for k in cond],
                    *[repr(rs.design[n]) if isinstance(rs.design[n], float) else rs.design[n] for n in names], rs.hash])
    return buf.getvalue()


def _applied(spec: StudySpec, runs: list[RunSpec]) -> dict:
    """The SI value of every factor's parameter path in every run (for ``results.zarr/applied``)."""
    from ..spec.study import split_path

    cols = [(p, c.name) for c in spec.columns for p in c.paths]
    vals = np.full((len(runs), len(cols)), np.nan)
    units = []
    for j, (p, _) in enumerate(cols):
        sec, path = split_path(p)
        try:
            units.append(str(spec.tree(sec).unit(path) or ""))
        except Exception:  # noqa: BLE001 - a path without a declared unit
            units.append("")
        for i, rs in enumerate(runs):
            v = getattr(rs, sec).get(path)
            if isinstance(v, (int, float)) and not isinstance(v, bool):
                vals[i, j] = float(v)
    return {"values": vals, "parameters": [p for p, _ in cols], "units": units, "factors": [n for _, n in cols]}


def _run_toml(rs: RunSpec) -> str:
    import tomli_w

    content = rs.content()
    content["hash"] = rs.hash
    content["stochveh_version"] = __version__
    return tomli_w.dumps(_toml_safe(content))


def _toml_safe(d):
    if isinstance(d, dict):
        return {str(k): _toml_safe(v) for k, v in d.items()}
    if isinstance(d, (list, tuple)):
        return [_toml_safe(v) for v in d]
    return d


def prepare_study(study: Path | str | StudySpec, out: Path | str | None = None, overrides=None,
                  force: bool = False, _locked: bool = False) -> StudyRun:
    """Validate the study and lay out its folder (idempotent: an identical study is resumed)."""
    spec = study if isinstance(study, StudySpec) else load_study(study, overrides)
    runs = spec.runs()
    spec.check_runs(runs)
    out_dir = Path(out) if out is not None else default_out(spec)
    if not _locked:
        with _storage_errors(out_dir), StudyLock(out_dir):
            return _prepare(spec, runs, out_dir, force)
    return _prepare(spec, runs, out_dir, force)


@contextmanager
def _storage_errors(out_dir: Path):
    """Turn "cannot write the study folder" errors (disk full, read-only, no permission) into one-line
    :class:`StoreError` messages; anything else passes through."""
    try:
        yield
    except (OSError, sqlite3.Error) as exc:
        problem = storage_problem(exc)
        if problem is None:
            raise
        raise StoreError(f"{out_dir}: cannot write the study folder: {problem}; runs done before are kept — "
                         "free some space (or make the folder writable) and run the same command again") from None


def _prepare(spec: StudySpec, runs: list[RunSpec], out_dir: Path, force: bool) -> StudyRun:
    from ..results.store import create_store

    study_hash = spec.study_hash(runs)
    mpath = out_dir / "study.json"
    old = None
    if mpath.exists():
        try:
            old = read_manifest(out_dir)
        except StoreError:
            if force:
                old = {}
            elif not _run_specs_agree(out_dir, runs):
                raise StoreError(f"{mpath}: damaged, and the run specs in {out_dir / 'runs'} are not this study's; "
                                 "use another --out, or --force to start the folder over") from None
            # a damaged manifest of this very study: prepared again below, results kept
    if old is not None:
        if old.get("study_hash") == study_hash:
            notes = _ensure_prepared(out_dir, runs, old)
            return StudyRun(out_dir, old, spec, notes)
        if not force:
            raise SpecError(out_dir, "study.json", "the same study (this folder holds another study or another "
                            "version of it; use another --out, or --force to start it over)", old.get("name"))
        import shutil

        for name in ("results.zarr", "catalog.sqlite", "catalog.sqlite-wal", "catalog.sqlite-shm", "runs", "report",
                     "exports", "design.csv", "study.json"):
            p = out_dir / name
            if p.is_dir():
                shutil.rmtree(p)
            elif p.exists():
                p.unlink()
    out_dir.mkdir(parents=True, exist_ok=True)
    channels = _channels(spec)
    n_time, rate = _n_time(runs)
    if rate <= 0:
        raise SpecError(spec.file, "scenario.output_rate", "a positive output rate")
    time_axis = np.arange(n_time) / rate
    names = [c.name for c in spec.columns]
    design = np.array([[v if isinstance(v, (int, float)) and not isinstance(v, bool) else np.nan
                        for v in (rs.design[n] for n in names)] for rs in runs], dtype=float).reshape(len(runs), len(names))
    unit = np.array([[rs.unit_design[n] for n in names] for rs in runs], dtype=float).reshape(len(runs), len(names))

    atomic_write(out_dir / "study.toml", spec.text)
    atomic_write(out_dir / "design.csv", _design_csv(spec, runs))
    _write_run_specs(out_dir, runs)
    d = spec.raw.design
    attrs = {
        "name": spec.name, "seed": spec.seed, "study_hash": study_hash, "stochveh_version": __version__,
        "template": spec.template, "design_method": d.method,
        # a matrix design's size is its file's row count, not the (unused) `samples` default
        "design_options": json.dumps({**({"rows": len({rs.sample for rs in runs if rs.sample >= 0}), "file": str(d.file)}
                                         if d.method == "matrix" else {"samples": d.samples}),
                                      "include_nominal": d.include_nominal, **(d.model_extra or {})}),
        "n_factors": len(names), "output_rate": rate, "terrain_kind": spec.terrain_kind,
    }
    create_store(out_dir / "results.zarr", len(runs), channels, time_axis, names, design, unit, attrs,
                 applied=_applied(spec, runs))
    notes = _ensure_catalog(out_dir, runs)
    manifest = {
        **attrs, "n_runs": len(runs), "n_time": n_time, "channels": channels,
        "factors": [{"name": c.name, "paths": list(c.paths), "kind": c.kind, "dist": c.marginal.describe(),
                     "tags": list(c.tags)} for c in spec.columns],
        "grid": {k: list(v) for k, v in spec.raw.grid.items()},
        "populations": [p[0] for p in spec.populations()],
        "source": str(spec.file.resolve()), "overrides": {k: cli_value_text(v) for k, v in spec.overrides.items()},
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "outputs": spec.raw.outputs.model_dump(),
        "execution": spec.raw.execution.model_dump(), "analysis": spec.raw.analysis,
        "description": spec.raw.description, "template_hooks": _template_hooks(spec),
    }
    (out_dir / "cache").mkdir(exist_ok=True)
    atomic_write(mpath, json.dumps(manifest, indent=1, default=str))
    return StudyRun(out_dir, manifest, spec, notes)


def open_study_run(study_dir: Path | str) -> StudyRun:
    d = Path(study_dir)
    return StudyRun(d, read_manifest(d))


def _run_specs_agree(out_dir: Path, runs: list[RunSpec]) -> bool:
    """True when the folder's run specs are those of ``runs`` (every one present has the same hash)."""
    seen = 0
    for rs in runs:
        p = out_dir / "runs" / rs.run_id / "run.toml"
        try:
            text = p.read_text()
        except (OSError, UnicodeDecodeError):
            continue
        if f'hash = "{rs.hash}"' not in text:
            return False
        seen += 1
    return seen > 0


def _write_run_specs(out_dir: Path, runs: list[RunSpec]) -> int:
    """Write every missing or damaged ``runs/<id>/run.toml``; returns how many were written."""
    n = 0
    for rs in runs:
        p = out_dir / "runs" / rs.run_id / "run.toml"
        try:
            ok = p.exists() and f'hash = "{rs.hash}"' in p.read_text()
        except (OSError, UnicodeDecodeError):
            ok = False
        if not ok:
            atomic_write(p, _run_toml(rs))
            n += 1
    return n


def _ensure_prepared(out_dir: Path, runs: list[RunSpec], manifest: dict) -> list[str]:
    """A prepared folder of this study: put back what a damage removed — missing run specs, a
    missing or empty catalog (rebuilt from the results) — and check the store; returns notes."""
    from ..results.store import catalog_state, open_data

    notes = []
    n = _write_run_specs(out_dir, runs)
    if n:
        notes.append(f"{n} missing run spec(s) written again")
    if not (out_dir / "design.csv").is_file():
        atomic_write(out_dir / "design.csv", _design_csv_from_specs(out_dir, manifest))
        notes.append("design.csv written again")
    open_data(out_dir / "results.zarr", (len(runs), len(manifest["channels"]), int(manifest["n_time"])))
    return notes + _ensure_catalog(out_dir, runs)


def _ensure_catalog(out_dir: Path, runs: list[RunSpec]) -> list[str]:
    """Rows for every run in the catalog; a missing or empty catalog is rebuilt from the results
    (done records and verified chunks); a damaged one is a one-line :class:`StoreError`."""
    from ..results.store import catalog_state

    state, detail = catalog_state(out_dir)
    if state == "damaged":
        raise StoreError(f"{out_dir}: {detail}; the results are kept — `stochveh repair {out_dir}` rebuilds it")
    if state in ("missing", "empty"):
        counts = rebuild_catalog(out_dir, {rs.index: rs.hash for rs in runs})
        return [f"{detail}; rebuilt from the results ({counts['done']} done, {counts['pending']} pending)"] \
            if counts["done"] else []
    cat = Catalog(out_dir / "catalog.sqlite")
    cat.add_runs([(rs.index, rs.hash) for rs in runs])
    cat.close()
    return []


def rebuild_catalog(study_dir: Path, hashes: dict[int, str], keep_existing: bool = False) -> dict[str, int]:
    """Write ``catalog.sqlite`` from the done records: a run whose ``runs/<id>/done.json`` names its
    hash and whose chunk passes the recorded crc32 is done, the others pending. With
    ``keep_existing`` the rows of a readable catalog are merged in: a done row stays done only if
    its chunk verifies, a failed row stays failed. Returns the counts by status."""
    from ..results.store import check_block, open_data, rebuilt_rows

    study_dir = Path(study_dir)
    rows = rebuilt_rows(study_dir, len(hashes), hashes)
    path = study_dir / "catalog.sqlite"
    if keep_existing and path.is_file():
        old = {r["idx"]: r for r in Catalog(path).rows()}
        arr = open_data(study_dir / "results.zarr")
        for row in rows:
            o = old.get(row["idx"])
            if o is None or o["hash"] != hashes[row["idx"]] or row["status"] == "done":
                continue
            if o["status"] == "done" and check_block(arr, o["idx"], o["checksum"])[0] is not None:
                row.update({k: o[k] for k in row})
            elif o["status"] == "failed":
                row.update({k: o[k] for k in row})
    tmp = path.with_name(f".{path.name}.{os.getpid()}.rebuild")
    for p in (tmp, tmp.with_name(tmp.name + "-wal"), tmp.with_name(tmp.name + "-shm")):
        p.unlink(missing_ok=True)
    cat = Catalog(tmp)
    cat.restore(rows)
    cat.close()
    with open(tmp, "rb") as fh:
        os.fsync(fh.fileno())
    for suffix in ("-wal", "-shm"):
        path.with_name(path.name + suffix).unlink(missing_ok=True)
    os.replace(tmp, path)
    counts = {s: 0 for s in ("pending", "running", "done", "failed")}
    for r in rows:
        counts[r["status"]] += 1
    return counts


def _design_csv_from_specs(study_dir: Path, manifest: dict) -> str:
    """design.csv written again from the run specs (the same text ``prepare`` wrote)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    cond = list(manifest.get("grid", {}))
    names = [f["name"] for f in manifest["factors"]]
    w.writerow(["run", "run_id", "population", "sample", *cond, *names, "hash"])
    for i in range(int(manifest["n_runs"])):
        rs = load_run_spec(study_dir, i)
        w.writerow([i, f"r{i:06d}", rs["population"], rs["sample"], *[rs["conditions"][k] for k in cond],
                    *[repr(rs["design"][n]) if isinstance(rs["design"][n], float) else rs["design"][n] for n in names],
                    rs["hash"]])
    return buf.getvalue()


# ---------------------------------------------------------------------------------------------
def load_run_spec(study_dir: Path, index: int) -> dict[str, Any]:
    import tomllib

    with open(Path(study_dir) / "runs" / f"r{index:06d}" / "run.toml", "rb") as fh:
        return tomllib.load(fh)


_MANIFESTS: dict[str, dict] = {}
_CATALOGS: dict[tuple[str, int], Catalog] = {}

#: status of a run_one result when the study folder cannot be written (disk full, read-only):
#: not a failure of the run, a reason to stop the study (the run stays pending)
STORAGE = "storage"

_STORAGE_ERRNOS = {errno.ENOSPC, errno.EROFS, errno.EDQUOT, errno.EACCES, errno.EPERM, errno.EIO, errno.EFBIG}
_SQLITE_STORAGE = ("disk is full", "readonly", "read-only", "unable to open database", "disk i/o error")


def storage_problem(exc: BaseException) -> str | None:
    """A one-line description when ``exc`` (or an exception it wraps) means the study folder cannot be
    written — no space left, read-only, no permission, I/O error — else ``None``."""
    seen = set()
    e: BaseException | None = exc
    while e is not None and id(e) not in seen:
        seen.add(id(e))
        if isinstance(e, OSError) and e.errno in _STORAGE_ERRNOS:
            return os_error_text(e)
        if isinstance(e, sqlite3.OperationalError) and any(t in str(e).lower() for t in _SQLITE_STORAGE):
            return f"catalog.sqlite: {e}"
        e = e.__cause__ or e.__context__
    return None


def process_catalog(study_dir: Path) -> Catalog:
    """This process's catalog connection for ``study_dir`` (one per process, reused by every run)."""
    key = (str(study_dir), os.getpid())
    cat = _CATALOGS.get(key)
    if cat is None:
        cat = _CATALOGS[key] = Catalog(Path(study_dir) / "catalog.sqlite")
    return cat


def _timeout_handler(signum, frame):
    raise TimeoutError("run exceeded its time limit")


@contextmanager
def _soft_timeout(seconds: float | None):
    """SIGALRM after ``seconds``: interrupts Python code of the run (main thread of a process only; the
    coordinator's hard limit covers the rest, see executors)."""
    if not seconds or threading.current_thread() is not threading.main_thread() or not hasattr(signal, "setitimer"):
        yield
        return
    old = signal.signal(signal.SIGALRM, _timeout_handler)
    signal.setitimer(signal.ITIMER_REAL, float(seconds))
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def run_one(task: tuple[str, int] | tuple[str, int, float | None]) -> tuple[int, str, str, float]:
    """Worker entry point: run one member and write its results; returns (index, status, reason, wall).

    ``status`` is ``done``, ``failed`` (the run raised, diverged or overran ``timeout`` seconds; the
    reason is in the catalog) or :data:`STORAGE` (the study folder could not be written; nothing of
    this run was recorded and the coordinator stops the study). A run already ``done`` in the catalog
    (a duplicate dispatch) is not run or written again.
    """
    study_dir, index = Path(task[0]), int(task[1])
    timeout = task[2] if len(task) > 2 else None
    cat = process_catalog(study_dir)
    worker = f"{socket.gethostname()}:{os.getpid()}"
    try:  # read the run spec, import its template and terrain kind: not part of the timed run
        loaded, load_error = _load(study_dir, index), None
    except Exception as exc:  # noqa: BLE001 - recorded as the run's failure below
        loaded, load_error = None, exc
    t0 = time.perf_counter()
    try:
        if not cat.mark_running(index, worker):
            return index, "done", "already done", 0.0
    except Exception as exc:
        problem = storage_problem(exc)
        if problem is None:
            raise
        return index, STORAGE, problem, 0.0
    if load_error is not None:
        return _record_failure(cat, index, time.perf_counter() - t0, _reason(load_error))
    try:
        with _soft_timeout(timeout):
            block, scalars = _simulate(study_dir, index, *loaded)
    except KeyboardInterrupt:
        raise
    except BaseException as exc:  # noqa: BLE001 - every failure of a member is recorded, the study goes on
        wall = time.perf_counter() - t0
        reason = _reason(exc)
        return _record_failure(cat, index, wall, reason)
    from ..results.chunks import chunk_stat
    from ..results.store import write_done_record, write_run

    try:
        checksum = write_run(study_dir / "results.zarr", index, block)
        chunk = chunk_stat(study_dir / "results.zarr", index)  # the file as written (resume's stamp)
        wall = time.perf_counter() - t0
        row = cat.row(index) or {}
        write_done_record(study_dir, index, {"hash": row.get("hash", ""), "checksum": checksum, "scalars": scalars,
                                             "wall": wall, "attempts": row.get("attempts", 1), "worker": worker,
                                             "finished": time.time(), **({"chunk": list(chunk)} if chunk else {})})
        cat.mark_done(index, wall, scalars, checksum)
    except Exception as exc:
        # the study folder cannot take the results (disk full, a damaged store): a storage problem that
        # stops the study, never a failure of this run
        wall = time.perf_counter() - t0
        problem = storage_problem(exc)
        if problem is None:
            problem = exc.args[0] if isinstance(exc, StoreError) and exc.args else \
                f"results.zarr: cannot store the results ({type(exc).__name__}: {' '.join(str(exc).split())[:160]})"
        return index, STORAGE, problem, wall
    _digest(study_dir, index, block, checksum, *loaded)
    return index, "done", "", wall


def _digest(study_dir: Path, index: int, block: np.ndarray, checksum: str, manifest: dict, rs: dict, tpl) -> None:
    """The run's digest for the report (:mod:`stochveh.analysis.digest`), after the run is done:
    a cache, so any problem only leaves it to the report to compute."""
    try:
        from ..analysis.digest import run_digest, template_analysis_channels
        from ..results.store import time_axis

        run_digest(study_dir, index, block, checksum, manifest, time_axis(study_dir), template_analysis_channels(manifest, tpl))
    except Exception:  # noqa: BLE001 - never a failure of the run
        pass


def _record_failure(cat: Catalog, index: int, wall: float, reason: str) -> tuple[int, str, str, float]:
    try:
        cat.mark_failed(index, wall, reason)
    except Exception as exc:
        problem = storage_problem(exc)
        if problem is None:
            raise
        return index, STORAGE, problem, wall
    return index, "failed", reason, wall


def lost_run(task: tuple, reason: str, wall: float) -> tuple[int, str, str, float]:
    """Coordinator side: record a run whose worker died or was killed (executors' ``lost`` callback)."""
    return _record_failure(process_catalog(Path(task[0])), int(task[1]), wall, reason)


def _reason(exc: BaseException) -> str:
    if isinstance(exc, TimeoutError):
        return f"timeout: {exc}"
    if isinstance(exc, (SimulationDiverged, StochvehError)):
        return f"{type(exc).__name__}: {exc}"
    tb = traceback.extract_tb(exc.__traceback__)
    where = f" (at {Path(tb[-1].filename).name}:{tb[-1].lineno})" if tb else ""
    return f"{type(exc).__name__}: {exc}{where}"


def warm_worker() -> None:
    """Start-up of a worker process: import what every run needs (template and terrain registries,
    the store), so that a run's time limit does not pay for it."""
    from ..results import store  # noqa: F401
    from ..terrain import TERRAINS
    from ..vehicles import TEMPLATES

    TEMPLATES.load_plugins()
    TERRAINS.load_plugins()


def _load(study_dir: Path, index: int) -> tuple[dict, dict, Any]:
    """(manifest, run spec, template) of run ``index``; imports the template and terrain kinds."""
    from ..spec.study import resolve_template
    from ..terrain import TERRAINS

    key = str(study_dir.resolve())
    manifest = _MANIFESTS.get(key)
    if manifest is None:
        manifest = json.loads((study_dir / "study.json").read_text())
        _MANIFESTS[key] = manifest
    rs = load_run_spec(study_dir, index)
    tpl = resolve_template(rs["template"], None)
    TERRAINS.load_plugins()
    return manifest, rs, tpl


def _simulate(study_dir: Path, index: int, manifest: dict, rs: dict, tpl) -> tuple[np.ndarray, dict]:
    from ..terrain.base import TerrainContext, build_terrain

    params = ParameterTree(_tuples(rs["model"]))
    scenario = ParameterTree(_tuples(rs["scenario"]))
    terrain_params = ParameterTree(_tuples(rs["terrain"]))
    seed = int(rs["seed"])
    fixed = rs["terrain"].get("seed", -1)
    if isinstance(fixed, (int, float)) and fixed >= 0:  # terrain.seed fixes the realisation
        tseed = np.random.SeedSequence(int(fixed))
    else:
        tseed = np.random.SeedSequence(seed, spawn_key=tuple(rs["terrain_seed_key"]))
    mseed = np.random.SeedSequence(seed, spawn_key=tuple(rs["model_seed_key"]))
    ctx = TerrainContext(base_dir=Path(rs["base_dir"]), cache_dir=study_dir / "cache",
                         extra={"path_length": tpl.travel_length(params, scenario)})
    terrain = build_terrain(rs["terrain_kind"], terrain_params, tseed, ctx)
    kwargs = {}
    if getattr(tpl, "needs_workdir", False):
        kwargs["workdir"] = study_dir / "runs" / f"r{index:06d}" / "work"
    result = tpl.simulate(params, scenario, terrain, mseed, **kwargs)
    result.check_finite()
    chans = manifest["channels"]
    n_t = int(manifest["n_time"])
    block = np.full((len(chans), n_t), np.nan)
    for k, ch in enumerate(chans):
        v = np.asarray(result.channels[ch["name"]], dtype=float)
        m = min(v.size, n_t)
        block[k, :m] = v[:m]
    return block, {k: float(v) for k, v in result.scalars.items()}


def _tuples(d: dict) -> dict:
    return {k: (tuple(v) if isinstance(v, list) else v) for k, v in d.items()}


# ---------------------------------------------------------------------------------------------
def hard_limit(timeout: float | None) -> float | None:
    """The coordinator's kill deadline for a run with time limit ``timeout`` [s]: the limit plus a
    grace of max(1 s, 10 %) so that a run interruptible by SIGALRM fails cleanly first."""
    return None if not timeout else float(timeout) + max(1.0, 0.1 * float(timeout))


def _clean_partials(study_dir: Path) -> None:
    """Remove temporary chunk files (``*.partial``) left in the store by a killed worker."""
    root = study_dir / "results.zarr" / "data" / "c"
    if not root.is_dir():
        return
    stack = [root]
    while stack:
        with os.scandir(stack.pop()) as entries:
            for e in entries:
                if e.is_dir(follow_symlinks=False):
                    stack.append(Path(e.path))
                elif e.name.endswith(".partial"):
                    try:
                        os.unlink(e.path)
                    except OSError:
                        pass


def execute(sr: StudyRun, jobs: int | None = 1, executor: str = "auto", progress: bool = True,
            timeout: float | None = None, retries: int = 0, verify: bool | str = True, console=None,
            **executor_options) -> RunSummary:
    """Run every member of a prepared study that is not done. Caller holds the lock.

    A done run whose chunk no longer matches its checksum (a torn or lost write) is run again;
    a chunk verified before and unchanged since (same size and mtime) is not read again unless
    ``verify="full"`` (:func:`~stochveh.results.store.check_done_chunks`).
    ``timeout`` [s] limits each run: SIGALRM inside the worker at the limit, and the coordinator
    kills the worker at :func:`hard_limit` (process and dask executors). Raises
    :class:`StoreError` when the study folder cannot be written (disk full, read-only): the runs
    done so far are kept, the rest stay pending for a resume.
    """
    from ..results.store import check_done_chunks, open_data
    from .executors import make_executor

    m = sr.manifest
    arr = open_data(sr.dir / "results.zarr", (sr.n_runs, len(m["channels"]), int(m["n_time"])))
    cat = sr.catalog
    cat.reset_interrupted()
    _clean_partials(sr.dir)
    if verify:
        rows = cat.rows()
        bad = check_done_chunks(sr.dir, arr, rows, full=verify == "full")
        if bad:
            cat.mark_pending(bad)
        _adopt_recorded(sr.dir, cat, arr, [r for r in rows if r["status"] != "done" or r["idx"] in bad])
    if executor == "auto" and (jobs or 1) <= 1 and _runs_user_code(m):
        executor = "process"  # a crash of user code (os.abort, a segfault) fails its run, not the study
    todo = cat.indices("pending", "failed") if retries or _rerun_failed(sr) else cat.indices("pending")
    t0 = time.perf_counter()
    executed = 0
    interrupted = False
    storage: str | None = None
    written: list[int] = []
    if todo:
        ex = make_executor(executor, jobs, hard_timeout=hard_limit(timeout), initializer=warm_worker, **executor_options)
        if hasattr(ex, "check_access"):
            ex.check_access(sr.dir)
        bar = _Progress(len(todo), progress, console)
        try:
            attempts = {i: 0 for i in todo}
            queue = list(todo)
            while queue and storage is None:
                retry = []
                for idx, status, reason, wall in ex.map_unordered(run_one, [(str(sr.dir), i, timeout) for i in queue],
                                                                  lost_run):
                    if status == STORAGE:
                        storage = reason
                        break
                    executed += 1
                    if status == "done":
                        written.append(idx)
                    if status == "failed" and attempts[idx] < retries:
                        attempts[idx] += 1
                        retry.append(idx)
                    else:
                        bar.advance(status, idx, reason)
                queue = retry
        except KeyboardInterrupt:
            interrupted = True
            ex.cancel()
            cat.reset_interrupted()
        except BaseException:
            ex.cancel()
            raise
        else:
            if storage is not None:
                ex.cancel()
                try:
                    cat.reset_interrupted()
                except Exception:  # the catalog may be unwritable too: the next resume resets it
                    pass
            else:
                ex.close()
        finally:
            bar.stop()
            if written:
                from ..results.store import stamp_written_chunks

                stamp_written_chunks(sr.dir, written)
    counts, failures = cat.counts(), cat.failures()
    cat.close()
    _close_catalogs(sr.dir)
    if storage is not None:
        c = counts
        raise StoreError(f"{sr.dir}: cannot write the study's results: {storage}; the {c['done']} runs done are "
                         "kept — free some space (or make the folder writable) and run the same command again "
                         "to resume")
    return RunSummary(sr.dir, counts, failures, time.perf_counter() - t0, executed, interrupted)


def _close_catalogs(study_dir: Path) -> None:
    """Close this process's cached catalog connection of ``study_dir`` (the serial executor's)."""
    cat = _CATALOGS.pop((str(study_dir), os.getpid()), None)
    if cat is not None:
        cat.close()


def _adopt_recorded(study_dir: Path, cat: Catalog, arr, rows: list[dict]) -> None:
    """Runs the catalog does not have as done but whose done record and chunk verify (a kill between
    the record and the catalog commit, a commit lost in a power cut) are done: restored, not re-run."""
    from ..results.store import check_block, done_record_path, read_done_record

    adopt = []
    for r in rows:
        if r["status"] == "failed" or not done_record_path(study_dir, r["idx"]).exists():
            continue
        rec = read_done_record(study_dir, r["idx"])
        if rec is None or rec.get("hash") != r["hash"] or check_block(arr, r["idx"], rec["checksum"])[0] is None:
            continue
        adopt.append({**r, "status": "done", "attempts": max(int(r["attempts"] or 0), int(rec.get("attempts", 1))),
                      "finished": rec.get("finished"), "wall": rec.get("wall"), "worker": rec.get("worker"),
                      "error": None, "scalars": json.dumps(rec.get("scalars") or {}), "checksum": rec["checksum"]})
    if adopt:
        cat.restore(adopt)
        from ..results.store import stamp_written_chunks

        stamp_written_chunks(study_dir, [r["idx"] for r in adopt])  # verified just above


def _runs_user_code(manifest: dict) -> bool:
    """True for templates that run the user's own code (a Python function, an external solver)."""
    t = str(manifest.get("template", ""))
    return t.startswith("python:") or t == "external"


def _rerun_failed(sr: StudyRun) -> bool:
    return bool(sr.manifest.get("execution", {}).get("retry_failed", False))


class _Progress:
    """Progress of the runs of one execute call.

    ``enabled``: ``True`` a rich progress bar (a terminal); ``"log"`` one line on stderr every
    ``interval`` seconds (default 10 s, env ``STOCHVEH_PROGRESS_INTERVAL``) and at the end --
    done/failed/pending, rate, ETA -- for output that goes to a file or pipe; ``False`` nothing.
    """

    def __init__(self, total: int, enabled, console=None, interval: float | None = None):
        self.enabled = enabled
        self.total = total
        self.done = 0
        self.failed = 0
        self.t0 = time.perf_counter()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = None
        if enabled == "log":
            if interval is None:
                try:
                    interval = float(os.environ.get("STOCHVEH_PROGRESS_INTERVAL", "10"))
                except ValueError:
                    interval = 10.0
            self.interval = max(0.05, interval)
            self._thread = threading.Thread(target=self._ticker, name="stochveh-progress", daemon=True)
            self._thread.start()
        elif enabled:
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

            self.p = Progress(TextColumn("[bold]runs"), BarColumn(), MofNCompleteColumn(), TextColumn("{task.fields[info]}"),
                              TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn(), console=console, transient=False)
            self.task = self.p.add_task("runs", total=total, info="")
            self.p.start()

    def line(self) -> str:
        """``runs: 12/128 finished (11 done, 1 failed, 116 pending), 0.8 runs/s, elapsed 15 s, ETA 2 min 25 s``."""
        with self._lock:
            done, failed = self.done, self.failed
        finished = done + failed
        wall = time.perf_counter() - self.t0
        rate = finished / wall if wall > 0 else 0.0
        pending = self.total - finished
        eta = _duration(pending / rate) if rate > 0 else "unknown"
        return (f"runs: {finished}/{self.total} finished ({done} done, {failed} failed, {pending} pending), "
                f"{rate:.3g} runs/s, elapsed {_duration(wall)}, ETA {eta if pending else '0 s'}")

    def _ticker(self) -> None:
        while not self._stop.wait(self.interval):
            print(self.line(), file=sys.stderr, flush=True)

    def advance(self, status: str, idx: int, reason: str) -> None:
        with self._lock:
            if status == "failed":
                self.failed += 1
            else:
                self.done += 1
        if self.enabled is True:
            self.p.update(self.task, advance=1, info=f"[red]{self.failed} failed" if self.failed else "")

    def stop(self) -> None:
        if self.enabled == "log":
            self._stop.set()
            if self._thread is not None:
                self._thread.join()
            print(self.line(), file=sys.stderr, flush=True)
        elif self.enabled:
            self.p.stop()


def _duration(seconds: float) -> str:
    """``42 s``, ``3 min 5 s``, ``2 h 10 min``."""
    s = int(round(seconds))
    if s < 60:
        return f"{s} s"
    if s < 3600:
        return f"{s // 60} min {s % 60} s"
    return f"{s // 3600} h {(s % 3600) // 60} min"


def run_study(study: Path | str, out: Path | str | None = None, overrides=None, jobs: int | None = None,
              executor: str | None = None, progress: bool = True, report: bool = True, force: bool = False,
              timeout: float | None = None, retries: int | None = None, console=None, verify: bool | str = True,
              **executor_options) -> RunSummary:
    """Prepare (or resume) and execute a study, then write its report. Holds the folder lock.

    ``jobs``/``executor``/``timeout``/``retries``/``scheduler`` given here (the command line) take
    precedence over the study's ``[execution]`` table. A ``scheduler`` address implies the dask
    executor. The dask executor's LocalCluster has one worker per core unless ``jobs`` is given
    (here or in the study file). ``verify="full"`` re-reads every done run's chunk (``--verify``);
    by default only chunks changed since they were last verified are read.
    """
    from . import noop

    with noop.capture_inputs() as opened:  # what the study is made from (the no-op resume's record)
        study_sha = None if isinstance(study, StudySpec) else noop.file_sha(study)
        spec = study if isinstance(study, StudySpec) else load_study(study, overrides)
        out_dir = Path(out) if out is not None else default_out(spec)
        jobs, executor, timeout, retries = _execution_settings(spec, jobs, executor, timeout, retries, executor_options)
    if "batch" in executor_options:  # batch executors: job logs and job ids in the study folder
        executor_options.setdefault("study_dir", out_dir)
    with _storage_errors(out_dir), StudyLock(out_dir):
        noop.forget(out_dir)
        with noop.capture_inputs() as prepared:
            sr = prepare_study(spec, out_dir, force=force, _locked=True)
        inputs = noop.input_stats(opened + prepared, out_dir)
        in_process = executor == "serial" or (executor == "auto" and (jobs or 1) <= 1)
        if report and spec.raw.outputs.report and not in_process:  # the report's imports, while the workers run
            # (not with runs in this process: their own imports would share the import locks)
            from ..report.html import preload

            preload(spec.raw.outputs.figures or "interactive")
        summary = execute(sr, jobs=jobs, executor=executor, progress=progress, timeout=timeout, retries=retries,
                          console=console, verify=verify, **executor_options)
        summary.extra["notes"] = sr.notes
        c = summary.counts
        if study_sha is not None and not summary.interrupted and not c.get("pending") and not c.get("running"):
            noop.record(out_dir, Path(study), study_sha, overrides, inputs, sr.manifest, spec.raw.outputs.report,
                        retries, _rerun_failed(sr))
        if report and not summary.interrupted and spec.raw.outputs.report:
            from ..report.html import write_report

            t0 = time.perf_counter()
            summary.report = write_report(sr.dir)
            summary.extra["report_seconds"] = time.perf_counter() - t0
    return summary


_ADDRESS = re.compile(r"^(?:(?:tcp|tls|ws|wss|ucx)://)?(?:\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.\-]+):\d{1,5}$")


def _execution_settings(spec: StudySpec, jobs, executor, timeout, retries, options: dict):
    """Resolve and check the execution settings (command line over ``[execution]``); SpecError naming
    ``--option`` or ``execution.key`` for a bad one. ``options`` gets the scheduler address."""
    from ..units import to_si
    from .executors import executor_names

    ex = spec.raw.execution
    cli = "<command line>"
    if jobs is not None and (isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1):
        raise SpecError(cli, "--jobs", "a whole number of workers >= 1", jobs)
    where_ex = (cli, "--executor") if executor is not None else (spec.file, "execution.executor")
    executor = executor or ex.executor
    names = executor_names()
    if executor not in names:
        raise SpecError(*where_ex, f"one of {', '.join(names)}", executor)
    scheduler = options.get("scheduler")
    where_sch = (cli, "--scheduler")
    if scheduler is None and ex.scheduler:
        scheduler, where_sch = ex.scheduler, (spec.file, "execution.scheduler")
    if scheduler is not None:
        if not isinstance(scheduler, str) or not _ADDRESS.match(scheduler.strip()):
            raise SpecError(*where_sch, "a Dask scheduler address tcp://HOST:PORT", scheduler)
        if executor == "auto":
            executor = "dask"
        elif executor != "dask":
            raise SpecError(*where_sch, f"--executor dask (a scheduler address is used by the dask executor only, "
                            f"not {executor!r})", scheduler)
        options["scheduler"] = scheduler.strip()
    from .executors import BATCH_EXECUTORS

    if executor in BATCH_EXECUTORS:  # worker jobs from [execution.batch]; --jobs N: at most N jobs
        options["batch"] = ex.batch.model_dump() if ex.batch is not None else {}
        options["study_name"] = spec.raw.name
    if jobs is None:
        jobs = ex.jobs if ("jobs" in ex.model_fields_set or executor not in ("dask", *BATCH_EXECUTORS)) else None
    if timeout is not None:
        if isinstance(timeout, bool) or not isinstance(timeout, (int, float)) or not (math.isfinite(timeout) and timeout > 0):
            raise SpecError(cli, "--timeout", "a positive number of seconds", timeout)
        timeout = float(timeout)
    elif ex.timeout is not None:
        timeout = to_si(ex.timeout, "s", file=spec.file, key="execution.timeout")
        if not (math.isfinite(timeout) and timeout > 0):
            raise SpecError(spec.file, "execution.timeout", "a positive duration (e.g. '10 min')", ex.timeout)
    if retries is not None:
        if isinstance(retries, bool) or not isinstance(retries, int) or not 0 <= retries <= 100:
            raise SpecError(cli, "--retries", "a whole number from 0 to 100", retries)
    else:
        retries = ex.retries
    return jobs, executor, timeout, retries


# ---------------------------------------------------------------------------------------------
def folder_spec(study_dir: Path | str, manifest: dict | None = None) -> StudySpec:
    """The study of a folder, from its own copy ``study.toml`` (not the source file, which may have
    been edited since), resolved where the source was (relative model files, CSV designs) and with
    the recorded ``--set`` overrides."""
    d = Path(study_dir)
    copy = d / "study.toml"
    try:
        text = copy.read_text()
    except (OSError, UnicodeDecodeError):
        raise StoreError(f"{copy}: missing or unreadable; run the original study file again with "
                         f"`stochveh run STUDY --out {d}`") from None
    if manifest is not None and manifest.get("source"):
        source = Path(manifest["source"])
    else:
        try:
            base = Path(load_run_spec(d, 0)["base_dir"])
        except (OSError, KeyError, ValueError):
            base = d
        source = base / "study.toml"
    overrides = (manifest or {}).get("overrides") or {}
    sets = [f"{k}={v}" for k, v in overrides.items()] if isinstance(overrides, dict) else []
    return load_study(source, sets or None, text=text)


def repair_study(study_dir: Path | str) -> dict[str, Any]:
    """Put a damaged study folder back in order without losing a verified result (``stochveh repair``).

    * ``study.json`` damaged: written again from the folder's ``study.toml`` when that reproduces
      the run specs in ``runs/``;
    * store metadata (``results.zarr/**/zarr.json``) damaged or missing: written again from
      ``study.json``; chunks are not touched;
    * run specs and ``design.csv`` missing: written again;
    * ``catalog.sqlite`` missing, empty or damaged (a damaged one is kept as
      ``catalog.sqlite.damaged``): rebuilt — a run is done when its done record's checksum matches
      its chunk; a readable catalog's done rows are kept when their chunk verifies, failed rows stay;
      every other run is pending, for the next ``stochveh run``/``resume``.

    Returns ``{"fixed": [what was written], "counts": {status: n}}``.
    """
    d = Path(study_dir)
    if not d.is_dir():
        raise SpecError(d, "", "a study folder made by `stochveh run` or `stochveh prepare` (no such folder)")
    if not any((d / n).exists() for n in ("study.json", "study.toml", "runs", "results.zarr")):
        raise SpecError(d, "", "a study folder made by `stochveh run` or `stochveh prepare` (no study.json)")
    fixed: list[str] = []
    with _storage_errors(d), StudyLock(d):
        from ..results.store import catalog_state

        try:
            manifest = read_manifest(d)
        except StoreError:
            manifest = None
        state, detail = catalog_state(d)
        if state == "damaged":
            for suffix in ("", "-wal", "-shm"):
                p = d / f"catalog.sqlite{suffix}"
                if p.exists():
                    os.replace(p, d / f"catalog.sqlite.damaged{suffix}")
            fixed.append("catalog.sqlite (the damaged one is kept as catalog.sqlite.damaged)")
        spec, runs = None, None
        try:
            spec = folder_spec(d, manifest)
            runs = spec.runs()
        except (StochvehError, OSError):
            spec = None
        if spec is not None and manifest is not None and spec.study_hash(runs) != manifest["study_hash"]:
            spec = None  # the copy no longer gives this study (a referenced file changed): use what is there
        if manifest is None:
            if spec is None or not _run_specs_agree(d, runs):
                raise StoreError(f"{d / 'study.json'}: damaged, and the folder's study.toml does not reproduce its run "
                                 f"specs; run the original study file with its --set options: `stochveh run STUDY --out {d}`")
            spec.check_runs(runs)
            manifest = _prepare(spec, runs, d, force=False).manifest
            fixed.append("study.json")
        fixed += _repair_store_metadata(d, manifest)
        if spec is not None:
            n = _write_run_specs(d, runs)
            if n:
                fixed.append(f"{n} run spec(s)")
        if not _readable_csv(d / "design.csv"):
            try:
                atomic_write(d / "design.csv", _design_csv_from_specs(d, manifest))
                fixed.append("design.csv")
            except (OSError, KeyError, ValueError):
                pass
        hashes = {}
        for i in range(manifest["n_runs"]):
            try:
                hashes[i] = str(load_run_spec(d, i)["hash"])
            except (OSError, KeyError, ValueError):
                hashes[i] = ""
        if state in ("missing", "empty"):
            state, _ = catalog_state(d)  # (a study.json written again above also rebuilt it)
            if state != "ok":
                fixed.append("catalog.sqlite")
        before = None
        if state == "ok":
            cat = Catalog(d / "catalog.sqlite")
            before = {r["idx"]: r["status"] for r in cat.rows()}
            cat.close()
        counts = rebuild_catalog(d, hashes, keep_existing=(state == "ok"))
        if before is not None:
            after = {r["idx"]: r["status"] for r in Catalog(d / "catalog.sqlite").rows()}
            changed = sum(1 for i, s in after.items() if before.get(i) != s)
            if changed:
                fixed.append(f"catalog.sqlite ({changed} run(s) whose status did not match the results)")
        _clean_partials(d)
    return {"fixed": fixed, "counts": counts}


def _readable_csv(path: Path) -> bool:
    try:
        with open(path, newline="") as fh:
            return bool(next(csv.reader(fh), None))
    except (OSError, UnicodeDecodeError, csv.Error):
        return False


def _repair_store_metadata(d: Path, manifest: dict) -> list[str]:
    """Write again every ``zarr.json`` of the store that is missing or unreadable (from study.json);
    a store that is gone entirely is created empty (its runs are then pending)."""
    import shutil

    from ..results.store import DEFAULT_CODEC, chunk_codec, create_store

    z = d / "results.zarr"
    nodes = ["", "data", "time", "design", "unit_design"]
    broken = []
    for node in nodes:
        p = z / node / "zarr.json" if node else z / "zarr.json"
        try:
            meta = json.loads(p.read_bytes())
            if not isinstance(meta, dict) or meta.get("zarr_format") != 3:
                raise ValueError("not zarr v3 metadata")
        except (OSError, ValueError):
            broken.append(node)
    if not broken:
        return []
    n_runs, n_time = int(manifest["n_runs"]), int(manifest["n_time"])
    names = [f["name"] for f in manifest["factors"]]
    keys = ("name", "seed", "study_hash", "stochveh_version", "template", "design_method", "design_options",
            "n_factors", "output_rate", "terrain_kind")
    attrs = {k: manifest[k] for k in keys if k in manifest}
    design = np.full((n_runs, len(names)), np.nan)
    unit = np.full((n_runs, len(names)), np.nan)
    for i in range(n_runs):  # the design values, from the run specs (for a store created anew)
        try:
            rs = load_run_spec(d, i)
        except (OSError, ValueError):
            continue
        for j, n in enumerate(names):
            v = rs.get("design", {}).get(n)
            if isinstance(v, (int, float)) and not isinstance(v, bool):
                design[i, j] = v
            unit[i, j] = rs.get("unit_design", {}).get(n, np.nan)
    fresh = d / ".results.zarr.repair"
    if fresh.exists():
        shutil.rmtree(fresh)
    fresh.mkdir()
    create_store(fresh / "results.zarr", n_runs, manifest["channels"], np.arange(n_time) / float(manifest["output_rate"]),
                 names, design, unit, attrs, codec=chunk_codec(z) or DEFAULT_CODEC)  # the chunks' own codec
    if not z.is_dir():
        os.replace(fresh / "results.zarr", z)
        shutil.rmtree(fresh)
        return ["results.zarr (it was missing: created empty)"]
    for node in broken:
        src = fresh / "results.zarr" / node
        dst = z / node
        dst.mkdir(parents=True, exist_ok=True)
        atomic_write(dst / "zarr.json", (src / "zarr.json").read_bytes())
        if node in ("time", "design", "unit_design") and not (dst / "c").exists() and (src / "c").exists():
            shutil.copytree(src / "c", dst / "c")
    shutil.rmtree(fresh)
    return [f"results.zarr/{n + '/' if n else ''}zarr.json" for n in broken]
