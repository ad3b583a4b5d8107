"""``cosim/EnergySplit-v0``: the HEV power split of a recorded run as a gymnasium environment.

One episode is one vehicle's measured power-demand trace (the in-segment rows of RUN_DIR/steps.parquet,
eq. 11), exactly what the offline energy stage replays. Everything physical is the energy stage's own
code (:mod:`cosim.energy`): the powertrain of eqs. 8-12 (:class:`~cosim.energy.powertrain.Powertrain`),
its gear rule and component/SOC masks, the engine on/off state with its start cost and minimum times
(:mod:`cosim.energy.engine`), the rollout's action mask and fallback
(:func:`cosim.energy.rollout.allowed_actions`), and the DP optimum of the same trace and settings
(:func:`cosim.energy.stage.dp_optimum`). Settings are the run's ``[energy]`` section (``energy=``
overrides keys, e.g. ``{"engine_cost": "paper"}``).

Observation (float32): [SOC [-], P_dem [kW], speed [m/s], engine on [0/1], progress k/N [-]].
Action: ``action_type="discrete"`` -- an index into the throttle grid th = linspace(0, 1,
``throttle_points``) (th = 0: engine off); ``"box"`` -- a throttle in [0, 1], evaluated exactly by the
same model (below half the first grid step it means engine off). An action the step does not allow
(component limits, SOC window, minimum on/off time) is replaced by the allowed grid throttle nearest to
it, and costs ``invalid_action_penalty_g``; ``info["action_mask"]`` lists the allowed grid actions.

Reward per step [g, negated]: -(fuel_rate dt + start fuel + chi (SOC - SOC0)^2 dt + penalty), with
chi = ``charge_weight`` (default: the paper's ``energy.charge_weight``, eq. 8's charge-sustaining term).
``info`` carries the running totals (``fuel_g`` with the start fuel, ``engine_starts``), and the DP
optimum of the same trace (``dp_fuel_g``, ``dp_fuel_corrected_g``, ``lambda_g_per_soc``); on the last
step also ``fuel_corrected_g`` (the stage's SOC correction) and ``gap_to_dp_pct``.
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from cosim.energy.correction import corrected_fuel_g
from cosim.energy.demand import read_run
from cosim.energy.engine import EngineModes
from cosim.energy.powertrain import Gearing, Powertrain
from cosim.energy.rollout import Drives, allowed_actions, mode_tables, next_mode
from cosim.energy.settings import check
from cosim.energy.stage import dp_optimum


class EnergySplitEnv(gym.Env):
    metadata = {"render_modes": []}

    def __init__(self, run_dir: str | Path | None = None, vehicle_id: str | None = None,
                 action_type: str = "discrete", energy: dict | None = None, charge_weight: float | None = None,
                 invalid_action_penalty_g: float = 5.0, compute_dp: bool = True):
        if run_dir is None:
            raise ValueError("cosim/EnergySplit-v0 needs run_dir=RUN (an mpc or ccc run folder)")
        if action_type not in ("discrete", "box"):
            raise ValueError(f"action_type {action_type!r}: allowed 'discrete' or 'box'")
        import dataclasses

        from cosim.settings.config import ScenarioError

        scenario, traces, _, _ = read_run(run_dir)
        if not traces:
            raise ValueError(f"{run_dir}: no in-segment steps")
        try:
            cfg = dataclasses.replace(scenario.energy, **(energy or {}))
            check(cfg)
        except (TypeError, ValueError) as exc:
            raise ScenarioError(f"{run_dir}: energy override {energy}: {exc}") from exc
        self.cfg, self.run_dir = cfg, Path(run_dir)
        self.dt_s = float(scenario.sim.step_s)
        self.pt = Powertrain.from_config(cfg, self.dt_s)
        self.modes = EngineModes.from_config(cfg, self.dt_s)
        self._nxt_mode, self._yld_mode = mode_tables(self.modes, self.pt.throttle)
        self.traces = {t.vehicle_id: t for t in traces}
        if vehicle_id is not None and vehicle_id not in self.traces:
            raise ValueError(f"{run_dir}: vehicle {vehicle_id!r} not in the run ({', '.join(self.traces)})")
        self.vehicle_id = vehicle_id
        self.action_type = action_type
        self.charge_weight = float(cfg.charge_weight if charge_weight is None else charge_weight)
        self.penalty_g = float(invalid_action_penalty_g)
        self.compute_dp = compute_dp
        n_a = self.pt.throttle.size
        self.action_space = (spaces.Discrete(n_a) if action_type == "discrete"
                             else spaces.Box(0.0, 1.0, shape=(1,), dtype=np.float32))
        self.observation_space = spaces.Box(np.array([0.0, -500.0, 0.0, 0.0, 0.0], dtype=np.float32),
                                            np.array([1.0, 500.0, 100.0, 1.0, 1.0], dtype=np.float32),
                                            dtype=np.float32)
        self._cache: dict[str, tuple] = {}
        self._vid = None

    # ---- episode data (cached per vehicle) -----------------------------------------------------------
    def episode(self, vehicle_id: str) -> tuple:
        """(trace, drives, per-step drive rows, DP solution or None, DP rollout or None) of a vehicle."""
        if vehicle_id not in self._cache:
            tr = self.traces[vehicle_id]
            drives = Drives.of_trace(self.pt, tr)
            sol, ro = dp_optimum(self.pt, self.cfg, drives, self.modes) if self.compute_dp else (None, None)
            self._cache[vehicle_id] = (tr, drives, drives.rows(), sol, ro)
        return self._cache[vehicle_id]

    def dp_actions(self, vehicle_id: str | None = None) -> np.ndarray:
        """The DP optimum's throttle grid indices along the trace (its forward pass)."""
        *_, ro = self.episode(vehicle_id or self._vid)
        return np.rint(ro.steps["throttle"] * (self.pt.throttle.size - 1)).astype(np.int64)

    # ---- gymnasium API -------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        vid = (options or {}).get("vehicle_id") or self.vehicle_id
        if vid is None:
            ids = sorted(self.traces)
            vid = ids[int(self.np_random.integers(len(ids)))]
        if vid not in self.traces:
            raise ValueError(f"{self.run_dir}: vehicle {vid!r} not in the run")
        self._vid = vid
        self._k, self._soc, self._mode = 0, float(self.cfg.soc_initial), int(self.modes.initial)
        self._fuel_g, self._starts, self._invalid = 0.0, 0, 0
        self._step_eval()
        return self._obs(), self._info()

    def _step_eval(self) -> None:
        """The battery step of every grid action at the current SOC and the allowed mask (the rollout's)."""
        if self._k >= self._n():
            self._mask = np.zeros(self.pt.throttle.size, dtype=bool)
            return
        row = self.episode(self._vid)[2][self._k]
        self._st = self.pt.battery(np.array([[self._soc]]), row, broadcast=True)
        ok, forced, none = allowed_actions(self.modes, self._st.feasible, self._st.relaxed,
                                           np.array([self._mode]), self._nxt_mode)
        self._mask, self._yielded = ok[0], bool(forced[0] | none[0])

    def _n(self) -> int:
        return len(self.episode(self._vid)[0])

    def _obs(self) -> np.ndarray:
        tr = self.episode(self._vid)[0]
        k = min(self._k, self._n() - 1)
        return np.array([self._soc, tr.p_dem_w[k] / 1000.0, tr.speed_mps[k], float(self.modes.on[self._mode]),
                         self._k / self._n()], dtype=np.float32).clip(self.observation_space.low,
                                                                      self.observation_space.high)

    def _info(self) -> dict:
        tr, _, _, sol, ro = self.episode(self._vid)
        info = {"vehicle_id": self._vid, "step": self._k, "soc": self._soc, "fuel_g": self._fuel_g,
                "engine_starts": self._starts, "invalid_actions": self._invalid,
                "action_mask": self._mask.astype(np.int8)}
        if sol is not None:
            lam = sol.lambda_g_per_soc
            info.update(dp_fuel_g=ro.fuel_g, lambda_g_per_soc=lam,
                        dp_fuel_corrected_g=corrected_fuel_g(ro.fuel_g, self.cfg.soc_initial, ro.soc_final, lam))
        return info

    def step(self, action):
        if self._k >= self._n():
            raise RuntimeError("step() after the episode ended: call reset()")
        th_grid = self.pt.throttle
        k, st = self._k, self._st
        if self.action_type == "discrete":
            a = int(action)
            valid = bool(self._mask[a])
            if not valid:
                a = self._nearest_allowed(th_grid[a])
            fuel_rate, soc_next, feasible, th = (float(st.fuel_gps[0, a]), float(st.soc_next[0, a]),
                                                 bool(st.feasible[0, a]), float(th_grid[a]))
        else:
            th = float(np.clip(np.asarray(action, dtype=float).reshape(-1)[0], 0.0, 1.0))
            if th < 0.5 * th_grid[1]:
                th = 0.0
            fuel_rate, soc_next, feasible, valid = self._exact(k, th)
            a = int(np.argmin(np.abs(th_grid - th)))
            if not valid:
                a = self._nearest_allowed(th)
                th = float(th_grid[a])
                fuel_rate, soc_next, feasible = (float(st.fuel_gps[0, a]), float(st.soc_next[0, a]),
                                                 bool(st.feasible[0, a]))
        start = bool(th > 0 and not self.modes.on[self._mode])
        step_fuel = fuel_rate * self.dt_s + (self.modes.start_g if start else 0.0)
        soc_term = self.charge_weight * (self._soc - self.cfg.soc_initial) ** 2 * self.dt_s
        reward = -(step_fuel + soc_term + (0.0 if valid else self.penalty_g))
        self._fuel_g += step_fuel
        self._starts += int(start)
        self._invalid += int(not valid)
        self._mode = int(next_mode(self.modes, np.array([self._mode]), np.array([a]), np.array([self._yielded]),
                                   self._nxt_mode, self._yld_mode)[0])
        self._soc = float(np.clip(soc_next, self.pt.soc_min, self.pt.soc_max)) if feasible else soc_next
        self._k += 1
        self._step_eval()
        terminated = self._k >= self._n()
        info = self._info()
        info["action_valid"] = valid
        if terminated and "lambda_g_per_soc" in info:
            corr = corrected_fuel_g(self._fuel_g, self.cfg.soc_initial, self._soc, info["lambda_g_per_soc"])
            info.update(fuel_corrected_g=corr, gap_to_dp_pct=100.0 * (corr / info["dp_fuel_corrected_g"] - 1.0))
        return self._obs(), float(reward), terminated, False, info

    def _nearest_allowed(self, th: float) -> int:
        idx = np.flatnonzero(self._mask)
        return int(idx[np.argmin(np.abs(self.pt.throttle[idx] - th))])

    def _exact(self, k: int, th: float) -> tuple[float, float, bool, bool]:
        """(fuel rate [g/s], next SOC, feasible, allowed) of a continuous throttle at step k (same model)."""
        _, drives, _, _, _ = self.episode(self._vid)
        g = drives.gearing
        gear = Gearing(g.omega_radps[k:k + 1], g.gear[k:k + 1], g.engine_ok[k:k + 1])
        d = self.pt.drive(drives.drive.p_dem_w[k:k + 1, 0], gear, np.array([th]))
        st = self.pt.battery(np.array([self._soc]), d)
        on = th > 0
        nxt = self.modes.next_on[self._mode] if on else self.modes.next_off[self._mode]
        mode_ok = nxt >= 0 or self._yielded
        feasible = bool(st.feasible[0])
        allowed = (feasible and mode_ok) or (not self._mask.any())
        return float(st.fuel_gps[0]), float(st.soc_next[0]), feasible, allowed
