"""Per-vehicle metrics of one run (``vehicles.csv``) and platoon aggregates (``summary.json``).

All from the step log: positions are geometric front-bumper x [m], rows are labelled with SUMO's
output time (see :mod:`cosim.plant`). Definitions:

- crossing time of a position: linear interpolation between the last row before it and the first
  row at or past it [s];
- ``travel_time_s``: crossing of x = segment end minus crossing of x = 0;
- ``stops``: times the speed falls below 0.1 m/s after having been above it (SUMO's halting
  threshold, as tripinfo ``waitingCount``); ``stopped_time_s``: time spent below it;
- ``red_light_violations``: stop lines whose first row past the line is labelled red in the
  program read back from SUMO;
- ``collisions``: SUMO collision events involving the vehicle, plus rows with a negative gap;
- ``min_time_gap_s``: min of gap / speed over rows with speed > 1 m/s; ``min_time_gap_settled_s`` the
  same from t = SETTLE_S on, after the random initial gaps (often inside any safe gap) are recovered;
- ``fuel_sumo_g``: SUMO HBEFA4 fuel of the rows inside the measured segment [g];
- ``exit_time_lb_s``: the vehicle's own earliest exit from its start state (:mod:`cosim.bound`);
  ``travel_time_lb_s``: the scenario's travel-time bound, that of the front vehicle, which is at
  x = 0 at t = 0 (so its exit bound is its travel-time bound), repeated on every row.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from cosim.bound import Light, exit_time_lb
from cosim.config import Scenario
from cosim.v2x import Corridor

HALTING_SPEED_MPS = 0.1
SETTLE_S = 10.0   # the initial gaps are random: time gaps are also reported from this time on [s]


def crossing_time(t: np.ndarray, x: np.ndarray, x_star: float) -> float:
    """First time the trajectory reaches x_star (linear interpolation); NaN if it never does."""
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
    return [Light(p.stop_line_m, tuple(p.green_windows(-p.cycle_s, horizon_s + 2 * p.cycle_s)))
            for p in corridor.programs]


def vehicle_metrics(df: pd.DataFrame, sc: Scenario, corridor: Corridor, controller: str,
                    collisions: list[tuple[float, str, str]], init_x: dict[str, float],
                    init_v: dict[str, float]) -> pd.DataFrame:
    dt, end = sc.sim.step_s, sc.segment_end_m
    lights = lights_of(corridor, sc.sim.duration_s + 1000.0)
    vmax, amax = sc.corridor.speed_limit_mps, sc.vehicle.max_accel_mps2
    rows = []
    for vid, g in df.groupby("vehicle_id", sort=False):
        t, x, v = g["time_s"].to_numpy(), g["x_m"].to_numpy(), g["speed_mps"].to_numpy()
        a, gap = g["accel_mps2"].to_numpy(), g["gap_m"].to_numpy()
        t0, t1 = crossing_time(t, x, 0.0), crossing_time(t, x, end)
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
        exit_lb, _ = exit_time_lb(init_x[vid], init_v[vid], lights, end, vmax, amax)
        row = {
            "vehicle_id": vid, "controller": controller, "index": int(g["index"].iloc[0]),
            "travel_time_s": t1 - t0, "entry_time_s": t0, "exit_time_s": t1,
            "exit_time_lb_s": exit_lb,
            "stops": count_stops(v), "stopped_time_s": float((v < HALTING_SPEED_MPS).sum() * dt),
            "red_light_violations": red, "collisions": coll,
            "min_gap_m": float(np.nanmin(gap)) if np.isfinite(gap).any() else math.nan,
            "min_time_gap_s": float(tg.min()) if tg.size else math.nan,
            "min_time_gap_settled_s": float(settled.min()) if settled.size else math.nan,
            "max_decel_mps2": float(max(0.0, -a.min())),
            "max_accel_mps2": float(max(0.0, a.max())),
            "fuel_sumo_g": float(g["fuel_sumo_mg"].to_numpy()[seg].sum() / 1000.0),
            "fuel_trip_g": float(g["fuel_sumo_mg"].sum() / 1000.0),
            "overrides": int(g["overridden"].sum()),
        }
        ms = g["solve_ms"].to_numpy()
        ms = ms[np.isfinite(ms)]
        if ms.size:
            status = g["solve_status"].to_numpy()
            fb = g["fallback"].to_numpy()
            row["solver_failures"] = int(((fb != "") & (status != "")).sum())
            row["solve_ms_p50"] = float(np.percentile(ms, 50))
            row["solve_ms_p95"] = float(np.percentile(ms, 95))
        rows.append(row)
    veh = pd.DataFrame(rows).sort_values("index").reset_index(drop=True)
    # The scenario's travel-time bound (the front vehicle's, which enters at t = 0), beside every row.
    veh.insert(veh.columns.get_loc("travel_time_s") + 1, "travel_time_lb_s", float(veh["exit_time_lb_s"].iloc[0]))
    return veh


def summary(veh: pd.DataFrame, sc: Scenario, controller: str, extra: dict) -> dict:
    """Platoon aggregates with the scenario's lower bound beside them."""
    front = veh.iloc[0]
    lb = {"exit_time_s": float(front["exit_time_lb_s"]),
          "travel_time_s": float(front["travel_time_lb_s"]),
          "per_vehicle": [{"vehicle_id": r.vehicle_id, "exit_time_lb_s": float(r.exit_time_lb_s)}
                          for r in veh.itertuples()]}
    agg = {}
    for col in ("travel_time_s", "exit_time_s", "fuel_sumo_g", "stops", "stopped_time_s", "max_decel_mps2"):
        agg[f"mean_{col}"] = float(veh[col].mean())
    agg["max_exit_time_s"] = float(veh["exit_time_s"].max())
    for col in ("stops", "red_light_violations", "collisions", "overrides"):
        agg[f"total_{col}"] = int(veh[col].sum())
    agg["min_gap_m"] = float(veh["min_gap_m"].min())
    agg["min_time_gap_s"] = float(veh["min_time_gap_s"].min())
    agg["min_time_gap_settled_s"] = float(veh["min_time_gap_settled_s"].min())
    agg["completed_vehicles"] = int(np.isfinite(veh["exit_time_s"]).sum())
    if "solver_failures" in veh:
        agg["total_solver_failures"] = int(veh["solver_failures"].sum())
        agg["solve_ms_p50"] = float(veh["solve_ms_p50"].median())
        agg["solve_ms_p95"] = float(veh["solve_ms_p95"].max())
    out = {"scenario": sc.name, "controller": controller, "seed": sc.seed, "vehicles": len(veh),
           "lower_bound": lb, **agg, **extra}
    return out
