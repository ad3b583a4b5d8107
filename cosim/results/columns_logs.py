"""The one table of output columns, part 2: the logs of a run folder (``steps.parquet``, ``crossings.csv``,
``signals.csv``, ``spat.parquet``), its ``timing.json`` and what the energy stage adds (``energy/energy.csv``,
``energy/steps.parquet``). Part 1 and the rules: :mod:`cosim.results.columns`."""

from __future__ import annotations

from cosim.results.columns import C, Output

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
                      "beside the switch that really happened; cosim.sim.spat)", (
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
    C("solve_ms_p95", "ms", "largest 95th percentile (`mpc`)"),
    C("solves", "-", "solves of the run: vehicle-steps with a solve time (`mpc`; 0 for the others)"),
    C("solve_ms_all_p50", "ms", "median over all solves of the run (`mpc`)"),
    C("solve_ms_all_p95", "ms", "95th percentile over all solves of the run (`mpc`)"),
    C("solve_ms_all_p99", "ms", "99th percentile over all solves of the run (`mpc`)"),
    C("controller_share_of_wall", "-", "`controller_s` / `wall_s`")))

ENERGY = Output("energy", "`energy/energy.csv` (the energy stage, cosim.energy.stage; one row per vehicle and "
                          "strategy: `rl`, `rl_paper`, `mpc_ems`, `dp`, `rule`)", (
    C("vehicle_id", "-", "as in vehicles.csv"),
    C("strategy", "-", "the energy-management strategy"),
    C("fuel_g", "g", "HEV fuel over the measured segment, engine starts included"),
    C("soc_final", "-", "battery state of charge at the end (0-1)"),
    C("fuel_corrected_g", "g", "fuel corrected to the initial SOC with the DP's marginal cost `lambda_g_per_soc`"),
    C("compute_s", "s", "the strategy's own computation time (its share of learning plus its rollout)"),
    C("fuel_corrected_fixed_g", "g", "the same with a fixed engine-battery efficiency"),
    C("lambda_g_per_soc", "g", "marginal fuel of charge, per unit SOC (from the DP)"),
    C("implied_efficiency", "-", "the efficiency that `lambda_g_per_soc` implies"),
    C("soc_lowest", "-", "lowest SOC reached"),
    C("soc_highest", "-", "highest SOC reached"),
    C("infeasible_steps", "-", "steps where the power demand could not be met"),
    C("steps", "-", "steps of the trace"),
    C("engine_on_frac", "-", "share of steps with the engine on"),
    C("running_fuel_g", "g", "fuel of the running engine"),
    C("start_fuel_g", "g", "fuel of engine starts"),
    C("engine_starts", "-", "engine starts"),
    C("distance_km", "km", "distance of the trace"),
    C("engine_starts_per_km", "1/km", "`engine_starts` / `distance_km`"),
    C("engine_efficiency", "-", "engine work / fuel energy while on"),
    C("battery_out_kj", "kJ", "battery discharge"),
    C("battery_in_kj", "kJ", "battery charge"),
    C("brake_kj", "kJ", "friction-brake energy"),
    C("gap_to_dp_pct", "%", "`fuel_corrected_g` over the DP's, minus 1, in per cent"),
    C("dp_bound_ok", "-", "the DP is not beaten (true unless there is a bug)")))

ENERGY_STEPS = Output("energy_steps", "`energy/steps.parquet` (one row per vehicle, strategy and step; "
                                      "cosim.energy.rollout)", (
    C("time_s", "s", "as in steps.parquet"),
    C("vehicle_id", "-", "as in vehicles.csv"),
    C("strategy", "-", "as in energy.csv"),
    C("soc", "-", "battery state of charge at the start of the step (0-1)"),
    C("p_dem_w", "W", "eq. 11 power demand at the wheels"),
    C("p_en_w", "W", "engine power"),
    C("p_b_w", "W", "battery power (positive: discharge)"),
    C("throttle", "-", "the action: engine torque over its maximum at that speed (0: engine off, declutched)"),
    C("engine_speed_radps", "rad/s", "engine speed"),
    C("engine_torque_nm", "N m", "engine torque"),
    C("motor_speed_radps", "rad/s", "motor speed"),
    C("motor_torque_nm", "N m", "motor torque (negative: regenerating)"),
    C("fuel_rate_gps", "g/s", "engine fuel rate"),
    C("brake_w", "W", "friction-brake power"),
    C("battery_current_a", "A", "battery current"),
    C("gear", "-", "gear (1 = first)"),
    C("engine_on", "-", "the engine runs"),
    C("engine_start", "-", "the engine starts in this step")))
