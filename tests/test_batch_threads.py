"""The batched C solve shared by threads (issue 29, S7) gives the one-thread doubles, bit for bit.

Specifications: every batch the solver was called with in a real run (the arterial at 50 % connected,
first 60 s, solved on one thread) gives the same decision vectors, flags and iterations, bit for bit,
on 2 and 3 threads; so does a batch of 200 of those problems, repeatedly; the run itself with the
solver on the usable cores writes the same vehicles.csv and crossings.csv as the run on one thread;
small batches and ``COSIM_SOLVER_THREADS=1`` stay on one thread, and a bad value is one clear error.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from cosim.settings.config import load_scenario
from cosim.planner import mpc_batch_c
from cosim.planner.mpc_batch_c import CBatch, solver_threads
from cosim.runner import run_once

ROOT = Path(__file__).resolve().parents[1]
ARTERIAL = ROOT / "scenarios" / "arterial.toml"
CORES = len(os.sched_getaffinity(0))


def same_solution(a: tuple, b: tuple) -> bool:
    """Decision vectors identical as bytes (NaN included), same flags and iterations."""
    return a[0].tobytes() == b[0].tobytes() and np.array_equal(a[1], b[1]) and np.array_equal(a[2], b[2])


def record_arterial_calls(out_dir):
    """Run the arterial at 50 %, first 60 s, with the batched solve on one thread, recording every call:
    ([(P, W0, limits, result)], the solver, the run's result). Shared with tests/test_batch_speedups.py."""
    sc = load_scenario(ARTERIAL, {"traffic.connected_share": 0.5, "sim.end_s": 60.0})
    calls, solvers = [], []
    solve = CBatch.solve

    def recording(self, P, W0, limits=None, threads=None):
        out = solve(self, P, W0, limits, threads)
        calls.append((np.array(P, dtype=float), np.array(W0, dtype=float), np.array(limits, dtype=float), out))
        solvers.append(self)
        return out

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(mpc_batch_c, "THREADS", 1)
        mp.setattr(CBatch, "solve", recording)
        result = run_once(sc, "mpc", out_dir, reuse=False, keep_sumo_outputs=False)
    return calls, solvers[0], result


@pytest.fixture(scope="module")
def arterial_runs(tmp_path_factory):
    """The arterial at 50 %, first 60 s, solved on one thread (every call's inputs and outputs
    recorded) and on the usable cores: (recorded calls, one-thread run, threaded run, solver)."""
    sc = load_scenario(ARTERIAL, {"traffic.connected_share": 0.5, "sim.end_s": 60.0})
    base = tmp_path_factory.mktemp("batch-threads")
    calls, solver, one = record_arterial_calls(base / "one")
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(mpc_batch_c, "THREADS", None)
        mp.delenv(mpc_batch_c.THREADS_ENV, raising=False)
        many = run_once(sc, "mpc", base / "many", reuse=False, keep_sumo_outputs=False)
    return calls, one, many, solver


def test_recorded_batches_equal_on_two_and_three_threads(arterial_runs):
    """Every recorded call of the real run, re-solved on 2 and 3 threads: the same doubles."""
    calls, _, _, solver = arterial_runs
    sizes = np.array([len(c[0]) for c in calls])
    assert len(calls) > 50 and sizes.max() >= 2 * mpc_batch_c.MIN_CHUNK and sizes.sum() > 1000
    for P, W0, lim, ref in calls:
        assert same_solution(solver.solve(P, W0, lim, threads=1), ref)
        for t in (2, 3):
            assert same_solution(solver.solve(P, W0, lim, threads=t), ref), (len(P), t)


def test_a_batch_of_200_equals_one_thread_repeatedly(arterial_runs):
    """200 of the run's problems in one call (the latest ones, so most are far from a cold start),
    ten times on 2 threads and on 4: bit for bit the one-thread result each time, and the threads
    shared the work (each solved some of the 200 at least once; together exactly the 200)."""
    calls, _, _, solver = arterial_runs
    P = np.concatenate([c[0] for c in calls])[-200:]
    W0 = np.concatenate([c[1] for c in calls])[-200:]
    lim = np.concatenate([c[2] for c in calls])[-200:]
    assert len(P) == 200
    ref = solver.solve(P, W0, lim, threads=1)
    assert ref[1].mean() > 0.9 and ref[2].min() >= 1 and solver.last_split == (200,)
    helped = 0
    for _ in range(10):
        for t in (2, 4):
            assert same_solution(solver.solve(P, W0, lim, threads=t), ref), t
            assert len(solver.last_split) == t and sum(solver.last_split) == 200
            helped += solver.last_split[0] < 200
    assert helped > 0                                # a pool thread solved some vehicles
    if CORES >= 2:
        assert solver_threads(200) >= 2


def test_threaded_run_writes_the_same_outputs(arterial_runs):
    """The run with the solver on the usable cores: vehicles.csv and crossings.csv byte-identical to
    the run on one thread."""
    _, one, many, _ = arterial_runs
    for name in ("vehicles.csv", "crossings.csv"):
        a, b = (r.out_dir / name for r in (one, many))
        assert a.is_file() and a.read_bytes() == b.read_bytes(), name
    assert len(one.vehicles) > 10


def test_thread_count_rules(monkeypatch):
    """Below two chunks one thread; never more than the usable cores; $COSIM_SOLVER_THREADS=1 forces
    one thread and the module attribute wins over it; a bad value names the variable."""
    monkeypatch.setattr(mpc_batch_c, "THREADS", None)
    monkeypatch.delenv(mpc_batch_c.THREADS_ENV, raising=False)
    assert solver_threads(1) == 1 and solver_threads(2 * mpc_batch_c.MIN_CHUNK - 1) == 1
    assert solver_threads(10_000) == CORES
    monkeypatch.setenv(mpc_batch_c.THREADS_ENV, "1")
    assert solver_threads(10_000) == 1
    monkeypatch.setattr(mpc_batch_c, "THREADS", 2)
    assert solver_threads(10_000) == min(2, CORES)
    monkeypatch.setattr(mpc_batch_c, "THREADS", None)
    for bad in ("0", "two", "-3"):
        monkeypatch.setenv(mpc_batch_c.THREADS_ENV, bad)
        with pytest.raises(ValueError, match="COSIM_SOLVER_THREADS"):
            solver_threads(100)
