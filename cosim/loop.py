"""The co-simulation loop, as Fig. 1 of the paper: observe -> plan (higher level) -> apply -> step -> log.

Controllers see only :class:`~cosim.observation.Observation` objects; the plant is driven through
:class:`~cosim.plant.SumoPlant`. Every row of the log is the state at a label time t plus the command
applied during the step from t to t + dt.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from cosim.config import Scenario
from cosim.observation import Command, ControllerSpec
from cosim.plant import OVERRIDE_TOL_MPS, SumoPlant
from cosim.v2x import Corridor, green_windows, leader_view, make_observation, power_demand_w, signal_view

LOG_COLUMNS = ("time_s", "vehicle_id", "index", "x_m", "speed_mps", "accel_mps2", "command_mps", "gap_m",
               "leader_id", "tls_id", "signal_state", "signal_distance_m", "fuel_sumo_mg",
               "target_speed_mps", "window_lo_mps", "window_hi_mps", "solve_ms", "solve_status",
               "solve_iterations", "fallback", "overridden")


@dataclass
class LoopResult:
    columns: dict[str, list] = field(default_factory=lambda: {c: [] for c in LOG_COLUMNS})
    corridor: Corridor | None = None
    collisions: list[tuple[float, str, str]] = field(default_factory=list)
    steps: int = 0
    controller_s: float = 0.0       # wall time inside make_step [s]


def run_loop(plant: SumoPlant, sc: Scenario, spec: ControllerSpec, controllers: dict, order: dict[str, int],
             connected: set[str]) -> LoopResult:
    """Drive ``plant`` until every vehicle has left or ``sim.duration_s``; return the step log."""
    import time

    dt = sc.sim.step_s
    res = LoopResult()
    cols = res.columns
    plant.step()                                   # inserts the platoon: its state at label t = 0
    corridor = Corridor.from_programs(plant.signal_programs(), sc.segment_end_m)
    res.corridor = corridor
    length = sc.vehicle.length_m
    prev_speed: dict[str, float] = {}
    last_cmd: dict[str, float] = {}
    plans: dict[str, tuple[float, tuple, tuple]] = {}
    taken: set[str] = set()
    nan = math.nan
    while plant.expected_vehicles() > 0 and plant.time_s <= sc.sim.duration_s + 1e-9:
        t = plant.time_s
        ids = tuple(sorted(plant.vehicle_ids(), key=order.__getitem__))
        if not ids:
            plant.step()
            continue
        x, v, fuel = plant.read(ids)
        sig_cache: dict[str, tuple[str, float]] = {}
        new_plans = {}
        accel_now: dict[str, float] = {}
        for j, vid in enumerate(ids):
            vj = float(v[j])
            a = (vj - prev_speed[vid]) / dt if vid in prev_speed else 0.0
            prev_speed[vid] = vj
            accel_now[vid] = a
            prog = corridor.next_light(float(x[j]))
            if prog is not None:
                if prog.tls_id not in sig_cache:
                    sig_cache[prog.tls_id] = plant.signal_state(prog.tls_id) + (None,)
                state, tts, wins = sig_cache[prog.tls_id]
            if j > 0:
                lid = ids[j - 1]
                gap = float(x[j - 1] - length - x[j])
            else:
                lid, gap = "", nan
            overridden = vid in last_cmd and abs(vj - last_cmd[vid]) > OVERRIDE_TOL_MPS
            cmd: Command | None = None
            if spec.commands_speed and vid in connected:
                if vid not in taken:
                    plant.take_control(vid)
                    taken.add(vid)
                sview = None
                if prog is not None:
                    if wins is None:
                        wins = green_windows(prog, t)
                        sig_cache[prog.tls_id] = (state, tts, wins)
                    sview = signal_view(prog, float(x[j]), state, tts, wins)
                lview = None
                if j > 0:
                    lv = float(v[j - 1])
                    lview = leader_view(lid, gap, lv, accel_now[lid], lid in connected, plans.get(lid))
                obs = make_observation(t_s=t, step_s=dt, vid=vid, index=order[vid], x_m=float(x[j]), v_mps=vj,
                                       a_mps2=a, sc=sc, signal=sview, leader=lview)
                t0 = time.perf_counter()
                cmd = controllers[vid].make_step(obs)
                res.controller_s += time.perf_counter() - t0
                if cmd.speed_mps is None:
                    plant.release(vid)
                    last_cmd.pop(vid, None)
                else:
                    plant.set_speed(vid, cmd.speed_mps)
                    last_cmd[vid] = cmd.speed_mps
                if cmd.plan_position_m:
                    new_plans[vid] = (t, cmd.plan_position_m, cmd.plan_speed_mps)
            _append(cols, t, vid, order[vid], float(x[j]), vj, a, cmd, gap, lid,
                    prog.tls_id if prog else "", state if prog else "",
                    (prog.stop_line_m - float(x[j])) if prog else nan, float(fuel[j]) * dt, overridden)
        plans = new_plans
        plant.step()
        res.steps += 1
    res.collisions = list(plant.collisions)
    return res


def _append(cols: dict, t, vid, index, x, v, a, cmd: Command | None, gap, lid, tls, state, dist, fuel_mg,
            overridden) -> None:
    nan = math.nan
    cols["time_s"].append(t)
    cols["vehicle_id"].append(vid)
    cols["index"].append(index)
    cols["x_m"].append(x)
    cols["speed_mps"].append(v)
    cols["accel_mps2"].append(a)
    cols["gap_m"].append(gap)
    cols["leader_id"].append(lid)
    cols["tls_id"].append(tls)
    cols["signal_state"].append(state)
    cols["signal_distance_m"].append(dist)
    cols["fuel_sumo_mg"].append(fuel_mg)
    cols["overridden"].append(overridden)
    if cmd is None:
        for c in ("command_mps", "target_speed_mps", "window_lo_mps", "window_hi_mps", "solve_ms"):
            cols[c].append(nan)
        cols["solve_status"].append("")
        cols["solve_iterations"].append(0)
        cols["fallback"].append("")
        return
    cols["command_mps"].append(nan if cmd.speed_mps is None else cmd.speed_mps)
    cols["target_speed_mps"].append(nan if cmd.target_speed_mps is None else cmd.target_speed_mps)
    lo, hi = cmd.window_mps if cmd.window_mps else (nan, nan)
    cols["window_lo_mps"].append(lo)
    cols["window_hi_mps"].append(hi)
    s = cmd.solve
    cols["solve_ms"].append(s.solve_ms if s else nan)
    cols["solve_status"].append(s.status if s else "")
    cols["solve_iterations"].append(s.iterations if s else 0)
    cols["fallback"].append(s.fallback if s else "")


def add_power_demand(df, sc: Scenario) -> None:
    """Add ``power_demand_w`` (eq. 11, SI) and ``in_segment`` columns to a step-log DataFrame."""
    v = sc.vehicle
    df["power_demand_w"] = power_demand_w(df["speed_mps"].to_numpy(), df["accel_mps2"].to_numpy(), v.mass_kg,
                                          v.frontal_area_m2, v.drag_coefficient, v.rolling_resistance,
                                          v.air_density_kgpm3, v.mass_factor, v.road_grade_rad)
    x = df["x_m"].to_numpy()
    df["in_segment"] = (x >= 0.0) & (x <= sc.segment_end_m)
    df["power_demand_w"] = df["power_demand_w"].astype(np.float64)
