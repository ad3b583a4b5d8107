"""Q-learning (Table I, eqs. 14-17): reproducibility, convergence to value iteration, pymdptoolbox."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from cosim.energy.demand import traces_from_steps
from cosim.energy.mdp import build_mdp, dense_mdp, designs, q_backup, value_iteration
from cosim.energy.powertrain import Powertrain
from cosim.energy.qlearning import compare_with_vi, q_learning_paper, q_learning_sync
from cosim.energy.settings import EnergyConfig
from cosim.energy.tpm import DemandGrid, estimate_tpm
from tests.test_energy_synth import synthetic_steps

SMALL = dict(rl_soc_points=9, p_dem_bins=6, speed_bins=3, throttle_points=5, rl_charge_weight=100.0)


def _mdp(design: str, **over):
    cfg = dataclasses.replace(EnergyConfig(), **{**SMALL, **over})
    pt = Powertrain.from_config(cfg, 0.5)
    traces = traces_from_steps(synthetic_steps(2), 0.5)
    tpm = estimate_tpm(traces, DemandGrid.from_config(cfg))
    return build_mdp(pt, tpm, cfg, designs(cfg)[design]), tpm


@pytest.fixture(scope="module")
def small_rl():
    return _mdp("rl")


@pytest.fixture(scope="module")
def small_paper():
    return _mdp("rl_paper")


def test_mdp_is_well_formed(small_rl):
    mdp, _ = small_rl
    n_s, n_c, n_a = mdp.shape
    assert n_s == 9 and n_a == 5 and 3 <= n_c <= 18
    np.testing.assert_allclose(mdp.transition.sum(1), 1.0)
    assert mdp.allowed.any(-1).all()                            # every state keeps an action
    assert np.isfinite(mdp.cost[mdp.allowed]).all() and np.isinf(mdp.cost[~mdp.allowed]).all()
    assert ((mdp.w_hi >= 0) & (mdp.w_hi <= 1)).all() and (mdp.j_lo <= n_s - 2).all()


def test_paper_schedule_is_reproducible_with_a_seed(small_paper):
    mdp, _ = small_paper
    a = q_learning_paper(mdp, np.random.default_rng([1, 0, 1]))
    b = q_learning_paper(mdp, np.random.default_rng([1, 0, 1]))
    c = q_learning_paper(mdp, np.random.default_rng([2, 0, 1]))
    np.testing.assert_array_equal(a.q, b.q)
    assert not np.array_equal(a.q, c.q)
    assert a.iterations == 10000 and np.isfinite(a.q[mdp.allowed]).all()


def test_sync_schedule_is_reproducible_and_converges_to_value_iteration(small_rl):
    mdp, tpm = small_rl
    a = q_learning_sync(mdp, np.random.default_rng(7), sweeps=300)
    b = q_learning_sync(mdp, np.random.default_rng(7), sweeps=300)
    np.testing.assert_array_equal(a.q, b.q)
    _, q_star, it = value_iteration(mdp, tol_g=1e-9)
    # value iteration really is a fixed point of eq. 16
    resid = np.abs(np.where(mdp.allowed, q_backup(mdp, q_star.min(-1)) - q_star, 0.0)).max()
    assert resid < 1e-7 and it > 10
    chk = compare_with_vi(a.q, q_star, tpm.occupancy[mdp.cells])
    assert chk["policy_agreement"] > 0.9
    assert chk["greedy_loss_g"] < 1e-3 * np.abs(q_star[mdp.allowed]).mean()
    assert chk["value_rel_error"] < 0.05
    # the paper's schedule is far from it on the same kind of MDP (the gap the issue asks to report)
    paper = q_learning_paper(mdp, np.random.default_rng(7))
    assert compare_with_vi(paper.q, q_star, tpm.occupancy[mdp.cells])["greedy_loss_g"] > chk["greedy_loss_g"]


def test_value_iteration_matches_pymdptoolbox(small_paper):
    mdptoolbox = pytest.importorskip("mdptoolbox.mdp")
    mdp, _ = small_paper
    v, q_star, _ = value_iteration(mdp, tol_g=1e-11)
    p, r = dense_mdp(mdp)
    np.testing.assert_allclose(p.sum(-1), 1.0)
    vi = mdptoolbox.ValueIteration(p, -r, mdp.discount, epsilon=1e-10, max_iter=100000)   # it maximises reward
    vi.run()
    np.testing.assert_allclose(-np.asarray(vi.V), v.ravel(), rtol=1e-6, atol=1e-6)
    pi = mdptoolbox.PolicyIteration(p, -r, mdp.discount)
    pi.run()
    ours = q_star.reshape(-1, q_star.shape[-1])
    theirs = np.asarray(pi.policy)
    # same greedy actions wherever the optimum is unique (ties may break differently)
    gap = np.sort(ours, axis=1)[:, 1] - np.sort(ours, axis=1)[:, 0]
    unique = gap > 1e-6
    assert unique.mean() > 0.5
    assert (ours.argmin(1)[unique] == theirs[unique]).all()
    np.testing.assert_allclose(-np.asarray(pi.V), v.ravel(), rtol=1e-6, atol=1e-6)


def test_pymdptoolbox_qlearning_runs_on_the_same_mdp(small_paper):
    mdptoolbox = pytest.importorskip("mdptoolbox.mdp")
    mdp, _ = small_paper
    p, r = dense_mdp(mdp)
    np.random.seed(3)
    ql = mdptoolbox.QLearning(p, -r, mdp.discount, n_iter=10000)
    ql.run()
    theirs = -np.asarray(ql.Q).reshape(mdp.shape)
    ours = q_learning_paper(mdp, np.random.default_rng(3)).q
    _, q_star, _ = value_iteration(mdp)
    # both are 10 000-transition estimates with 1/sqrt(k+2) steps of the same Q*: neither has converged
    # (values ~10 % of Q*), and their greedy policies are about equally good
    a = compare_with_vi(np.where(mdp.allowed, theirs, np.inf), q_star)
    b = compare_with_vi(ours, q_star)
    assert a["value_rel_error"] > 0.8 and b["value_rel_error"] > 0.8
    assert abs(a["policy_agreement"] - b["policy_agreement"]) < 0.25
    assert 0.2 < b["greedy_loss_g"] / a["greedy_loss_g"] < 5.0
