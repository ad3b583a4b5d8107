"""MPC energy management, the paper's benchmark lower level (its ref. [28]): a receding horizon over
the predicted power demand with the same model, the same cost and the same charge-sustaining term as
the ``rl`` design (:func:`cosim.energy.mdp.stage_cost_g`).

At step k with SOC s the MPC minimises over the throttle sequence of H = ``mpc_ems_horizon_steps``
steps
    sum_{j<H} cost(SOC_j, th_j; P^_{k+j}, v^_{k+j}) + chi (SOC_H - SOC0)^2 dt
and applies th_0. The inner problem is solved exactly on the throttle grid by a small DP over SOC
(linear interpolation, the DP's exact penalty at the SOC window, component limits masked), so no
solver and no SUMO is involved. Step j = 0 uses the logged demand of step k (known at k) at the exact
SOC; steps j >= 1 use the forecast ``mpc_ems_prediction``:
  * ``tpm`` (default) -- the conditional mean of the TPM chain (eq. 13) from the current demand cell,
    P^_{k+j} = sum_c' P^j[c, c'] P_mean[c'] (and the same for speed). The forecast depends only on the
    cell, so the cost-to-go of steps 1..H is computed once per cell on ``mpc_ems_soc_points`` SOC
    points over [soc_min, soc_max] -- the same receding-horizon law, tabulated;
  * ``preview`` -- the logged future demand (perfect preview, as if the higher level's plan were
    exact); ``constant`` -- the current demand held. Both are solved at every step on a local band of
    41 SOC points around s, wide enough for the fastest SOC change over the horizon.
Both RL and the default MPC-EMS therefore know the same thing: the TPM. The engine state enters as in the
DP: the horizon's state is (engine mode, SOC), each start costs the start fuel (``modes``).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from cosim.energy.dp import BIG_G, WINDOW_PENALTY_G_PER_SOC
from cosim.energy.engine import EngineModes
from cosim.energy.grid import grid_position
from cosim.energy.mdp import MDP, Design, stage_cost_g
from cosim.energy.powertrain import Drive, Powertrain
from cosim.energy.rollout import Drives
from cosim.energy.settings import EnergyConfig

LOCAL_POINTS = 41


def _tail_values(pt: Powertrain, cfg: EnergyConfig, design: Design, rows: Drive, soc: np.ndarray,
                 modes: EngineModes) -> np.ndarray:
    """Cost-to-go V_1 (..., M, n_g) on ``soc`` (n_g,) and every engine mode of the horizon steps 1..H-1
    given their drive rows (..., H-1, 1, n_a) and the terminal charge-sustaining cost; leading axes are
    independent problems. Engine starts cost the start fuel and the minimum times restrict the modes
    (:meth:`cosim.energy.engine.EngineModes.combine`)."""
    ds = float(soc[1] - soc[0])
    v = design.charge_weight * (soc - cfg.soc_initial) ** 2 * pt.dt_s
    lead = rows.fuel_gps.shape[:-3]
    v = np.broadcast_to(v, lead + (modes.n,) + soc.shape).copy()
    steps = rows.fuel_gps.shape[-3]
    if steps == 0:
        return v
    st = pt.battery(soc[..., None, :, None], rows)                                # (..., H-1, n_g, n_a)
    cost = stage_cost_g(pt, cfg, design, st.soc, st.soc_next, st.fuel_gps)
    over = np.maximum(pt.soc_min - st.soc_next, 0.0) + np.maximum(st.soc_next - pt.soc_max, 0.0)
    cost = cost + np.where(st.relaxed, WINDOW_PENALTY_G_PER_SOC * np.nan_to_num(over), BIG_G)
    j, w = grid_position(st.soc_next, float(soc[0]), ds, soc.size)
    on_a = np.asarray(pt.throttle) > 0
    groups = ((True, np.flatnonzero(on_a)), (False, np.flatnonzero(~on_a)))
    on_t, off_t = modes.targets()
    for h in range(steps - 1, -1, -1):
        vals = {True: {}, False: {}}
        for is_on, idx in groups:
            jh, wh, ch = j[..., h, :, :][..., idx], w[..., h, :, :][..., idx], cost[..., h, :, :][..., idx]
            for t in (on_t if is_on else off_t):
                if idx.size == 0:
                    vals[is_on][t] = np.full(lead + soc.shape, BIG_G)
                    continue
                flat = v[..., t, :].reshape(lead + (-1,))
                lo = np.take_along_axis(flat, jh.reshape(lead + (-1,)), -1).reshape(jh.shape)
                hi = np.take_along_axis(flat, (jh + 1).reshape(lead + (-1,)), -1).reshape(jh.shape)
                vals[is_on][t] = (ch + lo * (1 - wh) + hi * wh).min(-1)
        v = np.stack([r[0] for r in modes.combine(vals[True], vals[False], BIG_G)], axis=-2)
    return v


def _stack(rows: list[Drive]) -> Drive:
    return Drive(**{f.name: np.stack([np.asarray(getattr(r, f.name)) for r in rows])
                    for f in dataclasses.fields(Drive)})


def mpc_ems_score(pt: Powertrain, cfg: EnergyConfig, design: Design, drives: Drives, trace_cells: np.ndarray,
                  mdp: MDP | None = None, tails: np.ndarray | None = None, modes: EngineModes | None = None):
    """Score function of the MPC-EMS along one trace (module doc). For ``tpm`` pass the rl MDP (its cells
    and TPM) or precomputed ``tails`` from :func:`tpm_tails`; ``trace_cells`` are the trace's MDP cells."""
    modes = EngineModes.build(0.0) if modes is None else modes
    horizon = cfg.mpc_ems_horizon_steps
    mode = cfg.mpc_ems_prediction
    on_a = np.asarray(pt.throttle) > 0
    fuel = np.asarray(drives.drive.fuel_gps)
    n = drives.n_steps
    if mode == "tpm":
        if tails is None:
            tails = tpm_tails(pt, cfg, design, mdp, modes)
        grid = np.linspace(pt.soc_min, pt.soc_max, cfg.mpc_ems_soc_points)
    rows = drives.rows()
    dmax = max(pt.comp.bat_i_dis_max_a, pt.comp.bat_i_chg_max_a) * pt.dt_s / pt.comp.capacity_c

    def score(k: int, soc_now: float, soc_next: np.ndarray, engine: int = 0) -> np.ndarray:
        if mode == "tpm":
            g, v1 = grid, tails[trace_cells[k]]
        else:
            if mode == "preview":
                fut = [rows[min(k + j, n - 1)] for j in range(1, horizon)]
            else:
                fut = [rows[k]] * (horizon - 1)
            band = max(horizon - 1, 1) * dmax
            g = np.linspace(max(pt.soc_min, soc_now - band), min(pt.soc_max, soc_now + band), LOCAL_POINTS)
            if g[-1] - g[0] < 1e-9:
                g = np.linspace(pt.soc_min, pt.soc_max, LOCAL_POINTS)
            v1 = _tail_values(pt, cfg, design, _expand(_stack(fut)) if fut else _empty(rows[k]), g, modes)
        val = modes.next_value(engine, on_a, soc_next, g, v1)
        return stage_cost_g(pt, cfg, design, soc_now, soc_next, fuel[k]) + modes.action_cost_g(engine, on_a) + val

    return score


def _expand(d: Drive) -> Drive:
    return Drive(**{f.name: np.asarray(getattr(d, f.name))[..., None, :] for f in dataclasses.fields(Drive)})


def _empty(row: Drive) -> Drive:
    return Drive(**{f.name: np.asarray(getattr(row, f.name))[None, None, :][:0] for f in dataclasses.fields(Drive)})


def tpm_tails(pt: Powertrain, cfg: EnergyConfig, design: Design, mdp: MDP,
              modes: EngineModes | None = None) -> np.ndarray:
    """V_1 of every MDP cell (n_c, M, n_g) for the ``tpm`` forecast: steps j = 1..H-1 at the conditional-mean
    demand and speed of the TPM chain started in the cell."""
    modes = EngineModes.build(0.0) if modes is None else modes
    horizon = cfg.mpc_ems_horizon_steps
    grid = np.linspace(pt.soc_min, pt.soc_max, cfg.mpc_ems_soc_points)
    n_c = mdp.p_w.size
    if horizon <= 1:
        return np.broadcast_to(design.charge_weight * (grid - cfg.soc_initial) ** 2 * pt.dt_s,
                               (n_c, modes.n, grid.size)).copy()
    dist = np.eye(n_c)
    p_hat, v_hat = [], []
    for _ in range(1, horizon):
        dist = dist @ mdp.transition
        p_hat.append(dist @ mdp.p_w)
        v_hat.append(dist @ mdp.v_mps)
    p_hat, v_hat = np.stack(p_hat, 1), np.stack(v_hat, 1)                  # (n_c, H-1)
    d = Drives.of(pt, p_hat.ravel(), v_hat.ravel()).drive
    shaped = Drive(**{f.name: np.broadcast_to(np.asarray(getattr(d, f.name)), d.fuel_gps.shape)
                      .reshape(n_c, horizon - 1, 1, -1) for f in dataclasses.fields(Drive)})
    out = np.empty((n_c, modes.n, grid.size))
    chunk = max(1, 200_000 // (grid.size * (horizon - 1) * pt.throttle.size))
    for a in range(0, n_c, chunk):
        part = Drive(**{f.name: getattr(shaped, f.name)[a:a + chunk] for f in dataclasses.fields(Drive)})
        out[a:a + chunk] = _tail_values(pt, cfg, design, part, grid, modes)
    return out
