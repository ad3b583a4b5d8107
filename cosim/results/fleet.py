"""Fleet figures of one run: one definition each, used by every summary, class table and comparison.

The rules of the table of output columns (:mod:`cosim.results.columns`):

- a vehicle *finished* when it reached the end of the measured segment (corridor) or arrived (a
  user's network): its ``travel_time_s`` (and ``exit_time_s``) is a number;
- fuel per finished vehicle [g]: the mean of ``fuel_sumo_g`` over the vehicles that finished;
- fuel per km [g/km]: the finished vehicles' ``fuel_sumo_g`` summed, over their distance summed, the
  distance being SUMO's ``route_length_m`` (tripinfo ``routeLength``) on a user's network, where the
  whole trip is the measured segment, and ``segment_distance_m`` on the corridor.

Both take a ``vehicles.csv`` DataFrame (or a part of it, e.g. one class) and give None where no vehicle
finished (``null`` in JSON).
"""

from __future__ import annotations

import numpy as np
import pandas as pd


def finished(veh: pd.DataFrame) -> pd.DataFrame:
    """The rows of the vehicles that finished (their ``travel_time_s`` is a number)."""
    return veh[np.isfinite(veh["travel_time_s"].to_numpy(dtype=float))]


def mean_over_finished(veh: pd.DataFrame, column: str) -> float | None:
    """Mean of ``column`` over the vehicles that finished (NaNs dropped; None if none)."""
    s = pd.Series(finished(veh)[column], dtype=float).dropna()
    return float(s.mean()) if len(s) else None


def distance_column(veh: pd.DataFrame) -> str:
    """The distance a per-km figure divides by: ``route_length_m`` on a user's network, else
    ``segment_distance_m``."""
    return "route_length_m" if "route_length_m" in veh else "segment_distance_m"


def fuel_per_vehicle_g(veh: pd.DataFrame) -> float | None:
    """Fuel per finished vehicle [g]."""
    return mean_over_finished(veh, "fuel_sumo_g")


def fuel_per_km_g(veh: pd.DataFrame) -> float | None:
    """Fuel per km over the finished vehicles' km [g/km] (None without a finished vehicle or distance)."""
    done = finished(veh)
    col = distance_column(done)
    if col not in done:
        return None
    km = float(done[col].sum()) / 1000.0
    return float(done["fuel_sumo_g"].sum() / km) if km > 0 else None
