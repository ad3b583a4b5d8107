"""Run folders: deterministic, atomic, reusable, and readable by SUMO's own tools."""

from __future__ import annotations

import json
import subprocess

import pandas as pd
import pytest

from cosim.runner import is_complete, run_once
from sumo_net.build import sumo_binary
from tests.conftest import small


def test_same_scenario_and_seed_give_the_same_numbers(tmp_path, corridor8):
    sc = small(corridor8)
    a = run_once(sc, "ccc", tmp_path / "a")
    b = run_once(sc, "ccc", tmp_path / "b")
    c = run_once(sc.with_overrides({"seed": 7}), "ccc", tmp_path / "c")
    sa, sb = pd.read_parquet(a.out_dir / "steps.parquet"), pd.read_parquet(b.out_dir / "steps.parquet")
    pd.testing.assert_frame_equal(sa, sb)
    assert not sa["x_m"].equals(pd.read_parquet(c.out_dir / "steps.parquet")["x_m"])


def test_run_folder_is_complete_and_reused(tmp_path, corridor8):
    sc = small(corridor8)
    out = tmp_path / "run"
    first = run_once(sc, "sumo", out)
    assert not first.reused and is_complete(out)
    names = {p.name for p in out.iterdir()}
    assert {"manifest.json", "steps.parquet", "vehicles.csv", "summary.json", "fcd.xml", "tripinfo.xml",
            "sumo"} <= names
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]      # no temp folder left
    again = run_once(sc, "sumo", out)
    assert again.reused
    changed = run_once(sc.with_overrides({"signals.green_s": 20.0}), "sumo", out)
    assert not changed.reused
    m = json.loads((out / "manifest.json").read_text())
    assert m["scenario"]["signals"]["green_s"] == 20.0 and m["complete"] is True


def test_failed_run_leaves_no_folder(tmp_path, corridor8, monkeypatch):
    import cosim.runner as runner

    def boom(*a, **k):
        raise RuntimeError("solver exploded")

    monkeypatch.setattr(runner, "vehicle_metrics", boom)
    with pytest.raises(RuntimeError):
        run_once(small(corridor8), "sumo", tmp_path / "run")
    assert list(tmp_path.iterdir()) == []


def test_sumocfg_runs_in_plain_sumo(tmp_path, corridor8):
    res = run_once(small(corridor8), "sumo", tmp_path / "run")
    proc = subprocess.run([sumo_binary("sumo"), "-c", "run.sumocfg", "--fcd-output", str(tmp_path / "f.xml"),
                           "--tripinfo-output", str(tmp_path / "t.xml")], cwd=res.out_dir / "sumo",
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert "Error" not in proc.stderr
    assert (tmp_path / "t.xml").read_text().count("<tripinfo ") == 4


def test_partially_connected_platoon(tmp_path, corridor8):
    sc = small(corridor8, **{"platoon.connected": 2})
    res = run_once(sc, "ccc", tmp_path / "run")
    steps = pd.read_parquet(res.out_dir / "steps.parquet")
    commanded = steps.groupby("vehicle_id")["command_mps"].apply(lambda s: s.notna().any())
    assert commanded.to_dict() == {"v0": True, "v1": True, "v2": False, "v3": False}
    assert (res.vehicles["collisions"] == 0).all()
