"""Never lose a user's files: the folder rule of cosim/outdir.py on every command that writes.

Every refusal must name the folder, exit 2 in one line and leave every file in place. The runs are real
(SUMO through libsumo) but tiny: 2 lights, 2 vehicles.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from cosim.cli import main
from tests.conftest import CORRIDOR8, ROOT

TINY = ["--set", "corridor.signal_count=2", "--set", "platoon.vehicles=2", "--set", "sim.duration_s=200"]


def run(capsys, *args) -> tuple[int, str, str]:
    rc = main(["run", str(CORRIDOR8), *TINY, *args])
    out, err = capsys.readouterr()
    return rc, out, err


def snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def refused(rc: int, err: str, folder: str) -> None:
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("cosim: error: ") and folder in lines[0], err


def test_existing_foreign_folder_is_not_touched(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "thesis.tex").write_text("two years of work")
    before = snapshot(tmp_path)
    rc, _, err = run(capsys, "--out", "mine")
    refused(rc, err, "mine")
    assert "not a run folder written by cosim" in err
    assert snapshot(tmp_path) == before and not any(p.name.startswith(".") for p in tmp_path.iterdir())


def test_dot_and_parents_and_home_are_refused(tmp_path, monkeypatch, capsys):
    work = tmp_path / "a" / "b"
    work.mkdir(parents=True)
    (work / "keep.txt").write_text("x")
    (tmp_path / "a" / "keep.txt").write_text("y")
    monkeypatch.chdir(work)
    before = snapshot(tmp_path)
    for out, why in ((".", "working directory"), ("..", "parent of the working directory"),
                     (str(tmp_path), "parent of the working directory")):
        rc, _, err = run(capsys, "--out", out, "--force")
        refused(rc, err, out)
        assert why in err
    monkeypatch.setenv("HOME", str(tmp_path / "a"))
    rc, _, err = run(capsys, "--out", str(tmp_path / "a"), "--force")
    refused(rc, err, str(tmp_path / "a"))
    assert snapshot(tmp_path) == before


def test_a_comma_in_the_path_is_refused_before_sumo_sees_it(tmp_path, monkeypatch, capsys):
    # netconvert and sumo split file options at commas: "a,b/run/net.net.xml" would be two files
    monkeypatch.chdir(tmp_path)
    rc, _, err = run(capsys, "--out", "a,b/run")
    refused(rc, err, "a,b/run")
    assert "list separator" in err and not any(tmp_path.iterdir())
    (tmp_path / "c,d").mkdir()
    monkeypatch.chdir(tmp_path / "c,d")                 # a relative --out inside such a folder, too
    rc, _, err = run(capsys, "--out", "run")
    refused(rc, err, "run")
    assert not any((tmp_path / "c,d").iterdir())


@pytest.mark.parametrize("name", ["../../etc", "a/b", "..", ".hidden"])
def test_scenario_name_is_one_plain_folder_name(tmp_path, monkeypatch, capsys, name):
    monkeypatch.chdir(tmp_path)
    rc, _, err = run(capsys, "--set", f"name={name}")
    refused(rc, err, "corridor8.toml")
    assert repr(name) in err and "one plain folder name" in err
    assert list(tmp_path.iterdir()) == [] and not (ROOT.parent / "etc" / "sumo-seed1").exists()


def test_run_folder_rules_force_files_and_default_names(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    rc, _, err = run(capsys, "--out", "r")
    assert rc == 0, err
    m = json.loads((tmp_path / "r" / "manifest.json").read_text())
    assert {f for f in m["files"] if "/" not in f} == {p.name for p in (tmp_path / "r").iterdir()}
    assert "sumo/net.net.xml" in m["files"]
    # other inputs into the same folder: refused without --force, replaced with it
    rc, _, err = run(capsys, "--out", "r", "--set", "signals.red_s=20")
    refused(rc, err, "r")
    assert "signals.red_s was 30.0, now 20.0" in err and "--force" in err
    rc, _, err = run(capsys, "--out", "r", "--set", "signals.red_s=20", "--force")
    assert rc == 0, err
    assert json.loads((tmp_path / "r" / "manifest.json").read_text())["scenario"]["signals"]["red_s"] == 20.0
    # a file of the user's inside a run folder: the folder is no longer cosim's to replace
    (tmp_path / "r" / "notes.txt").write_text("mine")
    before = snapshot(tmp_path / "r")
    rc, _, err = run(capsys, "--out", "r", "--force")
    refused(rc, err, "r")
    assert "notes.txt" in err and snapshot(tmp_path / "r") == before
    (tmp_path / "r" / "notes.txt").unlink()
    (tmp_path / "r" / "sumo" / "my_edit.xml").write_text("<mine/>")            # nor in a subfolder
    rc, _, err = run(capsys, "--out", "r", "--force")
    refused(rc, err, "r")
    assert "sumo/my_edit.xml" in err and (tmp_path / "r" / "sumo" / "my_edit.xml").is_file()
    # default folders: --set overrides and GLOSA ranges never share one
    for extra in ([], ["--set", "signals.red_s=20"], ["-c", "glosa", "--glosa-range", "500"]):
        rc, _, err = run(capsys, *extra)
        assert rc == 0, err
    names = sorted(p.name for p in (tmp_path / "runs" / "corridor8").iterdir())
    assert len(names) == 3 and names[0].startswith("glosa-500m-seed1-set-"), names   # TINY is --set too
    assert names[1].startswith("sumo-seed1-set-") and names[2].startswith("sumo-seed1-set-")


def test_stale_temporary_folder_of_a_dead_pid_is_removed(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    target = tmp_path / "r"
    stale = tmp_path / f".r.tmp-{dead.pid}"
    (stale / "sumo").mkdir(parents=True)
    live = tmp_path / f".r.tmp-{os.getppid()}"      # a live writer's folder stays
    live.mkdir()
    rc, out, err = run(capsys, "--out", "r")
    assert rc == 0, err
    assert not stale.exists() and live.exists() and (target / "manifest.json").is_file()
    assert f"removed {stale.name}: a temporary folder left by a run that was killed" in out


def test_unwritable_output_is_one_line(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "f").write_text("a file")
    for out in ("f/run", "/proc/1/run", "/sys/run"):
        rc, _, err = run(capsys, "--out", out)
        refused(rc, err, out)
        assert "cannot write there" in err


def test_export_scenario_and_sweep_refuse_foreign_folders(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    rc, _, err = run(capsys, "--out", "r")
    assert rc == 0, err
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "data.csv").write_text("1,2")
    before = snapshot(tmp_path / "mine")
    for argv in (["export", "r", "mine"], ["export", "r", "."],
                 ["scenario", str(CORRIDOR8), "--out", "mine", *TINY],
                 ["sweep", str(ROOT / "scenarios" / "sweeps" / "green_split.toml"), "--out", "mine"]):
        rc = main(argv)
        _, err = capsys.readouterr()
        assert rc == 2, (argv, err)
        assert "refusing to write there" in err and argv[-1 if argv[0] == "export" else 3] in err, err
    assert snapshot(tmp_path / "mine") == before
    assert main(["export", "r", "exp"]) == 0 and main(["export", "r", "exp"]) == 0   # its own export: fine
