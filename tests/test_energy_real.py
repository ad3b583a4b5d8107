"""The energy stage on a real co-simulation run: corridor8 with the ccc controller (SUMO via libsumo)."""

from __future__ import annotations

import pandas as pd
import pytest

from cosim.energy.stage import STRATEGIES, run_energy
from cosim.runner import run_once
from tests.conftest import CORRIDOR8


@pytest.fixture(scope="module")
def ccc_energy(tmp_path_factory):
    from cosim.settings.config import load_scenario

    res = run_once(load_scenario(CORRIDOR8), "ccc", tmp_path_factory.mktemp("real") / "run")
    table = run_energy(res.out_dir)
    return res, table, pd.read_parquet(res.out_dir / "energy" / "steps.parquet")


def test_every_vehicle_every_strategy(ccc_energy):
    res, table, steps = ccc_energy
    assert len(table) == 8 * len(STRATEGIES)
    assert set(table.vehicle_id) == set(res.vehicles.vehicle_id)
    logged = pd.read_parquet(res.out_dir / "steps.parquet", columns=["vehicle_id", "in_segment"])
    per = logged[logged.in_segment].groupby("vehicle_id").size()
    assert (steps[steps.strategy == "dp"].groupby("vehicle_id").size() == per).all()


def test_acceptance_on_a_real_run(ccc_energy):
    _, table, steps = ccc_energy
    assert table.dp_bound_ok.all(), table[~table.dp_bound_ok]
    assert (table.infeasible_steps == 0).all()
    assert steps.soc.between(0.4, 0.8).all()
    rl = table[table.strategy == "rl"]
    assert (rl.gap_to_dp_pct < 3.0).all(), rl[["vehicle_id", "gap_to_dp_pct"]]
    # the paper's schedule is measurably worse than the design that reaches the DP
    paper = table[table.strategy == "rl_paper"]
    assert paper.gap_to_dp_pct.mean() > rl.gap_to_dp_pct.mean() + 3.0


def test_logged_demand_is_eq11_in_si_with_the_table2_chassis(ccc_energy):
    """The energy stage takes P_dem from the log: check it is v (delta M a + rho Cd A v^2 / 2 + M g mu)."""
    res, _, steps = ccc_energy
    log = pd.read_parquet(res.out_dir / "steps.parquet")
    log = log[log.in_segment]
    v, a = log.speed_mps.to_numpy(), log.accel_mps2.to_numpy()
    expected = v * (1.05 * 1000.0 * a + 0.5 * 1.205 * 0.3 * 2.25 * v ** 2 + 1000.0 * 9.81 * 0.008)
    assert abs(log.power_demand_w.to_numpy() - expected).max() < 1e-6
    dp = steps[steps.strategy == "dp"].sort_values(["vehicle_id", "time_s"])
    assert abs(dp.p_dem_w.to_numpy() - log.sort_values(["vehicle_id", "time_s"]).power_demand_w.to_numpy()).max() == 0
