"""Score functions of the causal strategies for :func:`cosim.energy.rollout.rollout_many`.

* :func:`q_policy_score` -- a learned Q table applied to a vehicle's real trace: at step k the demand
  cell of (P_dem[k], v[k]) and the Q values interpolated linearly between the two SOC grid points
  around the exact SOC; the rollout takes the best feasible throttle (Table I, step 5).
* :func:`lookahead_score` -- the same learned table used through its value V(s) = min_a Q(s, a): the
  step cost and next SOC of each throttle are evaluated exactly at the real demand and SOC, and the
  next state's value is the TPM expectation of V (interpolated at the exact next SOC):
      score(a) = r(SOC, a; P_dem[k], v[k]) + tau sum_c' T[c, c'] V(SOC'(a), c').
  This is Table I's greedy step with the table generalised from the cell's representative demand to
  the demand actually logged (``rl_policy = 'lookahead'``).
Both read the table rows of the current engine mode (row m * n_soc + j, :mod:`cosim.energy.mdp`) and the
lookahead adds the start fuel of each action.
* :func:`rule_score` -- the rule-based thermostat (charge-depleting / charge-sustaining):
    - braking (P_dem < 0): engine off, regenerate (th = 0);
    - SOC above ``rule_soc_high``: charge-depleting, electric whenever feasible (else the smallest
      feasible throttle);
    - with the engine state on (``engine_cost = 'start'``) a running engine keeps running while the
      transmission-input power is above ``rule_ev_off_kw`` (hysteresis: it starts above
      ``rule_ev_max_kw``);
    - a charge flag switches on below ``rule_soc_low`` and off above ``rule_soc_high``;
    - flag off and transmission-input power <= ``rule_ev_max_kw``: electric only (th = 0);
    - otherwise the engine follows the demand: the smallest throttle whose engine power covers the
      transmission-input power (plus ``rule_charge_kw`` while the flag is on); if none covers it, the
      largest feasible one.
"""

from __future__ import annotations

import numpy as np

from cosim.energy.demand import Trace
from cosim.energy.engine import EngineModes
from cosim.energy.mdp import MDP, Design, stage_cost_g
from cosim.energy.powertrain import Powertrain
from cosim.energy.rollout import Drives
from cosim.energy.settings import EnergyConfig

_BIG = 1.0e9


def q_policy_score(mdp: MDP, q: np.ndarray, trace: Trace):
    """Greedy policy of ``q`` (n_s, n_c, n_a) along ``trace`` (module doc)."""
    cells = mdp.cell_of(trace.p_dem_w, trace.speed_mps).tolist()
    soc = mdp.soc_grid
    lo, ds, top = float(soc[0]), float(soc[1] - soc[0]), soc.size - 1
    qf = np.where(np.isfinite(q), q, _BIG)
    n_soc, n_m = soc.size, mdp.modes.n

    def score(k: int, soc_now: float, soc_next: np.ndarray, mode: int = 0) -> np.ndarray:
        x = min(max((soc_now - lo) / ds, 0.0), float(top))
        j = min(int(x), top - 1)
        w = x - j
        c = cells[k]
        j += (mode if n_m > 1 else 0) * n_soc
        return qf[j, c] * (1.0 - w) + qf[j + 1, c] * w

    return score


def lookahead_score(pt: Powertrain, cfg: EnergyConfig, design: Design, mdp: MDP, q: np.ndarray,
                    trace: Trace, drives: Drives):
    """One-step lookahead on the learned value (module doc)."""
    cells = mdp.cell_of(trace.p_dem_w, trace.speed_mps).tolist()
    soc = mdp.soc_grid
    v = np.where(np.isfinite(q), q, _BIG).min(-1)                       # (n_s, n_c)
    w_next = (mdp.transition @ v.T).T                                   # E_{c'|c} V(j, c'): (n_s, n_c)
    n_soc, modes = soc.size, mdp.modes
    cols = np.ascontiguousarray(w_next.T).reshape(w_next.shape[1], modes.n, n_soc)    # (n_c, M, n_soc)
    fuel = np.asarray(drives.drive.fuel_gps)
    tau = mdp.discount
    on_a = np.asarray(pt.throttle) > 0

    def score(k: int, soc_now: float, soc_next: np.ndarray, mode: int = 0) -> np.ndarray:
        base = stage_cost_g(pt, cfg, design, soc_now, soc_next, fuel[k])
        row = cols[cells[k]]
        if modes.n == 1:
            return base + tau * np.interp(soc_next, soc, row[0])
        val = modes.next_value(mode, on_a, soc_next, soc, row)
        return base + modes.action_cost_g(mode, on_a) + tau * val

    return score


def rule_score(pt: Powertrain, cfg: EnergyConfig, drives: Drives, modes: EngineModes | None = None):
    """The thermostat (module doc); it keeps its charge flag between calls, so use one per rollout.
    ``modes``: the run's engine model (the hysteresis applies when it has a start cost)."""
    engine_on = modes.on if modes is not None and modes.start_g > 0 else None
    off_w = 1000.0 * cfg.rule_ev_off_kw
    p_en = drives.drive.p_en_w
    p_dem = np.asarray(drives.drive.p_dem_w)[:, 0]
    p_in = np.maximum(p_dem, 0.0) / pt.comp.eta_tr
    state = {"charging": False}
    ev_w, chg_w = 1000.0 * cfg.rule_ev_max_kw, 1000.0 * cfg.rule_charge_kw
    prefer_off = np.asarray(pt.throttle, dtype=float)     # lowest throttle first: th = 0 if feasible

    def score(k: int, soc_now: float, soc_next: np.ndarray, mode: int = 0) -> np.ndarray:
        if soc_now < cfg.rule_soc_low:
            state["charging"] = True
        elif soc_now > cfg.rule_soc_high:
            state["charging"] = False
        ev = off_w if engine_on is not None and engine_on[mode] else ev_w
        if p_dem[k] < 0 or soc_now > cfg.rule_soc_high or (not state["charging"] and p_in[k] <= ev):
            return prefer_off
        target = p_in[k] + (chg_w if state["charging"] else 0.0)
        pe = p_en[k]
        return np.where(pe >= target, pe - target, _BIG - pe)

    return score
