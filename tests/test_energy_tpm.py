"""Transition probability matrix of eq. 13: grids, maximum-likelihood counts, stochastic rows, fallback."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from cosim.energy.demand import Trace
from cosim.energy.settings import EnergyConfig
from cosim.energy.tpm import DemandGrid, estimate_tpm
from tests.test_energy_synth import synthetic_steps


def _trace(p_kw, v, vid="a", t0=0.0, dt=0.5):
    p = np.asarray(p_kw, dtype=float) * 1000.0
    v = np.asarray(v, dtype=float)
    return Trace(vid, t0 + dt * np.arange(p.size), v, np.zeros_like(v), p, dt)


@pytest.fixture()
def grid() -> DemandGrid:
    # power bins of 10 kW on [-20, 20] kW, speed bins of 10 m/s on [0, 20] m/s
    return DemandGrid.from_config(dataclasses.replace(EnergyConfig(), p_dem_min_kw=-20.0, p_dem_max_kw=20.0,
                                                      p_dem_bins=4, speed_max_mps=20.0, speed_bins=2))


def test_grid_edges_and_clipping(grid):
    assert grid.p_bin(np.array([-1e6, -20e3, -0.1, 0.0, 19.9e3, 1e6])).tolist() == [0, 0, 1, 2, 3, 3]
    assert grid.v_bin(np.array([0.0, 9.99, 10.0, 35.0])).tolist() == [0, 0, 1, 1]
    assert grid.cell(np.array([5e3]), np.array([15.0]))[0] == 1 * 4 + 2


def test_maximum_likelihood_counts_by_hand(grid):
    # power bins 2,2,3,2,2,3 at 15 m/s (speed bin 1): from bin 2 -> 2 twice, -> 3 twice; from 3 -> 2 once
    tr = _trace([5, 5, 15, 5, 5, 15], [15] * 6)
    tpm = estimate_tpm([tr], grid)
    eq13 = tpm.eq13()
    assert eq13.shape == (2, 4, 4)
    assert eq13[1, 2, 2] == pytest.approx(0.5) and eq13[1, 2, 3] == pytest.approx(0.5)
    assert eq13[1, 3, 2] == pytest.approx(1.0)
    assert tpm.counts.sum() == 5 and tpm.fallback[1 * 4 + 2] == 0
    np.testing.assert_allclose(tpm.matrix.sum(1), 1.0)
    assert tpm.p_mean_w[1 * 4 + 2] == pytest.approx(5e3) and tpm.v_mean_mps[6] == pytest.approx(15.0)


def test_counts_pool_many_traces_and_skip_gaps(grid):
    a = _trace([5, 15], [15, 15], "a")
    b = _trace([5, 5], [15, 15], "b")
    gap = Trace("c", np.array([0.0, 5.0]), np.array([15.0, 15.0]), np.zeros(2), np.array([5e3, 15e3]), 0.5)
    tpm = estimate_tpm([a, b, gap], grid)
    assert tpm.counts.sum() == 2                                 # the pair 5 s apart is not a transition
    assert tpm.eq13()[1, 2, 3] == pytest.approx(0.5)


def test_unseen_rows_fall_back_documented(grid):
    # bin 2 is left only at low speed; the high-speed cell of bin 2 is seen as a destination only
    tr = _trace([5, -5, 5, 5], [5, 5, 5, 15])
    tpm = estimate_tpm([tr], grid)
    hi_cell = 1 * 4 + 2
    assert tpm.counts[hi_cell].sum() == 0
    assert tpm.fallback[hi_cell] == 1                            # speed-pooled row, speed bin kept
    pooled = tpm.counts.reshape(2, 4, 2, 4).sum(axis=(0, 2))[2]
    np.testing.assert_allclose(tpm.matrix[hi_cell, 4:8], pooled / pooled.sum())
    assert tpm.matrix[hi_cell, :4].sum() == 0.0
    # power bin 0 was never left at any speed: identity
    assert tpm.fallback[0] == 2 and tpm.matrix[0, 0] == 1.0
    np.testing.assert_allclose(tpm.matrix.sum(1), 1.0)
    assert (tpm.matrix >= 0).all()


def test_rows_stochastic_on_a_real_shaped_trace():
    steps = synthetic_steps(2)
    from cosim.energy.demand import traces_from_steps

    traces = traces_from_steps(steps, 0.5)
    tpm = estimate_tpm(traces, DemandGrid.from_config(EnergyConfig()))
    np.testing.assert_allclose(tpm.matrix.sum(1), 1.0, atol=1e-12)
    np.testing.assert_allclose(tpm.eq13().sum(-1), 1.0, atol=1e-12)
    assert tpm.occupancy.sum() == sum(len(t) for t in traces)
    assert tpm.counts.sum() == sum(len(t) - 1 for t in traces)


def test_tpm_from_many_runs_pools_their_counts(tmp_path):
    from cosim.energy.demand import read_traces
    from tests.test_energy_synth import write_run

    a = write_run(tmp_path / "a", synthetic_steps(2, seed=0))
    b = write_run(tmp_path / "b", synthetic_steps(1, seed=5))
    grid = DemandGrid.from_config(EnergyConfig())
    traces = read_traces([a, b])
    assert [t.vehicle_id for t in traces] == ["a/v0", "a/v1", "b/v0"]
    both = estimate_tpm(traces, grid)
    one = estimate_tpm(traces[:2], grid)
    other = estimate_tpm(traces[2:], grid)
    np.testing.assert_array_equal(both.counts, one.counts + other.counts)
    np.testing.assert_allclose(both.matrix.sum(1), 1.0)
