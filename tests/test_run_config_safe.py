"""The SUMO configuration cosim leaves in a run folder never writes over what the run recorded (issue 30).

`cosim run` makes a run, then real ``sumo -c <run>/sumo/run.sumocfg`` (the eclipse-sumo binary) runs the
configuration as a user would to look at the run; every file the run recorded is byte-unchanged
afterwards, nothing new appears beside them (so cosim still owns and may replace the folder), and the
run itself still recorded SUMO's outputs (they go on its command line, not in the config). Once on the
generated corridor (mpc) and once on a user's own ``.sumocfg`` whose additional file holds a detector
that writes its own output.
"""

from __future__ import annotations

import hashlib
import subprocess
import sys
from pathlib import Path

import pytest

from sumo_net.build import sumo_binary
from tests.conftest import CORRIDOR8, ROOT
from tests.user_net import write_user_scenario


def _digests(folder: Path) -> dict[str, str]:
    return {p.relative_to(folder).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def _cosim_run(toml: Path, out: Path, *sets: str) -> None:
    args = [a for s in sets for a in ("--set", s)]
    proc = subprocess.run([sys.executable, "-m", "cosim.cli", "run", str(toml), "-c", "mpc", "--out", str(out), *args],
                          capture_output=True, text=True, cwd=out.parent, env={"COLUMNS": "200", "PATH": "/usr/bin:/bin",
                                                                              "PYTHONPATH": str(ROOT)})
    assert proc.returncode == 0, proc.stderr


def _sumo_c(run: Path, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sumo_binary("sumo"), "-c", str(run / "sumo" / "run.sumocfg"), "--no-step-log", "true"],
                          capture_output=True, text=True, cwd=cwd, timeout=120)


@pytest.mark.parametrize("kind", ["corridor", "user_sumocfg"])
def test_sumo_on_the_left_config_changes_no_recorded_file(tmp_path, kind):
    run = tmp_path / "run"
    if kind == "corridor":
        _cosim_run(CORRIDOR8, run, "corridor.signal_count=2", "platoon.vehicles=3", "sim.duration_s=300")
        recorded = {"fcd.xml", "tripinfo.xml"}
    else:
        _cosim_run(write_user_scenario(tmp_path / "user"), run)
        recorded = {"fcd.xml", "tripinfo.xml", "collisions.xml", "sumo/additional/loop0.xml"}
    before = _digests(run)
    assert recorded <= before.keys()                      # the run recorded SUMO's outputs itself
    top_before = {p.name for p in run.iterdir()}
    for cwd in (run / "sumo", tmp_path):                  # from the config's folder and from elsewhere
        proc = _sumo_c(run, cwd)
        assert proc.returncode == 0, proc.stderr
        after = _digests(run)
        changed = sorted(f for f in before if after.get(f) != before[f])
        assert changed == [], f"sumo -c run.sumocfg wrote over the run's {changed}"
        assert {p.name for p in run.iterdir()} == top_before     # nothing new beside the run's files
