"""The one table of output columns, part 2: the logs of a run folder (``steps.parquet``, ``crossings.csv``,
``signals.csv``, ``spat.parquet``) and its ``timing.json``. Part 1 and the rules: :mod:`cosim.columns`."""

from __future__ import annotations

from cosim.columns import C, Output

STEPS = Output("steps", "`steps.parquet` (one row per vehicle and step)", (
    C("time_s", "s", "SUMO label time of the row"),
    C("vehicle_id", "-", "as in vehicles.csv"),
    C("index", "-", "as in vehicles.csv"),
    C("x_m", "m", "front bumper: distance from x = 0 (geometric x on the corridor, along the route on a user's "
                  "network)"),
    C("speed_mps", "m/s", "speed at the label time"),
    C("accel_mps2", "m/s²", "(v - v_previous) / step"),
    C("command_mps", "m/s", "commanded speed (empty for SUMO-driven vehicles)"),
    C("gap_m", "m", "bumper-to-bumper gap to the leader (empty: no leader)"),
    C("leader_id", "-", "the leader's id (empty: none)"),
    C("tls_id", "-", "next light"),
    C("signal_state", "-", "its state for the vehicle's link, simplified to `r`, `y` or `g`"),
    C("signal_distance_m", "m", "distance to its stop line"),
    C("fuel_sumo_mg", "mg", "SUMO HBEFA4 fuel of the step"),
    C("target_speed_mps", "m/s", "eq. 3 target speed (empty for SUMO-driven vehicles)"),
    C("window_lo_mps", "m/s", "eqs. 4-6 speed window, lower end"),
    C("window_hi_mps", "m/s", "eqs. 4-6 speed window, upper end"),
    C("solve_ms", "ms", "MPC solve wall time of the step (the only wall-clock column)"),
    C("solve_status", "-", "MPC solver status"),
    C("solve_iterations", "-", "MPC solver iterations"),
    C("fallback", "-", "the fallback used when a solve failed (empty: none)"),
    C("overridden", "-", "SUMO changed the commanded speed"),
    C("route_m", "m", "front bumper's distance along the vehicle's route"),
    C("connected", "-", "as in vehicles.csv"),
    C("power_demand_w", "W", "eq. 11 power demand"),
    C("in_segment", "-", "0 <= x <= segment_end_m (always true on a user's network)")))

CROSSINGS = Output("crossings", "`crossings.csv` (one row per stop-line crossing)", (
    C("time_s", "s", "label time of the step in which the front bumper crossed the line"),
    C("vehicle_id", "-", "as in vehicles.csv"),
    C("tls_id", "-", "the light"),
    C("link_index", "-", "the vehicle's own link of that light"),
    C("state", "-", "SUMO's state character of that link: `r`/`u` red, `y`/`Y` yellow, `G`/`g`/`s` green, `o`/`O` "
                    "off"),
    C("connected", "-", "as in vehicles.csv")))

SIGNALS = Output("signals", "`signals.csv` (every change of a light's state string)", (
    C("time_s", "s", "label time of the change"),
    C("tls_id", "-", "the light"),
    C("state", "-", "one character per link, SUMO's order")))

SPAT = Output("spat", "`spat.parquet` (actuated lights with `spat.log`: every forecast of an actuated phase "
                      "beside the switch that really happened; cosim.spat)", (
    C("time_s", "s", "when the forecast was made"),
    C("tls_id", "-", "the light"),
    C("phase", "-", "the running phase's index in the program"),
    C("actuated", "-", "the phase is actuated (maxDur > minDur)"),
    C("spent_s", "s", "time spent in the phase"),
    C("min_end_s", "s", "earliest end (J2735 minEndTime: SUMO's getNextSwitch), absolute"),
    C("max_end_s", "s", "latest end (phase start + maxDur), absolute"),
    C("likely_end_s", "s", "the forecast's likely end (J2735 likelyTime), absolute"),
    C("next_switch_s", "s", "SUMO's getNextSwitch at that time, absolute"),
    C("confidence", "-", "the likely end's confidence in [0, 1] (statistical forecast; empty while none is "
                         "learned)"),
    C("forecast", "-", "`spat.forecast`: `program`, `min_end` or `statistical`"),
    C("actual_end_s", "s", "when the phase really ended, absolute (empty: after the run)"),
    C("raw_end_s", "s", "the statistical forecast before its learned correction"),
    C("radar_vehicles", "-", "radar targets on the approach beyond its loops"),
    C("radar_far_share", "-", "the farthest one's distance as a share of the radar's range")))

TIMING = Output("timing", "`timing.json` (wall clock: the only file that differs between two runs of one seed)", (
    C("wall_s", "s", "the whole run: build, loop, metrics, writing"),
    C("loop_s", "s", "the co-simulation loop"),
    C("controller_s", "s", "time inside the controllers' `make_steps`"),
    C("created", "-", "local time the run finished"),
    C("solver_per_vehicle", "ms", "per vehicle id: `solve_ms_p50`, `solve_ms_p95`, the median and 95th percentile "
                                  "of its MPC solve time"),
    C("solve_ms_p50", "ms", "median of the vehicles' medians (`mpc`)"),
    C("solve_ms_p95", "ms", "largest 95th percentile (`mpc`)")))
