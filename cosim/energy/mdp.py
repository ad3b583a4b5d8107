"""The lower-level MDP of Section III.C, built from the TPM (eq. 13) and the powertrain (eqs. 8-12).

State s = (SOC grid point j, demand cell c). Two state designs:
  * ``speed_state=True`` (``rl``): c is a (speed bin, power bin) cell; transitions are the joint TPM;
  * ``speed_state=False`` (``rl_paper``, the paper's SOC + demand state): c is a power bin; transitions
    are the speed-pooled TPM.
Only observed cells are kept (a fallback row's probability of an unobserved cell goes to the nearest
observed one); each is represented by the mean demand and speed of its samples.

Action a = throttle grid index. Cost (the paper's reward, minimised) per step of dt seconds
(:func:`stage_cost_g`):
    r(s, a) = (fuel_rate(a) [g/s] + chi (SOC_j - SOC0)^2) dt  [+ m(SOC_j -> SOC')]              [g]
``rl_paper`` uses the paper's chi = 1000 and no m; ``rl`` adds m, the fuel equivalent of the step's
open-circuit battery energy at ``equivalence_efficiency`` (the correction's pricing, per step), with
a lighter chi (``rl_charge_weight``). Why: with discounting, the paper's reward values stored energy
at zero near SOC0, so the stationary policy settles where the penalty slope equals what SOC is worth,
d* = lambda (1 - tau) / (2 chi dt) ~ 0.02 below SOC0 (measured 0.017-0.021), and chi = 1000 [g/s]
forbids the SOC swings of the optimum (pulse-and-glide, +-0.03). Solved exactly (value iteration),
the paper's MDP is still 3.5-6 % above the DP on corridor8 mpc traces; the rl design is ~1.4 %.
Next state: the SOC update of eq. 10 lands between grid points j_lo and j_lo + 1 with weight w on the
upper one; as a finite MDP this is P(j_lo) = 1 - w, P(j_lo + 1) = w (so value iteration interpolates
linearly); the next cell is drawn from the TPM row of c.
Engine state (:mod:`cosim.energy.engine`): the ``rl`` design adds the engine mode to the state; the
mode index is folded into the SOC axis of every table (row m * n_soc + j is mode m, SOC point j), so
the next "SOC row" of an action is next_mode * n_soc + j_lo and the learning code is unchanged. An
engine start costs the start fuel; a switch the minimum on/off times forbid is not allowed unless no
allowed action remains (it yields, as in the rollout). ``rl_paper`` keeps the paper's state (one mode).
Allowed actions are the feasible ones (masked, eq. 8 limits). Where none is feasible, the actions that
only break the SOC window are allowed at ``infeasible_penalty_g`` extra (next SOC clamped to the grid),
and failing those, th = 0 -- so every state has an action and values stay finite.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import sparse

from cosim.energy.correction import step_equivalent_fuel_g
from cosim.energy.engine import EngineModes
from cosim.energy.grid import grid_position
from cosim.energy.powertrain import Powertrain
from cosim.energy.settings import EnergyConfig
from cosim.energy.tpm import TPM


@dataclass(frozen=True)
class Design:
    """A state design and cost of the lower level (module doc)."""

    name: str
    speed_state: bool
    charge_weight: float          # chi [g/s]
    equivalent_fuel: bool
    engine_state: bool = True     # the engine mode is part of the state (cosim.energy.engine)


def designs(cfg: EnergyConfig) -> dict[str, Design]:
    """``rl`` (the design that reaches the DP) and ``rl_paper`` (the paper's state and reward)."""
    return {"rl": Design("rl", cfg.rl_speed_state, cfg.rl_charge_weight, cfg.rl_equivalent_fuel),
            "rl_paper": Design("rl_paper", False, cfg.charge_weight, False, False)}


def stage_cost_g(pt: Powertrain, cfg: EnergyConfig, design: Design, soc, soc_next, fuel_gps):
    """Cost of one step [g] (module doc); vectorised. Also used by the MPC-EMS."""
    cost = (fuel_gps + design.charge_weight * (soc - cfg.soc_initial) ** 2) * pt.dt_s
    if design.equivalent_fuel:
        cost = cost + step_equivalent_fuel_g(pt.comp, soc, soc_next, cfg.equivalence_efficiency)
    return cost


@dataclass(frozen=True, eq=False)
class MDP:
    soc_grid: np.ndarray     # (n_soc,); the first table axis is n_s = n_modes * n_soc (module doc)
    p_w: np.ndarray          # (n_c,) representative demand of each kept cell
    v_mps: np.ndarray        # (n_c,)
    cells: np.ndarray        # (n_c,) grid cell (speed design) or power bin (paper design) of each kept cell
    transition: np.ndarray   # (n_c, n_c) row-stochastic
    cost: np.ndarray         # (n_s, n_c, n_a) [g], +inf where not allowed
    allowed: np.ndarray      # (n_s, n_c, n_a)
    j_lo: np.ndarray         # (n_s, n_c, n_a) lower next-SOC grid index
    w_hi: np.ndarray         # (n_s, n_c, n_a) weight of j_lo + 1
    discount: float
    speed_state: bool
    tpm: TPM
    modes: EngineModes = EngineModes.stateless()

    @property
    def shape(self) -> tuple[int, int, int]:
        return self.cost.shape

    @property
    def n_states(self) -> int:
        return self.cost.shape[0] * self.cost.shape[1]

    def flat_next(self) -> tuple[np.ndarray, np.ndarray]:
        """Flat indices j_lo * n_c + c and (j_lo + 1) * n_c + c into an (n_s, n_c) array."""
        n_c = self.cost.shape[1]
        lo = self.j_lo * n_c + np.arange(n_c)[None, :, None]
        return lo, lo + n_c

    def cell_of(self, p_w, v_mps) -> np.ndarray:
        """Kept-cell index of each (demand, speed) sample; samples in a dropped cell map to the nearest kept
        cell in (power / bin width, speed / bin width) distance (documented fallback)."""
        g = self.tpm.grid
        raw = g.cell(p_w, v_mps) if self.speed_state else g.p_bin(p_w)
        lut = np.full(g.n_cells if self.speed_state else g.n_p, -1)
        lut[self.cells] = np.arange(self.cells.size)
        out = lut[raw]
        miss = out < 0
        if miss.any():
            dp = np.diff(g.p_edges_w[:2])[0]
            dv = np.diff(g.v_edges_mps[:2])[0] if self.speed_state else np.inf
            pc, vc = g.centres()
            if not self.speed_state:
                pc, vc = pc[:g.n_p], np.zeros(g.n_p)
            d = ((pc[raw[miss], None] - pc[None, self.cells]) / dp) ** 2
            if self.speed_state:
                d = d + ((vc[raw[miss], None] - vc[None, self.cells]) / dv) ** 2
            out = out.copy()
            out[miss] = np.argmin(d, axis=1)
        return out


def _observed_chain(matrix: np.ndarray, occupancy: np.ndarray, centres: tuple[np.ndarray, np.ndarray],
                    scale: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
    """Observed cells and their transition matrix; probability that a fallback row sends to an unobserved
    cell goes to the nearest observed cell instead (distance in bin widths of power and speed)."""
    cells = np.flatnonzero(occupancy > 0)
    sub = matrix[cells]                                                     # (n_obs, n_all)
    trans = sub[:, cells].copy()
    lost = np.flatnonzero(sub.sum(0) * (occupancy == 0) > 0)
    if lost.size:
        pc, vc = centres
        d = ((pc[lost, None] - pc[None, cells]) / scale[0]) ** 2 + ((vc[lost, None] - vc[None, cells]) / scale[1]) ** 2
        near = np.argmin(d, axis=1)
        np.add.at(trans, (slice(None), near), sub[:, lost])
    return cells, trans / trans.sum(1, keepdims=True)


def build_mdp(pt: Powertrain, tpm: TPM, cfg: EnergyConfig, design: Design,
              modes: EngineModes | None = None) -> MDP:
    """The finite MDP on the ``rl_soc_points`` SOC grid (module doc); ``modes`` is the run's engine model
    (used when ``design.engine_state``)."""
    modes = modes if (modes is not None and design.engine_state) else EngineModes.stateless()
    speed_state = design.speed_state
    g = tpm.grid
    dp_w, dv = float(g.p_edges_w[1] - g.p_edges_w[0]), float(g.v_edges_mps[1] - g.v_edges_mps[0])
    if speed_state:
        cells, trans = _observed_chain(tpm.matrix, tpm.occupancy, g.centres(), (dp_w, dv))
        p_w, v_mps = tpm.p_mean_w[cells], tpm.v_mean_mps[cells]
    else:
        mat, occ, p_m, v_m = tpm.pooled()
        pc = g.centres()[0][:g.n_p]
        cells, trans = _observed_chain(mat, occ, (pc, np.zeros_like(pc)), (dp_w, 1.0))
        p_w, v_mps = p_m[cells], v_m[cells]
    soc = np.linspace(cfg.soc_min, cfg.soc_max, cfg.rl_soc_points)
    st = pt.evaluate(soc[:, None, None], p_w[None, :, None], v_mps[None, :, None], pt.throttle[None, None, :])
    base = stage_cost_g(pt, cfg, design, st.soc, st.soc_next, st.fuel_gps)
    strict = st.feasible
    any_strict = strict.any(-1, keepdims=True)
    relaxed_only = ~any_strict & st.relaxed
    none = ~any_strict & ~st.relaxed.any(-1, keepdims=True)
    th0 = np.zeros(strict.shape, dtype=bool)
    th0[..., 0] = True
    allowed = strict | relaxed_only | (none & th0)
    cost = np.where(allowed, base + np.where(strict, 0.0, cfg.infeasible_penalty_g), np.inf)
    j_lo, w_hi = grid_position(st.soc_next, soc[0], soc[1] - soc[0], soc.size)
    on_a = np.asarray(pt.throttle) > 0
    blocks = []
    for m in range(modes.n):
        nxt = modes.next_modes(m, on_a)
        ok = allowed & (nxt >= 0)
        forced = ~ok.any(-1, keepdims=True)
        ok = np.where(forced, allowed, ok)
        nm = np.where(forced, modes.next_modes(m, on_a, forced=True), nxt)
        blocks.append((np.where(ok, cost + modes.action_cost_g(m, on_a), np.inf), ok, nm * soc.size + j_lo))
    cost, allowed, j_lo = (np.concatenate([b[i] for b in blocks], axis=0) for i in range(3))
    w_hi = np.concatenate([w_hi] * modes.n, axis=0)
    return MDP(soc, p_w, v_mps, cells, trans, cost, allowed, j_lo, w_hi, float(cfg.discount), speed_state, tpm,
               modes)


BIG_G = 1.0e9      # finite stand-in for a disallowed action inside the iterations (inf arithmetic is slow)


def finite_cost(mdp: "MDP") -> np.ndarray:
    return np.where(mdp.allowed, mdp.cost, BIG_G)


def q_backup(mdp: MDP, v_table: np.ndarray, flat=None, cost=None, trans_t=None) -> np.ndarray:
    """Bellman backup Q = r + tau E[V(s')] for every (s, a) (eq. 16) given V on (n_s, n_c); disallowed
    actions get BIG_G + ... (pass ``cost``/``trans_t`` precomputed to save time)."""
    lo, hi = flat if flat is not None else mdp.flat_next()
    cost = finite_cost(mdp) if cost is None else cost
    trans_t = sparse.csr_matrix(mdp.transition) if trans_t is None else trans_t
    ev = np.ascontiguousarray((trans_t @ v_table.T).T).ravel()          # ev[j, c] = sum_c' T[c, c'] V[j, c']
    return cost + mdp.discount * (ev[lo] * (1.0 - mdp.w_hi) + ev[hi] * mdp.w_hi)


def value_iteration(mdp: MDP, tol_g: float = 1e-6, max_iter: int = 20000,
                    v0: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, int]:
    """Exact value iteration of eq. 14 until the sup-norm change is below ``tol_g`` (so |V - V*| <=
    tol tau / (1 - tau)): (V, Q with +inf on disallowed actions, iterations). ``v0`` warm-starts it (the
    fixed point does not depend on it)."""
    flat = mdp.flat_next()
    cost = finite_cost(mdp)
    trans_t = sparse.csr_matrix(mdp.transition)
    v = np.zeros(mdp.cost.shape[:2]) if v0 is None else np.where(np.isfinite(v0), v0, 0.0)
    for it in range(1, max_iter + 1):
        q = q_backup(mdp, v, flat, cost, trans_t)
        v_new = q.min(-1)
        if np.max(np.abs(v_new - v)) < tol_g:
            return v_new, np.where(mdp.allowed, q, np.inf), it
        v = v_new
    return v, np.where(mdp.allowed, q, np.inf), max_iter


def dense_mdp(mdp: MDP) -> tuple[np.ndarray, np.ndarray]:
    """The same MDP as dense arrays for pymdptoolbox: P (A, S, S) and cost R (S, A), s = j * n_c + c.
    Disallowed actions keep the state's th = 0 transition at a cost of 1e6 g (never optimal)."""
    n_s, n_c, n_a = mdp.shape
    n = n_s * n_c
    p = np.zeros((n_a, n, n))
    rows = np.arange(n)
    lo, hi = mdp.flat_next()
    for a in range(n_a):
        lo_a = lo[..., a].ravel() // n_c
        hi_a = hi[..., a].ravel() // n_c
        w = mdp.w_hi[..., a].ravel()
        c = np.tile(np.arange(n_c), n_s)
        nxt = np.zeros((n, n_c, n_s))
        nxt[rows, :, lo_a] += (1 - w)[:, None] * mdp.transition[c]
        nxt[rows, :, hi_a] += w[:, None] * mdp.transition[c]
        p[a] = nxt.transpose(0, 2, 1).reshape(n, n)
    r = np.where(np.isfinite(mdp.cost), mdp.cost, 1e6).reshape(n, n_a)
    return p, r
