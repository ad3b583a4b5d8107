"""`cosim compare` is paired (issue 30, defect 4): every run's means are over the same finished vehicles.

Real runs: corridor_demand cut to 2 lights, 2 minutes of 600 veh/h at 50 % connected, stopped at
180 s, so that vehicles are still on the road when the runs end and `mpc` has finished one vehicle
more than `sumo` (measured: 11 against 12 of 23).
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from cosim.results.class_table import METRICS, read_class_rows
from cosim.cli import main
from cosim.commands.console import compare_table
from tests.conftest import ROOT

SETS = {"corridor.signal_count": "2", "demand.duration_s": "120", "sim.duration_s": "180",
        "traffic.connected_share": "0.5"}


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> dict[str, object]:
    base = tmp_path_factory.mktemp("paired")
    out = {}
    for ctrl in ("sumo", "mpc"):
        args = ["run", str(ROOT / "scenarios" / "corridor_demand.toml"), "-c", ctrl, "--out", str(base / ctrl)]
        for k, v in SETS.items():
            args += ["--set", f"{k}={v}"]
        assert main(args) == 0
        out[ctrl] = base / ctrl
    return out


def _finished(run) -> pd.DataFrame:
    veh = pd.read_csv(run / "vehicles.csv")
    return veh[np.isfinite(veh["travel_time_s"].astype(float))]


def test_the_finished_sets_differ(runs):
    done = {c: set(_finished(d)["vehicle_id"]) for c, d in runs.items()}
    assert done["sumo"] != done["mpc"]                       # the premise of the test below


def test_compare_means_are_over_the_vehicles_that_finished_in_every_run(runs):
    done = {c: _finished(d) for c, d in runs.items()}
    both = set(done["sumo"]["vehicle_id"]) & set(done["mpc"]["vehicle_id"])
    df = compare_table([runs["sumo"], runs["mpc"]]).set_index("controller")
    for ctrl, fin in done.items():
        same = fin[fin["vehicle_id"].isin(both)]
        assert df.loc[ctrl, "travel_time_s"] == pytest.approx(same["travel_time_s"].mean(), rel=1e-12)
        assert df.loc[ctrl, "fuel_sumo_g"] == pytest.approx(same["fuel_sumo_g"].mean(), rel=1e-12)
        assert df.loc[ctrl, "paired_vehicles"] == len(both)
        assert df.loc[ctrl, "left_out_vehicles"] == len(fin) - len(both)
        veh = pd.read_csv(runs[ctrl] / "vehicles.csv")
        assert df.loc[ctrl, "paired_vehicles"] + df.loc[ctrl, "left_out_vehicles"] \
            + df.loc[ctrl, "unfinished_vehicles"] == len(veh)
    assert df["left_out_vehicles"].sum() > 0


def test_class_rows_are_paired_per_class(runs):
    fins = {c: _finished(d).set_index("vehicle_id") for c, d in runs.items()}
    both = sorted(set(fins["sumo"].index) & set(fins["mpc"].index))
    same_class = [v for v in both if fins["sumo"].loc[v, "class"] == fins["mpc"].loc[v, "class"]]
    rows = read_class_rows([runs["sumo"], runs["mpc"]])
    for ctrl, fin in fins.items():
        mine = rows[rows["controller"] == ctrl].set_index("class")
        assert mine.loc["network", "vehicles"] == len(both)
        for cls in ("connected", "human_behind_connected", "human"):
            ids = [v for v in same_class if fin.loc[v, "class"] == cls]
            if not ids:
                continue
            assert mine.loc[cls, "vehicles"] == len(ids)
            assert mine.loc[cls, "mean_travel_time_s"] == pytest.approx(fin.loc[ids, "travel_time_s"].mean())
            finished_here = int((fin["class"] == cls).sum())
            assert mine.loc[cls, "left_out_vehicles"] == finished_here - len(ids)


def test_a_single_run_keeps_its_own_figures(runs):
    # nothing to pair with: the class rows are the run's own summary.json figures
    summ = json.loads((runs["mpc"] / "summary.json").read_text())
    rows = read_class_rows([runs["mpc"]]).set_index("class")
    for cls, fig in summ["classes"].items():
        for key, _, _ in METRICS:
            if fig.get(key) is not None:
                assert rows.loc[cls, key] == pytest.approx(fig[key]), (cls, key)
        assert rows.loc[cls, "left_out_vehicles"] == 0


def test_compare_says_how_many_were_left_out(runs, capsys):
    assert main(["compare", str(runs["sumo"]), str(runs["mpc"])]) == 0
    out = capsys.readouterr().out
    n = len(set(_finished(runs["sumo"])["vehicle_id"]) & set(_finished(runs["mpc"])["vehicle_id"]))
    assert f"paired on the {n} vehicles that finished in every run" in out
    assert "left out" in out
