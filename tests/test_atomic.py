"""cosim.atomic: what it writes is complete at its final path, or the old content stays (no leftovers)."""

from __future__ import annotations

import json
import os

import pytest

from cosim.atomic import build_file, replace_folder, tmp_name, write_file, write_json


def test_tmp_name_is_a_hidden_sibling_with_the_pid(tmp_path):
    assert tmp_name(tmp_path / "run") == tmp_path / f".run.tmp-{os.getpid()}"
    assert tmp_name(tmp_path / "run", pid=7, kind="old") == tmp_path / ".run.old-7"


def test_write_file_replaces_and_a_failing_writer_keeps_the_old_file(tmp_path):
    path = tmp_path / "table.csv"
    write_file(path, lambda p: p.write_text("a,b\n1,2\n"))
    assert path.read_text() == "a,b\n1,2\n"

    def half(p):
        p.write_text("a,b\n3")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError, match="disk full"):
        write_file(path, half)
    assert path.read_text() == "a,b\n1,2\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["table.csv"]


def test_write_json_passes_dump_options(tmp_path):
    path = tmp_path / "point.json"
    write_json(path, {"b": 1, "when": tmp_path}, fsync=True, indent=1, default=str)
    text = path.read_text()
    assert text.startswith('{\n "b": 1')
    assert json.loads(text)["when"] == str(tmp_path)


def test_replace_folder_swaps_a_complete_folder_in(tmp_path):
    target, tmp = tmp_path / "run", tmp_path / ".run.tmp-1"
    target.mkdir()
    (target / "old.txt").write_text("old")
    tmp.mkdir()
    (tmp / "new.txt").write_text("new")
    replace_folder(tmp, target)
    assert [p.name for p in target.iterdir()] == ["new.txt"]
    assert [p.name for p in tmp_path.iterdir()] == ["run"]           # neither tmp nor old is left


def test_replace_folder_into_an_empty_place_and_back_on_failure(tmp_path):
    target = tmp_path / "energy"
    tmp = tmp_path / ".energy-x"
    tmp.mkdir()
    replace_folder(tmp, target, old=tmp_path / ".energy-old-1")
    assert target.is_dir() and not tmp.exists()
    (target / "kept.csv").write_text("1")
    with pytest.raises(FileNotFoundError):                           # the new folder vanished: nothing to move in
        replace_folder(tmp_path / "missing", target)
    assert (target / "kept.csv").read_text() == "1"                  # the old folder was moved back
    assert sorted(p.name for p in tmp_path.iterdir()) == ["energy"]


def test_build_file_moves_the_built_file_and_removes_the_build_folder(tmp_path):
    lib = tmp_path / "lib.so"

    def build(folder):
        out = folder / "out.so"
        out.write_bytes(b"\x7fELF")
        return out

    build_file(lib, build)
    assert lib.read_bytes() == b"\x7fELF"

    def broken(folder):
        (folder / "half.so").write_bytes(b"\x7f")
        raise RuntimeError("cc failed")

    with pytest.raises(RuntimeError, match="cc failed"):
        build_file(tmp_path / "other.so", broken)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["lib.so"]
