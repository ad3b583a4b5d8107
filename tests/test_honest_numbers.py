"""Every number honest: per-vehicle bounds no vehicle beats, strict JSON, deceleration over the measured
segment, and byte-identical files for one seed. Real SUMO runs on a 3-light corridor."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

from cosim.results.bound import Light, crossing_windows, exit_time_lb, not_red_windows, own_exit_time_lb
from cosim.cli import main
from cosim.results.metrics import bound_violations
from cosim.runner import run_once
from tests.conftest import CORRIDOR8, small

CONTROLLERS = (("sumo", None), ("glosa", 100.0), ("ccc", None), ("mpc", None))


def strict_json(text: str) -> dict:
    def no_constant(name):
        raise ValueError(f"not JSON: {name}")
    return json.loads(text, parse_constant=no_constant)


@pytest.fixture(scope="module")
def runs(corridor8, shared_run):
    out = {}
    for green, red in ((15.0, 30.0), (10.0, 35.0)):          # a short green delays the followers
        sc = small(corridor8, **{"signals.green_s": green, "signals.red_s": red})
        for ctrl, rng in CONTROLLERS:
            out[(ctrl, green)] = shared_run(sc, ctrl, rng)
    return out


def test_own_bound_by_hand():
    # One light at 500 m, green [30, 45). Entry at t = 2 s with 10 m/s, v_max 20, a_max 2, dt 0.5: the
    # bound starts from 10 + 2 * 0.5 = 11 m/s, reaches 20 m/s after 4.5 s and 69.75 m, cruises 430.25 m
    # in 21.5125 s: arrival 28.0125 s, before the window (opened dt early, 29.5 s) -> exit 29.5 s.
    light = [Light(500.0, ((30.0, 45.0), (75.0, 90.0)))]
    assert own_exit_time_lb(2.0, 10.0, light, 500.0, 20.0, 2.0, 0.5) == pytest.approx(29.5)
    # the continuous bound from the same state would be 30 s: the relaxations are what SUMO's steps allow
    assert exit_time_lb(0.0, 10.0, light, 500.0, 20.0, 2.0, 2.0)[0] == pytest.approx(30.0)
    # arriving in the last step of a green (44.6 s in [30, 45)) leaves the first row past the line at
    # 45 s, red: the crossing can only come in the next window, from 74.5 s
    assert own_exit_time_lb(19.6, 20.0, light, 500.0, 20.0, 2.0, 0.5) == pytest.approx(74.5)
    assert exit_time_lb(0.0, 20.0, light, 500.0, 20.0, 2.0, 19.6)[0] == pytest.approx(44.6)
    assert crossing_windows(((30.0, 45.0), (75.2, 75.4), (90.2, 100.0)), 0.5) == ((29.5, 44.5), (90.0, 99.5))
    # a free run past the light: 11 -> 20 m/s, then the rest at 20 m/s to 900 m
    light = [Light(500.0, ((0.0, 100.0),))]
    t = own_exit_time_lb(1.0, 10.0, light, 900.0, 20.0, 2.0, 0.5)
    assert t == pytest.approx(1.0 + 4.5 + (900.0 - 69.75) / 20.0)


def test_yellow_counts_as_passable():
    # red 30, green 12, yellow 3 from t = 0: passable [30, 45), [75, 90), ...
    w = not_red_windows((30.0, 12.0, 3.0), ("r", "g", "y"), 0.0, 0.0, 100.0)
    assert w[:2] == ((30.0, 45.0), (75.0, 90.0))


def test_no_vehicle_beats_its_own_bound(runs, corridor8):
    # (On the full corridor8, mpc seed 1, followers that enter later and faster travel up to 0.89 s
    # below the front's travel bound: the reason for each vehicle's own bound. Too slow for a test.)
    for key, res in runs.items():
        v = res.vehicles
        assert len(v) == 4 and np.isfinite(v["exit_time_s"]).all(), key
        assert bound_violations(v) == [], key
        assert (v["exit_time_s"] >= v["exit_time_lb_s"]).all(), key
        assert (v["travel_time_s"] >= v["travel_time_lb_s"]).all(), key
        assert np.allclose(v["travel_time_lb_s"], v["exit_time_lb_s"] - v["entry_time_s"])
        lb = res.summary["lower_bound"]
        assert lb["vehicles_beating_their_bound"] == 0
        # the front vehicle enters at t = 0: its own (discrete-step) bound is at most dt below the
        # scenario-level continuous one, and it never beats either
        assert v["entry_time_s"].iloc[0] == 0.0
        front_lb = lb["front_travel_time_lb_s"]
        assert front_lb - 0.5 - 1e-9 <= v["travel_time_lb_s"].iloc[0] <= front_lb
        assert v["travel_time_s"].iloc[0] >= front_lb - 1e-9, key


def test_the_checker_names_a_vehicle_that_beats_its_bound(runs):
    v = runs[("mpc", 15.0)].vehicles.copy()
    v.loc[2, "exit_time_s"] = v.loc[2, "exit_time_lb_s"] - 0.25
    bad = bound_violations(v)
    assert len(bad) == 1 and bad[0].startswith("v2 exit ") and "< bound" in bad[0]


def test_max_decel_is_over_the_measured_segment(runs, corridor8):
    for key, res in runs.items():
        steps = pd.read_parquet(res.out_dir / "steps.parquet")
        for r in res.vehicles.itertuples():
            g = steps[steps["vehicle_id"] == r.vehicle_id]
            seg = g[(g["x_m"] >= 0.0) & (g["x_m"] <= small(corridor8).segment_end_m)]
            assert r.max_decel_mps2 == pytest.approx(max(0.0, -seg["accel_mps2"].min())), key
            assert r.max_decel_trip_mps2 == pytest.approx(max(0.0, -g["accel_mps2"].min())), key
            assert r.max_decel_trip_mps2 >= r.max_decel_mps2


def test_same_seed_gives_byte_identical_files(runs, corridor8, tmp_path):
    first = runs[("mpc", 15.0)]
    sc = small(corridor8, **{"signals.green_s": 15.0, "signals.red_s": 30.0})
    again = run_once(sc, "mpc", tmp_path / "again", keep_sumo_outputs=False)
    assert not again.reused
    for name in ("vehicles.csv", "summary.json"):
        assert (first.out_dir / name).read_bytes() == (again.out_dir / name).read_bytes(), name
    t1, t2 = (strict_json((r.out_dir / "timing.json").read_text()) for r in (first, again))
    assert t1["wall_s"] > 0 and t2["wall_s"] > 0 and set(t1["solver_per_vehicle"]) == {"v0", "v1", "v2", "v3"}


def test_unfinished_run_writes_null_counts_and_warns(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    rc = main(["run", str(CORRIDOR8), "--set", "corridor.signal_count=3", "--set", "platoon.vehicles=4",
               "--set", "sim.duration_s=60", "--out", "short"])
    out, err = capsys.readouterr()
    assert rc == 0, err
    summ = strict_json((tmp_path / "short" / "summary.json").read_text())
    assert summ["mean_travel_time_s"] is None and summ["max_exit_time_s"] is None
    assert summ["unfinished_vehicles"] == 4 and summ["completed_vehicles"] == 0
    warn = [line for line in out.splitlines() if line.startswith("warning:")]
    assert len(warn) == 1 and "4 of 4 vehicles did not reach the end" in warn[0]
    assert "nan" not in out.lower()
    veh = pd.read_csv(tmp_path / "short" / "vehicles.csv")
    assert veh["exit_time_s"].isna().all() and not math.isnan(veh["fuel_sumo_g"].iloc[0])


def test_cli_says_what_it_means(capsys):
    assert main(["keys"]) == 0
    out = capsys.readouterr().out
    assert "simulation and control step [s]" in out and out.count("[m/s]") >= 3   # rich used to eat "[...]"
    with pytest.raises(SystemExit) as stop:
        main(["--version"])
    assert stop.value.code == 0 and capsys.readouterr().out.startswith("cosim ")
    with pytest.raises(SystemExit):
        main(["run", "--help"])
    helptext = " ".join(capsys.readouterr().out.split())
    assert "default: sumo" in helptext and "10 <= R <= 5000" in helptext
    assert main(["run", str(CORRIDOR8), "-c", "glosa", "--glosa-range", "5"]) == 2
    assert capsys.readouterr().err.strip() == "cosim: error: --glosa-range 5: allowed 10 <= R <= 5000 m"


def test_the_checker_names_a_vehicle_that_beats_its_platoon_bound(runs):
    v = runs[("mpc", 15.0)].vehicles.copy()
    assert bound_violations(v) == []
    v.loc[3, "platoon_bound_violations"] = 2
    bad = bound_violations(v)
    assert bad == ["v3 crossed 2 lines before its platoon bound"]


def test_a_human_above_the_limit_does_not_beat_its_own_bound(tmp_path):
    # SUMO drives a human of speedFactor 1.2 at 24 m/s on a 20 m/s lane; its own bound takes that top
    # speed (on the lane's limit alone every one of these drivers beat its bound, and one of
    # corridor_actuated, fixed time, 300 veh/h, seed 1 by 44 s)
    from cosim.settings.config import load_scenario
    from tests.conftest import ROOT

    sc = load_scenario(ROOT / "scenarios" / "corridor_demand.toml").with_overrides({
        "corridor.signal_count": 2, "demand.flow_vph": 300.0, "demand.duration_s": 120.0, "sim.duration_s": 300.0,
        "traffic.connected_share": 0.0, "traffic.speed_factor_mean": 1.2, "traffic.speed_factor_dev": 0.0,
        "signals.red_s": 5.0, "signals.green_s": 60.0})            # long greens: the speed limit binds
    res = run_once(sc, "sumo", tmp_path / "run", keep_sumo_outputs=False)
    v = res.vehicles
    steps = pd.read_parquet(res.out_dir / "steps.parquet")
    assert steps["speed_mps"].max() > 23.0                      # above the lane's 20 m/s
    assert len(v) > 5 and not bound_violations(v)
    assert (v["travel_time_s"] >= v["travel_time_lb_s"] - 1e-6).all()
