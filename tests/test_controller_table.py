"""The controller table (cosim/controllers.py): one row makes a controller known to `cosim scenario`,
`cosim run`, the scenario check, sweeps and the figures.

Before the table, `cosim scenario` ordered its jobs with its own dict ``{"mpc": 0, "ccc": 1, "glosa":
2, "sumo": 3}``: a controller accepted everywhere else but missing there crashed the command with
``TypeError: '<' not supported between instances of 'NoneType' and 'int'`` (measured on dc75bbb by
adding a name to ``cosim.settings.config.CONTROLLER_NAMES``). Here a dummy controller is added through one row
and run end to end."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest

from cosim import controllers
from cosim.cli import main
from cosim.settings.config import ScenarioError, load_scenario
from cosim.sim.observation import Command, ControllerSpec
from tests.conftest import CORRIDOR8

HOLD_MPS = 8.0          # the dummy's constant set speed [m/s]


class HoldSpeedFleet:
    """Every commanded vehicle asks for HOLD_MPS; SUMO's safe speed (speed mode 31) stays on as the net,
    so it still stops for red lights and leaders."""

    def __init__(self, ctx):
        self.ctx = ctx

    def make_steps(self, observations: dict) -> dict:
        return {vid: Command(speed_mps=HOLD_MPS) for vid in observations}


HOLD = controllers.ControllerEntry(
    "hold", "constant 8 m/s", None, 1, lambda ctx, glosa_range_m=None: ControllerSpec("hold", speed_mode=31),
    fleet=HoldSpeedFleet, color="#CC79A7", linestyle="--", marker="P")


@pytest.fixture
def with_hold(monkeypatch):
    """The one table entry (the forked pool workers of `cosim scenario` inherit it)."""
    monkeypatch.setattr(controllers, "CONTROLLERS", controllers.CONTROLLERS + (HOLD,))


def test_jobs_follow_the_table_for_a_name_no_list_knew(with_hold, tmp_path):
    from cosim.commands.scenario import make_jobs

    sc = load_scenario(CORRIDOR8, {"run.controllers": ["sumo", "hold", "glosa", "mpc"]})
    jobs = make_jobs(sc, tmp_path, [1, 2], {"sumo", "hold", "glosa", "mpc"})
    # run order of the rows: mpc (0), hold (1), glosa (2, one run per range), sumo (3)
    assert [j.label for j in jobs if j.seed == 1] == ["mpc", "hold", "glosa@100m", "glosa@300m", "glosa@500m", "sumo"]
    assert {j.out_dir.name for j in jobs if j.controller == "hold"} == {"hold-seed1", "hold-seed2"}


def test_a_name_outside_the_table_is_refused_with_the_allowed_ones():
    with pytest.raises(ScenarioError, match=r"run.controllers contains 'hold': allowed sumo, glosa, glosa_queue, ccc, mpc"):
        load_scenario(CORRIDOR8, {"run.controllers": ["sumo", "hold"]})


def test_styles_come_from_the_row(with_hold):
    from cosim.figures import style

    assert (style.color("hold"), style.linestyle("hold"), style.marker("hold")) == ("#CC79A7", "--", "P")
    assert style.label("hold") == "constant 8 m/s" and style.label("glosa@300m") == "SUMO GLOSA (300m)"
    n = len(controllers.CONTROLLERS)     # hold is appended last, mpc is the last real row
    assert controllers.display_rank("hold") == n - 1 and controllers.display_rank("mpc") == n - 2


def test_a_dummy_controller_from_one_table_entry_runs_cosim_scenario_end_to_end(with_hold, tmp_path):
    toml = tmp_path / "tiny.toml"
    toml.write_text('''name = "tiny"
[sim]
duration_s = 300.0
[corridor]
signal_count = 2
[platoon]
vehicles = 3
[run]
seeds = [3]
controllers = ["sumo", "hold"]
''')
    out = tmp_path / "out"
    assert main(["scenario", str(toml), "--out", str(out), "--workers", "2"]) == 0
    runs = pd.read_csv(out / "runs.csv")
    assert sorted(runs.controller) == ["hold", "sumo"]
    summary = pd.read_csv(out / "summary.csv")
    assert list(summary.controller) == ["sumo", "hold"]                 # display order of the rows
    hold = json.loads((out / "hold-seed3" / "manifest.json").read_text())
    assert hold["complete"] and hold["controller"] == "hold"
    steps = pd.read_parquet(out / "hold-seed3" / "steps.parquet")
    # vehicles depart at the platoon's speeds (up to 12.6 m/s here) and brake to the set speed at once
    late = steps[steps.time_s >= 10.0]
    sumo = pd.read_parquet(out / "sumo-seed3" / "steps.parquet")
    assert late.speed_mps.max() <= HOLD_MPS + 1e-6 < sumo[sumo.time_s >= 10.0].speed_mps.max()
    vehicles = pd.read_csv(out / "hold-seed3" / "vehicles.csv")
    assert len(vehicles) == 3 and vehicles.travel_time_s.notna().all()
    assert (runs.red_light_violations == 0).all() and (runs.collisions == 0).all()
    report = (out / "report.md").read_text()
    assert "fig07_hold" in report and (out / "figures" / "fig07_hold.png").is_file()
    # `cosim run` takes it too: its --controller choices are the table's names
    assert main(["run", str(toml), "-c", "hold", "--set", "seed=3", "--out", str(tmp_path / "one")]) == 0
    assert Path(tmp_path / "one" / "vehicles.csv").read_bytes() == (out / "hold-seed3" / "vehicles.csv").read_bytes()
