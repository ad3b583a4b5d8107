"""The one table of output columns, part 3: the tables across runs, ``cosim compare`` (and a scenario's
``runs.csv`` / ``summary.csv``) and the sweep's ``results.parquet`` / ``results.csv``. Part 1 and the
rules: :mod:`cosim.results.columns`. The sweep's metric lists (:mod:`cosim.sweep.results`) are read from here."""

from __future__ import annotations

from dataclasses import replace

from cosim.results.columns import CLASS_FIGURES, SUMMARY, VEHICLES, C, Output

_FIN = "mean over the paired vehicles (finished in every compared run) of vehicles.csv's"


def _mean_of(name: str, label: str, fmt: str) -> C:
    return C(name, VEHICLES.column(name).unit, f"{_FIN} `{name}`", label, fmt)


def _sum_of(name: str, label: str) -> C:
    return C(name, "-", f"sum over every vehicle of vehicles.csv's `{name}`", label, "{:.0f}")


# what `cosim compare` shows, in its order (cosim.commands.console.compare_table)
COMPARE = Output("compare", "`cosim compare` and a scenario's `runs.csv` (one row per run folder)", (
    C("run", "-", "the run folder"),
    C("controller", "-", "`glosa@Rm` for GLOSA"),
    C("seed", "-", "the run's seed"),
    C("lower_bound_s", "s", "the front vehicle's travel-time bound (`lower_bound.front_travel_time_lb_s`)",
      "front bound [s]", "{:.1f}"),
    _mean_of("travel_time_s", "travel [s]", "{:.1f}"),
    _mean_of("travel_time_lb_s", "own bound [s]", "{:.1f}"),
    _mean_of("exit_time_s", "exit [s]", "{:.1f}"),
    _mean_of("stops", "stops/veh", "{:.2f}"),
    _mean_of("stopped_time_s", "stopped [s]", "{:.1f}"),
    C("fuel_sumo_g", "g", f"{_FIN} `fuel_sumo_g`: the fuel per finished vehicle (the summary's `mean_fuel_sumo_g`)",
      "fuel HBEFA4 per finished vehicle [g]", "{:.1f}"),
    _mean_of("min_gap_m", "min gap [m]", "{:.2f}"),
    C("max_decel_mps2", "m/s²", f"{_FIN} own `max_decel_mps2` (the summary's `mean_vehicle_max_decel_mps2`)",
      "mean max decel [m/s²]", "{:.2f}"),
    _sum_of("red_light_violations", "red viol."),
    _sum_of("collisions", "coll."),
    _sum_of("overrides", "overrides"),
    C("paired_vehicles", "-", "vehicles the means are over: those that finished in every compared run of the same "
                              "scenario and seed (cosim.results.pairing; a run compared with no other: its own finished "
                              "ones)", "paired", "{:.0f}"),
    C("left_out_vehicles", "-", "finished in this run but not in every compared run (not in the means)"),
    C("unfinished_vehicles", "-", "still on their way when this run ended"),
    C("travel_lb_s", "s", "(`runs.csv`) the same as `lower_bound_s`", "front bound [s]", "{:.1f}"),
    C("travel_over_lb", "-", "(`runs.csv`) `travel_time_s` / `travel_lb_s`", "travel/front bound", "{:.3f}"),
    C("run_wall_s", "s", "(`runs.csv`) the run's wall time (timing.json)", "run [s]", "{:.2f}"),
    C("fuel_hev_g", "g", "(`runs.csv`) SOC-corrected HEV fuel of the energy stage's `rl`, mean over the vehicles "
                         "(empty without the energy stage)", "fuel HEV [g]", "{:.1f}"),
    C("seeds", "-", "(`summary.csv`: the runs.csv means over seeds per controller) how many seeds")))

# the columns of vehicles.csv that `cosim compare` averages (the rest of COMPARE is identity or runs.csv)
COMPARE_MEANS = tuple(c for c in COMPARE.columns[4:15])
COMPARE_SUMMED = ("red_light_violations", "collisions", "overrides")

CI95 = "<figure>_ci95"
CLASS_TABLE = Output("class_table", "`classes.csv` (per controller and class) and `runs_classes.csv` (per run and "
                                    "class) of `cosim scenario` on mixed traffic or a user's network, and the class "
                                    "table of `cosim compare` (cosim.results.class_table)", (
    C("controller", "-", "`glosa@Rm` for GLOSA"),
    C("seed", "-", "(`runs_classes.csv`) the run's seed"),
    C("class", "-", "`connected`, `human_behind_connected`, `human` or `network` (every vehicle)"),
    C("runs", "-", "(`classes.csv`) runs (seeds) aggregated"),
    C("vehicles", "-", "paired vehicles of the class: finished with that class in every compared run of the seed "
                       "(`classes.csv`: mean over seeds)"),
    C("left_out_vehicles", "-", "finished with that class in this run but not paired (`classes.csv`: mean over "
                                "seeds)"),
    *(C(c.name, c.unit, "the class figure over the paired vehicles (`classes.csv`: mean over seeds; violations and "
                        "collisions summed)", c.label, c.fmt)
      for c in CLASS_FIGURES.columns if c.name not in ("vehicles", "completed_vehicles", "throughput_last_light_vph")),
    C(CI95, "", "(`classes.csv`) half-width of the 95 % t-interval over seeds of each figure above (NaN with one "
                "seed; 0 for the summed counts)")))

# summary.json keys a sweep row copies, in results.csv's order
SWEEP_SUMMARY_KEYS = ("mean_travel_time_s", "mean_exit_time_s", "max_exit_time_s", "mean_fuel_sumo_g", "mean_stops",
                      "total_stops", "mean_stopped_time_s", "mean_vehicle_max_decel_mps2", "min_gap_m",
                      "min_time_gap_s", "total_red_light_violations", "total_collisions", "total_overrides",
                      "completed_vehicles", "unfinished_vehicles", "total_solver_failures", "steps",
                      "total_platoon_bound_violations")
SWEEP_TIMING_KEYS = ("solve_ms_p50", "solve_ms_p95")
SWEEP_CLASS_GROUPS = ("connected", "human_behind_connected", "human", "network")
SWEEP_CLASS_FIGURES = ("vehicles", "mean_travel_time_s", "mean_delay_s", "stops_per_vehicle",
                       "hard_brakings_per_vehicle", "fuel_per_vehicle_g", "fuel_per_km_g", "red_light_violations",
                       "collisions")
SWEEP_CLASS_COLUMNS = tuple(f"{g}_{m}" for g in SWEEP_CLASS_GROUPS for m in SWEEP_CLASS_FIGURES)
CLASS_PATTERN = "<class>_<figure>"

_ID = (C("point_id", "-", "the point's id (digest of its settings)"),
       C("index", "-", "the point's place in the grid"),
       C("status", "-", "`done`, `failed` or `missing`"),
       C("controller", "-", "label, e.g. `glosa@300`"),
       C("controller_name", "-", "the controller"),
       C("glosa_range_m", "m", "GLOSA's range (empty for other controllers)"),
       C("seed", "-", "the point's seed"),
       C("<swept key>", "-", "one column per swept scenario key, e.g. `mpc.horizon_steps`"))
_DERIVED = (
    C("vehicles_beating_bound", "-", "vehicles whose exit is before their own bound or that crossed a line before "
                                     "their platoon-aware bound: always 0 (`cosim sweep` names such points, exits 1)"),
    C("lb_travel_time_s", "s", "the front vehicle's scenario-level bound (`lower_bound.front_travel_time_lb_s`)"),
    C("lb_exit_time_s", "s", "the same as an exit time"),
    C("mean_travel_time_lb_s", "s", "mean of every vehicle's own travel-time bound"),
    C("mean_platoon_travel_time_lb_s", "s", "mean of every vehicle's platoon-aware travel-time bound"),
    C("mean_excess_travel_time_s", "s", "`mean_travel_time_s` - `mean_travel_time_lb_s`"),
    C("mean_fuel_trip_g", "g", "mean of vehicles.csv's `fuel_trip_g` over every vehicle (HBEFA4 over the trip)"),
    C("vehicles", "-", "rows of vehicles.csv"),
    C("wall_s", "s", "the run's wall time (a failed run: up to its failure)"),
    C("worker_s", "s", "the run plus the worker's bookkeeping"))
_TAIL = (C("error", "-", "one line (failed points)"),
         C("scenario_digest", "-", "digest of the point's scenario"),
         C("code_hash", "-", "the code that ran"),
         C("host", "-", "machine"), C("pid", "-", "worker process"),
         C("started", "s", "epoch time the point started"), C("finished", "s", "epoch time it finished"),
         C("reused_run", "-", "the point reused a complete run folder"))
_TIMING = (C("solve_ms_p50", "ms", "from the run's timing.json"), C("solve_ms_p95", "ms", "from the run's timing.json"))

# axis labels of the sweep report's figures (matplotlib mathtext)
_AXIS = {"mean_travel_time_s": "mean travel time [s]", "mean_exit_time_s": "mean exit time [s]",
         "mean_fuel_sumo_g": "fuel per finished vehicle, HBEFA4 [g]",
         "mean_fuel_trip_g": "trip fuel per finished vehicle, HBEFA4 [g]",
         "mean_stops": "stops per finished vehicle", "total_stops": "stops (every vehicle)", "min_gap_m": "min gap [m]",
         "min_time_gap_s": "min time gap [s]", "mean_excess_travel_time_s": "travel time above bound [s]",
         "mean_stopped_time_s": "stopped time per finished vehicle [s]", "total_solver_failures": "solver failures",
         "wall_s": "wall time per run [s]",
         "mean_vehicle_max_decel_mps2": "mean of each vehicle's max deceleration [m/s$^2$]"}


def _axis(c: C) -> C:
    return replace(c, label=_AXIS[c.name]) if c.name in _AXIS else c


SWEEP = Output("sweep", "`cosim sweep`: `results.parquet` / `results.csv` (one row per point)", _ID + tuple(
    _axis(SUMMARY.column(k)) for k in SWEEP_SUMMARY_KEYS) + _TIMING + tuple(_axis(c) for c in _DERIVED) + (
    C(CLASS_PATTERN, "", "for each class (`connected`, `human_behind_connected`, `human`, `network`) the figures "
                         f"{', '.join(f'`{m}`' for m in SWEEP_CLASS_FIGURES)} of summary.json's class figures "
                         "(empty where a class has no vehicle)"),) + _TAIL)

# every metric a sweep report may plot, in results.csv's order
SWEEP_METRICS = SWEEP_SUMMARY_KEYS + SWEEP_TIMING_KEYS + tuple(c.name for c in _DERIVED) + SWEEP_CLASS_COLUMNS
