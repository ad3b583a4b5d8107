"""Run a strategy along a trace at the exact (continuous) SOC, step by step.

A strategy is a ``score(k, soc, soc_next, mode) -> (n_a,)`` function: at step k it sees the current SOC,
the next SOC of every throttle of the grid (eq. 10 at the exact SOC) and the engine mode
(:mod:`cosim.energy.engine`), and returns a score per action; the rollout applies the lowest-scoring
*feasible* action that the engine's minimum on/off times allow (they yield when no such action is
feasible). Each engine start adds the modes' ``start_g`` to the strategy's fuel. If no action is feasible, it takes
the best action that only violates the SOC window (or th = 0) and counts the step in
``infeasible_steps`` -- reported, never hidden. The SOC then follows eq. 10.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from cosim.energy.demand import Trace
from cosim.energy.engine import EngineModes
from cosim.energy.powertrain import Drive, Gearing, Powertrain

STEP_COLUMNS = ("soc", "p_dem_w", "p_en_w", "p_b_w", "throttle", "engine_speed_radps", "engine_torque_nm",
                "motor_speed_radps", "motor_torque_nm", "fuel_rate_gps", "brake_w", "battery_current_a", "gear",
                "engine_on", "engine_start")


@dataclass(frozen=True, eq=False)
class Drives:
    """SOC-independent step data of a whole trace: ``drive`` arrays are (N, n_a)."""

    gearing: Gearing
    drive: Drive

    @classmethod
    def of(cls, pt: Powertrain, p_dem_w: np.ndarray, speed_mps: np.ndarray) -> "Drives":
        p = np.asarray(p_dem_w, dtype=float)
        g = pt.gearing(p, speed_mps)
        col = Gearing(g.omega_radps[:, None], g.gear, g.engine_ok[:, None])
        return cls(g, pt.drive(p[:, None], col, pt.throttle[None, :]))

    @classmethod
    def of_trace(cls, pt: Powertrain, trace: Trace) -> "Drives":
        return cls.of(pt, trace.p_dem_w, trace.speed_mps)

    @property
    def n_steps(self) -> int:
        return self.drive.fuel_gps.shape[0]

    def slice(self, start: int, end: int, expand: bool = False) -> Drive:
        """Steps [start, end); ``expand`` inserts a SOC axis: (C, 1, n_a)."""
        def cut(a):
            a = np.asarray(a)
            a = np.broadcast_to(a, self.drive.fuel_gps.shape)[start:end]
            return a[:, None, :] if expand else a
        return Drive(**{f.name: cut(getattr(self.drive, f.name)) for f in dataclasses.fields(Drive)})

    def rows(self) -> list[Drive]:
        """One (n_a,) Drive per step (views)."""
        full = {f.name: np.broadcast_to(np.asarray(getattr(self.drive, f.name)), self.drive.fuel_gps.shape)
                for f in dataclasses.fields(Drive)}
        return [Drive(**{k: v[i] for k, v in full.items()}) for i in range(self.n_steps)]


Score = Callable[[int, float, np.ndarray, int], np.ndarray]


@dataclass(frozen=True, eq=False)
class Rollout:
    steps: dict[str, np.ndarray]   # STEP_COLUMNS, one value per step (SOC at the start of the step)
    soc_final: float
    infeasible_steps: int
    dt_s: float
    compute_s: float = 0.0         # this strategy's share of the rollout time [s]
    start_g: float = 0.0           # fuel of one engine start [g]

    @property
    def starts(self) -> int:
        return int(self.steps["engine_start"].sum())

    @property
    def running_fuel_g(self) -> float:
        """Fuel burnt while running (eq. 9), without the starts [g]."""
        return float(self.steps["fuel_rate_gps"].sum() * self.dt_s)

    @property
    def fuel_g(self) -> float:
        """Running fuel plus ``start_g`` per engine start [g]."""
        return self.running_fuel_g + self.start_g * self.starts


def mode_tables(modes: EngineModes, throttle: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(next mode, yielding next mode) of every (mode, action): (M, n_a) each; -1 = forbidden."""
    on_a = np.asarray(throttle) > 0
    return (np.where(on_a[None, :], modes.next_on[:, None], modes.next_off[:, None]),
            np.where(on_a[None, :], modes.yield_on[:, None], modes.yield_off[:, None]))


def allowed_actions(modes: EngineModes, feasible: np.ndarray, relaxed: np.ndarray, mode: np.ndarray,
                    nxt_mode: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The actions a strategy in engine ``mode`` (m,) may take given the step's ``feasible`` and ``relaxed``
    masks (m, n_a) (module doc): (mask (m, n_a), the minimum on/off time yielded (m,), no feasible action at
    all (m,): then the SOC-violating actions are allowed, failing those th = 0, and the step is counted)."""
    ok = feasible & (nxt_mode[mode] >= 0)
    forced = ~ok.any(1) & feasible.any(1)          # the minimum on/off time yields
    if forced.any():
        ok = np.where(forced[:, None], feasible, ok)
    none = ~ok.any(1)
    if none.any():                 # rare: fall back to SOC-violating actions, then th = 0
        ok = ok.copy()
        for i in np.flatnonzero(none):
            if relaxed[i].any():
                ok[i] = relaxed[i]
            else:
                ok[i] = False
                ok[i, 0] = True
    return ok, forced, none


def next_mode(modes: EngineModes, mode: np.ndarray, act: np.ndarray, yielded: np.ndarray, nxt_mode: np.ndarray,
              yld_mode: np.ndarray) -> np.ndarray:
    """Engine mode after action ``act`` from ``mode`` (both (m,)); ``yielded``: the constraint gave way."""
    new = np.where(yielded, yld_mode[mode, act], nxt_mode[mode, act])
    return np.where(new >= 0, new, yld_mode[mode, act])


def rollout_many(pt: Powertrain, drives: Drives, soc0: float, scores: dict[str, Score],
                 modes: EngineModes | None = None) -> dict[str, Rollout]:
    """Run several strategies in lockstep on one trace (one battery evaluation per step for all).

    ``scores[name](k, soc, soc_next)`` gets the step index, the strategy's current SOC and the next SOC of
    every throttle (NaN-free where feasible) and the engine mode; it returns one score per action (lower is
    better). Other step data (fuel, engine power, ...) is in ``drives.drive`` at row k. ``modes`` (default:
    two modes, no start cost) is the engine model every strategy obeys."""
    modes = EngineModes.build(0.0) if modes is None else modes
    names = list(scores)
    fns = [scores[n] for n in names]
    m, n = len(names), drives.n_steps
    rec = np.zeros((m, len(STEP_COLUMNS), n))
    soc = np.full(m, float(soc0))
    bad = np.zeros(m, dtype=int)
    gear = drives.gearing.gear
    rows = np.arange(m)
    spent = np.zeros(m)
    n_a = drives.drive.fuel_gps.shape[1]
    scored = np.empty((m, n_a))
    mode = np.full(m, modes.initial, dtype=np.int64)
    nxt_mode, yld_mode = mode_tables(modes, pt.throttle)
    clock = time.perf_counter
    t_all = clock()
    for k, dk in enumerate(drives.rows()):
        st = pt.battery(soc[:, None], dk, broadcast=False)
        soc_l = soc.tolist()
        mode_l = mode.tolist()
        nxt_all = np.broadcast_to(st.soc_next, (m, n_a))
        for i, fn in enumerate(fns):
            t0 = clock()
            scored[i] = fn(k, soc_l[i], nxt_all[i], mode_l[i])
            spent[i] += clock() - t0
        ok, forced, none = allowed_actions(modes, np.broadcast_to(st.feasible, (m, n_a)),
                                           np.broadcast_to(st.relaxed, (m, n_a)), mode, nxt_mode)
        bad += none
        masked = np.where(ok, scored, np.inf)
        act = masked.argmin(1)
        stuck = ~np.isfinite(masked[rows, act])
        if stuck.any():                # every allowed score was inf: the first allowed action
            act[stuck] = ok[stuck].argmax(1)

        def pick(a, act=act):
            return a[act] if a.ndim == 1 else a[rows, act]

        th = pick(st.throttle)
        was_on = modes.on[mode]
        w = pick(st.omega_radps)
        rec[:, :, k] = np.stack([soc, pick(st.p_dem_w), pick(st.p_en_w), pick(st.p_b_w), th, np.where(th > 0, w, 0.0),
                                 pick(st.t_en_nm), w, pick(st.t_m_nm), pick(st.fuel_gps), pick(st.brake_w),
                                 pick(st.i_a), np.full(m, gear[k] + 1.0), (th > 0).astype(float),
                                 ((th > 0) & ~was_on).astype(float)], axis=1)
        mode = next_mode(modes, mode, act, forced | none, nxt_mode, yld_mode)
        nxt = pick(st.soc_next).astype(float)
        # a feasible step may leave the window by rounding only (<= 1e-12): clip it; a counted infeasible one not
        soc = np.where(pick(st.feasible), np.clip(nxt, pt.soc_min, pt.soc_max), nxt)
    t_end = clock()
    shared = (t_end - t_all - spent.sum()) / m      # model evaluation, shared evenly
    return {name: Rollout(dict(zip(STEP_COLUMNS, rec[i])), float(soc[i]), int(bad[i]), pt.dt_s,
                          float(spent[i] + shared), modes.start_g) for i, name in enumerate(names)}


def rollout(pt: Powertrain, drives: Drives, soc0: float, score: Score, modes: EngineModes | None = None) -> Rollout:
    """One strategy (see :func:`rollout_many`)."""
    return rollout_many(pt, drives, soc0, {"_": score}, modes)["_"]
