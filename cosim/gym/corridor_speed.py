"""``cosim/CorridorSpeed-v0``: one vehicle's acceleration with SUMO in the loop.

The environment drives the same plant and loop as ``cosim run`` (:class:`cosim.sim.plant.SumoPlant`,
:class:`cosim.sim.loop.CoSimLoop`, networks from :func:`cosim.sim.sumo_inputs.build_any`): at every step the loop
observes, the other commanded vehicles get their commands from the ``others`` controller family
(``mpc`` or ``ccc``, through :func:`cosim.planner.registry.make_fleet`; ``sumo``: only the controlled
vehicle is commanded, the rest drive with SUMO's Krauss model), the agent's acceleration becomes the
controlled vehicle's speed command for the step, v_cmd = max(0, v + a dt), and the loop logs and
steps SUMO. SUMO's safety checks stay on for the controlled vehicle: with ``sumo_safe_speed=True``
(default) its speed mode is 31 (:data:`cosim.sim.plant.SPEED_MODE_SAFETY_NET`: Krauss safe speed, accel and
decel limits, right of way, red lights), so SUMO may override a command, which costs a penalty;
``sumo_safe_speed=None`` uses the speed mode ``cosim run`` gives the ``others`` family (the mpc's default
is 30: every check but the safe speed, the MPC keeping its own hard gap). The vehicles ahead of the controlled one in the loop's order are planned before
its observation is returned and the ones behind after its action, as ``cosim run`` orders them.

``gymnasium.make("cosim/CorridorSpeed-v0")`` is corridor8 (scenarios/corridor8.toml of this checkout),
vehicle ``v1`` (the paper's vehicle 2), others ``mpc``. ``reset(seed=s)`` rebuilds the scenario with
seed s (networks are cached per seed) and replays it exactly; a reset without a seed replays the last
seed. One SUMO per process: the first reset starts libsumo, later resets *reload* it
(:meth:`cosim.sim.plant.SumoPlant.reload`); a second environment in the same process is refused while the
first is open, and ``close()`` ends the session.

Observation (float32, from the same :class:`cosim.sim.observation.Observation` the controllers get):
[speed, acceleration, lane speed limit [m/s, m/s^2], distance to the next stop line [m] (capped at
1000, 1000 when none), its state one-hot (green, yellow, red), time to its switch, start and end of its
next green window relative to now [s] (capped at 120), leader present, gap [m] (capped at 200, 200
when none), leader speed and acceleration]. ``info["observation"]`` is the Observation itself (a
policy may use it directly: the MPC as a policy reproduces ``cosim run -c mpc``).

Action: acceleration [m/s^2], Box [-max_decel, max_accel] of the scenario's vehicle (float64).
Reward [g, negated]: -(SUMO's fuel of the step + ``time_weight_gps`` dt + ``override_penalty_g`` if
SUMO overrode the command + ``red_light_penalty_g`` per red-light crossing + ``collision_penalty_g``
per collision). The episode terminates when the vehicle has left the network (or collided); it is
truncated at the scenario's end time.
"""

from __future__ import annotations

import math
import shutil
import tempfile
from pathlib import Path

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from cosim.settings.config import Scenario, ScenarioError, load_scenario
from cosim.sim.loop import CoSimLoop
from cosim.sim.observation import Command, Observation
from cosim.sim.plant import OVERRIDE_TOL_MPS, SPEED_MODE_SAFETY_NET, SumoPlant
from cosim.planner.context import ControllerContext
from cosim.planner.registry import controller_spec, make_fleet

DEFAULT_SCENARIO = Path(__file__).resolve().parents[2] / "scenarios" / "corridor8.toml"
OTHERS = ("mpc", "ccc", "sumo")
_CAP_DIST_M, _CAP_TIME_S, _CAP_GAP_M = 1000.0, 120.0, 200.0
_holder: list = []          # the environment that holds this process's SUMO session


def observation_vector(obs: Observation) -> np.ndarray:
    """The float32 vector of the module doc."""
    sig, lead = obs.signal, obs.leader
    dist, onehot, switch, w0, w1 = _CAP_DIST_M, (0.0, 0.0, 0.0), _CAP_TIME_S, _CAP_TIME_S, _CAP_TIME_S
    if sig is not None:
        dist = min(sig.distance_m, _CAP_DIST_M)
        onehot = (float(sig.state == "g"), float(sig.state == "y"), float(sig.state == "r"))
        switch = min(max(sig.time_to_switch_s, 0.0), _CAP_TIME_S)
        if sig.green_windows:
            g = sig.green_windows[0]
            w0 = min(max(g.start_s - obs.time_s, 0.0), _CAP_TIME_S)
            w1 = min(max(g.end_s - obs.time_s, 0.0), _CAP_TIME_S)
    present, gap, lv, la = 0.0, _CAP_GAP_M, 0.0, 0.0
    if lead is not None:
        present, gap = 1.0, min(max(lead.gap_m, 0.0), _CAP_GAP_M)
        lv, la = lead.speed_mps, lead.accel_mps2 if math.isfinite(lead.accel_mps2) else 0.0
    return np.array([obs.speed_mps, obs.accel_mps2, obs.speed_limit_mps, dist, *onehot, switch, w0, w1,
                     present, gap, lv, la], dtype=np.float32)


class CorridorSpeedEnv(gym.Env):
    metadata = {"render_modes": []}

    def __init__(self, scenario: str | Path | Scenario | None = None, vehicle_id: str = "v1", others: str = "mpc",
                 overrides: dict | None = None, time_weight_gps: float = 0.3, override_penalty_g: float = 0.5,
                 red_light_penalty_g: float = 100.0, collision_penalty_g: float = 200.0,
                 sumo_safe_speed: bool | None = True):
        if others not in OTHERS:
            raise ValueError(f"others={others!r}: allowed {', '.join(OTHERS)}")
        if isinstance(scenario, Scenario):
            base = scenario.with_overrides(overrides) if overrides else scenario
        else:
            base = load_scenario(Path(scenario) if scenario else DEFAULT_SCENARIO, overrides or None)
        if base.network.external:
            raise ScenarioError(f"{base.name}: CorridorSpeed-v0 drives the generated corridor only")
        self.base, self.vehicle_id, self.others = base, vehicle_id, others
        self.sumo_safe_speed = sumo_safe_speed
        self.weights = (float(time_weight_gps), float(override_penalty_g), float(red_light_penalty_g),
                        float(collision_penalty_g))
        veh = base.vehicle
        self.dt = float(base.sim.step_s)
        # float64, so that a policy's speed command v + a dt comes back to the last bit or so
        self.action_space = spaces.Box(-veh.max_decel_mps2, veh.max_accel_mps2, shape=(1,), dtype=np.float64)
        low = np.array([0, -50, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, -50], dtype=np.float32)
        high = np.array([100, 50, 100, _CAP_DIST_M, 1, 1, 1, _CAP_TIME_S, _CAP_TIME_S, _CAP_TIME_S, 1, _CAP_GAP_M,
                         100, 50], dtype=np.float32)
        self.observation_space = spaces.Box(low, high, dtype=np.float32)
        self._work = Path(tempfile.mkdtemp(prefix="cosim-gym-"))
        self._files: dict[int, tuple] = {}
        self._plant: SumoPlant | None = None
        self._loop: CoSimLoop | None = None
        self._seed = int(base.seed)
        self.scenario = base

    # ---- session -------------------------------------------------------------------------------------
    def _session(self, sc: Scenario):
        from cosim.sim.sumo_inputs import build_any

        seed = int(sc.seed)
        if seed not in self._files:
            self._files[seed] = build_any(sc, self._work / f"seed{seed}")
        files, init = self._files[seed]
        spec = controller_spec("mpc" if self.others == "sumo" else self.others, ControllerContext.from_scenario(sc))
        options = spec.sumo_options
        out = self._work / f"seed{seed}"
        if self._plant is None:
            if _holder and _holder[0] is not self:
                raise RuntimeError("one SUMO per process: close the other CorridorSpeed-v0 environment first")
            self._plant = SumoPlant(files, self.dt, out, options, write_outputs=False).__enter__()
            _holder[:] = [self]
        else:
            self._plant.reload(files, out, options)
        return files, init, spec

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self._seed = int(seed)
        sc = self.base if self._seed == self.base.seed else self.base.with_overrides({"seed": self._seed})
        self.scenario = sc
        _, init, spec = self._session(sc)
        ids = [v[0] for v in init.vehicles]
        if self.vehicle_id not in ids:
            raise ScenarioError(f"{sc.name}: vehicle {self.vehicle_id!r} is not in the run ({', '.join(ids)})")
        order = {vid: i for i, vid in enumerate(ids)}
        if self.others == "sumo":
            connected, self._fleet = {self.vehicle_id}, None
        else:
            connected, self._fleet = set(init.connected) | {self.vehicle_id}, \
                make_fleet(self.others, ControllerContext.from_scenario(sc))
        self._loop = CoSimLoop(self._plant, sc, spec, self._fleet, connected, order, getattr(init, "end_s", None))
        self._loop.start()
        self._safe, self._fuel_g, self._n_cross, self._n_coll = False, 0.0, 0, 0
        self._obs_all = self._loop.observe()
        self._pending = self._plan_others(ahead=True)
        while self.vehicle_id not in self._obs_all:            # not inserted yet: let the others drive
            if self._loop.finished:
                raise ScenarioError(f"{sc.name}: vehicle {self.vehicle_id!r} never entered the network")
            self._drive({})
        obs = self._obs_all[self.vehicle_id]
        return np.clip(observation_vector(obs), self.observation_space.low, self.observation_space.high), \
            self._info(obs)

    def _plan_others(self, ahead: bool) -> dict:
        """Commands of the other commanded vehicles ahead of (``ahead``) or behind the controlled one in
        the loop's order. The ones ahead are planned before the observation goes to the agent and the rest
        after its action, so that every planner runs in the order ``cosim run`` runs it (the MPC's solver
        engine is shared by the vehicles of a process)."""
        if self._fleet is None:
            return {}
        ids = list(self._obs_all)
        cut = ids.index(self.vehicle_id) if self.vehicle_id in ids else len(ids)
        part = ids[:cut] if ahead else ids[cut + 1:]
        return self._fleet.make_steps({k: self._obs_all[k] for k in part}) if part else {}

    def _drive(self, own: dict) -> None:
        """Commands of the vehicles behind, the controlled one's, apply, log + SUMO step, observe, and plan
        the vehicles ahead for the next step."""
        commands = self._pending
        commands.update(own)
        commands.update(self._plan_others(ahead=False))
        self._loop.apply(commands)
        if own and not self._safe:
            if self.sumo_safe_speed:          # SUMO's Krauss safe speed stays on for the controlled vehicle
                self._plant.take_control(self.vehicle_id, SPEED_MODE_SAFETY_NET)
            self._safe = True
        self._loop.advance()
        self._obs_all = self._loop.observe() if not self._loop.finished else {}
        self._pending = self._plan_others(ahead=True) if self._obs_all else {}

    def _info(self, obs: Observation | None) -> dict:
        return {"observation": obs, "time_s": self._loop.t_s, "fuel_g": self._fuel_g,
                "red_light_crossings": self._n_cross, "collisions": self._n_coll, "seed": self._seed}

    def step(self, action):
        if self._loop is None:
            raise RuntimeError("call reset() first")
        vid, loop = self.vehicle_id, self._loop
        obs = self._obs_all.get(vid)
        if obs is None:
            raise RuntimeError("step() after the episode ended: call reset()")
        lo, hi = float(self.action_space.low[0]), float(self.action_space.high[0])
        a = float(np.clip(np.asarray(action, dtype=float).reshape(-1)[0], lo, hi))
        v_cmd = max(0.0, obs.speed_mps + a * self.dt)
        n_rows, n_cross, n_coll = len(loop.res.rows), len(loop.res.crossings), len(self._plant.collisions)
        self._drive({vid: Command(speed_mps=v_cmd)})
        row = next(r for r in loop.res.rows[n_rows:] if r[1] == vid)
        fuel_g = row[12] / 1000.0                                    # fuel_sumo_mg of the step
        red = sum(1 for c in loop.res.crossings[n_cross:] if c[1] == vid and c[4][:1] in ("r", "u"))
        coll = sum(1 for c in self._plant.collisions[n_coll:] if vid in (c[1], c[2]))
        nxt = self._obs_all.get(vid)
        overridden = nxt is not None and abs(nxt.speed_mps - v_cmd) > OVERRIDE_TOL_MPS
        w_time, w_over, w_red, w_coll = self.weights
        reward = -(fuel_g + w_time * self.dt + w_over * overridden + w_red * red + w_coll * coll)
        self._fuel_g += fuel_g
        self._n_cross += red
        self._n_coll += coll
        present = vid in self._plant.vehicle_ids()
        terminated = (not present) or coll > 0
        truncated = (not terminated) and (loop.finished or nxt is None)
        info = self._info(nxt)
        info.update(overridden=bool(overridden), command_mps=v_cmd, accel_mps2=a)
        vec = observation_vector(nxt) if nxt is not None else np.zeros(self.observation_space.shape, np.float32)
        return np.clip(vec, self.observation_space.low, self.observation_space.high), float(reward), terminated, \
            truncated, info

    def log(self):
        """The loop's step log so far (LOG_COLUMNS rows, as ``cosim run`` writes to steps.parquet)."""
        return self._loop.res.rows if self._loop else []

    def close(self):
        if self._plant is not None:
            self._plant.__exit__(None, None, None)
            self._plant = None
        if _holder and _holder[0] is self:
            _holder.clear()
        shutil.rmtree(self._work, ignore_errors=True)
        super().close()
