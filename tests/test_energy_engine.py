"""The engine's on/off state (cosim.energy.engine): modes, the DP as the optimum of the problem with a
start cost, minimum on/off times in the rollout and the DP, the paper's cost and the run folder's mode."""

from __future__ import annotations

import dataclasses
import os
import stat

import numpy as np
import pytest

from cosim.energy.demand import traces_from_steps
from cosim.energy.dp import dp_rollout, dp_score, solve_dp
from cosim.energy.engine import EngineModes, count_starts
from cosim.energy.powertrain import Powertrain
from cosim.energy.rollout import Drives, rollout
from cosim.energy.settings import EnergyConfig
from cosim.energy.stage import evaluate, run_energy
from tests.test_energy_synth import synthetic_steps, write_run

CFG = EnergyConfig()


@pytest.fixture(scope="module")
def trace():
    tr = traces_from_steps(synthetic_steps(1), 0.5)[0]
    pt = Powertrain.from_config(CFG, 0.5)
    return tr, pt, Drives.of_trace(pt, tr)


def _on_runs(on: np.ndarray) -> tuple[list[int], list[int]]:
    """Lengths of the on runs and the off runs between them (steps)."""
    edges = np.flatnonzero(np.diff(on.astype(int))) + 1
    runs = np.split(on, edges)
    return [r.size for r in runs if r[0]], [r.size for r in runs if not r[0]]


def test_modes_of_minimum_times():
    m = EngineModes.build(1.2, min_on_steps=3, min_off_steps=2)
    assert m.n == 5 and m.on.tolist() == [False, False, True, True, True] and m.initial == 1
    # off held 1 step may not start (min off 2); held 2 may; on held 1-2 may not stop, held 3 may
    assert m.next_on.tolist() == [-1, 2, 3, 4, 4] and m.next_off.tolist() == [1, 1, -1, -1, 0]
    assert m.start_cost_g().tolist() == [1.2, 1.2, 0.0, 0.0, 0.0]
    two = EngineModes.build(0.5)
    assert two.n == 2 and two.next_on.tolist() == [1, 1] and two.next_off.tolist() == [0, 0]
    assert count_starts(np.array([0, 0.1, 0.2, 0, 0, 0.3, 0])) == 2
    assert count_starts(np.array([0.1, 0.2])) == 1 and count_starts(np.array([0.1]), initially_on=True) == 0
    paper = EngineModes.from_config(dataclasses.replace(CFG, engine_cost="paper"), 0.5)
    assert paper.start_g == 0.0 and paper.n == 2
    timed = EngineModes.from_config(dataclasses.replace(CFG, engine_min_on_s=1.2, engine_min_off_s=0.5), 0.5)
    assert (timed.min_on_steps, timed.min_off_steps) == (3, 1)


def test_dp_is_the_optimum_of_the_problem_with_starts(trace):
    """The start-cost DP costs less (starts charged) than the paper's DP path charged for its starts, and
    it starts the engine far less often; with a zero start cost it is the paper's DP exactly."""
    tr, pt, drives = trace
    free = EngineModes.build(0.0)
    costly = EngineModes.build(1.2)
    sol_free = solve_dp(pt, drives, 0.6, 201, 0.01, 101, 0.02, 2, modes=free)
    sol_cost = solve_dp(pt, drives, 0.6, 201, 0.01, 101, 0.02, 2, modes=costly)
    paper = dp_rollout(pt, drives, sol_free, 0.6)
    drivable = dp_rollout(pt, drives, sol_cost, 0.6)
    # the paper's path replayed under the start cost: same actions, each start charged 1.2 g
    replay = rollout(pt, drives, 0.6,
                     lambda k, s, nxt, m: np.where(pt.throttle == paper.steps["throttle"][k], 0.0, 1.0), costly)
    np.testing.assert_allclose(replay.steps["throttle"], paper.steps["throttle"])
    assert replay.fuel_g == pytest.approx(paper.running_fuel_g + 1.2 * paper.starts, rel=1e-12)
    lam = sol_cost.lambda_g_per_soc
    corr = lambda r: r.fuel_g + lam * (0.6 - r.soc_final)  # noqa: E731
    assert corr(drivable) <= corr(replay) + 1e-6
    assert drivable.starts < paper.starts
    assert drivable.starts == count_starts(drivable.steps["throttle"])
    # the start fuel is part of fuel_g, not of the running fuel
    assert drivable.fuel_g == pytest.approx(drivable.running_fuel_g + 1.2 * drivable.starts, rel=1e-12)
    # price of drivability on the running fuel: positive, and less than the starts it saves
    assert drivable.running_fuel_g >= paper.running_fuel_g - 0.5
    assert corr(drivable) < paper.running_fuel_g + 1.2 * paper.starts


def test_minimum_on_and_off_times_hold_in_the_dp_and_the_rollout(trace):
    tr, pt, drives = trace
    modes = EngineModes.build(1.2, min_on_steps=6, min_off_steps=4)
    sol = solve_dp(pt, drives, 0.6, 201, 0.01, 0, modes=modes)
    ro = rollout(pt, drives, 0.6, dp_score(pt, drives, sol), modes)
    on = ro.steps["engine_on"] > 0
    ok = np.asarray(drives.drive.ok)
    on_runs, off_runs = _on_runs(on)
    assert on.any() and ro.infeasible_steps == 0
    # every on run lasts >= 6 steps unless the engine could not run (its speed window) at the step it stopped
    ends = np.flatnonzero(on[:-1] & ~on[1:]) + 1
    for e, length in zip(ends, on_runs):
        assert length >= 6 or not ok[e, 1:].any(), (e, length)
    # every off run between two on runs lasts >= 4 steps unless th = 0 was infeasible where it ended
    starts = np.flatnonzero(~on[:-1] & on[1:]) + 1
    inner = [(s, n) for s, n in zip(starts, off_runs[1:] if not on[0] else off_runs)]
    for s, length in inner:
        assert length >= 4 or not ok[s, 0], (s, length)


def test_paper_cost_and_start_cost_in_the_stage(tmp_path):
    traces = traces_from_steps(synthetic_steps(1), 0.5)
    paper = evaluate(traces, dataclasses.replace(CFG, engine_cost="paper"), 0.5, 1).table.set_index("strategy")
    start = evaluate(traces, CFG, 0.5, 1).table.set_index("strategy")
    np.testing.assert_allclose(paper.fuel_g, paper.running_fuel_g)              # the paper's cost: starts free
    assert (paper.start_fuel_g == 0).all() and (paper.engine_starts > 0).all()   # ... but counted
    np.testing.assert_allclose(start.start_fuel_g, 1.2 * start.engine_starts)
    assert start.loc["dp", "engine_starts"] < paper.loc["dp", "engine_starts"]
    for s in ("rl", "mpc_ems"):
        assert start.loc[s, "engine_starts"] < paper.loc[s, "engine_starts"]
    km = float(np.sum(traces[0].speed_mps) * 0.5) / 1000.0
    np.testing.assert_allclose(start.engine_starts_per_km, start.engine_starts / km)
    assert (start.fuel_corrected_g >= start.loc["dp", "fuel_corrected_g"] - 1e-9).all()
    assert (start.soc_lowest <= start.soc_final + 1e-12).all() and (start.soc_highest >= start.soc_final - 1e-12).all()


def test_energy_folder_gets_the_run_folders_mode(tmp_path):
    folder = write_run(tmp_path / "run", synthetic_steps(1))
    os.chmod(folder, 0o755)
    run_energy(folder)
    assert stat.S_IMODE((folder / "energy").stat().st_mode) == 0o755
