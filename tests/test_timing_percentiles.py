"""timing.json's percentiles over all solves of a run and the controller's share of the wall time
(issue 29 item 2), on real small runs: they must be those of the step log's solve times."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from cosim.metrics import solve_percentiles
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
