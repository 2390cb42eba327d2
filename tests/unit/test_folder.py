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
