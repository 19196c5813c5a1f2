"""orv_gym.atomic_files: the one atomic writer (complete file or none, usual permissions, no temporary left)."""

from __future__ import annotations

import os

import pytest

from orv_gym.atomic_files import atomic_save, atomic_write_text


def test_text_is_written_whole_with_the_usual_permissions(tmp_path):
    target = tmp_path / "sub" / "summary.md"
    atomic_write_text(target, "one\ntwo\n")
    assert target.read_text() == "one\ntwo\n"
    umask = os.umask(0)
    os.umask(umask)
    assert target.stat().st_mode & 0o777 == 0o666 & ~umask
    assert list(target.parent.iterdir()) == [target]


def test_the_writer_sees_a_temporary_name_with_the_final_suffix(tmp_path):
    seen = []

    def writer(path):
        seen.append(path)
        with open(path, "wb") as fh:
            fh.write(b"zip")

    atomic_save(tmp_path / "model.zip", writer)
    assert seen[0].endswith(".zip") and os.path.dirname(seen[0]) == str(tmp_path)
    assert (tmp_path / "model.zip").read_bytes() == b"zip"


def test_a_failed_write_keeps_the_old_file_and_leaves_nothing_behind(tmp_path):
    target = tmp_path / "results.csv"
    target.write_text("old")

    def failing(path):
        with open(path, "w") as fh:
            fh.write("half")
        raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        atomic_save(target, failing)
    assert target.read_text() == "old"
    assert list(tmp_path.iterdir()) == [target]
