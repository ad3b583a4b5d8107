"""`cosim scenario` end to end on a tiny scenario: every controller x seed, the GLOSA choice, figures,
report.md, summary; a second call reuses every run; an unknown scenario lists the ones that exist."""

from __future__ import annotations

import importlib.util
import json

import pandas as pd
import pytest

from cosim.commands import scenario as scenario_cmd
from cosim.cli import main
from tests.conftest import ROOT

HAVE_MPC = importlib.util.find_spec("cosim.planner.mpc") is not None
HAVE_ENERGY = scenario_cmd.run_energy_fn() is not None
CONTROLLERS = ["sumo", "glosa", "ccc"] + (["mpc"] if HAVE_MPC else [])


@pytest.fixture(scope="module", autouse=True)
def frozen_code_hash():
    """Runs are keyed by a hash of the package sources; in a tree that others edit while the tests run,
    freeze it so "unchanged inputs" means unchanged here (the pool's forked workers inherit the patch)."""
    import cosim.runner

    mp = pytest.MonkeyPatch()
    mp.setattr(cosim.runner, "code_hash", lambda: "frozen-for-test")
    yield
    mp.undo()


@pytest.fixture(scope="module")
def done(tmp_path_factory):
    d = tmp_path_factory.mktemp("scn")
    toml = d / "tiny.toml"
    toml.write_text(f"""name = "tiny"
description = "2 lights, 3 vehicles"
[sim]
duration_s = 300.0
[corridor]
signal_count = 2
[platoon]
vehicles = 3
[glosa]
ranges_m = [100.0, 500.0]
[run]
seeds = [3]
controllers = {json.dumps(CONTROLLERS)}
""")
    out = d / "out"
    code = main(["scenario", str(toml), "--out", str(out), "--workers", "2"])
    return {"toml": toml, "out": out, "code": code}


def test_second_call_reuses_every_run(done, capsys):
    main(["scenario", str(done["toml"]), "--out", str(done["out"]), "--workers", "2"])
    timing = json.loads((done["out"] / "timing.json").read_text())
    assert timing["runs_reused"] == timing["runs_total"] > 0
    assert "reused" in capsys.readouterr().out


def test_every_controller_and_seed_ran_and_the_report_is_complete(done):
    out = done["out"]
    runs = pd.read_csv(out / "runs.csv")
    assert sorted(runs.controller) == sorted(["sumo", "glosa@100m", "glosa@500m", "ccc"] + (["mpc"] if HAVE_MPC else []))
    assert (runs.seed == 3).all()
    for d in ("sumo-seed3", "glosa-100m-seed3", "glosa-500m-seed3", "ccc-seed3"):
        assert json.loads((out / d / "manifest.json").read_text())["complete"]
    summary = pd.read_csv(out / "summary.csv")
    best = [c for c in summary.controller if c.startswith("glosa@")]
    assert len(best) == 1                                        # one GLOSA range is carried forward ...
    g = runs[runs.controller.str.startswith("glosa@")]
    assert best[0] == g.loc[g.fuel_sumo_g.idxmin(), "controller"]   # ... the one with the lowest fuel
    assert (summary.travel_time_s >= summary.travel_lb_s - 1e-6).all()
    report = (out / "report.md").read_text()
    for needle in ("## Scenario", "## Controllers", "### GLOSA range", "## Software", "libsumo", "fig07_ccc",
                   "fig08_speed_profiles", "fig13_fuel_travel_vs_bound"):
        assert needle in report, needle
    assert "Why a short range drives as plain `sumo`" in report and "- 100 m: " in report     # issue 30
    for png in report.split("](")[1:]:
        target = png.split(")")[0]
        assert (out / target).exists(), target                  # every figure, PDF, table the report links
    timing = json.loads((out / "timing.json").read_text())
    assert timing["runs_total"] == len(runs) and timing["figures_s"] > 0
    if HAVE_ENERGY and HAVE_MPC:                                  # Tables III/IV and Figs. 9-12
        assert (out / "ccc-seed3" / "energy" / "energy.csv").is_file()
        assert (out / "mpc-seed3" / "energy" / "energy.csv").is_file()
        assert list((out / "tables" / "seed3").glob("*")) and "Tables III and IV" in report
        assert (out / "figures" / "fig12_engine_points.png").is_file()
        assert summary.set_index("controller").loc["mpc", "fuel_hev_g"] > 0


def test_exit_code_says_whether_every_stage_ran(done):
    report = (done["out"] / "report.md").read_text()
    if HAVE_ENERGY:
        assert done["code"] == 0 and "## Incomplete" not in report
    else:
        assert done["code"] == 1 and "## Incomplete" in report and "energy stage" in report


def test_a_missing_stage_is_said_not_skipped(done, monkeypatch, capsys):
    monkeypatch.setattr(scenario_cmd, "run_energy_fn", lambda: None)
    monkeypatch.setattr(scenario_cmd, "controller_availability", lambda ctrls: {"ccc": "ImportError: test"})
    assert main(["scenario", str(done["toml"]), "--out", str(done["out"] / "again"),
                 "--set", 'run.controllers=["sumo", "ccc"]']) == 1
    out = capsys.readouterr().out
    assert "[stage unavailable]" in out and "energy stage" in out and "controller 'ccc' cannot run" in out
    report = (done["out"] / "again" / "report.md").read_text()
    assert "## Incomplete" in report and "controller 'ccc' cannot run" in report


def test_unknown_scenario_lists_the_existing_ones(monkeypatch, capsys):
    monkeypatch.chdir(ROOT)
    assert main(["scenario", "nope"]) == 2
    err = capsys.readouterr().err
    assert "no scenario 'nope'" in err and "corridor8" in err
    assert main(["scenario", "scenarios/nope.toml"]) == 2       # what `make scenario NAME=nope` runs
    assert "corridor8" in capsys.readouterr().err
