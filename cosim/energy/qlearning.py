"""Q-learning of Table I (eqs. 14-17) on the MDP of :mod:`cosim.energy.mdp`, two schedules.

``paper`` -- exactly the paper's schedule (Section III.C): discount tau = 0.96, N_K = 10 000 sampled
transitions k = 0..N_K-1, learning rate gamma_k = 1/sqrt(k+2), epsilon-greedy with epsilon_k =
0.2 * 0.99^k, Q = 0 initially, a random restart state every 100 transitions (as pymdptoolbox's
QLearning, the toolbox the paper used). Each transition draws the next demand cell from the TPM row
and the next SOC grid point from the interpolation weights (the finite MDP). A pure-Python loop over
precomputed lists: no numpy call per iteration.

``sync`` -- the schedule of the ``rl`` design: synchronous Q-learning with a generative model
(Kearns & Singh 1999). Each sweep k = 0..``rl_sweeps``-1 updates every allowed (s, a) once with eq. 17,
    Q(s, a) <- Q(s, a) + gamma_k (r(s, a) + tau min_a' Q(s', a') - Q(s, a)),
with the rescaled linear rate gamma_k = 1 / (1 + (1 - tau) k) (Wainwright 2019, sharper than
1/sqrt(k) for discounted problems) from the myopic start Q = r / (1 - tau). The next demand cell c' is
drawn from the TPM row of c (one draw per origin cell and sweep, shared by all SOC points and actions
of that cell: common random numbers); the SOC part of s' is the known battery model (eq. 10, linear
interpolation on the SOC grid). Vectorised over all (s, a). Why not the paper's schedule: 10 000
single transitions cannot visit the ~190 000 state-action pairs of a useful table, and epsilon =
0.2 * 0.99^k is below 1e-3 after 500 transitions, so most of the table keeps its initial value.

Both draw every random number from one numpy Generator seeded from the scenario seed.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np

from cosim.energy.mdp import BIG_G, MDP, finite_cost


@dataclass(frozen=True, eq=False)
class QResult:
    q: np.ndarray            # (n_s, n_c, n_a), +inf where not allowed
    schedule: str
    iterations: int
    updates: int             # number of single (s, a) updates


def q_learning_paper(mdp: MDP, rng: np.random.Generator, iterations: int = 10000, epsilon0: float = 0.2,
                     epsilon_decay: float = 0.99, restart_steps: int = 100) -> QResult:
    """The paper's schedule (module doc); returns the Q table with +inf on disallowed actions."""
    n_s, n_c, n_a = mdp.shape
    n = n_s * n_c
    allowed = mdp.allowed.reshape(n, n_a)
    acts = [np.flatnonzero(row).tolist() for row in allowed]
    cost = mdp.cost.reshape(n, n_a)
    cost_l = [cost[s, a].tolist() for s, a in enumerate(acts)]
    jlo = mdp.j_lo.reshape(n, n_a)
    whi = mdp.w_hi.reshape(n, n_a)
    lo_l = [(jlo[s, a] * n_c).tolist() for s, a in enumerate(acts)]
    w_l = [whi[s, a].tolist() for s, a in enumerate(acts)]
    cum = np.cumsum(mdp.transition, axis=1)
    cum[:, -1] = 1.0
    cum_l = cum.tolist()
    q = [[0.0] * len(a) for a in acts]
    u_eps, u_act, u_cell, u_soc = (rng.random(iterations).tolist() for _ in range(4))
    starts = rng.integers(0, n, size=iterations // max(restart_steps, 1) + 1).tolist()
    eps = [epsilon0 * epsilon_decay ** k for k in range(iterations)]
    tau = mdp.discount
    s = starts[0]
    for k in range(iterations):
        if k and k % restart_steps == 0:
            s = starts[k // restart_steps]
        qs = q[s]
        if u_eps[k] < eps[k]:
            i = int(u_act[k] * len(qs))
        else:
            i = qs.index(min(qs))
        c = s % n_c
        c_next = bisect.bisect_left(cum_l[c], u_cell[k])
        s_next = lo_l[s][i] + (n_c if u_soc[k] < w_l[s][i] else 0) + min(c_next, n_c - 1)
        qs[i] += (cost_l[s][i] + tau * min(q[s_next]) - qs[i]) / math.sqrt(k + 2)
        s = s_next
    out = np.full((n, n_a), np.inf)
    for s, a in enumerate(acts):
        out[s, a] = q[s]
    return QResult(out.reshape(n_s, n_c, n_a), "paper", iterations, iterations)


def q_learning_sync(mdp: MDP, rng: np.random.Generator, sweeps: int = 100) -> QResult:
    """Synchronous Q-learning (module doc); returns the Q table with +inf on disallowed actions."""
    n_s, n_c, n_a = mdp.shape
    lo, hi = mdp.flat_next()
    w = mdp.w_hi
    w0 = 1.0 - w
    allowed = mdp.allowed
    cost = finite_cost(mdp)              # disallowed actions sit at BIG_G and are never the minimum
    cum = np.cumsum(mdp.transition, axis=1)
    cum[:, -1] = 1.0
    tau = mdp.discount
    q = np.where(allowed, cost / (1.0 - tau), BIG_G)            # myopic start: the step cost forever
    u = rng.random((sweeps, n_c))
    for k in range(sweeps):
        c_next = np.minimum((cum < u[k][:, None]).sum(1), n_c - 1)
        v = q.min(-1)[:, c_next].ravel()                             # V(j, c'(c)) laid out as (n_s, n_c)
        target = cost + tau * (v[lo] * w0 + v[hi] * w)
        q += (target - q) * (1.0 / (1.0 + (1.0 - tau) * k))
    return QResult(np.where(allowed, q, np.inf), "sync", sweeps, sweeps * int(allowed.sum()))


def compare_with_vi(q: np.ndarray, q_star: np.ndarray, weight: np.ndarray | None = None) -> dict:
    """Convergence check against value iteration: greedy-policy agreement and value error.

    ``weight`` (n_c,) weights cells (e.g. by occupancy); SOC points are weighted equally."""
    n_s, n_c, _ = q.shape
    wgt = np.ones((n_s, n_c)) * (np.ones(n_c) if weight is None else np.asarray(weight, dtype=float))[None, :]
    wgt = wgt / wgt.sum()
    v, v_star = q.min(-1), q_star.min(-1)
    agree = (np.argmin(q, -1) == np.argmin(q_star, -1)).astype(float)
    # value of the learned greedy action under the optimal Q (loss of acting greedily on q)
    loss = np.take_along_axis(q_star, np.argmin(q, -1)[..., None], -1)[..., 0] - v_star
    err = np.abs(np.where(np.isfinite(v), v, 0.0) - v_star)
    return {"policy_agreement": float((agree * wgt).sum()),
            "value_rel_error": float((err * wgt).sum() / max((np.abs(v_star) * wgt).sum(), 1e-12)),
            "greedy_loss_g": float((np.where(np.isfinite(loss), loss, 1e6) * wgt).sum())}
