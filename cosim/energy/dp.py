"""Deterministic dynamic programming over SOC for a known trace: the optimum (lower bound).

Same powertrain, same throttle grid and the same masks as every other strategy. The DP minimises the
raw fuel sum_k fuel_rate_k dt [g] subject to every eq. 8 limit at every step and the final-SOC
(charge-sustaining) constraint SOC_N >= SOC_target. Fuel only buys SOC, so the optimum ends at
SOC_N = SOC0 unless regeneration forces it higher; its corrected fuel is then its raw fuel, and every
strategy's corrected fuel is >= the DP's up to the grid error -- a violation is a bug.

Two passes:
  1. coarse: ``dp_soc_points`` points on [soc_min, soc_max], three targets at once (SOC0 and
     SOC0 +- d, sharing the expensive powertrain evaluation); the outer two price SOC for the correction
     rule (:mod:`cosim.energy.correction`), the central one gives a first optimal path;
  2. refined: ``dp_refine_points`` points on a band of +- ``dp_refine_half_width`` around that path
     (a per-step grid that moves with the path), central target only; leaving the band costs the exact
     penalty below. Linear interpolation over-estimates a convex cost-to-go by O(ds), which costs the
     coarse pass ~0.5 % of fuel at 401 points on smooth cruising traces; the band pass at ds = 2e-4 is
     within ~0.03 % of a 6401-point DP. The band follows the coarse pass's path, traced cheaply on its
grid (the SOC change of the best action at the nearest grid point).

The final-SOC constraint is an exact penalty ramp of 1e5 g per unit SOC below the target (250x what a
unit of SOC is worth here, so it binds whenever the target is reachable). The ramp is linear, so the
grid interpolates it exactly; a hard window would collapse on the grid during forced regeneration,
where every step shifts SOC by a non-grid amount. Actions that break a component limit cost BIG_G;
actions that only leave the SOC window (or band) cost the same penalty per unit SOC (next SOC clamped
for the interpolation), so that the cost-to-go stays finite and smooth at the edges instead of letting
BIG leak through the interpolation. The forward pass (:func:`dp_score` in a rollout) starts from SOC0
at the exact continuous SOC and only ever takes strictly feasible actions.

Engine state (:mod:`cosim.energy.engine`): the state is (engine mode, SOC), the cost of an off -> on
switch is the start fuel, and the minimum on/off times restrict the mode transitions exactly as in the
rollout, so the DP is the optimum of the problem every strategy faces. With two modes (no minimum
times) a step costs what it cost without the engine state: the on actions read V of the on mode, th = 0
reads V of the off mode, and the off mode adds the start fuel to its on branch.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from cosim.energy.engine import EngineModes
from cosim.energy.grid import grid_position
from cosim.energy.powertrain import Drive, Powertrain
from cosim.energy.rollout import Drives, Rollout, rollout

BIG_G = 1.0e7
WINDOW_PENALTY_G_PER_SOC = 1.0e5
CHUNK = 16


@dataclass(frozen=True, eq=False)
class ValueTable:
    """Cost-to-go V_k(mode, SOC) on the per-step uniform grids lo_k + i ds, i < n [g]."""

    lo: np.ndarray        # (N + 1,)
    ds: float
    value_g: np.ndarray   # (N + 1, M, n)

    @property
    def n(self) -> int:
        return self.value_g.shape[-1]

    def at(self, k: int, mode, soc) -> np.ndarray:
        """V_k at (``mode``, ``soc``) (broadcast together) by linear interpolation, plus the exact penalty
        for lying outside the grid."""
        x = (np.asarray(soc, dtype=float) - self.lo[k]) / self.ds
        top = self.n - 1.0
        xc = np.clip(x, 0.0, top)
        j = np.minimum(xc.astype(np.int64), self.n - 2)
        w = xc - j
        row = self.value_g[k]
        val = row[mode, j] * (1.0 - w) + row[mode, j + 1] * w
        return val + (WINDOW_PENALTY_G_PER_SOC * self.ds) * (np.maximum(-x, 0.0) + np.maximum(x - top, 0.0))


@dataclass(frozen=True, eq=False)
class DPSolution:
    table: ValueTable                       # the finest table: the forward pass uses it
    optimum_g: tuple[float, float, float]   # coarse J* at SOC0 for targets SOC0 - d, SOC0, SOC0 + d [g]
    delta_soc: float
    candidates: tuple = ()                  # the last two passes' tables (roll out both, keep the better)
    modes: EngineModes = field(default_factory=lambda: EngineModes.build(0.0))

    @property
    def lambda_g_per_soc(self) -> float:
        """Optimal marginal fuel cost of final SOC (central difference) [g per unit SOC]."""
        return (self.optimum_g[2] - self.optimum_g[0]) / (2.0 * self.delta_soc)


def _backward(pt: Powertrain, drives: Drives, lo: np.ndarray, ds: float, n: int, terminal: np.ndarray,
              modes: EngineModes, track: bool = False):
    """Backward recursion on per-step grids lo_k + i ds for T terminal costs (T, n) at once.
    Returns (history (N + 1, M, n) of the middle target, V_0 (T, M, n), and with ``track`` the SOC change
    and the next mode (N, M, n) of the middle target's best action at each grid point)."""
    n_steps = drives.n_steps
    offs = np.arange(n) * ds
    n_t = terminal.shape[0]
    n_m = modes.n
    mid = n_t // 2
    hist = np.empty((n_steps + 1, n_m, n))
    dsoc = np.empty((n_steps, n_m, n)) if track else None
    nmode = np.empty((n_steps, n_m, n), dtype=np.int64) if track else None
    v = np.repeat(terminal[:, None, :], n_m, axis=1)                       # (T, M, n)
    hist[n_steps] = v[mid]
    fuel = drives.drive.fuel_gps * pt.dt_s                                  # (N, n_a)
    on_all = np.asarray(pt.throttle) > 0
    on_t, off_t = modes.targets()
    for end in range(n_steps, 0, -CHUNK):
        start = max(0, end - CHUNK)
        soc = (lo[start:end, None] + offs[None, :])[:, :, None]             # (C, n, 1)
        part = drives.slice(start, end, expand=True)
        cols = np.flatnonzero(np.asarray(part.ok).any(axis=(0, 1)))         # actions some step of the chunk allows
        if cols.size == 0:
            cols = np.array([0])
        part = Drive(**{f.name: np.asarray(getattr(part, f.name))[..., cols] for f in dataclasses.fields(Drive)})
        soc_next, relaxed = pt.battery_next(soc, part)                      # (C, n, n_a')
        lo_next = lo[start + 1:end + 1, None, None]
        j, w = grid_position(soc_next, lo_next, ds, n)
        over = np.maximum(lo_next - soc_next, 0.0) + np.maximum(soc_next - (lo_next + offs[-1]), 0.0)
        add = np.where(relaxed, WINDOW_PENALTY_G_PER_SOC * over, BIG_G) + fuel[start:end, None, cols]
        w0 = 1.0 - w
        groups = [(True, np.flatnonzero(on_all[cols])), (False, np.flatnonzero(~on_all[cols]))]
        parts = {is_on: (np.ascontiguousarray(j[..., idx]), np.ascontiguousarray(w[..., idx]),
                         np.ascontiguousarray(w0[..., idx]), np.ascontiguousarray(add[..., idx]))
                 for is_on, idx in groups if idx.size}
        if track:
            best_d = np.empty((end - start, n_m, n))
            best_m = np.empty((end - start, n_m, n), dtype=np.int64)
        for k in range(end - 1, start - 1, -1):
            i = k - start
            vals, args = {True: {}, False: {}}, {True: {}, False: {}}
            for is_on, idx in groups:
                for t in (on_t if is_on else off_t):
                    if idx.size == 0:
                        vals[is_on][t] = np.full((n_t, n), BIG_G)
                        args[is_on][t] = None
                        continue
                    pj, pw, pw0, padd = parts[is_on]
                    ji = pj[i]
                    if n_t == 1:
                        vt = v[0, t]                                           # (n,)
                        q = vt[ji][None]                                       # (1, n, n_g)
                        q *= pw0[i]
                        q2 = vt[ji + 1][None]
                    else:
                        vt = v[:, t]                                           # (T, n)
                        q = np.take(vt, ji, axis=1)                            # (T, n, n_g)
                        q *= pw0[i]
                        q2 = np.take(vt, ji + 1, axis=1)
                    q2 *= pw[i]
                    q += q2
                    q += padd[i]
                    vals[is_on][t] = q.min(-1)
                    args[is_on][t] = q[mid].argmin(-1) if track else None
            res = modes.combine(vals[True], vals[False], BIG_G)
            v = np.stack([r[0] for r in res], axis=1)                          # (T, M, n)
            hist[k] = v[mid]
            if track:
                rows = np.arange(n)
                for mm, (_, took_on, t_on, t_off) in enumerate(res):
                    d = np.zeros(n)
                    for is_on, idx in groups:
                        a = args[is_on][t_on if is_on else t_off]
                        if a is None:
                            continue
                        sel = took_on[mid] if is_on else ~took_on[mid]
                        d = np.where(sel, soc_next[i][rows, idx[a]] - soc[i, :, 0], d)
                    best_d[i, mm] = d
                    best_m[i, mm] = np.where(took_on[mid], t_on, t_off)
        if track:
            dsoc[start:end] = best_d
            nmode[start:end] = best_m
    return hist, v, (dsoc, nmode) if track else None


def solve_dp(pt: Powertrain, drives: Drives, soc0: float, n_soc: int, delta_soc: float = 0.01,
             refine_points: int = 201, refine_half_width: float = 0.02, refine_passes: int = 2,
             modes: EngineModes | None = None) -> DPSolution:
    """All passes (module doc) over ``drives`` (the trace's SOC-independent step data); ``refine_points = 0``
    or ``refine_passes = 0`` keeps the coarse pass only. ``modes``: the engine model (default: two modes,
    no start cost)."""
    modes = EngineModes.build(0.0) if modes is None else modes
    n_steps = drives.n_steps
    ds = (pt.soc_max - pt.soc_min) / (n_soc - 1)
    grid = pt.soc_min + np.arange(n_soc) * ds
    targets = np.array([soc0 - delta_soc, soc0, soc0 + delta_soc])
    terminal = WINDOW_PENALTY_G_PER_SOC * np.maximum(targets[:, None] - grid[None, :], 0.0)
    lo = np.full(n_steps + 1, pt.soc_min)
    passes = refine_passes if refine_points > 0 else 0
    hist, v0, path = _backward(pt, drives, lo, ds, n_soc, terminal, modes, track=passes > 0)
    opt = tuple(float(np.interp(soc0, grid, v0[t, modes.initial])) for t in range(3))
    tables = [ValueTable(lo, ds, hist)]
    for p in range(passes):
        centre = _grid_path(tables[-1], path, soc0, modes.initial)
        hw = min(refine_half_width / 4 ** p, 0.5 * (pt.soc_max - pt.soc_min))
        lo_b = np.clip(centre - hw, pt.soc_min, pt.soc_max - 2.0 * hw)
        ds_b = 2.0 * hw / (refine_points - 1)
        term_b = WINDOW_PENALTY_G_PER_SOC * np.maximum(soc0 - (lo_b[-1] + np.arange(refine_points) * ds_b), 0.0)
        hist_b, _, path = _backward(pt, drives, lo_b, ds_b, refine_points, term_b[None, :], modes,
                                    track=p < passes - 1)
        tables.append(ValueTable(lo_b, ds_b, hist_b))
    return DPSolution(tables[-1], opt, float(delta_soc), tuple(tables[-2:]), modes)


def _grid_path(table: ValueTable, path, soc0: float, mode0: int) -> np.ndarray:
    """Approximate optimal SOC path of a pass: at each step the SOC change (and next mode) of the best
    action at the nearest grid point (the band of the next pass only needs to contain the optimum)."""
    dsoc, nmode = path
    ds, top = table.ds, table.n - 1
    los = table.lo.tolist()
    out = [soc0]
    s, m = soc0, mode0
    for k in range(dsoc.shape[0]):
        i = min(max(int(round((s - los[k]) / ds)), 0), top)
        s, m = s + float(dsoc[k, m, i]), int(nmode[k, m, i])
        out.append(s)
    return np.asarray(out)


def dp_score(pt: Powertrain, drives: Drives, sol: DPSolution):
    """Score of the DP's forward pass: fuel dt + start fuel + V_{k+1}(mode', SOC_next)."""
    fuel = drives.drive.fuel_gps * pt.dt_s
    table, modes = sol.table, sol.modes
    on_a = np.asarray(pt.throttle) > 0

    def score(k: int, soc_now: float, soc_next: np.ndarray, mode: int = 0) -> np.ndarray:
        nxt = modes.next_modes(mode, on_a)
        nxt = np.where(nxt >= 0, nxt, modes.next_modes(mode, on_a, forced=True))
        return fuel[k] + modes.action_cost_g(mode, on_a) + table.at(k + 1, nxt, soc_next)

    return score


def dp_rollout(pt: Powertrain, drives: Drives, sol: DPSolution, soc0: float) -> Rollout:
    """Forward pass at the exact SOC with the DP's cost-to-go."""
    return rollout(pt, drives, soc0, dp_score(pt, drives, sol), sol.modes)
