"""Per-vehicle metrics of one run (``vehicles.csv``) and platoon aggregates (``summary.json``).

All from the step log: positions are geometric front-bumper x [m], rows are labelled with SUMO's
output time (see :mod:`cosim.sim.plant`). Definitions:

- crossing time of a position: linear interpolation between the last row before it and the first
  row at or past it [s];
- ``travel_time_s``: crossing of x = segment end minus crossing of x = 0;
- ``stops``: times the speed falls below 0.1 m/s after having been above it (SUMO's halting
  threshold, as tripinfo ``waitingCount``); ``stopped_time_s``: time spent below it;
- ``red_light_violations``: stop lines crossed while the vehicle's own link was red, from the loop's
  crossing log (``crossings.csv``, :mod:`cosim.sim.loop`: the same check on every network); without that
  log, stop lines whose first row past the line is labelled red in the program read back from SUMO;
- ``collisions``: SUMO collision events involving the vehicle, plus rows with a negative gap;
- ``min_time_gap_s``: min of gap / speed over rows with speed > 1 m/s; ``min_time_gap_settled_s`` the
  same from t = SETTLE_S on, after the random initial gaps (often inside any safe gap) are recovered;
- ``fuel_sumo_g``: SUMO HBEFA4 fuel of the rows inside the measured segment [g];
- ``max_decel_mps2``: largest deceleration over the rows inside the measured segment (the insertion
  transient before x = 0, where SUMO corrects the random start gaps, is ``max_decel_trip_mps2``);
- ``entry_speed_mps``: speed during the step in which the vehicle crosses x = 0 [m/s];
- behind actuated lights (``signals.type = "actuated"``) the program does not fix the greens, so the
  bounds treat every light as open (free flow under the speed and acceleration limits);
- ``exit_time_lb_s``: the vehicle's own earliest exit from its own state at x = 0 (entry time and
  speed, :func:`cosim.results.bound.own_exit_time_lb`), so no vehicle under any controller beats it; its speed
  limit is the lane's, or the vehicle's own top speed from its entry on (x >= 0, so the step that
  crosses the segment end counts too) where that is higher (a human's speedFactor above 1);
  ``travel_time_lb_s`` = ``exit_time_lb_s`` - ``entry_time_s``, its own travel-time bound;
- ``platoon_exit_time_lb_s`` / ``platoon_travel_time_lb_s``: the platoon-aware bound, the own one
  chained behind the platoon leader's with the least crossing headway of the gap rule
  (:func:`cosim.results.bound.platoon_exit_times_lb`, :func:`platoon_headway_s`); ``platoon_bound_violations``:
  lines (stop lines and the segment end) the vehicle crossed before that bound (always 0 in a correct
  run); a vehicle of a demand flow keeps its own bound there; ``platoon_start_exit_time_lb_s``: the
  same chain from every platoon vehicle's state at t = 0 instead of its entry (what no controller can
  beat whatever it does before x = 0; NaN outside the platoon);
- ``summary.json``'s ``lower_bound.front_travel_time_lb_s``: the scenario-level bound, that of the
  front vehicle (at x = 0 at t = 0) in continuous time (:func:`cosim.results.bound.exit_time_lb`).

Wall-clock figures (solve times, loop time) are not here but in the run's ``timing.json``
(:func:`solver_timing`), so that two runs of one seed give byte-identical files. Every column and key,
with its unit and meaning, is in the table of output columns (:mod:`cosim.results.columns`, checked here before
anything is written), and docs/outputs.md is generated from it.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from cosim.results.bound import (
    GAP_TOLERANCE_M, Light, beats_bound, exit_time_lb, min_crossing_headway_s, not_red_windows,
    own_exit_time_lb, platoon_exit_times_lb
)
from cosim.results.columns import SUMMARY, VEHICLES, check
from cosim.settings.config import Scenario
from cosim.sim.v2x import Corridor

HALTING_SPEED_MPS = 0.1
SETTLE_S = 10.0   # the initial gaps are random: time gaps are also reported from this time on [s]
# summary.json's means over the finished vehicles: (vehicles.csv column, summary key); the mean of the
# vehicles' own largest decelerations says so in its name (it is not the fleet's largest)
MEANS = (("travel_time_s", "mean_travel_time_s"), ("exit_time_s", "mean_exit_time_s"),
         ("fuel_sumo_g", "mean_fuel_sumo_g"), ("stops", "mean_stops"), ("stopped_time_s", "mean_stopped_time_s"),
         ("max_decel_mps2", "mean_vehicle_max_decel_mps2"))


def crossing_time(t: np.ndarray, x: np.ndarray, x_star: float) -> float:
    """First time the trajectory passes x_star (linear interpolation); NaN if it never reaches it. A
    vehicle that stands exactly on x_star (SUMO can stop a front bumper on the stop line itself) passes
    it when it moves on, not when it arrives; one that ends there reached it when it arrived."""
    idx = np.flatnonzero(x > x_star)
    if idx.size == 0:
        idx = np.flatnonzero(x >= x_star)
    if idx.size == 0:
        return math.nan
    k = int(idx[0])
    if k == 0 or x[k] == x_star:
        return float(t[k])
    return float(t[k - 1] + (t[k] - t[k - 1]) * (x_star - x[k - 1]) / (x[k] - x[k - 1]))


def count_stops(speed: np.ndarray) -> int:
    below = speed < HALTING_SPEED_MPS
    moving_before = np.maximum.accumulate(~below)
    starts = below[1:] & ~below[:-1] & moving_before[:-1]
    return int(starts.sum()) + 0


def lights_of(corridor: Corridor, horizon_s: float) -> list[Light]:
    """Every light with its green windows (the plan the controllers aim at)."""
    return [Light(p.stop_line_m, tuple(p.green_windows(-p.cycle_s, horizon_s + 2 * p.cycle_s)))
            for p in corridor.programs]


def always_open(corridor: Corridor, horizon_s: float) -> list[Light]:
    """Every light passable at any time: the only program-free bound behind actuated lights, whose
    greens the program file does not fix (free flow under the limits)."""
    return [Light(p.stop_line_m, ((-1e9, horizon_s + 1e9),)) for p in corridor.programs]


def passable_lights(corridor: Corridor, horizon_s: float) -> list[Light]:
    """Every light with the windows in which it is not red (green or yellow): what a bound must allow."""
    return [Light(p.stop_line_m, not_red_windows(p.durations_s, p.states, p.phase0_start_s, -p.cycle_s,
                                                 horizon_s + 2 * p.cycle_s)) for p in corridor.programs]


def entry_state(t: np.ndarray, x: np.ndarray, v: np.ndarray) -> tuple[float, float]:
    """Crossing time of x = 0 [s] and the speed of the step in which it happens [m/s] (NaN, NaN if never)."""
    idx = np.flatnonzero(x >= 0.0)
    if idx.size == 0:
        return math.nan, math.nan
    return crossing_time(t, x, 0.0), float(v[int(idx[0])])


def vehicle_metrics(df: pd.DataFrame, sc: Scenario, corridor: Corridor, controller: str,
                    collisions: list[tuple[float, str, str]], init_x: dict | None = None,
                    init_v: dict | None = None, red_by_vehicle: dict[str, int] | None = None) -> pd.DataFrame:
    """One row per vehicle (see the module docstring; ``init_x``/``init_v`` are not needed any more:
    each bound comes from the vehicle's own entry state in the log). ``red_by_vehicle``: red-light
    violations per vehicle from the crossing log (:func:`cosim.results.network_metrics.red_crossings`)."""
    dt, end = sc.sim.step_s, sc.segment_end_m
    horizon = sc.sim.duration_s + 1000.0
    actuated = sc.signals.type == "actuated"
    passable = always_open(corridor, horizon) if actuated else passable_lights(corridor, horizon)
    vmax, amax = sc.corridor.speed_limit_mps, sc.vehicle.max_accel_mps2
    rows = []
    for vid, g in df.groupby("vehicle_id", sort=False):
        t, x, v = g["time_s"].to_numpy(), g["x_m"].to_numpy(), g["speed_mps"].to_numpy()
        a, gap = g["accel_mps2"].to_numpy(), g["gap_m"].to_numpy()
        t0, v_entry = entry_state(t, x, v)
        t1 = crossing_time(t, x, end)
        if red_by_vehicle is not None:
            red = int(red_by_vehicle.get(vid, 0))
        else:
            red = 0
            for p in corridor.programs:
                past = np.flatnonzero(x > p.stop_line_m)
                if past.size and p.state_at(float(t[past[0]])) == "r" and past[0] > 0:
                    red += 1
        neg_gap = int(np.nansum(gap < 0.0)) if np.isfinite(gap).any() else 0
        coll = sum(1 for _, c, vic in collisions if vid in (c, vic)) + neg_gap
        fast = v > 1.0
        tg = gap[fast] / v[fast]
        settled = tg[(t[fast] >= SETTLE_S) & np.isfinite(tg)]
        tg = tg[np.isfinite(tg)]
        seg = g["in_segment"].to_numpy()
        # a human driver's speedFactor above 1 lets SUMO drive it above the lane's limit: its bound
        # takes the faster of the limit and its own top speed from x = 0 on (d67 of
        # corridor_actuated, fixed time, 300 veh/h, seed 1 drove 24.2 m/s and beat a 20 m/s bound by 44 s)
        inside = x >= 0.0
        v_top = max(vmax, float(v[inside].max())) if inside.any() else vmax
        exit_lb = (own_exit_time_lb(t0, v_entry, passable, end, v_top, amax, dt) if math.isfinite(t0)
                   else math.nan)
        row = {
            "vehicle_id": vid, "controller": controller, "index": int(g["index"].iloc[0]),
            "travel_time_s": t1 - t0, "travel_time_lb_s": exit_lb - t0,
            "platoon_travel_time_lb_s": exit_lb - t0, "entry_time_s": t0,
            "entry_speed_mps": v_entry, "exit_time_s": t1, "exit_time_lb_s": exit_lb, "platoon_exit_time_lb_s": exit_lb,
            "platoon_start_exit_time_lb_s": math.nan,
            "stops": count_stops(v), "stopped_time_s": float((v < HALTING_SPEED_MPS).sum() * dt),
            "red_light_violations": red, "collisions": coll, "platoon_bound_violations": 0,
            "min_gap_m": float(np.nanmin(gap)) if np.isfinite(gap).any() else math.nan,
            "min_time_gap_s": float(tg.min()) if tg.size else math.nan,
            "min_time_gap_settled_s": float(settled.min()) if settled.size else math.nan,
            "max_decel_mps2": float(max(0.0, -a[seg].min())) if seg.any() else math.nan,
            "max_decel_trip_mps2": float(max(0.0, -a.min())),
            "max_accel_mps2": float(max(0.0, a.max())),
            "fuel_sumo_g": float(g["fuel_sumo_mg"].to_numpy()[seg].sum() / 1000.0),
            "fuel_trip_g": float(g["fuel_sumo_mg"].sum() / 1000.0),
            "overrides": int(g["overridden"].sum()),
        }
        if np.isfinite(g["solve_ms"].to_numpy()).any():
            status, fb = g["solve_status"].to_numpy(), g["fallback"].to_numpy()
            row["solver_failures"] = int(((fb != "") & (status != "")).sum())
        rows.append(row)
        lines_m = [p.stop_line_m for p in corridor.programs if p.stop_line_m > 0.0]
        lines_m += [end] if not lines_m or end > lines_m[-1] else []     # as cosim.results.bound: each line once
        row["_crossings"] = [crossing_time(t, x, line) for line in lines_m]
        row["_start"] = (float(t[0]), float(x[0]), float(v[0]))
    apply_platoon_bound(rows, sc, passable)
    out = pd.DataFrame(rows).sort_values("index").reset_index(drop=True)
    check(VEHICLES, out.columns)
    return out


def platoon_headway_s(sc: Scenario) -> float:
    """h_min of the platoon-aware bound [s]: the gap rule S0 + t_hw v with S0 the vType's minGap less
    :data:`cosim.results.bound.GAP_TOLERANCE_M` and t_hw the smaller of the MPC's hard time headway and Krauss's
    tau (:mod:`cosim.results.bound` says why that bounds every controller)."""
    v = sc.vehicle
    return min_crossing_headway_s(v.length_m, v.min_gap_m - GAP_TOLERANCE_M, min(sc.mpc.time_headway_s, v.tau_s),
                                  sc.corridor.speed_limit_mps, v.max_accel_mps2, sc.sim.step_s)


def apply_platoon_bound(rows: list[dict], sc: Scenario, passable: list[Light], tol_s: float = 1e-6) -> None:
    """Fill the platoon-aware columns of the generated platoon's rows (``v0`` .. ``v{n-1}``, in that
    order) and count the lines each vehicle crossed before its bound; pops the rows' ``_crossings``."""
    crossings = {r["vehicle_id"]: r.pop("_crossings") for r in rows}
    starts = {r["vehicle_id"]: r.pop("_start") for r in rows}
    by_id = {r["vehicle_id"]: r for r in rows}
    platoon = [by_id[f"v{i}"] for i in range(sc.platoon.vehicles) if f"v{i}" in by_id]
    if platoon:
        limits = (sc.segment_end_m, sc.corridor.speed_limit_mps, sc.vehicle.max_accel_mps2, sc.sim.step_s,
                  platoon_headway_s(sc))
        b = sc.vehicle.max_decel_mps2    # the vType's decel: SUMO's red-light rule (cosim.results.bound.launch_time_s)
        lb = platoon_exit_times_lb([(r["entry_time_s"], r["entry_speed_mps"]) for r in platoon], passable, *limits,
                                   decel_mps2=b)
        first = [starts[r["vehicle_id"]] for r in platoon]
        from_start = platoon_exit_times_lb([(t0, v0) for t0, _, v0 in first], passable, *limits,
                                           start_m=[x0 for _, x0, _ in first], decel_mps2=b)
        for r, (exit_lb, _) in zip(platoon, from_start):
            r["platoon_start_exit_time_lb_s"] = exit_lb
        for r, (exit_lb, at_lights) in zip(platoon, lb):
            r["platoon_exit_time_lb_s"] = exit_lb
            r["platoon_travel_time_lb_s"] = exit_lb - r["entry_time_s"]
            r["_lines_lb"] = at_lights + [exit_lb] * (len(crossings[r["vehicle_id"]]) - len(at_lights))
    for r in rows:
        bounds = r.pop("_lines_lb", None) or [math.nan] * (len(crossings[r["vehicle_id"]]) - 1) + [r["exit_time_lb_s"]]
        r["platoon_bound_violations"] = sum(beats_bound(c, b, tol_s)
                                            for c, b in zip(crossings[r["vehicle_id"]], bounds))


def solver_timing(df: pd.DataFrame) -> dict[str, dict[str, float]]:
    """Per vehicle: median and 95th percentile of the solve wall time [ms] (for ``timing.json``)."""
    out = {}
    for vid, g in df.groupby("vehicle_id", sort=False):
        ms = g["solve_ms"].to_numpy()
        ms = ms[np.isfinite(ms)]
        if ms.size:
            out[str(vid)] = {"solve_ms_p50": float(np.percentile(ms, 50)), "solve_ms_p95": float(np.percentile(ms, 95))}
    return out


def solve_percentiles(df: pd.DataFrame) -> dict[str, float | int]:
    """p50, p95 and p99 [ms] of the solve wall time over every solve of a run (all vehicles and steps
    with a finite ``solve_ms``: one per connected vehicle-step that planned), and their count. A run
    without solves gives ``{"solves": 0}``."""
    ms = df["solve_ms"].to_numpy(dtype=float)
    ms = ms[np.isfinite(ms)]
    if not ms.size:
        return {"solves": 0}
    p50, p95, p99 = (float(v) for v in np.percentile(ms, [50, 95, 99]))
    return {"solves": int(ms.size), "solve_ms_all_p50": p50, "solve_ms_all_p95": p95, "solve_ms_all_p99": p99}


def bound_violations(veh: pd.DataFrame, tol_s: float = 1e-6) -> list[str]:
    """Vehicles whose exit is earlier than their own bound, as "v3 exit 120.00 s < bound 120.50 s", and
    platoon vehicles that crossed a line before their platoon-aware bound, as "v4 crossed 2 lines before
    its platoon bound" (a correct run has none: a violation means a bound or the simulation is wrong)."""
    if "exit_time_lb_s" not in veh:      # a user's network has no corridor bound
        return []
    out = [f"{r.vehicle_id} exit {r.exit_time_s:.2f} s < bound {r.exit_time_lb_s:.2f} s"
           for r in veh.itertuples() if beats_bound(r.exit_time_s, r.exit_time_lb_s, tol_s)]
    if "platoon_bound_violations" in veh:
        out += [f"{r.vehicle_id} crossed {int(r.platoon_bound_violations)} "
                f"line{'s' if r.platoon_bound_violations != 1 else ''} before its platoon bound"
                for r in veh.itertuples() if r.platoon_bound_violations > 0]
    return out


def front_bound(veh: pd.DataFrame, sc: Scenario, corridor: Corridor) -> tuple[float, float]:
    """The scenario-level bound: the front vehicle's earliest exit and travel time [s] from its state at
    x = 0, in continuous time over the green windows (the plan's bound, e.g. 435 s on corridor8)."""
    front = veh.iloc[0]
    if not math.isfinite(front["entry_time_s"]):
        return math.nan, math.nan
    horizon = sc.sim.duration_s + 1000.0
    lights = always_open(corridor, horizon) if sc.signals.type == "actuated" else lights_of(corridor, horizon)
    exit_lb, _ = exit_time_lb(0.0, float(front["entry_speed_mps"]), lights, sc.segment_end_m,
                              sc.corridor.speed_limit_mps, sc.vehicle.max_accel_mps2, float(front["entry_time_s"]))
    return exit_lb, exit_lb - float(front["entry_time_s"])


def platoon_figures(veh: pd.DataFrame, sc: Scenario) -> dict:
    """``summary.json`` -> ``lower_bound.platoon``: the platoon-aware bound of the generated platoon
    (h_min, the last vehicle's bound, the mean bound and the mean excess over it of the vehicles that
    finished, the lines crossed before it)."""
    ids = [f"v{i}" for i in range(sc.platoon.vehicles)]
    p = veh[veh["vehicle_id"].isin(ids)]
    out = {"headway_s": platoon_headway_s(sc), "vehicles": len(p)}
    if len(p):
        last = p.set_index("vehicle_id").loc[[i for i in ids if i in set(p["vehicle_id"])][-1]]
        done = np.isfinite(p["exit_time_s"].to_numpy(dtype=float))
        excess = (p["travel_time_s"] - p["platoon_travel_time_lb_s"]).to_numpy(dtype=float)[done]
        out.update({"last_vehicle_id": str(last.name), "last_exit_time_lb_s": float(last["platoon_exit_time_lb_s"]),
                    "last_travel_time_lb_s": float(last["platoon_travel_time_lb_s"]),
                    "mean_travel_time_lb_s": float(p["platoon_travel_time_lb_s"].mean()),
                    "mean_excess_travel_time_s": float(excess.mean()) if excess.size else math.nan,
                    "max_excess_travel_time_s": float(excess.max()) if excess.size else math.nan,
                    "last_start_exit_time_lb_s": float(last["platoon_start_exit_time_lb_s"]),
                    "mean_start_exit_time_lb_s": float(p["platoon_start_exit_time_lb_s"].mean())})
    out["platoon_bound_violations"] = int(p["platoon_bound_violations"].sum()) if len(p) else 0
    return out


def json_safe(obj):
    """``obj`` with every non-finite float replaced by None (JSON has no NaN)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    return obj


def summary(veh: pd.DataFrame, sc: Scenario, controller: str, extra: dict,
            corridor: Corridor | None = None) -> dict:
    """Platoon aggregates with the bounds beside them. Means are over the vehicles that finished;
    ``unfinished_vehicles`` counts the others. Non-finite values are None (``null`` in JSON)."""
    front_exit, front_travel = front_bound(veh, sc, corridor) if corridor is not None else (math.nan, math.nan)
    lb = {"front_exit_time_lb_s": front_exit, "front_travel_time_lb_s": front_travel,
          "mean_travel_time_lb_s": float(veh["travel_time_lb_s"].mean()),
          "per_vehicle": [{"vehicle_id": r.vehicle_id, "exit_time_lb_s": float(r.exit_time_lb_s),
                           "travel_time_lb_s": float(r.travel_time_lb_s)} for r in veh.itertuples()],
          "vehicles_beating_their_bound": len(bound_violations(veh))}
    if "platoon_exit_time_lb_s" in veh:
        lb["platoon"] = platoon_figures(veh, sc)
    agg = {}
    done = np.isfinite(veh["exit_time_s"].to_numpy(dtype=float))
    for col, key in MEANS:
        vals = veh[col].to_numpy(dtype=float)[done]
        agg[key] = float(vals.mean()) if vals.size else math.nan
    agg["max_exit_time_s"] = float(veh["exit_time_s"].max()) if done.all() else math.nan
    for col in ("stops", "red_light_violations", "collisions", "overrides", "platoon_bound_violations"):
        if col in veh:
            agg[f"total_{col}"] = int(veh[col].sum())
    agg["min_gap_m"] = float(veh["min_gap_m"].min())
    agg["min_time_gap_s"] = float(veh["min_time_gap_s"].min())
    agg["min_time_gap_settled_s"] = float(veh["min_time_gap_settled_s"].min())
    agg["completed_vehicles"] = int(done.sum())
    agg["unfinished_vehicles"] = int((~done).sum())
    if "solver_failures" in veh:
        agg["total_solver_failures"] = int(veh["solver_failures"].sum())
    out = {"scenario": sc.name, "controller": controller, "seed": sc.seed, "vehicles": len(veh),
           "lower_bound": lb, **agg, **extra}
    check(SUMMARY, out)
    return json_safe(out)


def run_end_text(sc: Scenario) -> str:
    """The setting that ended a run, named as the user set it (issue 30): ``sim.end_s`` on a user's
    network when set, else its sumocfg's end; ``sim.duration_s`` on the generated corridor."""
    if sc.network.external:
        if sc.sim.end_s > 0:
            return f"sim.end_s = {sc.sim.end_s:g} s"
        return "the sumocfg's end (sim.end_s = 0; a sumocfg without one: begin + sim.duration_s)"
    unused = f"; sim.end_s = {sc.sim.end_s:g} s applies to a user's network only" if sc.sim.end_s > 0 else ""
    return f"sim.duration_s = {sc.sim.duration_s:g} s{unused}"


def unfinished_warning(summ: dict, sc: Scenario) -> str | None:
    """One line when some vehicles did not reach the end of the measured segment, else None."""
    n = summ.get("unfinished_vehicles") or 0
    if not n:
        return None
    if sc.network.external:
        return (f"{n} of {summ['vehicles']} vehicles were still on their way when the run ended at "
                f"{run_end_text(sc)}; means are over the {summ['completed_vehicles']} trips that finished")
    return (f"{n} of {summ['vehicles']} vehicles did not reach the end of the measured segment "
            f"({sc.segment_end_m:g} m) within {run_end_text(sc)}; means are over the "
            f"{summ['completed_vehicles']} that did")
