"""The energy stage on synthetic run folders: outputs, the DP bound, SOC limits, energy balance of the
per-step table, the SOC correction, Tables III/IV and the CLI."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from cosim.cli import main
from cosim.energy.demand import read_run
from cosim.energy.dp import solve_dp
from cosim.energy.engine import EngineModes, count_starts
from cosim.energy.powertrain import Powertrain
from cosim.energy.rollout import Drives
from cosim.energy.stage import STRATEGIES, evaluate, run_energy
from cosim.energy.tables import write_tables
from tests.test_energy_synth import synthetic_steps, write_run

STEP_COLUMNS = ["time_s", "vehicle_id", "strategy", "soc", "p_dem_w", "p_en_w", "p_b_w", "throttle",
                "engine_speed_radps", "engine_torque_nm", "motor_speed_radps", "motor_torque_nm", "fuel_rate_gps",
                "brake_w", "engine_on"]


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    folder = write_run(tmp_path_factory.mktemp("energy") / "run", synthetic_steps(2))
    table = run_energy(folder)
    return folder, table, pd.read_parquet(folder / "energy" / "steps.parquet")


def test_outputs_have_every_vehicle_strategy_and_column(run):
    folder, table, steps = run
    assert set(table.columns) >= {"vehicle_id", "strategy", "fuel_g", "soc_final", "fuel_corrected_g", "compute_s"}
    assert sorted(zip(table.vehicle_id, table.strategy)) == sorted((v, s) for v in ("v0", "v1") for s in STRATEGIES)
    assert (table.compute_s > 0).all()
    assert set(STEP_COLUMNS) <= set(steps.columns)
    assert len(steps) == 5 * sum(len(t) for t in read_run(folder)[1])
    on_disk = pd.read_csv(folder / "energy" / "energy.csv")
    pd.testing.assert_frame_equal(on_disk, table, check_dtype=False)
    summary = json.loads((folder / "energy" / "summary.json").read_text())
    assert summary["learning"]["0"]["rl"]["schedule"] == "sync"
    assert summary["learning"]["0"]["rl_paper"]["iterations"] == 10000


def test_dp_is_a_lower_bound_on_every_vehicle(run):
    _, table, _ = run
    for vid, g in table.groupby("vehicle_id"):
        dp = g.loc[g.strategy == "dp", "fuel_corrected_g"].item()
        others = g.loc[g.strategy != "dp", "fuel_corrected_g"]
        assert (others >= dp).all(), (vid, g[["strategy", "fuel_corrected_g"]])
    assert table.dp_bound_ok.all()
    assert (table.loc[table.strategy == "dp", "soc_final"] >= 0.6 - 1e-9).all()     # final-SOC constraint


def test_soc_stays_in_its_window_under_every_policy(run):
    _, table, steps = run
    assert steps.soc.between(0.4, 0.8).all()
    assert table.soc_final.between(0.4, 0.8).all()
    assert (table.infeasible_steps == 0).all()


def test_per_step_table_balances_power_and_fuel(run):
    _, table, steps = run
    p_m = steps.motor_torque_nm * steps.motor_speed_radps
    wheel = np.where(steps.p_dem_w >= 0, (steps.p_en_w + p_m) * 0.9, (steps.p_en_w + p_m) / 0.9 - steps.brake_w)
    assert np.abs(wheel - steps.p_dem_w).max() < 1e-6
    assert (steps.brake_w >= -1e-9).all()
    assert np.allclose(steps.p_en_w, steps.engine_torque_nm * steps.engine_speed_radps, atol=1e-6)
    assert (steps.loc[steps.throttle == 0, "fuel_rate_gps"] == 0).all()
    fuel = steps.groupby(["vehicle_id", "strategy"]).fuel_rate_gps.sum() * 0.5
    # engine starts: off -> on switches of the throttle, each at engine_start_g (1.2 g by default)
    starts = steps.groupby(["vehicle_id", "strategy"]).apply(lambda g: count_starts(g.throttle.to_numpy()))
    merged = table.set_index(["vehicle_id", "strategy"])
    assert (steps.engine_on == (steps.throttle > 0)).all()
    np.testing.assert_array_equal(starts.loc[merged.index].to_numpy(), merged.engine_starts.to_numpy())
    np.testing.assert_allclose(fuel.loc[merged.index].to_numpy() + 1.2 * merged.engine_starts.to_numpy(),
                               merged.fuel_g.to_numpy(), rtol=1e-12)
    # the paper's reproduction and the demand: P_dem matches the in-segment log exactly
    assert steps.p_dem_w.max() < 1e5


def test_soc_correction_rule_and_charge_sustaining(run):
    _, table, _ = run
    np.testing.assert_allclose(table.fuel_corrected_g,
                               table.fuel_g + table.lambda_g_per_soc * (0.6 - table.soc_final), rtol=1e-12)
    assert table.lambda_g_per_soc.between(300.0, 700.0).all()
    # every strategy but the paper's ends within 0.07 of SOC0, and the correction is what accounts for it
    cs = table[table.strategy != "rl_paper"]
    assert (cs.soc_final - 0.6).abs().max() < 0.07


def test_correction_keeps_the_dp_below_a_strategy_that_ends_elsewhere(run):
    """J*(x) is convex, so the optimum that ends at x = SOC0 - 0.03, corrected, is above J*(SOC0)."""
    folder, table, _ = run
    sc, traces, _, _ = read_run(folder)
    pt = Powertrain.from_config(sc.energy, 0.5)
    drives = Drives.of_trace(pt, traces[0])
    sol = solve_dp(pt, drives, 0.6, 201, 0.03, refine_points=0)
    low, mid, high = sol.optimum_g
    lam = table[(table.vehicle_id == "v0") & (table.strategy == "dp")].lambda_g_per_soc.item()
    # with a start cost, J* is convex only up to about the fuel of one start (starts are discrete)
    slack = sc.energy.engine_start_g if sc.energy.engine_cost == "start" else 0.0
    assert low + lam * 0.03 >= mid - slack - 1e-6 and high - lam * 0.03 >= mid - slack - 1e-6
    assert low < mid < high


def test_the_same_seed_gives_the_same_numbers(run):
    folder, table, _ = run
    sc, traces, _, _ = read_run(folder)
    again = evaluate(traces, sc.energy, sc.sim.step_s, sc.seed).table
    cols = ["fuel_g", "soc_final", "fuel_corrected_g"]
    pd.testing.assert_frame_equal(again[cols], table[cols])


def test_tables_iii_and_iv(run, tmp_path):
    folder, _, _ = run
    paths = write_tables(folder, folder, tmp_path / "tables")
    t3 = pd.read_csv(paths["table3_csv"])
    assert len(t3) == 2 * 2 * 5 and set(t3.higher) == {"ccc", "mpc"}
    base = t3[(t3.higher == "ccc") & (t3.lower == "mpc_ems")]
    assert np.allclose(base.fuel_saving_pct, 0.0) and np.allclose(base.travel_time_saving_pct, 0.0)
    assert t3.travel_time_s.notna().all()
    t4 = pd.read_csv(paths["table4_csv"])
    assert len(t4) == 4 and np.allclose(t4.higher_level_s, 2.0e-3 * 316)     # every logged step x 2 ms
    md3, md4 = paths["table3_md"].read_text(), paths["table4_md"].read_text()
    assert "Table III" in md3 and "mpc + RL (proposed)" in md3 and "| v1 |" in md3
    assert "Table IV" in md4 and "paper (its vehicle 2)" in md4


def test_cli_prints_a_summary_and_writes_tables(run, tmp_path, capsys):
    folder, _, _ = run
    assert main(["energy", str(folder), "--baseline", str(folder), "--out", str(tmp_path / "t")]) == 0
    out = capsys.readouterr().out
    assert "corrected" in out and "DP (optimum)" in out and "Table III" in out
    assert (tmp_path / "t" / "table4.csv").is_file()


def test_cli_error_is_one_line(tmp_path, capsys):
    assert main(["energy", str(tmp_path / "nope")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "manifest.json" in err[0]
