"""timing.json's percentiles over all solves of a run and the controller's share of the wall time
(issue 29 item 2), on real small runs: they must be those of the step log's solve times."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from cosim.results.metrics import solve_percentiles
from cosim.runner import run_once
from tests.conftest import small


@pytest.fixture(scope="module")
def mpc_run(corridor8, tmp_path_factory):
    sc = small(corridor8, **{"sim.duration_s": 200.0})
    return run_once(sc, "mpc", tmp_path_factory.mktemp("timing") / "mpc", keep_sumo_outputs=False)


def test_percentiles_are_numpys_over_every_solve_of_the_step_log(mpc_run):
    timing = json.loads((mpc_run.out_dir / "timing.json").read_text())
    steps = pd.read_parquet(mpc_run.out_dir / "steps.parquet")
    ms = steps["solve_ms"].to_numpy(dtype=float)
    ms = ms[np.isfinite(ms)]
    assert ms.size > 100                       # 4 vehicles planning for most of 200 s at 0.5 s
    assert timing["solves"] == ms.size
    for q in (50, 95, 99):
        assert timing[f"solve_ms_all_p{q}"] == pytest.approx(float(np.percentile(ms, q)), rel=1e-12)
    assert 0.0 < timing["solve_ms_all_p50"] <= timing["solve_ms_all_p95"] <= timing["solve_ms_all_p99"]
    # the pooled p95 is not the worst vehicle's own p95 (the older figure, kept): both are in the file
    assert timing["solve_ms_p95"] == max(v["solve_ms_p95"] for v in timing["solver_per_vehicle"].values())


def test_controller_share_is_controller_time_over_wall_time(mpc_run):
    t = json.loads((mpc_run.out_dir / "timing.json").read_text())
    assert t["controller_share_of_wall"] == pytest.approx(t["controller_s"] / t["wall_s"], rel=1e-12)
    assert 0.0 < t["controller_share_of_wall"] < 1.0
    assert t["controller_s"] <= t["loop_s"] <= t["wall_s"]


def test_a_run_without_solves_says_so(corridor8, tmp_path):
    res = run_once(small(corridor8, **{"sim.duration_s": 120.0}), "sumo", tmp_path / "sumo", keep_sumo_outputs=False)
    t = json.loads((res.out_dir / "timing.json").read_text())
    assert t["solves"] == 0 and "solve_ms_all_p95" not in t
    assert 0.0 <= t["controller_share_of_wall"] < 0.01     # no planner: only the loop's bookkeeping


def test_solve_percentiles_by_hand():
    df = pd.DataFrame({"solve_ms": [np.nan, 1.0, 2.0, 3.0, 4.0, np.nan, 100.0]})
    got = solve_percentiles(df)
    assert got["solves"] == 5
    assert got["solve_ms_all_p50"] == 3.0                 # the median of 1, 2, 3, 4, 100
    assert got["solve_ms_all_p95"] == pytest.approx(4.0 + 0.8 * 96.0)   # linear between 4 and 100
    assert solve_percentiles(pd.DataFrame({"solve_ms": [np.nan]})) == {"solves": 0}


def test_slow_solve_causes_by_hand():
    """bench/solve_tail.py's classification of a hand-made step log: one row per cause."""
    from bench.solve_tail import classify, tail_report

    rows = [  # time_s, vehicle, solve_ms, status, iterations, fallback, leader, tls
        (0.0, "a", 50.0, "Solve_Succeeded", 40, "", "", "J1"),          # the run's first step
        (0.5, "a", 0.10, "Solve_Succeeded", 9, "", "", "J1"),
        (0.5, "b", 0.30, "Solve_Succeeded", 12, "", "", "J1"),          # b's first solve
        (1.0, "a", 30.0, "batch Maximum_Iterations_Exceeded -> SOLVER_RET_UNKNOWN", 70, "", "", "J1"),
        (1.0, "b", 0.12, "Maximum_Iterations_Exceeded", 60, "brake", "", "J1"),
        (1.5, "a", 9.0, "Solve_Succeeded", 8, "", "", "J1"),            # 1 ms per iteration: stalled
        (1.5, "b", 0.11, "Solve_Succeeded", 9, "", "a", "J1"),          # a new leader
        (2.0, "a", 0.10, "Solve_Succeeded", 9, "", "", "J2"),           # a new light
        (2.0, "b", 0.50, "Solve_Succeeded", 80, "", "a", "J1"),         # many iterations
        (2.5, "a", 0.10, "Solve_Succeeded", 9, "", "", "J2"),
        (2.5, "b", 0.11, "Solve_Succeeded", 9, "", "a", "J1"),
        (3.0, "c", np.nan, "", 0, "", "", ""),                          # not a solve
    ]
    cols = ["time_s", "vehicle_id", "solve_ms", "solve_status", "solve_iterations", "fallback", "leader_id", "tls_id"]
    got = classify(pd.DataFrame(rows, columns=cols))
    assert list(got["cause"]) == ["run_first_step", "other", "vehicle_first_solve", "batch_miss_fatrop", "fallback",
                                  "stalled", "new_leader", "new_light", "high_iterations", "other", "other"]
    assert list(got["batch_size"]) == [1, 2, 2, 2, 2, 2, 2, 2, 2, 2, 2]
    r = tail_report(pd.DataFrame(rows, columns=cols))
    assert r["solves"] == 11 and r["slow_solves"] == 1                  # above p95 of 11 values: the 50 ms one
    assert r["causes"]["run_first_step"]["slow"] == 1
