"""`cosim scenario` on a user's network: per-class tables over seeds, time-space figures, report.md."""

from __future__ import annotations

import pandas as pd

from cosim.cli import main
from tests.conftest import ROOT


def test_scenario_command_on_the_arterial_reports_per_class(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "rep"
    rc = main(["scenario", str(ROOT / "scenarios" / "arterial.toml"), "--out", str(out), "--workers", "2",
               "--set", "sim.end_s=45", "--set", "run.seeds=[1, 2]", "--set", 'run.controllers=["sumo", "glosa"]',
               "--set", "glosa.ranges_m=[300.0]", "--set", "traffic.connected_share=0.5"])
    assert rc == 0
    agg = pd.read_csv(out / "classes.csv")
    assert set(agg["controller"]) == {"sumo", "glosa@300m"}
    assert {"connected", "human", "network"} <= set(agg["class"]) and (agg["runs"] == 2).all()
    assert (agg["red_light_violations"] == 0).all() and (agg["collisions"] == 0).all()
    # paired (issue 30): on a seed both controllers are measured on the same number of vehicles
    assert (agg["left_out_vehicles"] >= 0).all()
    net = pd.read_csv(out / "runs_classes.csv").query("`class` == 'network'")
    assert (net.groupby("seed")["vehicles"].nunique() == 1).all()
    per_run = pd.read_csv(out / "runs_classes.csv")
    assert len(per_run[per_run["class"] == "network"]) == 4            # 2 controllers x 2 seeds
    report = (out / "report.md").read_text()
    assert "| controller | class |" in report and "Safety (summed over every run)" in report
    assert "Paired (issue 30)" in report
    assert (out / "figures" / "timespace_sumo.png").is_file() and "timespace_glosa_300m.png" in report
    assert not (out / "tables").exists()                                 # no paper tables for a user's network
