"""Files written whole or not at all (sim.atomic_files)."""

from __future__ import annotations

import pytest

from sim import atomic_files


def test_a_write_replaces_the_file_and_leaves_no_temporary(tmp_path):
    path = tmp_path / "sub" / "out.json"
    assert atomic_files.write_text(path, "one\n") == path  # the folder is created
    atomic_files.write_text(path, "two\n")
    assert path.read_text() == "two\n"
    atomic_files.write_bytes(path, b"\x00three")
    assert path.read_bytes() == b"\x00three"
    assert [p.name for p in path.parent.iterdir()] == ["out.json"]


def test_an_interrupted_write_keeps_the_old_file_and_removes_its_temporary(tmp_path):
    path = tmp_path / "out.txt"
    path.write_text("old\n")
    with pytest.raises(KeyboardInterrupt), atomic_files.replacing(path) as tmp:
        tmp.write_text("half")
        assert tmp.parent == path.parent and tmp.name.startswith(".out.txt.")
        raise KeyboardInterrupt
    assert path.read_text() == "old\n"
    assert [p.name for p in tmp_path.iterdir()] == ["out.txt"]


def test_the_temporary_keeps_the_suffix_its_writer_chooses_the_format_by(tmp_path):
    path = tmp_path / "a.npz"
    with atomic_files.replacing(path, suffix=".npz") as tmp:
        assert tmp.name.endswith(".npz")
        tmp.write_bytes(b"x")
        with atomic_files.replacing(path, suffix=".npz") as other:
            assert other != tmp  # two writers of one file at once do not meet
            other.write_bytes(b"y")
        assert path.read_bytes() == b"y"
    assert path.read_bytes() == b"x"  # the last to finish wins, whole
