"""The co-simulation loop, as Fig. 1 of the paper: observe -> plan (higher level) -> apply -> step -> log.

Controllers see only :class:`~cosim.observation.Observation` objects; the plant is driven through
:class:`~cosim.plant.SumoPlant`. Every row of the log is the state at a label time t plus the command
applied during the step from t to t + dt.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from cosim.config import Scenario
from cosim.observation import Command, ControllerSpec, LightSpat
from cosim.plant import OVERRIDE_TOL_MPS, SumoPlant
from cosim.v2x import Corridor, green_windows, leader_view, make_observation, power_demand_w, signal_view

LOG_COLUMNS = ("time_s", "vehicle_id", "index", "x_m", "speed_mps", "accel_mps2", "command_mps", "gap_m",
               "leader_id", "tls_id", "signal_state", "signal_distance_m", "fuel_sumo_mg",
               "target_speed_mps", "window_lo_mps", "window_hi_mps", "solve_ms", "solve_status",
               "solve_iterations", "fallback", "overridden")


_NO_CMD = (math.nan, math.nan, math.nan, math.nan, math.nan, "", 0, "")


@dataclass
class LoopResult:
    rows: list[tuple] = field(default_factory=list)      # one tuple per vehicle and step, LOG_COLUMNS order
    corridor: Corridor | None = None
    collisions: list[tuple[float, str, str]] = field(default_factory=list)
    steps: int = 0
    controller_s: float = 0.0       # wall time inside make_step [s]


def _command_fields(cmd: Command) -> tuple:
    """command_mps, target, window lo/hi, solve_ms, status, iterations, fallback of a command."""
    nan = math.nan
    lo, hi = cmd.window_mps if cmd.window_mps else (nan, nan)
    s = cmd.solve
    return (nan if cmd.speed_mps is None else cmd.speed_mps,
            nan if cmd.target_speed_mps is None else cmd.target_speed_mps, lo, hi,
            s.solve_ms if s else nan, s.status if s else "", s.iterations if s else 0, s.fallback if s else "")


def run_loop(plant: SumoPlant, sc: Scenario, spec: ControllerSpec, controllers: dict, order: dict[str, int],
             connected: set[str]) -> LoopResult:
    """Drive ``plant`` until every vehicle has left or ``sim.duration_s``; return the step log."""
    dt = sc.sim.step_s
    res = LoopResult()
    rows = res.rows
    plant.step()                                   # inserts the platoon: its state at label t = 0
    corridor = Corridor.from_programs(plant.signal_programs(), sc.segment_end_m)
    res.corridor = corridor
    length = sc.vehicle.length_m
    prev_speed: dict[str, float] = {}
    last_cmd: dict[str, float] = {}
    plans: dict[str, tuple[float, tuple, tuple]] = {}
    taken: set[str] = set()
    programs, n_lights = corridor.programs, len(corridor.programs)
    spat_cache: list = [None] * n_lights

    def spat_now(t_s: float) -> tuple[LightSpat, ...]:
        """Every light's SPaT at t; a static program's window list stays valid until its first window
        has ended, so each light is recomputed about once per cycle."""
        for k, p in enumerate(programs):
            cur = spat_cache[k]
            if cur is None or not cur.green_windows or cur.green_windows[0].end_s <= t_s:
                spat_cache[k] = LightSpat(p.tls_id, p.stop_line_m, green_windows(p, t_s))
        return tuple(spat_cache)

    nan = math.nan
    clock = time.perf_counter
    drive = spec.commands_speed
    while plant.expected_vehicles() > 0 and plant.time_s <= sc.sim.duration_s + 1e-9:
        t = plant.time_s
        ids = sorted(plant.vehicle_ids(), key=order.__getitem__)
        if not ids:
            plant.step()
            continue
        xs, vs, fuels = plant.read(ids)
        sig_cache: dict[str, tuple[str, float]] = {}
        spat = None
        new_plans = {}
        accel_now: dict[str, float] = {}
        for j, vid in enumerate(ids):
            x, v = xs[j], vs[j]
            a = (v - prev_speed[vid]) / dt if vid in prev_speed else 0.0
            prev_speed[vid] = v
            accel_now[vid] = a
            k_next = corridor.next_index(x)
            prog = programs[k_next] if k_next < n_lights else None
            if prog is not None:
                sig = sig_cache.get(prog.tls_id)
                if sig is None:
                    sig = sig_cache[prog.tls_id] = plant.signal_state(prog.tls_id)
                tls, state, dist = prog.tls_id, sig[0], prog.stop_line_m - x
            else:
                tls, state, dist = "", "", nan
            if j > 0:
                lid = ids[j - 1]
                gap = xs[j - 1] - length - x
            else:
                lid, gap = "", nan
            overridden = vid in last_cmd and abs(v - last_cmd[vid]) > OVERRIDE_TOL_MPS
            fields = _NO_CMD
            if drive and vid in connected:
                if vid not in taken:
                    plant.take_control(vid, spec.speed_mode)
                    taken.add(vid)
                sview = None
                if prog is not None:
                    if spat is None:
                        spat = spat_now(t)
                    sview = signal_view(prog, x, sig[0], sig[1], spat[k_next].green_windows)
                lview = None
                if j > 0:
                    lview = leader_view(lid, gap, vs[j - 1], accel_now[lid], lid in connected, plans.get(lid))
                obs = make_observation(t_s=t, step_s=dt, vid=vid, index=order[vid], x_m=x, v_mps=v,
                                       a_mps2=a, sc=sc, signal=sview, leader=lview,
                                       lights_ahead=spat[k_next:] if prog is not None else ())
                t0 = clock()
                cmd = controllers[vid].make_step(obs)
                res.controller_s += clock() - t0
                if cmd.speed_mps is None:
                    plant.release(vid)
                    last_cmd.pop(vid, None)
                else:
                    plant.set_speed(vid, cmd.speed_mps)
                    last_cmd[vid] = cmd.speed_mps
                if cmd.plan_position_m:
                    new_plans[vid] = (t, cmd.plan_position_m, cmd.plan_speed_mps)
                fields = _command_fields(cmd)
            rows.append((t, vid, order[vid], x, v, a, fields[0], gap, lid, tls, state, dist, fuels[j] * dt,
                         *fields[1:], overridden))
        plans = new_plans
        plant.step()
        res.steps += 1
    res.collisions = list(plant.collisions)
    return res


def add_power_demand(df, sc: Scenario) -> None:
    """Add ``power_demand_w`` (eq. 11, SI) and ``in_segment`` columns to a step-log DataFrame."""
    v = sc.vehicle
    df["power_demand_w"] = power_demand_w(df["speed_mps"].to_numpy(), df["accel_mps2"].to_numpy(), v.mass_kg,
                                          v.frontal_area_m2, v.drag_coefficient, v.rolling_resistance,
                                          v.air_density_kgpm3, v.mass_factor, v.road_grade_rad)
    x = df["x_m"].to_numpy()
    df["in_segment"] = (x >= 0.0) & (x <= sc.segment_end_m)
    df["power_demand_w"] = df["power_demand_w"].astype(np.float64)
