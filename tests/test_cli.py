"""The `cosim` command end to end: run, compare, keys."""

from __future__ import annotations

import subprocess
import sys

import pandas as pd

from tests.conftest import CORRIDOR8, ROOT


def cosim(*args):
    return subprocess.run([sys.executable, "-m", "cosim.cli", *args], capture_output=True, text=True, cwd=ROOT,
                          env={"COLUMNS": "200", "PATH": "/usr/bin:/bin"})


def test_run_then_compare(tmp_path):
    sets = ["--set", "corridor.signal_count=3", "--set", "platoon.vehicles=3", "--set", "seed=4"]
    for name in ("sumo", "ccc"):
        proc = cosim("run", str(CORRIDOR8), "-c", name, "--out", str(tmp_path / name), *sets)
        assert proc.returncode == 0, proc.stderr
        assert "lower bound" in proc.stdout and "v2" in proc.stdout
        veh = pd.read_csv(tmp_path / name / "vehicles.csv")
        assert list(veh["vehicle_id"]) == ["v0", "v1", "v2"] and (veh["controller"] == name).all()
    proc = cosim("compare", str(tmp_path / "sumo"), str(tmp_path / "ccc"))
    assert proc.returncode == 0, proc.stderr
    assert "sumo" in proc.stdout and "ccc" in proc.stdout
    proc = cosim("compare", str(tmp_path / "nothing"))
    assert proc.returncode == 2 and "not a run folder" in proc.stderr


def test_keys_lists_the_schema():
    proc = cosim("keys")
    assert proc.returncode == 0
    for key in ("signals.offset_step_s", "platoon.gap_m", "mpc.horizon_steps"):
        assert key in proc.stdout
