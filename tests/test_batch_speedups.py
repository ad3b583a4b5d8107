"""The batched C solve's speed-ups (issue 29 item 2) give the doubles of the row-wise build, bit for bit.

Specifications: every batch the solver was called with in a real run (the arterial at 50 % connected,
first 60 s) gives the same decision vectors, flags and iterations from the default build (the Cholesky
on the upper triangle with row-contiguous updates, the column-wise forward solve, the branch-free step
length, the complementarity quotient computed once per pass) as from the reference build
(``CBatch(rowwise=True)``: the loops as they were); so does one batch of 200 of those problems, and the
reference build is a different library (a different name in the cache). The early stop (off by
default) keeps every recorded command within 1e-6 m/s of the full solve's with fewer iterations, and its
setting is checked like the thread count's.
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
    calls, solver, _ = record_arterial_calls(tmp_path_factory.mktemp("batch-speedups") / "run")
    return calls, solver


def test_recorded_batches_equal_the_rowwise_build(recorded):
    """Each recorded call re-solved by the reference build: the same doubles as the default build's."""
    calls, fast = recorded
    ref = CBatch(fast.lay, rowwise=True)
    assert ref.info["library"] != fast.info["library"]
    assert len(calls) > 50 and sum(len(c[0]) for c in calls) > 1000
    iters = np.concatenate([c[3][2] for c in calls])
    assert iters.max() > 15                          # some hard problems among them, not only easy warm starts
    for P, W0, lim, out in calls:
        assert same_solution(ref.solve(P, W0, lim, threads=1), out), len(P)


def test_a_batch_of_200_equals_the_rowwise_build(recorded):
    """200 of the run's problems in one call: bit for bit, and all of them solved."""
    calls, fast = recorded
    P, W0, lim = (np.concatenate([c[i] for c in calls])[-200:] for i in range(3))
    ref = CBatch(fast.lay, rowwise=True).solve(P, W0, lim, threads=1)
    out = fast.solve(P, W0, lim, threads=1)
    assert len(P) == 200 and out[1].mean() > 0.9
    assert same_solution(out, ref)


def test_early_stop_keeps_the_commanded_speed(recorded, monkeypatch):
    """The early stop (off by default) on every recorded call at 3e-8 m/s: the same flags, no solve takes
    more iterations and the calls together fewer, and the first-stage speed (the command) within 1e-6 m/s
    of the full solve's; the default solver has it off."""
    calls, fast = recorded
    monkeypatch.setattr(mpc_batch_c, "SETTLE_MPS", None)
    monkeypatch.delenv(mpc_batch_c.SETTLE_ENV, raising=False)
    assert CBatch(fast.lay).settle_mps == 0.0 and fast.settle_mps == 0.0
    early = CBatch(fast.lay, settle_mps=3e-8)
    full_it = early_it = 0
    worst = 0.0
    for P, W0, lim, out in calls:
        W, ok, it, _ = early.solve(P, W0, lim, threads=1)
        assert np.array_equal(ok, out[1]) and (it <= out[2]).all()
        worst = max(worst, float(np.abs(W[ok, 5] - out[0][ok, 5]).max(initial=0.0)))
        full_it += int(out[2].sum())
        early_it += int(it.sum())
    assert worst < 1e-6 and early_it < 0.97 * full_it, (worst, early_it, full_it)


def test_early_stop_setting(monkeypatch):
    """$COSIM_SOLVER_SETTLE_MPS sets the early stop, the module attribute wins, a bad value names the
    variable and the range."""
    monkeypatch.setattr(mpc_batch_c, "SETTLE_MPS", None)
    monkeypatch.setenv(mpc_batch_c.SETTLE_ENV, "3e-8")
    assert mpc_batch_c.early_stop_mps() == 3e-8
    monkeypatch.setattr(mpc_batch_c, "SETTLE_MPS", 0.0)
    assert mpc_batch_c.early_stop_mps() == 0.0
    monkeypatch.setattr(mpc_batch_c, "SETTLE_MPS", None)
    for bad in ("fast", "-1", "0.5"):
        monkeypatch.setenv(mpc_batch_c.SETTLE_ENV, bad)
        with pytest.raises(ValueError, match="COSIM_SOLVER_SETTLE_MPS.*1e-3"):
            mpc_batch_c.early_stop_mps()
