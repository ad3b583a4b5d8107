"""Defect 3 of issue 30: one run, one fuel figure per definition.

The shipped arterial cut at 150 s leaves most vehicles on their way (real netconvert, real SUMO, the
``sumo`` and ``mpc`` controllers). Before the fix ``cosim compare`` showed the ``sumo`` run's fuel as
the mean over every vehicle, finished or not (109.4 g on a 300 s run) beside the class table's mean
over the finished ones (127.9 g), and its fuel per km once from SUMO's route lengths in g/km (105.0)
and once from the step log in g/100 km (10528). Now every "per vehicle" figure is over the vehicles
that finished, every "per km" figure is the finished vehicles' fuel over their distance in g/km, and
the headings say so.
"""

from __future__ import annotations

import json
import pandas as pd
import pytest

from cosim.results.class_table import METRICS, read_class_rows
from cosim.settings.config import load_scenario
from cosim.commands.console import COMPARE_COLUMNS, compare_table
from cosim.runner import run_once
from tests.conftest import ROOT

END_S = 150.0


@pytest.fixture(scope="module")
def arterial_runs(tmp_path_factory):
    sc = load_scenario(ROOT / "scenarios" / "arterial.toml", {"sim.end_s": END_S})
    base = tmp_path_factory.mktemp("fuel")
    dirs = []
    for ctrl in ("sumo", "mpc"):
        run_once(sc, ctrl, base / ctrl, keep_sumo_outputs=True)
        dirs.append(base / ctrl)
    return dirs


def test_the_runs_leave_vehicles_on_their_way(arterial_runs):
    for d in arterial_runs:
        summ = json.loads((d / "summary.json").read_text())
        assert summ["unfinished_vehicles"] > 0 and summ["completed_vehicles"] > 0


def test_fuel_per_vehicle_is_one_figure_in_the_run_table_the_class_table_and_the_summary(arterial_runs):
    # one run alone: the run table, the class table and the summary give the fuel per finished vehicle
    for d in arterial_runs:
        summ = json.loads((d / "summary.json").read_text())
        veh = pd.read_csv(d / "vehicles.csv")
        per_vehicle = float(veh[veh["exit_time_s"].notna()]["fuel_sumo_g"].mean())
        run = compare_table([d]).iloc[0]
        net = read_class_rows([d]).set_index("class").loc["network"]
        assert summ["mean_fuel_sumo_g"] == pytest.approx(per_vehicle, rel=1e-12)
        assert summ["network"]["fuel_per_vehicle_g"] == pytest.approx(per_vehicle, rel=1e-12)
        assert net["fuel_per_vehicle_g"] == pytest.approx(per_vehicle, rel=1e-12)
        assert run["fuel_sumo_g"] == pytest.approx(per_vehicle, rel=1e-12), "run table averages other vehicles"
    # compared side by side (paired on the vehicles that finished in both): the two tables still agree
    table = compare_table(arterial_runs).set_index("controller")
    rows = read_class_rows(arterial_runs)
    for ctrl in ("sumo", "mpc"):
        net = rows[(rows["controller"] == ctrl) & (rows["class"] == "network")].iloc[0]
        assert table.loc[ctrl, "fuel_sumo_g"] == pytest.approx(net["fuel_per_vehicle_g"], rel=1e-12)


def test_fuel_per_km_is_one_figure_in_one_unit(arterial_runs):
    for d in arterial_runs:
        summ = json.loads((d / "summary.json").read_text())
        veh = pd.read_csv(d / "vehicles.csv")
        done = veh[veh["exit_time_s"].notna()]
        per_km = float(done["fuel_sumo_g"].sum() / (done["route_length_m"].sum() / 1000.0))
        assert summ["fuel_per_km_g"] == pytest.approx(per_km, rel=1e-12)
        for group in [summ["network"], *summ["classes"].values()]:
            assert "fuel_per_100km_g" not in group
        assert summ["network"]["fuel_per_km_g"] == pytest.approx(per_km, rel=1e-12)


def test_every_fuel_heading_says_what_it_averages_over():
    heads = {key: head for key, head, _ in METRICS}
    heads.update({f"compare:{key}": head for key, head, _ in COMPARE_COLUMNS})
    assert "finished vehicle" in heads["fuel_per_vehicle_g"]
    assert "[g/km]" in heads["fuel_per_km_g"] and "finished" in heads["fuel_per_km_g"]
    assert "finished vehicle" in heads["compare:fuel_sumo_g"]


def test_every_mean_per_vehicle_is_over_the_finished_vehicles(arterial_runs):
    """The rule of cosim.results.columns for the other per-vehicle means too: before, a user's network averaged
    ``mean_stops`` and the class figures' stops and hard brakings over every vehicle, finished or not."""
    for d in arterial_runs:
        summ = json.loads((d / "summary.json").read_text())
        veh = pd.read_csv(d / "vehicles.csv")
        done = veh[veh["exit_time_s"].notna()]
        assert done["stops"].mean() != pytest.approx(veh["stops"].mean())      # the cut makes it matter
        assert summ["mean_stops"] == pytest.approx(float(done["stops"].mean()), rel=1e-12)
        assert summ["network"]["stops_per_vehicle"] == pytest.approx(float(done["stops"].mean()), rel=1e-12)
        assert summ["network"]["hard_brakings_per_vehicle"] == pytest.approx(float(done["hard_brakings"].mean()),
                                                                             rel=1e-12)
