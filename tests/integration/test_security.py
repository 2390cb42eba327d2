"""Hostile values never run a command they were not given, never write outside the study folder,
and a crash of the user's own code is a recorded run failure (issue 14).

* a parameter value full of shell syntax, substituted into a ``shell = true`` solver command,
  stays one argument (``shlex.quote``): nothing it names is executed;
* an external model whose terrain export names a file outside the run folder is refused at load;
* channel names that are paths (``../../../../X``, ``a/b``) or HTML (``"><img onerror=...>``)
  become plain file names in ``report/figures`` and ``exports``, and are escaped in the report page;
* a Python model function that aborts its process (``os.abort``) fails its run (the default
  executor runs user code in a worker process), the other runs complete;
* the Dask executor's direct kill only hits a child of the coordinator that started before the run.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from stochveh.errors import SpecError
from stochveh.external.solver import SolverSpec, Step, run_solver

from test_faults_helpers import catalog_rows, cli_run

HOSTILE = ["ok; touch PWNED #", "$(touch PWNED2)", "`touch PWNED3`", "a' ; touch PWNED4 ; '", "x\" && touch PWNED5 \""]


@pytest.mark.parametrize("value", HOSTILE)
def test_shell_mode_quotes_every_substituted_value(tmp_path, value):
    spec = SolverSpec((Step("printf '%s\\n' {value} > out.txt", shell=True),))
    run_solver(spec, tmp_path / "w", {"value": value})
    assert not list((tmp_path / "w").glob("PWNED*")) and not list(Path.cwd().glob("PWNED*"))
    assert (tmp_path / "w" / "out.txt").read_text() == value + "\n"  # one argument, verbatim


@pytest.mark.parametrize("name", ["../../../escape.csv", "/tmp/stochveh-escape.csv", "sub/../../escape.csv"])
def test_terrain_export_outside_the_run_folder_is_refused(tmp_path, name):
    from stochveh.external import load_external_model

    data = Path(__file__).resolve().parents[1] / "data" / "external"
    d = tmp_path / "m"
    shutil.copytree(data, d)
    p = d / "adams_like_model.toml"
    p.write_text(p.read_text() + f'\n[external.terrain]\nfile = "{name}"\n')
    with pytest.raises(SpecError, match=r"external\.terrain\.file: expected a file name inside the run directory"):
        load_external_model(p)


MODEL = '''
import numpy as np

def hostile(gain: float = 1.0, time=None):
    """Outputs whose names are paths and HTML."""
    y = gain * np.sin(time)
    return {"../../../../X": y, "a/b": 2 * y, '"><img src=x onerror=alert(1)>': 3 * y}


def aborts(gain: float = 1.0, time=None):
    """Aborts its process (SIGABRT) when gain > 1.05: a crash in user code."""
    import os
    if gain > 1.05:
        os.abort()
    return {"y": gain * time}
'''

STUDY = """\
type = "study"
name = "{name}"
seed = 5
[model]
template = "python:{module}:{fn}"
[scenario]
duration = "1 s"
output_rate = "20 Hz"
[design]
method = "matrix"
file = "rows.csv"
include_nominal = false
[[factors]]
path = "gain"
kind = "absolute"
dist = "uniform"
low = 0.5
high = 1.5
[analysis]
fatigue.enabled = false
sensitivity.enabled = false
reliability.enabled = false
"""


def _study(tmp_path: Path, fn: str, gains: list[float]) -> Path:
    (tmp_path / "hostile_model.py").write_text(MODEL)
    (tmp_path / "rows.csv").write_text("gain\n" + "".join(f"{g}\n" for g in gains))
    s = tmp_path / f"{fn}.toml"
    s.write_text(STUDY.format(name=fn, module=tmp_path / "hostile_model.py", fn=fn))
    return s


def _files(root: Path) -> set[Path]:
    return {p for p in root.rglob("*")}


def test_channel_names_never_become_paths_or_html(tmp_path):
    work = tmp_path / "work"
    work.mkdir()
    study = _study(work, "hostile", [0.9, 1.0, 1.1])
    before = _files(tmp_path)
    code, out, err = cli_run("run", study, "--out", work / "s", "-q", "--executor", "serial", cwd=work)
    assert code == 0, err
    code, out, err = cli_run("export", work / "s", "-f", "csv", cwd=work)
    assert code == 0, err
    created = _files(tmp_path) - before
    outside = [p for p in created if not p.is_relative_to(work / "s")]
    assert outside == [], outside  # nothing written outside the study folder
    assert not (tmp_path / "X").exists() and not any(p.name.startswith("X") for p in tmp_path.parent.iterdir())
    figs = sorted(p.name for p in (work / "s" / "report" / "figures").glob("*_runs.js"))
    assert len(figs) == 3 and all("/" not in f and not f.startswith(".") and "<" not in f for f in figs)
    # the interactive figures' text fields: the names shown as typed, never markup for plotly
    texts = [(work / "s" / "report" / "figures" / f).read_text() for f in figs]
    assert not any("<img" in t for t in texts) and sum("&lt;img src=x" in t for t in texts) == 1
    exported = sorted(p.name for p in (work / "s" / "exports" / "r000000").iterdir())
    assert len(exported) == 3 and all(set(f) <= set("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_-.")
                                      for f in exported)
    page = (work / "s" / "report" / "index.html").read_text()
    assert "<img src=x" not in page and "onerror=alert" not in page.replace("&lt;img src=x onerror=alert(1)&gt;", "")


def test_a_crash_of_user_code_is_a_recorded_run_failure(tmp_path):
    study = _study(tmp_path, "aborts", [0.9, 1.2, 1.0])
    code, out, err = cli_run("run", study, "--out", tmp_path / "s", "-q", "--no-report", cwd=tmp_path, timeout=180)
    assert code == 1, (out, err)  # the study ran; one run failed
    rows = catalog_rows(tmp_path / "s")
    assert rows[0]["status"] == rows[2]["status"] == "done"
    assert rows[1]["status"] == "failed" and "SIGABRT" in rows[1]["error"], rows[1]["error"]
    assert "failed r000001: worker process died while running it" in out


def test_validate_never_calls_a_declared_function(tmp_path):
    (tmp_path / "touchy.py").write_text(
        "from stochveh.vehicles.python_fn import outputs\n"
        "@outputs(y=('1', 'y'))\n"
        "def f(a: float = 1.0, time=None):\n"
        "    open(__file__ + '.called', 'w').close()\n"
        "    return {'y': a * time}\n")
    s = tmp_path / "s.toml"
    s.write_text(STUDY.format(name="t", module=tmp_path / "touchy.py", fn="f").replace('path = "gain"', 'path = "a"')
                 .replace('method = "matrix"\nfile = "rows.csv"', 'method = "lhs"\nsamples = 2'))
    code, out, err = cli_run("validate", s, cwd=tmp_path)
    assert code == 0, err
    assert not (tmp_path / "touchy.py.called").exists()


def test_direct_kill_only_hits_the_same_worker_process():
    from stochveh.runner.executors_dask import _our_child_since, _process_alive

    before = time.time()
    time.sleep(1.1)
    child = subprocess.Popen(["sleep", "30"])
    try:
        assert _process_alive(child.pid)
        assert _our_child_since(child.pid, time.time())  # our child, started before "now"
        assert not _our_child_since(child.pid, before - 1.0)  # started after the run: a reused PID
        assert not _our_child_since(1, time.time())  # not our child
    finally:
        child.kill()
        child.wait()
    assert not _process_alive(child.pid)


def test_a_dead_dask_worker_is_not_a_timeout(tmp_path):
    """The hard-limit watch skips a run whose worker process is gone (it crashed: the scheduler's
    worker-death handling records it), and flags one whose worker is alive and past the limit."""
    import socket

    from stochveh.runner.catalog import Catalog
    from stochveh.runner.core import _close_catalogs
    from stochveh.runner.executors_dask import DaskExecutor

    dead = subprocess.Popen(["true"])
    dead.wait()
    cat = Catalog(tmp_path / "catalog.sqlite")
    cat.add_runs([(0, "h0"), (1, "h1")])
    host = socket.gethostname()
    cat.mark_running(0, f"{host}:{dead.pid}")
    cat.mark_running(1, f"{host}:{os.getpid()}")
    cat.conn.execute("UPDATE runs SET started = started - 100")
    cat.close()
    ex = DaskExecutor.__new__(DaskExecutor)  # the watch only: no cluster needed
    ex.hard_timeout = 2.0
    ex._futures = {"k0": (None, [(str(tmp_path), 0, 1.0)], 0.0), "k1": (None, [(str(tmp_path), 1, 1.0)], 0.0)}
    try:
        overdue = ex._overdue(str(tmp_path))
    finally:
        _close_catalogs(tmp_path)
    assert [(key, idx) for key, idx, *_ in overdue] == [("k1", 1)]
