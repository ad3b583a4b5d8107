"""The four-lane C solve (``mpc_batch_lanes.c``, issue 29 item 1) gives the one-vehicle solve's doubles.

Specifications: every batch the solver was called with in a real run (the arterial at 50 % connected,
first 60 s) gives the same decision vectors, flags and iterations, bit for bit, from the four-lane solve
as from the one-vehicle loop (``CBatch.lanes = False``), on one thread and shared by 2 and 3; so do 200
of those problems in one call, every batch size from 4 to 11 (lanes left empty at the end), a batch
with a vehicle whose limit is not finite (it fails alone, its neighbours are untouched), and a batch
stopped at 3 iterations (every lane ends by the iteration limit); the lanes run where they should (the
one-vehicle loop below :data:`LANES_MIN` vehicles per thread).
"""

from __future__ import annotations

import numpy as np
import pytest

from cosim.planner import mpc_batch_c
from cosim.planner.mpc_batch_c import CBatch
from tests.test_batch_threads import record_arterial_calls, same_solution


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """Every batched call of the arterial at 50 %, first 60 s: [(P, W0, limits, result)], and the solver."""
    calls, solver, _ = record_arterial_calls(tmp_path_factory.mktemp("batch-lanes") / "run")
    return calls, solver


def _one_vehicle(solver: CBatch, P, W0, lim, threads: int = 1, max_iter: int | None = None):
    """The one-vehicle loop's result (the reference of the lanes)."""
    ref = CBatch(solver.lay, *solver.limits, max_iter=max_iter or solver.args[1])
    ref.lanes = False
    return ref.solve(P, W0, lim, threads=threads)


def _lanes(solver: CBatch, P, W0, lim, threads: int = 1, max_iter: int | None = None):
    fast = CBatch(solver.lay, *solver.limits, max_iter=max_iter or solver.args[1])
    assert fast.lanes and fast.info["library"] == solver.info["library"]
    return fast.solve(P, W0, lim, threads=threads)


def test_recorded_batches_equal_the_one_vehicle_loop(recorded):
    """Each recorded call (solved with the lanes where it had >= LANES_MIN vehicles): the one-vehicle loop
    gives the same doubles, and so do the lanes shared by 2 and 3 threads."""
    calls, solver = recorded
    sizes = np.array([len(c[0]) for c in calls])
    assert len(calls) > 50 and sizes.sum() > 1000 and sizes.max() >= 3 * mpc_batch_c.LANES_MIN
    assert np.concatenate([c[3][2] for c in calls]).max() > 15     # hard problems among them
    for P, W0, lim, out in calls:
        assert same_solution(_one_vehicle(solver, P, W0, lim), out), len(P)
        for t in (2, 3):
            assert same_solution(_lanes(solver, P, W0, lim, threads=t), out), (len(P), t)


def test_200_problems_and_every_small_batch(recorded):
    """200 of the run's problems in one call, and the first k of them for k = 4..11 (empty lanes at the
    end): bit for bit the one-vehicle loop, most of them solved."""
    calls, solver = recorded
    P, W0, lim = (np.concatenate([c[i] for c in calls])[-200:] for i in range(3))
    out = _lanes(solver, P, W0, lim)
    assert len(P) == 200 and out[1].mean() > 0.9 and len(set(out[2].tolist())) > 3
    assert same_solution(out, _one_vehicle(solver, P, W0, lim))
    for k in range(mpc_batch_c.LANES_MIN, 12):
        assert same_solution(_lanes(solver, P[:k], W0[:k], lim[:k]), _one_vehicle(solver, P[:k], W0[:k], lim[:k])), k


def test_a_failing_vehicle_and_the_iteration_limit(recorded):
    """A vehicle with a NaN speed limit fails alone among seven and the others keep their doubles; at
    max_iter = 3 every vehicle ends by the limit, with the one-vehicle loop's iterates."""
    calls, solver = recorded
    P, W0, lim = (np.concatenate([c[i] for c in calls])[-8:] for i in range(3))
    lim = lim.copy()
    lim[2, 1] = np.nan
    out = _lanes(solver, P, W0, lim)
    assert not out[1][2] and out[1].sum() >= 6
    assert same_solution(out, _one_vehicle(solver, P, W0, lim))
    short = _lanes(solver, P, W0, lim, max_iter=3)
    assert (short[2][~np.isnan(lim[:, 1])] == 3).all() and not short[1].any()
    assert same_solution(short, _one_vehicle(solver, P, W0, lim, max_iter=3))


def test_which_loop_runs(recorded, monkeypatch):
    """The lanes run from LANES_MIN vehicles per thread, the one-vehicle loop below (and with lanes off)."""
    calls, solver = recorded
    used: list[str] = []
    monkeypatch.setattr(solver, "dll", _Spy(solver.dll, used))
    P, W0, lim = (np.concatenate([c[i] for c in calls])[-8:] for i in range(3))
    solver.solve(P[:3], W0[:3], lim[:3], threads=1)
    solver.solve(P, W0, lim, threads=1)
    monkeypatch.setattr(solver, "lanes", False)
    solver.solve(P, W0, lim, threads=1)
    assert used == ["mpc_batch_solve", "mpc_batch_solve_lanes", "mpc_batch_solve"]


class _Spy:
    """The library, recording which solve function a call takes."""

    def __init__(self, dll, used: list):
        self._dll, self._used = dll, used

    def __getattr__(self, name):
        fn = getattr(self._dll, name)
        if not name.startswith("mpc_batch_solve"):
            return fn

        def call(*args):
            self._used.append(name)
            return fn(*args)
        return call
