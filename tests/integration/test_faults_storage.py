"""Disk full and read-only study folders: a clear one-line error, finished runs never damaged.

The disk is a real small filesystem — a tmpfs of a few MB mounted over a test folder (needs
root or CAP_SYS_ADMIN; where mounting is not allowed the disk-full tests are skipped, as ENOSPC
cannot be provoked without filling a real disk) — filled with a filler file so that the study
runs out of space part-way: during the runs (catalog or chunk writes) and during preparation.
Read-only is the same mount remounted read-only (as root, where permission bits do not apply),
or a folder without write permission (as another user).
"""

from __future__ import annotations

import hashlib
import os
import subprocess
from pathlib import Path

import pytest

from stochveh.results.store import verify_run
from stochveh.runner.core import prepare_study, run_study

from test_faults_helpers import (assert_bit_identical, catalog_rows, cli_run, data, one_error_line, python_study)

N = 40


def _mount(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["mount", *args], capture_output=True, text=True)


@pytest.fixture
def small_disk(tmp_path):
    """A 12 MB tmpfs mounted at tmp_path/disk (unmounted afterwards; room for a small study and its
    report, whose plotly.js copy alone is 4.8 MB). The tests fill it to the byte they need."""
    d = tmp_path / "disk"
    d.mkdir()
    res = _mount("-t", "tmpfs", "-o", "size=12m,mode=0755", "tmpfs", str(d))
    if res.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs here ({res.stderr.strip()}): disk-full needs root or CAP_SYS_ADMIN")
    try:
        yield d
    finally:
        subprocess.run(["umount", "-l", str(d)], capture_output=True)


def _fill(disk: Path, leave: int) -> Path:
    """Write a filler file so that about ``leave`` bytes stay free on ``disk``."""
    st = os.statvfs(disk)
    free = st.f_bavail * st.f_frsize
    filler = disk / "filler"
    with open(filler, "wb") as fh:
        fh.write(b"\0" * max(0, free - leave))
    return filler


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    d = tmp_path_factory.mktemp("ref")
    study = python_study(d / "ref.toml", samples=N)
    assert run_study(study, d / "s", executor="serial", progress=False, report=False).counts["done"] == N
    return data(d / "s")


def _chunks_match_reference(out: Path, ref) -> list[int]:
    """Indices of done runs; asserts each one's chunk verifies and equals the reference bit for bit."""
    now = data(out)
    done = [i for i, r in catalog_rows(out).items() if r["status"] == "done"]
    for i in done:
        assert verify_run(out / "results.zarr", i, catalog_rows(out)[i]["checksum"])
        assert_bit_identical(now[i], ref[i])
    return done


def test_disk_full_mid_study_then_resume(small_disk, tmp_path, reference):
    study = python_study(tmp_path / "s.toml", samples=N)
    out = small_disk / "s"
    prepare_study(study, out)
    filler = _fill(small_disk, 150 * 1024)
    code, stdout, err = cli_run("run", study, "--out", out, "--executor", "serial", "--no-report", "-q")
    assert code == 2, (stdout, err)
    line = one_error_line(err)
    assert line.startswith(f"stochveh: error: {out}: cannot write the study's results: ")
    assert ("No space left on device" in line) or ("database or disk is full" in line)
    assert "run the same command again to resume" in line
    done = _chunks_match_reference(out, reference)
    assert 0 < len(done) < N, "the disk should fill part-way through the study"
    before = {i: catalog_rows(out)[i]["finished"] for i in done}
    filler.unlink()
    code, stdout, err = cli_run("run", study, "--out", out, "--executor", "process", "-j", "2", "--no-report", "-q")
    assert code == 0, err
    rows = catalog_rows(out)
    assert all(r["status"] == "done" for r in rows.values()) and len(rows) == N
    assert {i: rows[i]["finished"] for i in done} == before, "runs finished before the disk filled were run again"
    assert_bit_identical(data(out), reference)


def test_disk_full_during_preparation_then_resume(small_disk, tmp_path, reference):
    study = python_study(tmp_path / "s.toml", samples=N)
    out = small_disk / "s"
    filler = _fill(small_disk, 40 * 1024)
    code, stdout, err = cli_run("run", study, "--out", out, "--executor", "serial", "--no-report", "-q")
    assert code == 2, (stdout, err)
    line = one_error_line(err)
    assert line.startswith(f"stochveh: error: {out}: cannot write the study folder: ")
    assert "No space left on device" in line or "database or disk is full" in line
    assert not (out / "study.json").exists()  # the manifest comes last: the folder is not a study yet
    filler.unlink()
    code, stdout, err = cli_run("run", study, "--out", out, "--executor", "serial", "--no-report", "-q")
    assert code == 0, err
    assert_bit_identical(data(out), reference)


def _tree_digest(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.fixture
def read_only(tmp_path):
    """(folder, make_read_only, make_writable): a tmpfs remounted ro as root, chmod for other users."""
    d = tmp_path / "ro"
    d.mkdir()
    if os.geteuid() != 0:
        yield d, lambda: _chmod_tree(d, 0o555), lambda: _chmod_tree(d, 0o755)
        return
    res = _mount("-t", "tmpfs", "-o", "size=16m,mode=0755", "tmpfs", str(d))
    if res.returncode != 0:
        pytest.skip(f"root cannot be denied writes by permission bits and cannot mount here ({res.stderr.strip()})")
    try:
        yield (d, lambda: _check(_mount("-o", "remount,ro", str(d))), lambda: _check(_mount("-o", "remount,rw", str(d))))
    finally:
        subprocess.run(["umount", "-l", str(d)], capture_output=True)


def _check(res: subprocess.CompletedProcess) -> None:
    assert res.returncode == 0, res.stderr


def _chmod_tree(root: Path, mode: int) -> None:
    for p in [root, *root.rglob("*")]:
        if p.is_dir():
            p.chmod(mode)


def test_read_only_study_folder(read_only, tmp_path, reference):
    folder, make_ro, make_rw = read_only
    study = python_study(tmp_path / "s.toml", samples=N)
    out = folder / "s"
    assert run_study(study, out, executor="serial", progress=False, report=False).counts["done"] == N
    digest = _tree_digest(out)
    make_ro()
    try:
        code, stdout, err = cli_run("run", study, "--out", out, "--executor", "serial", "--no-report", "-q")
        assert code == 2, (stdout, err)
        line = one_error_line(err)
        assert line.startswith(f"stochveh: error: {out}: cannot use this folder for a study: ")
        assert "Read-only file system" in line or "Permission denied" in line
        code, stdout, err = cli_run("run", study, "--out", folder / "new", "--no-report", "-q")
        assert code == 2
        line = one_error_line(err)
        assert line.startswith(f"stochveh: error: {folder / 'new'}: cannot use this folder for a study: ")
        # reading a read-only study still works
        code, stdout, err = cli_run("status", out)
        assert code == 0, err
        assert f"{N} done" in stdout
        assert_bit_identical(data(out), reference)
    finally:
        make_rw()
    assert _tree_digest(out) == digest
    assert not (folder / "new").exists()


def test_report_on_a_full_disk_is_one_line(small_disk, tmp_path):
    """`stochveh report` when the disk is full: exit 2, one line naming the cause; the results and the
    catalog are untouched and the next `report` (after freeing space) works."""
    study = python_study(tmp_path / "s.toml", samples=8)
    study.write_text(study.read_text() + "[analysis]\nfatigue.enabled = false\nsensitivity.enabled = false\n"
                     "reliability.enabled = false\n")
    out = small_disk / "s"
    assert run_study(study, out, executor="serial", progress=False, report=False).counts["done"] == 8
    rows, before = catalog_rows(out), data(out)
    filler = _fill(small_disk, 0)
    code, stdout, err = cli_run("report", out)
    assert code == 2, (stdout, err)
    line = one_error_line(err)
    assert line.startswith("stochveh: error: cannot write: No space left on device"), line
    assert not list(out.rglob("*.tmp"))  # no temporary file left behind
    filler.unlink()  # (reading the catalog, a WAL database, needs room for its shared-memory index)
    assert catalog_rows(out) == rows
    assert_bit_identical(data(out), before)
    code, stdout, err = cli_run("report", out)
    assert code == 0, err
    assert (out / "report" / "index.html").is_file()
