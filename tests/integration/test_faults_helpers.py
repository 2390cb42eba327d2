"""Shared pieces of the fault-injection tests (no tests here).

* ``response``: the model of most fault tests, run through the ``python`` template
  (``template = "python:<this file>:response"``): a deterministic function of its parameters and
  the run's seed that can sleep (so a run is "in flight" long enough to be killed), hang — where
  SIGALRM reaches it (``hang = 1``: a Python sleep) or where it does not (``hang = 2``: SIGALRM
  blocked in the running thread, then a long sleep: what a stuck numba kernel or C call looks
  like to the runner) — or crash its process (``hang = 3``).
* study-file writers, a CLI launcher (own session, so a test can SIGKILL exactly what it started),
  catalog and store readers.
"""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import time as _time
from pathlib import Path

import numpy as np

from stochveh.vehicles.python_fn import outputs

HERE = Path(__file__).resolve()
PYTHON = sys.executable


@outputs(y=("m", "a decaying oscillation with seeded noise"), z=("1", "a ramp"))
def response(amplitude: float = 1.0, frequency: float = 3.0, sleep: float = 0.0, hang: int = 0, gate: str = "",
             hold: int = 1, time=None, seed=None):
    """y = amplitude * exp(-t) * sin(2 pi frequency t) + 0.01 * N(0, 1) noise from the run's seed.

    ``hang``: 0 normal; 1 hangs in Python (SIGALRM interrupts it); 2 hangs with SIGALRM blocked
    (only killing the process stops it); 3 the process kills itself (a crash, every time).
    ``gate``: a file path; a run with ``hold = 1`` waits while it exists (a test holds runs "in
    flight" with it).
    """
    while gate and hold and os.path.exists(gate):
        _time.sleep(0.02)
    if hang == 3:
        os.kill(os.getpid(), signal.SIGKILL)
    if hang == 2:
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGALRM, signal.SIGINT})
        _time.sleep(600)
    elif hang == 1:
        _time.sleep(600)
    if sleep:
        _time.sleep(sleep)
    noise = np.random.default_rng(seed).standard_normal(time.size)
    return {"y": amplitude * np.exp(-time) * np.sin(2 * np.pi * frequency * time) + 0.01 * noise,
            "z": frequency * time}


def python_study(path: Path, name: str = "faults", samples: int = 12, sleep: float = 0.0, grid: str = "",
                 execution: str = "", seed: int = 11, gate: Path | None = None) -> Path:
    """A study of ``response`` (LHS over amplitude and frequency); returns the study file. Its results
    do not depend on ``sleep`` or ``gate``."""
    text = f"""\
type = "study"
name = "{name}"
seed = {seed}
[model]
template = "python:{HERE}:response"
set = {{ sleep = {sleep}, gate = "{gate or ''}" }}
[scenario]
duration = "0.5 s"
output_rate = "100 Hz"
[design]
method = "lhs"
samples = {samples}
include_nominal = false
[[factors]]
path = "amplitude"
dist = "uniform"
rel = 0.2
[[factors]]
path = "frequency"
dist = "normal"
std = 0.05
{grid}
{execution}
"""
    path.write_text(text)
    return path


def matrix_study(path: Path, rows: list[dict], name: str = "matrix", gate: Path | None = None) -> Path:
    """A study of ``response`` over the given rows (columns amplitude, frequency, hold, hang; CSV design).
    Its results depend on amplitude, frequency and the run index only."""
    cols = ("amplitude", "frequency", "hold", "hang")
    csv_path = path.with_suffix(".csv")
    csv_path.write_text(",".join(cols) + "\n" + "".join(",".join(str(r.get(c, 0)) for c in cols) + "\n" for r in rows))
    path.write_text(f"""\
type = "study"
name = "{name}"
seed = 17
[model]
template = "python:{HERE}:response"
set = {{ gate = "{gate or ''}" }}
[scenario]
duration = "0.5 s"
output_rate = "100 Hz"
[design]
method = "matrix"
file = "{csv_path.name}"
include_nominal = false
[[factors]]
path = "amplitude"
kind = "absolute"
dist = "uniform"
low = 0.0
high = 10.0
[[factors]]
path = "frequency"
kind = "absolute"
dist = "uniform"
low = 0.0
high = 10.0
[[factors]]
path = "hold"
kind = "absolute"
dist = "discrete"
values = [0, 1]
[[factors]]
path = "hang"
kind = "absolute"
dist = "discrete"
values = [0, 1, 2, 3]
""")
    return path


def quarter_car_study(path: Path, name: str = "qc-faults", samples: int = 31, duration: str = "2 s") -> Path:
    """A quarter-car study of 2 x (samples + 1) runs on ISO 8608 class C and E roads."""
    # imported here, not at the top: runs (CLI processes, workers) load this file by its path as the
    # ``python`` template's module, where tests/ is not on sys.path
    from quarter_car_studies import road_classes_study_text

    path.write_text(road_classes_study_text(name, duration, samples))
    return path


# -- processes ------------------------------------------------------------------------------------
def cli(*args, env: dict | None = None, cwd: Path | None = None) -> subprocess.Popen:
    """Start ``stochveh ARGS`` in its own session (so it, and only it, can be killed)."""
    e = dict(os.environ)
    e.pop("FORCE_COLOR", None)
    e.update(env or {})
    return subprocess.Popen([PYTHON, "-m", "stochveh", *map(str, args)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=e, cwd=cwd, start_new_session=True)


def cli_run(*args, timeout: float = 120, **kw) -> tuple[int, str, str]:
    p = cli(*args, **kw)
    try:
        out, err = p.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        kill_session(p)
        out, err = p.communicate()
        raise AssertionError(f"stochveh {args} did not finish in {timeout} s:\n{out}\n{err}")
    return p.returncode, out, err


def kill_session(p: subprocess.Popen) -> None:
    """SIGKILL the process group of a launcher started by :func:`cli` (its session id is its pid)."""
    try:
        os.killpg(p.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass


def alive(pid: int) -> bool:
    """True when ``pid`` exists and is not a zombie."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            state = fh.read().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError, IndexError):
        return False
    return state not in ("Z", "X")


def wait_until(cond, timeout: float = 30.0, every: float = 0.02, what: str = "condition"):
    t_end = _time.monotonic() + timeout
    while _time.monotonic() < t_end:
        v = cond()
        if v:
            return v
        _time.sleep(every)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


# -- catalog and store ----------------------------------------------------------------------------
def catalog_rows(study_dir: Path) -> dict[int, dict]:
    """Rows of catalog.sqlite by run index ({} while the catalog does not exist yet)."""
    path = Path(study_dir) / "catalog.sqlite"
    if not path.exists():
        return {}
    con = sqlite3.connect(f"file:{path}?mode=ro", uri=True, timeout=30)
    try:
        cur = con.execute("SELECT idx, hash, status, attempts, started, finished, worker, error, checksum FROM runs")
        names = [d[0] for d in cur.description]
        return {r[0]: dict(zip(names, r)) for r in cur.fetchall()}
    except sqlite3.OperationalError:  # created but no table yet
        return {}
    finally:
        con.close()


def count(study_dir: Path, status: str) -> int:
    return sum(1 for r in catalog_rows(study_dir).values() if r["status"] == status)


def running_pids(study_dir: Path) -> list[int]:
    out = []
    for r in catalog_rows(study_dir).values():
        if r["status"] == "running" and r["worker"]:
            out.append(int(r["worker"].rpartition(":")[2]))
    return out


def data(study_dir: Path) -> np.ndarray:
    import zarr

    return zarr.open_array(str(Path(study_dir) / "results.zarr" / "data"), mode="r")[:]


def assert_bit_identical(a: np.ndarray, b: np.ndarray) -> None:
    assert a.shape == b.shape and a.dtype == b.dtype == np.float64
    ia, ib = a.view(np.uint64), b.view(np.uint64)
    diff = np.argwhere(ia != ib)
    assert diff.size == 0, f"{len(diff)} values differ, first at {tuple(diff[0])}: {a[tuple(diff[0])]!r} vs {b[tuple(diff[0])]!r}"


def chunk_file(study_dir: Path, index: int) -> Path:
    """The zarr v3 chunk file of run ``index`` (data chunked (1, n_channel, n_time))."""
    return Path(study_dir) / "results.zarr" / "data" / "c" / str(index) / "0" / "0"


def one_error_line(err: str) -> str:
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert len(lines) == 1, f"expected one error line, got:\n{err}"
    assert "Traceback" not in err
    assert lines[0].startswith("stochveh: error: "), lines[0]
    return lines[0]


def session_pids(sid: int) -> list[int]:
    """Live (non-zombie) processes of session ``sid`` — everything a launcher from :func:`cli` started."""
    out = []
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/stat") as fh:
                fields = fh.read().rsplit(")", 1)[1].split()
        except (FileNotFoundError, ProcessLookupError, PermissionError):
            continue
        if int(fields[3]) == sid and fields[0] not in ("Z", "X"):
            out.append(int(d))
    return out
