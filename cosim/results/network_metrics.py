"""Per-vehicle metrics and the run summary on any SUMO network (a user's ``.sumocfg``).

On the generated corridor the measured segment is x in [0, last stop line] (:mod:`cosim.results.metrics`); on a
user's network it is each vehicle's whole trip. The columns carry the same names where they mean the
same thing, so tables, comparisons and sweeps treat both alike. Sources:

- SUMO's tripinfo output (``tripinfo.xml``, emissions device on): ``depart``, ``arrival``,
  ``duration`` -> ``travel_time_s`` [s], ``routeLength`` -> ``route_length_m`` [m], ``timeLoss`` ->
  ``time_loss_s`` [s] (time lost against driving at the allowed speed), ``waitingCount`` ->
  ``sumo_waiting_count``;
- the step log: ``stops`` (speed falling below 0.1 m/s after moving, as in :mod:`cosim.results.metrics`),
  ``stopped_time_s``, ``min_gap_m``, ``max_decel_mps2``, ``fuel_sumo_g`` (HBEFA4, every logged row) and
  ``fuel_per_km_g`` [g/km] (over ``route_length_m``), ``overrides`` and the solver columns;
- the loop's stop-line crossings (``crossings.csv``): ``red_light_violations`` = crossings made while
  the vehicle's *own* link showed red (``r``) or red-yellow (``u``);
- SUMO's collision events: ``collisions``.

A vehicle still in the network when the run ends has ``finished = false`` and NaN trip figures; the
summary counts it and writes ``null`` for a mean over no vehicle. Every column and key, with its unit and
meaning, is in the table of output columns (:mod:`cosim.results.columns`, checked here before anything is written).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pandas as pd

from cosim.results.columns import SUMMARY_NETWORK, VEHICLES_NETWORK, check
from cosim.results.fleet import fuel_per_km_g, fuel_per_vehicle_g
from cosim.results.metrics import HALTING_SPEED_MPS, count_stops

RED_STATES = ("r", "u")   # SUMO link states that forbid crossing the stop line


def read_tripinfo(path: Path) -> pd.DataFrame:
    """One row per finished trip: id, depart_s, arrival_s, duration_s, route_length_m, time_loss_s,
    waiting_count, fuel_trip_g (emissions device, absolute mg -> g)."""
    rows = []
    path = Path(path)
    if path.is_file() and path.stat().st_size > 0:
        try:
            for _, el in ET.iterparse(path, events=("end",)):
                if el.tag != "tripinfo":
                    continue
                em = el.find("emissions")
                fuel = float(em.get("fuel_abs", "nan")) / 1000.0 if em is not None else math.nan
                rows.append({"vehicle_id": el.get("id"), "depart_s": float(el.get("depart")),
                             "arrival_s": float(el.get("arrival")), "duration_s": float(el.get("duration")),
                             "route_length_m": float(el.get("routeLength")), "time_loss_s": float(el.get("timeLoss")),
                             "waiting_count": int(float(el.get("waitingCount", "0"))), "fuel_trip_g": fuel})
                el.clear()
        except ET.ParseError:
            pass          # a run cut short leaves an unterminated file: its complete entries are kept
    cols = ["vehicle_id", "depart_s", "arrival_s", "duration_s", "route_length_m", "time_loss_s", "waiting_count",
            "fuel_trip_g"]
    return pd.DataFrame(rows, columns=cols)


def red_crossings(crossings: pd.DataFrame) -> dict[str, int]:
    """Red-light violations per vehicle from the loop's crossing log."""
    if crossings is None or crossings.empty:
        return {}
    red = crossings[crossings["state"].astype(str).str[:1].isin(RED_STATES)]
    return red.groupby("vehicle_id").size().astype(int).to_dict()


def network_vehicle_metrics(df: pd.DataFrame, trips: pd.DataFrame, crossings: pd.DataFrame,
                            collisions: list[tuple[float, str, str]], controller: str) -> pd.DataFrame:
    """``vehicles.csv`` of a run on a user's network (see module docstring)."""
    trip = trips.set_index("vehicle_id") if not trips.empty else None
    red = red_crossings(crossings)
    coll: dict[str, int] = {}
    for _, a, b in collisions:
        for v in (a, b):
            coll[v] = coll.get(v, 0) + 1
    dt = float(np.median(np.diff(np.unique(df["time_s"].to_numpy())))) if len(df) > 1 else 0.0
    rows = []
    for vid, g in df.groupby("vehicle_id", sort=False):
        t, v, a = g["time_s"].to_numpy(), g["speed_mps"].to_numpy(), g["accel_mps2"].to_numpy()
        gap = g["gap_m"].to_numpy()
        tr = trip.loc[vid] if trip is not None and vid in trip.index else None
        done = tr is not None
        length = float(tr["route_length_m"]) if done else math.nan
        fuel = float(g["fuel_sumo_mg"].sum() / 1000.0)
        row = {"vehicle_id": vid, "controller": controller, "index": int(g["index"].iloc[0]), "finished": done,
               "entry_time_s": float(tr["depart_s"]) if done else float(t[0]),
               "exit_time_s": float(tr["arrival_s"]) if done else math.nan,
               "travel_time_s": float(tr["duration_s"]) if done else math.nan,
               "route_length_m": length, "time_loss_s": float(tr["time_loss_s"]) if done else math.nan,
               "stops": count_stops(v), "stopped_time_s": float((v < HALTING_SPEED_MPS).sum() * dt),
               "sumo_waiting_count": int(tr["waiting_count"]) if done else 0,
               "red_light_violations": int(red.get(vid, 0)), "collisions": int(coll.get(vid, 0)),
               "min_gap_m": float(np.nanmin(gap)) if np.isfinite(gap).any() else math.nan,
               "max_decel_mps2": float(max(0.0, -a.min())), "max_accel_mps2": float(max(0.0, a.max())),
               "fuel_sumo_g": fuel,
               "fuel_per_km_g": fuel / (length / 1000.0) if done and length > 0 else math.nan,
               "overrides": int(g["overridden"].sum())}
        status, fb = g["solve_status"].to_numpy(), g["fallback"].to_numpy()
        if np.isfinite(g["solve_ms"].to_numpy()).any():
            row["solver_failures"] = int(((fb != "") & (status != "")).sum())
        rows.append(row)
    out = pd.DataFrame(rows).sort_values(["index", "vehicle_id"]).reset_index(drop=True)
    check(VEHICLES_NETWORK, out.columns)
    return out


def _mean(s: pd.Series) -> float | None:
    s = pd.Series(s, dtype=float).dropna()
    return float(s.mean()) if len(s) else None


def network_summary(veh: pd.DataFrame, sc, controller: str, extra: dict) -> dict:
    """``summary.json`` of a run on a user's network: means over finished vehicles, totals over all, the
    fuel figures of :mod:`cosim.results.fleet`, and ``fleet_max_decel_mps2``, the largest deceleration of any
    vehicle (every key: :data:`cosim.results.columns.SUMMARY_NETWORK`)."""
    done = veh[veh["finished"]]
    out = {"scenario": sc.name, "controller": controller, "seed": sc.seed, "network": "external",
           "vehicles": int(len(veh)), "completed_vehicles": int(len(done)),
           "unfinished_vehicles": int(len(veh) - len(done)),
           "mean_travel_time_s": _mean(done["travel_time_s"]), "mean_time_loss_s": _mean(done["time_loss_s"]),
           "mean_fuel_sumo_g": fuel_per_vehicle_g(veh), "fuel_per_km_g": fuel_per_km_g(veh),
           "mean_stops": _mean(done["stops"]),
           "fleet_max_decel_mps2": _mean(pd.Series([veh["max_decel_mps2"].max()]))}
    for col in ("stops", "red_light_violations", "collisions", "overrides"):
        out[f"total_{col}"] = int(veh[col].sum())
    if "solver_failures" in veh:
        out["total_solver_failures"] = int(veh["solver_failures"].fillna(0).sum())
    out.update(extra)
    check(SUMMARY_NETWORK, out)
    return out
