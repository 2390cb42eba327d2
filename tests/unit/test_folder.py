"""stochveh.folder.atomic_write: all or nothing, and the permissions of a plain open()."""

from __future__ import annotations

import os
import stat

import pytest

from stochveh.folder import atomic_write


def test_atomic_write_replaces_whole_file_with_open_permissions(tmp_path):
    p = tmp_path / "a" / "study.json"
    atomic_write(p, "first")
    atomic_write(p, b"second")
    assert p.read_bytes() == b"second"
    ref = tmp_path / "ref"
    with open(ref, "w"):
        pass
    assert stat.S_IMODE(p.stat().st_mode) == stat.S_IMODE(ref.stat().st_mode)
    assert [q.name for q in p.parent.iterdir()] == ["study.json"]  # no temporary left


def test_failed_atomic_write_keeps_old_file_and_no_temporary(tmp_path):
    p = tmp_path / "x.txt"
    atomic_write(p, "old")

    with pytest.raises(TypeError):
        atomic_write(p, 12345)  # not str/bytes: the write fails inside
    assert p.read_text() == "old" and sorted(os.listdir(tmp_path)) == ["x.txt"]


def test_old_numba_caches_are_pruned_recent_ones_kept(tmp_path):
    import time

    from stochveh import _prune_numba_caches

    now = time.time()
    for k, age_days in enumerate([0, 1, 20, 30, 40, 50, 60]):
        d = tmp_path / f"numba-{k:016d}"
        d.mkdir()
        os.utime(d, (now - age_days * 86400, now - age_days * 86400))
    (tmp_path / "pint").mkdir()
    gone = _prune_numba_caches(tmp_path, keep=4, max_age_days=14)
    assert sorted(p.name for p in gone) == ["numba-0000000000000004", "numba-0000000000000005", "numba-0000000000000006"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["numba-0000000000000000", "numba-0000000000000001",
                                                           "numba-0000000000000002", "numba-0000000000000003", "pint"]
