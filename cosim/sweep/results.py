"""Per-point metrics rows and the sweep's tidy table (one row per point).

A point's row (``OUT/points/<id>.json``) holds its identity (point id, controller, seed, every swept
key), its status and error text, and the run's metrics. The metrics are platoon means over vehicles
(from the run's ``vehicles.csv`` / ``summary.json``) unless named ``total_`` (sums), ``min_``/``max_``
(extremes over the platoon) or ``lb_`` (the front vehicle's lower bound, cosim.results.bound):

- ``mean_travel_time_s`` / ``mean_exit_time_s`` / ``max_exit_time_s`` [s] (means over the vehicles that
  finished; ``unfinished_vehicles`` counts the others); ``lb_travel_time_s``, ``lb_exit_time_s`` [s]
  (the front vehicle's scenario-level bound) and ``mean_travel_time_lb_s`` (mean of every vehicle's own
  bound); ``mean_excess_travel_time_s`` = mean travel time - mean own bound [s];
  ``mean_platoon_travel_time_lb_s`` (mean platoon-aware bound, cosim.results.bound.platoon_exit_times_lb) and
  ``total_platoon_bound_violations`` (lines crossed before it: always 0);
  ``vehicles_beating_bound``: vehicles whose exit is earlier than their own bound, or that crossed a
  line before their platoon-aware bound (always 0 unless a bound or the simulation is wrong;
  `cosim sweep` reports such points);
- ``mean_fuel_sumo_g`` (HBEFA4 fuel inside the measured segment), ``mean_fuel_trip_g`` (whole trip) [g],
  both per finished vehicle;
- ``mean_stops``, ``total_stops``, ``mean_stopped_time_s`` [s];
- ``min_gap_m`` [m], ``min_time_gap_s`` [s], ``mean_vehicle_max_decel_mps2`` [m/s^2] (mean of each
  vehicle's own largest deceleration);
- ``total_red_light_violations``, ``total_collisions``, ``total_overrides``, ``completed_vehicles``;
- ``total_solver_failures``, ``solve_ms_p50``, ``solve_ms_p95`` [ms] (NaN for controllers without a solver;
  the times come from the run's timing.json);
- ``steps``, ``wall_s`` (the run, or a failed run up to its failure, [s]) and ``worker_s`` (the run plus the worker's bookkeeping, [s]);
- mixed traffic, per class (``connected``, ``human_behind_connected``, ``human``) and over the ``network``
  (:mod:`cosim.results.classes`): ``<class>_vehicles``, ``_mean_travel_time_s``, ``_mean_delay_s`` [s],
  ``_stops_per_vehicle``, ``_hard_brakings_per_vehicle``, ``_fuel_per_vehicle_g`` [g],
  ``_fuel_per_km_g`` [g/km], ``_red_light_violations``, ``_collisions`` (NaN where a class has
  no vehicle).

Every column, with its unit and meaning: :data:`cosim.results.columns_tables.SWEEP` (docs/outputs.md).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from cosim.atomic import write_file, write_json
from cosim.results.columns_tables import (SWEEP_CLASS_COLUMNS, SWEEP_CLASS_FIGURES, SWEEP_CLASS_GROUPS, SWEEP_METRICS,
                                  SWEEP_SUMMARY_KEYS, SWEEP_TIMING_KEYS)

# the metric lists come from the table of output columns (cosim.results.columns_tables: names, units, meanings)
SUMMARY_KEYS = SWEEP_SUMMARY_KEYS
TIMING_KEYS = SWEEP_TIMING_KEYS
# Mixed traffic (cosim.results.classes): per class and over the network, "<class>_<metric>", from summary.json
CLASS_GROUPS = SWEEP_CLASS_GROUPS
CLASS_METRICS = SWEEP_CLASS_FIGURES
CLASS_COLUMNS = SWEEP_CLASS_COLUMNS
METRIC_COLUMNS = SWEEP_METRICS
ID_COLUMNS = ("point_id", "index", "status", "controller", "controller_name", "glosa_range_m", "seed")
TAIL_COLUMNS = ("error", "scenario_digest", "code_hash", "host", "pid", "started", "finished", "reused_run")


def _num(x: Any) -> float:
    try:
        return float(x)
    except (TypeError, ValueError):
        return math.nan


def metrics_from_run(summ: dict, veh, timing: dict | None = None) -> dict[str, float]:
    """The metrics of one run from its summary dict, vehicles DataFrame and timing.json (see the module doc)."""
    from cosim.results.fleet import mean_over_finished
    from cosim.results.metrics import bound_violations

    out = {k: _num(summ.get(k)) for k in SUMMARY_KEYS}
    out.update({k: _num((timing or {}).get(k)) for k in TIMING_KEYS})
    lb = summ.get("lower_bound", {})
    out["lb_travel_time_s"] = _num(lb.get("front_travel_time_lb_s"))
    out["lb_exit_time_s"] = _num(lb.get("front_exit_time_lb_s"))
    per_lb = veh["travel_time_lb_s"] if "travel_time_lb_s" in veh else None
    out["mean_travel_time_lb_s"] = float(per_lb.mean()) if per_lb is not None else math.nan
    out["mean_excess_travel_time_s"] = out["mean_travel_time_s"] - out["mean_travel_time_lb_s"]
    out["mean_platoon_travel_time_lb_s"] = (float(veh["platoon_travel_time_lb_s"].mean())
                                            if "platoon_travel_time_lb_s" in veh else math.nan)
    out["mean_fuel_trip_g"] = _num(mean_over_finished(veh, "fuel_trip_g")) if "fuel_trip_g" in veh else math.nan
    out["vehicles"] = float(len(veh))
    out["vehicles_beating_bound"] = float(len(bound_violations(veh))) if "exit_time_lb_s" in veh else math.nan
    groups = dict(summ.get("classes") or {})
    if isinstance(summ.get("network"), dict):
        groups["network"] = summ["network"]
    for g in CLASS_GROUPS:
        fig = groups.get(g, {})
        for m in CLASS_METRICS:
            out[f"{g}_{m}"] = _num(fig.get(m))
    return out


def write_report_csv(out_dir: Path, name: str, table, float_format: str = "%.6g") -> list[Path]:
    """``OUT/report/<name>`` from a DataFrame, atomically; [] (nothing written) when it is None or empty."""
    if table is None or table.empty:
        return []
    path = Path(out_dir) / "report" / name
    path.parent.mkdir(parents=True, exist_ok=True)
    write_file(path, lambda p: table.to_csv(p, index=False, float_format=float_format))
    return [path]


def write_json_atomic(path: Path, data: dict) -> None:
    """A sweep's JSON file (``sweep.json``, a point file): one-space indent, flushed to disk, atomic."""
    write_json(path, data, fsync=True, indent=1, default=str)


def read_point(path: Path) -> dict | None:
    """A point file's row, or None if it is missing or unreadable."""
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def build_table(spec, out_dir: Path):
    """The tidy table of ``spec``'s points as found in ``out_dir/points`` (missing points: status 'missing')."""
    import pandas as pd

    rows = []
    for p in spec.points:
        row = read_point(out_dir / "points" / f"{p.point_id}.json")
        if row is None:
            row = {"point_id": p.point_id, "status": "missing", "values": dict(p.values)}
        flat = {c: row.get(c) for c in ID_COLUMNS}
        flat.update(point_id=p.point_id, index=p.index, controller=p.controller.label,
                    controller_name=p.controller.name, seed=p.seed,
                    glosa_range_m=p.controller.options(p.scenario).get("range_m", math.nan),
                    status=row.get("status", "missing"))
        flat.update(dict(p.values))
        flat.update({c: _num(row.get(c)) for c in METRIC_COLUMNS})
        flat.update({c: row.get(c, "") for c in TAIL_COLUMNS})
        flat["scenario_digest"] = p.scenario.digest()
        rows.append(flat)
    cols = list(ID_COLUMNS) + list(spec.swept_keys) + list(METRIC_COLUMNS) + list(TAIL_COLUMNS)
    df = pd.DataFrame(rows, columns=cols)
    df["error"] = df["error"].fillna("").astype(str)
    for c in ("code_hash", "host"):
        df[c] = df[c].fillna("").astype(str)
    for c in ("pid", "started", "finished"):
        df[c] = pd.to_numeric(df[c], errors="coerce")
    df["reused_run"] = df["reused_run"].map(lambda v: bool(v) if isinstance(v, bool) else False)
    return df


def write_table(df, out_dir: Path) -> tuple[Path, Path]:
    """``out_dir/results.parquet`` and ``results.csv``, each written atomically."""
    out_dir = Path(out_dir)
    pq, csv = out_dir / "results.parquet", out_dir / "results.csv"
    write_file(pq, lambda p: df.to_parquet(p, index=False))
    write_file(csv, lambda p: df.to_csv(p, index=False))
    return pq, csv
