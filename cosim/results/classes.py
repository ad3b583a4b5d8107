"""Vehicle classes of mixed traffic and their per-run aggregates (issue 11).

Classes (column ``class`` of ``vehicles.csv``):

- ``connected``: a vehicle cosim equips (it plans and commands its speed under ``ccc``/``mpc``, and it
  carries the GLOSA device under ``glosa``, so every comparison is paired on the same vehicles);
- ``human_behind_connected``: a human vehicle whose leader when it enters the measured segment (its
  first logged row inside it: x >= 0 on the corridor, insertion on a user's network) is connected;
- ``human``: every other vehicle.

Per-class figures of one run (``summary.json`` -> ``classes``; every mean over the vehicles that
finished): vehicles, completed vehicles, mean travel time [s], mean delay [s] (against each vehicle's
own travel-time bound on the corridor, SUMO's time loss on a user's network), stops per vehicle,
hard brakings (decelerations above ``HARD_BRAKE_MPS2`` inside the measured segment, counted per
braking episode) per vehicle, HBEFA4 fuel per finished vehicle [g] and per km over the finished
vehicles' km [g/km] (:mod:`cosim.results.fleet`), red-light violations and collisions (summed).
``network`` holds the same over all vehicles, plus the throughput at the
last light [veh/h].
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from cosim.results.fleet import fuel_per_km_g, fuel_per_vehicle_g

CLASSES = ("connected", "human_behind_connected", "human")
HARD_BRAKE_MPS2 = 4.5     # a braking harder than a comfortable maximum [m/s^2]


def hard_brakings(accel_mps2: np.ndarray) -> int:
    """Braking episodes with deceleration above HARD_BRAKE_MPS2 (consecutive rows count once)."""
    hard = np.asarray(accel_mps2) < -HARD_BRAKE_MPS2
    if hard.size == 0:
        return 0
    return int(hard[0]) + int((hard[1:] & ~hard[:-1]).sum())


def vehicle_classes(steps: pd.DataFrame, connected: set[str]) -> pd.DataFrame:
    """Per vehicle: ``connected`` (bool), ``class``, ``hard_brakings`` and ``segment_distance_m`` (route
    distance covered inside the measured segment [m]), from the step log."""
    rows = []
    for vid, g in steps.groupby("vehicle_id", sort=False):
        x = g["x_m"].to_numpy()
        inside = g["in_segment"].to_numpy() if "in_segment" in g else np.ones(len(g), bool)
        at = np.flatnonzero(inside)
        entry = int(at[0]) if at.size else 0
        lead = g["leader_id"].iloc[entry]
        lead = lead if isinstance(lead, str) else ""
        is_conn = vid in connected
        cls = "connected" if is_conn else ("human_behind_connected" if lead in connected else "human")
        route = g["route_m"].to_numpy() if "route_m" in g else x
        seg = route[inside]
        rows.append({"vehicle_id": vid, "connected": is_conn, "class": cls,
                     "hard_brakings": hard_brakings(g["accel_mps2"].to_numpy()[inside]),
                     "segment_distance_m": float(seg.max() - seg.min()) if seg.size else 0.0})
    return pd.DataFrame(rows, columns=["vehicle_id", "connected", "class", "hard_brakings", "segment_distance_m"])


def add_classes(veh: pd.DataFrame, steps: pd.DataFrame, connected: set[str]) -> pd.DataFrame:
    """``vehicles.csv`` with ``connected``, ``class`` and ``hard_brakings`` after ``vehicle_id``."""
    cls = vehicle_classes(steps, connected)
    out = veh.merge(cls, on="vehicle_id", how="left")
    cols = list(veh.columns)
    at = cols.index("vehicle_id") + 1
    order = cols[:at] + ["connected", "class"] + [c for c in cols[at:]] + ["hard_brakings", "segment_distance_m"]
    out["connected"] = out["connected"].fillna(False).astype(bool)
    out["class"] = out["class"].fillna("human")
    return out[[c for c in order if c in out.columns]]


def _delay(veh: pd.DataFrame) -> pd.Series:
    """Travel time minus the vehicle's own bound (corridor), else SUMO's time loss (a user's network)."""
    if "travel_time_lb_s" in veh:
        return veh["travel_time_s"] - veh["travel_time_lb_s"]
    if "time_loss_s" in veh:
        return veh["time_loss_s"]
    return pd.Series(np.nan, index=veh.index)


def _figures(veh: pd.DataFrame) -> dict:
    """The class figures (cosim.results.columns.CLASS_FIGURES): means over the vehicles that finished, the fuel
    figures of cosim.results.fleet, counts summed over every vehicle."""
    done = veh[np.isfinite(veh["travel_time_s"].astype(float))]

    def mean(s) -> float | None:
        s = pd.Series(s, dtype=float).dropna()
        return float(s.mean()) if len(s) else None

    return {"vehicles": int(len(veh)), "completed_vehicles": int(len(done)),
            "mean_travel_time_s": mean(done["travel_time_s"]), "mean_delay_s": mean(_delay(done)),
            "stops_per_vehicle": mean(done["stops"]), "hard_brakings_per_vehicle": mean(done.get("hard_brakings")),
            "fuel_per_vehicle_g": fuel_per_vehicle_g(veh), "fuel_per_km_g": fuel_per_km_g(veh),
            "red_light_violations": int(veh["red_light_violations"].sum()),
            "collisions": int(veh["collisions"].sum())}


def throughput_vph(crossings: pd.DataFrame, tls_id: str) -> float | None:
    """Vehicles per hour over the stop line of ``tls_id``: crossings over the span between the first and
    the last crossing (None with fewer than two crossings)."""
    c = crossings[crossings["tls_id"] == tls_id]["time_s"].to_numpy()
    if c.size < 2 or c.max() <= c.min():
        return None
    return float((c.size - 1) / (c.max() - c.min()) * 3600.0)


def class_summary(veh: pd.DataFrame, crossings: pd.DataFrame | None = None, last_tls: str = "") -> dict:
    """Per-class and network figures of one run (see module docstring)."""
    out = {cls: _figures(veh[veh["class"] == cls]) for cls in CLASSES if (veh["class"] == cls).any()}
    net = _figures(veh)
    if crossings is not None and last_tls:
        net["throughput_last_light_vph"] = throughput_vph(crossings, last_tls)
    return {"classes": out, "network": net}


def mean_ci95(values) -> tuple[float, float]:
    """Mean and half-width of its 95 % confidence interval (Student t, n - 1 degrees of freedom) over
    independent replications (seeds); NaNs are dropped; half-width NaN for fewer than two values."""
    from scipy import stats

    x = np.asarray([v for v in values if v is not None and not (isinstance(v, float) and math.isnan(v))], float)
    if x.size == 0:
        return math.nan, math.nan
    if x.size < 2:
        return float(x.mean()), math.nan
    half = float(stats.t.ppf(0.975, x.size - 1) * x.std(ddof=1) / math.sqrt(x.size))
    return float(x.mean()), half
