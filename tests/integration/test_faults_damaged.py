"""A damaged study folder never costs a finished result (issue 14).

Each case copies one finished quarter-car study (12 runs with per-run scalars), damages a file
of it the way a crash, a careless user or a bad disk would — deleted, emptied or garbage
catalog, truncated store metadata, a torn and a bit-flipped chunk, truncated or wrong
``study.json``, a deleted ``design.csv`` and ``run.toml``, an edited source study file — and
then runs the real commands a user would (``status``, ``report``, ``export``, ``repair``,
``resume``, ``run``). Every command gives its exit code and at most one line on stderr (never a
traceback); at the end every intact result is still there, bit for bit, with its scalars, and
only damaged runs were run again.

All commands of all cases run in one helper interpreter that forks a child per command (the
runner of ``test_bad_inputs_catalog``), so a case costs milliseconds, not interpreter start-ups.
"""

from __future__ import annotations

import json
import shutil
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

from stochveh.runner.core import run_study

from test_bad_inputs_catalog import RUNNER
from test_faults_helpers import assert_bit_identical, chunk_file, data, quarter_car_study

N = 12


def _rows(d: Path) -> dict[int, dict]:
    con = sqlite3.connect(f"file:{d / 'catalog.sqlite'}?mode=ro", uri=True)
    try:
        cur = con.execute("SELECT idx, status, attempts, scalars, checksum, error FROM runs")
        names = [c[0] for c in cur.description]
        return {r[0]: dict(zip(names, r)) for r in cur.fetchall()}
    finally:
        con.close()


def _sql(d: Path, statement: str) -> None:
    con = sqlite3.connect(d / "catalog.sqlite")
    con.execute(statement)
    con.commit()
    con.close()


def _flip(p: Path) -> None:
    b = bytearray(p.read_bytes())
    b[len(b) // 2] ^= 0x01
    p.write_bytes(bytes(b))


def _truncate(p: Path, keep: int | None = None) -> None:
    raw = p.read_bytes()
    p.write_bytes(raw[: len(raw) // 2 if keep is None else keep])


# (case, damage(folder, study file), commands: argv with {d} for the folder and {s} for the study file)
CASES = {
    "catalog deleted": (lambda d, s: (d / "catalog.sqlite").unlink(),
                        [["status", "{d}"], ["resume", "{d}", "-q"]]),
    "catalog emptied": (lambda d, s: (d / "catalog.sqlite").write_bytes(b""),
                        [["status", "{d}"], ["run", "{s}", "--out", "{d}", "-q"]]),
    "catalog garbage": (lambda d, s: (d / "catalog.sqlite").write_bytes(b"this is not a database\n" * 200),
                        [["status", "{d}"], ["resume", "{d}", "-q"], ["repair", "{d}"], ["resume", "{d}", "-q"]]),
    "store metadata truncated": (lambda d, s: _truncate(d / "results.zarr" / "data" / "zarr.json", 50),
                                 [["resume", "{d}", "-q"], ["status", "{d}"], ["report", "{d}"], ["repair", "{d}"],
                                  ["resume", "{d}", "-q"]]),
    "torn and flipped chunks": (lambda d, s: (_truncate(chunk_file(d, 3), 100), _flip(chunk_file(d, 7))),
                                [["status", "{d}"], ["report", "{d}"], ["export", "{d}", "-f", "csv"],
                                 ["resume", "{d}", "-q"]]),
    "study.json truncated": (lambda d, s: _truncate(d / "study.json", 30),
                             [["status", "{d}"], ["report", "{d}"], ["resume", "{d}"], ["repair", "{d}"],
                              ["resume", "{d}", "-q"]]),
    "study.json a list": (lambda d, s: (d / "study.json").write_text("[]"),
                          [["resume", "{d}"], ["run", "{s}", "--out", "{d}", "-q"]]),
    "study.json empty object": (lambda d, s: (d / "study.json").write_text("{}"),
                                [["status", "{d}"], ["repair", "{d}"], ["resume", "{d}", "-q"]]),
    "design.csv and a run.toml deleted": (lambda d, s: ((d / "design.csv").unlink(),
                                                        (d / "runs" / "r000004" / "run.toml").unlink()),
                                          [["report", "{d}"], ["resume", "{d}", "-q"]]),
    "catalog commits lost": (lambda d, s: _sql(d, "UPDATE runs SET status='running', checksum=NULL, scalars=NULL "
                                                  "WHERE idx IN (2, 9)"), [["resume", "{d}", "-q"]]),
    "source study file edited": (lambda d, s: s.write_text(s.read_text().replace("std = 0.05", "std = 0.07")),
                                 [["resume", "{d}", "-q"]]),
}


@pytest.fixture(scope="module")
def ref(tmp_path_factory):
    base = tmp_path_factory.mktemp("damaged")
    study = quarter_car_study(base / "qc.toml", samples=N // 2 - 1, duration="1 s")
    study.write_text(study.read_text() + '[outputs]\nchannels = ["sprung_accel", "tire_force"]\n'  # a short report
                     "[analysis]\nfatigue.enabled = false\nsensitivity.enabled = false\nreliability.enabled = false\n"
                     "compare.enabled = false\n")
    s = run_study(study, base / "ref", executor="serial", progress=False, report=False)
    assert s.counts["done"] == N
    return base, study


@pytest.fixture(scope="module")
def results(ref):
    base, study = ref
    jobs, where = [], {}
    for k, (cid, (damage, cmds)) in enumerate(CASES.items()):
        cdir = base / f"case{k:02d}"
        cdir.mkdir()
        d, s = cdir / "d", base / f"qc{k:02d}.toml"  # (next to the original: same base folder, same run specs)
        shutil.copytree(base / "ref", d)
        shutil.copy(study, s)
        m = json.loads((d / "study.json").read_text())
        m["source"] = str(s.resolve())  # the copy's own source file (edited by one case)
        (d / "study.json").write_text(json.dumps(m))
        damage(d, s)
        where[cid] = (d, len(jobs), len(cmds))
        jobs += [{"argv": [a.format(d="d", s=str(s)) for a in argv] + (["--no-report"] if argv[0] in ("run", "resume") else []),
                  "cwd": str(cdir)} for argv in cmds]
    (base / "jobs.json").write_text(json.dumps(jobs))
    (base / "runner.py").write_text(RUNNER)
    res = subprocess.run([sys.executable, str(base / "runner.py"), str(base / "jobs.json"), str(base / "out.json")],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    out = json.loads((base / "out.json").read_text())
    return {cid: (d, out[i:i + n]) for cid, (d, i, n) in where.items()}


def _check(r: dict, code: int, needle: str | None = None) -> str:
    """Exit code ``code``; at most one line on stderr (containing ``needle``), no traceback."""
    err = r["stderr"]
    assert "Traceback" not in err + r["stdout"], err
    assert r["code"] == code, (r["code"], err, r["stdout"])
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) <= 1, err
    if needle is not None:
        assert lines and needle in lines[0], err
    return lines[0] if lines else ""


def _intact(d: Path, ref_dir: Path, redone: set[int] = frozenset()) -> None:
    """Every run done, results bit-identical to the reference; scalars and checksums as recorded;
    only ``redone`` runs were run again."""
    rows, before = _rows(d), _rows(ref_dir)
    assert sorted(rows) == list(range(N)) and all(r["status"] == "done" for r in rows.values())
    assert_bit_identical(data(d), data(ref_dir))
    for i in range(N):
        assert rows[i]["checksum"] == before[i]["checksum"]
        assert json.loads(rows[i]["scalars"]) == json.loads(before[i]["scalars"]) != {}
        assert rows[i]["attempts"] == before[i]["attempts"] + (1 if i in redone else 0), i


def test_catalog_deleted_is_rebuilt_from_the_results(results, ref):
    d, (status, resume) = results["catalog deleted"]
    _check(status, 0, "catalog.sqlite is missing; the status shown is rebuilt from the results")
    assert f"{N} runs — {N} done, 0 failed" in status["stdout"]
    _check(resume, 0, f"catalog.sqlite is missing; rebuilt from the results ({N} done, 0 pending)")
    assert f"runs: {N} done, 0 failed, 0 pending (0 executed" in resume["stdout"]
    _intact(d, ref[0] / "ref")


def test_catalog_emptied_is_rebuilt_by_run(results, ref):
    d, (status, run) = results["catalog emptied"]
    _check(status, 0, "catalog.sqlite is empty")
    assert f"{N} done" in status["stdout"]
    _check(run, 0, "rebuilt from the results")
    assert "(0 executed" in run["stdout"]
    _intact(d, ref[0] / "ref")


def test_garbage_catalog_is_one_line_then_repaired(results, ref):
    d, (status, resume, repair, resume2) = results["catalog garbage"]
    _check(status, 0, "catalog.sqlite is damaged (file is not a database)")
    assert f"{N} done" in status["stdout"]
    _check(resume, 2, f"stochveh: error: d: catalog.sqlite is damaged (file is not a database); the results are kept "
                      f"— `stochveh repair d` rebuilds it")
    _check(repair, 0)
    assert "catalog.sqlite (the damaged one is kept as catalog.sqlite.damaged)" in repair["stdout"]
    assert f"runs: {N} done, 0 failed, 0 pending" in repair["stdout"]
    assert (d / "catalog.sqlite.damaged").read_bytes().startswith(b"this is not a database")
    _check(resume2, 0)
    assert "(0 executed" in resume2["stdout"]
    _intact(d, ref[0] / "ref")


def test_damaged_store_metadata_is_a_storage_problem_not_run_failures(results, ref):
    d, (resume, status, report, repair, resume2) = results["store metadata truncated"]
    line = _check(resume, 2, "d/results.zarr/data/zarr.json: the store's metadata cannot be read (JSONDecodeError")
    assert line.endswith("the results are kept — `stochveh repair d` rewrites it from study.json")
    _check(status, 2, "data/zarr.json: the store's metadata cannot be read")
    _check(report, 2, "data/zarr.json: the store's metadata cannot be read")
    _check(repair, 0)
    assert "written again: results.zarr/data/zarr.json" in repair["stdout"]
    assert (d / "results.zarr" / "data" / "zarr.json").read_bytes() == \
        (ref[0] / "ref" / "results.zarr" / "data" / "zarr.json").read_bytes()
    _check(resume2, 0)
    assert "(0 executed" in resume2["stdout"]
    _intact(d, ref[0] / "ref")  # no run was marked failed, none re-run


def test_torn_and_flipped_chunks_are_not_done_anywhere(results, ref):
    d, (status, report, export, resume) = results["torn and flipped chunks"]
    _check(status, 0)
    out = status["stdout"]
    assert f"{N - 2} done, 0 failed, 0 running, 0 pending, 2 damaged" in out
    assert "damaged r000003: its results chunk cannot be read (the Blosc header gives " in out  # torn: refused before decoding
    assert "damaged r000007: its results chunk fails its checksum (torn, lost or altered)" in out
    _check(report, 0)
    page = (d / "report" / "index.html").read_text()
    assert "Damaged results (2)" in page and page.count("<td>3</td>") and "fails its checksum" in page
    _check(export, 0)
    runs = sorted(p.name for p in (d / "exports").iterdir() if p.is_dir())
    assert runs == [f"r{i:06d}" for i in range(N) if i not in (3, 7)]
    readme = (d / "exports" / "README.txt").read_text()
    assert "r000003 damaged" in readme and "r000007 damaged" in readme
    _check(resume, 0)
    assert "(2 executed" in resume["stdout"]
    _intact(d, ref[0] / "ref", redone={3, 7})


def test_truncated_study_json_is_one_line_then_repaired(results, ref):
    d, (status, report, resume, repair, resume2) = results["study.json truncated"]
    for r in (status, report, resume):
        line = _check(r, 2, "stochveh: error: d/study.json: damaged (JSONDecodeError")
        assert line.endswith("the results are kept — `stochveh run STUDY --out d` (or `stochveh repair d`) writes it again")
    _check(repair, 0)
    assert "written again: study.json" in repair["stdout"]
    _check(resume2, 0)
    assert "(0 executed" in resume2["stdout"]
    _intact(d, ref[0] / "ref")


def test_study_json_of_the_wrong_shape(results, ref):
    d, (resume, run) = results["study.json a list"]
    _check(resume, 2, "d/study.json: damaged (a JSON list, not a study manifest)")
    _check(run, 0)
    assert "(0 executed" in run["stdout"]
    _intact(d, ref[0] / "ref")
    d, (status, repair, resume) = results["study.json empty object"]
    _check(status, 2, "d/study.json: damaged (no valid 'name')")
    _check(repair, 0)
    _check(resume, 0)
    assert "(0 executed" in resume["stdout"]
    _intact(d, ref[0] / "ref")


def test_deleted_design_csv_and_run_spec_are_written_again(results, ref):
    d, (report, resume) = results["design.csv and a run.toml deleted"]
    _check(report, 0)  # the report says the design table cannot be read; the resume below writes it again
    _check(resume, 0, "stochveh: note: d: 1 missing run spec(s) written again; design.csv written again")
    assert "(0 executed" in resume["stdout"]
    r = ref[0] / "ref"
    assert (d / "design.csv").read_text() == (r / "design.csv").read_text()
    assert (d / "runs" / "r000004" / "run.toml").read_text() == (r / "runs" / "r000004" / "run.toml").read_text()
    _intact(d, r)


def test_resume_uses_the_folders_own_copy_of_the_study(results, ref):
    d, (resume,) = results["source study file edited"]
    _check(resume, 0)
    assert "(0 executed" in resume["stdout"]
    _intact(d, ref[0] / "ref")


def test_runs_whose_catalog_commit_was_lost_are_adopted_not_rerun(results, ref):
    """A kill (or a power cut) between a run's done record and its catalog commit: the run's record
    and chunk verify, so resume restores it as done instead of running it again."""
    d, (resume,) = results["catalog commits lost"]
    _check(resume, 0)
    assert "(0 executed" in resume["stdout"]
    _intact(d, ref[0] / "ref")
