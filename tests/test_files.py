"""Atomic writes: whole or nothing, readable permissions."""

import os
import stat

import pytest

from ebvs_hybrid.files import atomic_path, write_atomic


def test_write_atomic_text_and_bytes(tmp_path):
    write_atomic(tmp_path / "a" / "t.txt", "é\n")
    write_atomic(tmp_path / "b.bin", b"\x00\x01")
    assert (tmp_path / "a" / "t.txt").read_text(encoding="utf-8") == "é\n"
    assert (tmp_path / "b.bin").read_bytes() == b"\x00\x01"
    mode = stat.S_IMODE(os.stat(tmp_path / "b.bin").st_mode)
    assert mode & stat.S_IRGRP or os.umask(0o022) & stat.S_IRGRP  # umask permissions, not mkstemp's 0600


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    target = tmp_path / "r.csv"
    target.write_text("old")
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        with open(tmp, "w") as fh:
            fh.write("half")
        raise RuntimeError("killed")
    assert target.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.csv"]


def test_atomic_files_moves_all_or_none(tmp_path):
    from ebvs_hybrid.files import atomic_files

    d = tmp_path / "out"
    d.mkdir()
    (d / "a.txt").write_text("old a")
    (d / "keep.txt").write_text("the user's")
    with pytest.raises(OSError), atomic_files(d) as stage:
        write_atomic(stage / "a.txt", "new a")
        raise OSError(28, "No space left on device")
    assert sorted(p.name for p in d.iterdir()) == ["a.txt", "keep.txt"] and (d / "a.txt").read_text() == "old a"
    with atomic_files(d) as stage:
        write_atomic(stage / "a.txt", "new a")
        write_atomic(stage / "b.txt", "new b")
    assert sorted(p.name for p in d.iterdir()) == ["a.txt", "b.txt", "keep.txt"]  # other files untouched
    assert (d / "a.txt").read_text() == "new a"


def test_a_symlink_at_the_target_is_replaced_not_followed(tmp_path):
    target = tmp_path / "precious"
    target.write_text("keep")
    link = tmp_path / "out.txt"
    link.symlink_to(target)
    write_atomic(link, "new")
    assert target.read_text() == "keep" and not link.is_symlink() and link.read_text() == "new"
