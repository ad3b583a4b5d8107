"""The one table of output columns: every column and key that cosim writes, with its unit and meaning.

Each output (a file, or one part of ``summary.json``) is one :class:`Output`, a tuple of
:class:`Column` rows (name, unit, meaning, and where a table shows it, its heading and number format).
The producers check what they write against it (:func:`check`: an undocumented column fails the run
loudly), ``cosim compare``, the class tables, the report and the sweep read their headings from it,
and ``docs/outputs.md`` is generated from it (:mod:`cosim.results.columns_doc`; ``tests/test_columns.py``
checks that the doc is current and that real runs produce exactly the columns listed).

Two rules hold for every aggregate (:mod:`cosim.results.fleet` computes the fuel figures):

- a mean "per vehicle" is over the vehicles that finished (reached the end of the measured segment;
  on a user's network, arrived), a count (violations, collisions, overrides, stops) is summed over all;
- a figure "per km" is the finished vehicles' fuel over the finished vehicles' distance [g/km].

Units are in the names (``_s`` s, ``_m`` m, ``_mps`` m/s, ``_mps2`` m/s², ``_g`` g, ``_mg`` mg,
``_w`` W, ``_ms`` ms, ``_vph`` veh/h).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Column:
    """One column of an output file (or one key of a JSON file)."""

    name: str          # as written (nested JSON keys dotted: ``lower_bound.front_exit_time_lb_s``)
    unit: str          # "s", "m/s", "g/km", ...; "-" for none
    meaning: str       # one sentence: what it is, over which vehicles
    label: str = ""    # heading where a table shows it, with its unit (e.g. "fuel per finished vehicle [g]")
    fmt: str = "{}"    # how a table formats it


@dataclass(frozen=True)
class Output:
    """One output: a file or one part of a JSON file."""

    key: str
    title: str
    columns: tuple[Column, ...]

    def names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.columns)

    def column(self, name: str) -> Column:
        for c in self.columns:
            if c.name == name:
                return c
        raise KeyError(f"{name!r} is not a column of {self.title} (cosim/results/columns.py)")


C = Column
FINISHED = "over the vehicles that finished"
MAX_DECEL = C("max_decel_mps2", "m/s²", "largest deceleration inside the measured segment", "max decel [m/s²]",
              "{:.2f}")
FUEL = C("fuel_sumo_g", "g", "SUMO HBEFA4 fuel inside the measured segment", "fuel HBEFA4 [g]", "{:.1f}")
IDENTITY = (C("vehicle_id", "-", "`v0` (front), `v1`, ... on the corridor; SUMO's id on a user's network"),
            C("connected", "-", "whether cosim equips the vehicle (commands it under ccc/mpc, advises it under glosa)"),
            C("class", "-", "`connected`, `human_behind_connected` (its leader when it entered was connected) or "
                            "`human` (cosim.results.classes)"),
            C("controller", "-", "`sumo`, `glosa`, `ccc`, `mpc`"),
            C("index", "-", "insertion order, 0 = the front of the platoon"))
SAFETY = (C("stops", "-", "times the speed fell below 0.1 m/s after having been above it (SUMO's halting "
                          "threshold)", "stops", "{:.2f}"),
          C("stopped_time_s", "s", "time spent below 0.1 m/s", "stopped [s]", "{:.1f}"),
          C("red_light_violations", "-", "stop lines crossed while the vehicle's own link was red (`r`) or "
                                         "red-yellow (`u`), from crossings.csv", "red viol.", "{:.0f}"),
          C("collisions", "-", "SUMO collision events involving the vehicle, plus rows with a negative gap",
            "coll.", "{:.0f}"))
TAIL = (C("overrides", "-", "steps in which SUMO changed a commanded speed by more than 0.01 m/s", "overrides",
          "{:.0f}"),
        C("solver_failures", "-", "(`mpc` only) solves that failed and fell back to the shifted plan or a brake"),
        C("hard_brakings", "-", "braking episodes above 4.5 m/s² inside the measured segment (consecutive steps "
                                "count once)"),
        C("segment_distance_m", "m", "distance between the first and the last logged position inside the measured "
                                     "segment (the corridor's per-km figures divide by it)"))
MIN_GAP = C("min_gap_m", "m", "smallest bumper-to-bumper gap to the leader (empty: no leader)", "min gap [m]",
            "{:.2f}")

VEHICLES = Output("vehicles", "`vehicles.csv` on the corridor (one row per vehicle)", IDENTITY[:3] + (
    IDENTITY[3], IDENTITY[4],
    C("travel_time_s", "s", "front bumper from x = 0 to `segment_end_m` (crossings interpolated linearly between "
                            "steps; empty: did not finish)", "travel [s]", "{:.1f}"),
    C("travel_time_lb_s", "s", "the vehicle's own travel-time lower bound: `exit_time_lb_s - entry_time_s`",
      "own bound [s]", "{:.1f}"),
    C("platoon_travel_time_lb_s", "s", "the platoon-aware bound as a travel time: `platoon_exit_time_lb_s - "
                                       "entry_time_s`"),
    C("entry_time_s", "s", "when the front bumper crosses x = 0"),
    C("entry_speed_mps", "m/s", "speed during the step in which it crosses x = 0"),
    C("exit_time_s", "s", "when the front bumper crosses `segment_end_m` (empty: did not finish)", "exit [s]",
      "{:.1f}"),
    C("exit_time_lb_s", "s", "its own earliest possible exit from its own entry time and speed, the lights' "
                             "not-red windows, v_max and a_max (`cosim.results.bound.own_exit_time_lb`): no vehicle under "
                             "any controller can beat it"),
    C("platoon_exit_time_lb_s", "s", "the platoon-aware bound: the own bound, and at every stop line and the "
                                     "segment end no earlier than the vehicle ahead in the platoon plus the least "
                                     "crossing headway h_min of the gap rule S0 + t_hw v "
                                     "(`cosim.results.bound.platoon_exit_times_lb`; 1.05 s on corridor8), and at the line "
                                     "after a light no earlier than SUMO's red-light rule lets a vehicle that waited "
                                     "there launch (`cosim.results.bound.launch_time_s`; why both hold for every "
                                     "controller: `cosim/results/bound.py`); a vehicle of a demand flow keeps its own "
                                     "bound"),
    C("platoon_start_exit_time_lb_s", "s", "the same chain from each platoon vehicle's state at t = 0 (in the "
                                           "lead-in) instead of its entry (empty outside the platoon)"),
    *SAFETY,
    C("platoon_bound_violations", "-", "lines (stop lines, segment end) crossed before the platoon-aware bound: "
                                       "always 0 in a correct run"),
    MIN_GAP,
    C("min_time_gap_s", "s", "smallest gap / speed over rows with speed > 1 m/s"),
    C("min_time_gap_settled_s", "s", "the same from t = 10 s on, after the random start gaps are recovered"),
    MAX_DECEL,
    C("max_decel_trip_mps2", "m/s²", "largest deceleration over the whole trip, including the insertion transient "
                                     "before x = 0 (SUMO corrects the random start gaps there, often at 4.5 m/s²)"),
    C("max_accel_mps2", "m/s²", "largest acceleration over the trip"),
    FUEL,
    C("fuel_trip_g", "g", "SUMO HBEFA4 fuel over the whole trip"),
    *TAIL))

VEHICLES_NETWORK = Output("vehicles_network", "`vehicles.csv` on a user's network (the whole trip is the "
                                              "measured segment)", IDENTITY + (
    C("finished", "-", "the trip ended inside the run (it has a tripinfo entry)"),
    C("entry_time_s", "s", "departure (tripinfo `depart`; first logged row if it did not finish)"),
    C("exit_time_s", "s", "arrival (tripinfo `arrival`; empty: did not finish)", "exit [s]", "{:.1f}"),
    C("travel_time_s", "s", "tripinfo `duration` (empty: did not finish)", "travel [s]", "{:.1f}"),
    C("route_length_m", "m", "tripinfo `routeLength`, the distance driven (the network's per-km figures divide "
                             "by it)"),
    C("time_loss_s", "s", "tripinfo `timeLoss`: time lost against driving at the allowed speed"),
    *SAFETY[:2],
    C("sumo_waiting_count", "-", "tripinfo `waitingCount`"),
    *SAFETY[2:], MIN_GAP,
    C("max_decel_mps2", "m/s²", "largest deceleration over the trip", "max decel [m/s²]", "{:.2f}"),
    C("max_accel_mps2", "m/s²", "largest acceleration over the trip"),
    C("fuel_sumo_g", "g", "SUMO HBEFA4 fuel over every logged row of the trip", "fuel HBEFA4 [g]", "{:.1f}"),
    C("fuel_per_km_g", "g/km", "`fuel_sumo_g` over `route_length_m` (empty: did not finish)"),
    *TAIL))

MEAN_FIGURES = (
    C("mean_travel_time_s", "s", f"mean travel time {FINISHED}"),
    C("mean_fuel_sumo_g", "g", f"mean `fuel_sumo_g` {FINISHED}: the fuel per finished vehicle"))
TOTALS = tuple(C(f"total_{n}", "-", f"sum of `{n}` over every vehicle")
               for n in ("stops", "red_light_violations", "collisions", "overrides"))
RUN_TAIL = (C("controller_options", "-", "e.g. `range_m` [m] of GLOSA, `speed_mode` of `mpc`"),
            C("steps", "-", "simulation steps run"),
            C("teleports", "-", "SUMO teleports during the run"),
            C("stop_link_handovers", "-", "times SUMO took a connected vehicle over a light showing `s` "
                                          "(stop, then go when clear), driving it while it showed `s` (cosim.sim.handover)"),
            C("lane_change_handovers", "-", "times SUMO drove a connected vehicle because its lane did not lead on along "
                                            "its route, until it did (a strategic lane change; cosim.sim.handover)"),
            C("yield_handovers", "-", "times SUMO drove a connected vehicle on a minor link (its junction model decides "
                                      "when it may go: a permissive left turn, a yield road), until it left the junction "
                                      "(cosim.sim.handover)"),
            C("cooperation_handovers", "-", "times SUMO drove a connected vehicle that blocked a vehicle signalling into its "
                                            "lane because its own lane did not lead on, until that one was in "
                                            "(cosim.sim.handover_coop)"),
            C("stop_windows", "-", "observations of connected vehicles in which the first light ahead whose link shows "
                                   "`s` had its windows opened on the `s` runs (a right turn on red as a green of low "
                                   "capacity; 0 where no static program shows `s`; cosim.sim.stop_window)"),
            C("classes", "-", "per vehicle class: the class figures below"),
            C("network", "-", "over every vehicle: the class figures below (on a user's network it replaces the "
                              "`\"external\"` marker)"),
            C("warnings", "-", "one line each: what the run warned about (e.g. unfinished vehicles)"))
HEAD = (C("scenario", "-", "the scenario's name"), C("controller", "-", "the controller that ran"),
        C("seed", "-", "the one seed of the run"), C("vehicles", "-", "rows of vehicles.csv"))
DONE = (C("completed_vehicles", "-", "vehicles that finished within the run (`sim.duration_s`, or `sim.end_s` on "
                                     "a user's network)"),
        C("unfinished_vehicles", "-", "vehicles still on their way when the run ended (cosim warns in one line)"))
PLATOON = "lower_bound.platoon."

SUMMARY = Output("summary", "`summary.json` on the corridor", HEAD + (
    C("lower_bound.front_exit_time_lb_s", "s", "scenario-level bound: the front vehicle's earliest exit from its "
                                               "state at x = 0, in continuous time over the green windows (435.0 s "
                                               "on corridor8)"),
    C("lower_bound.front_travel_time_lb_s", "s", "the same as a travel time (followers enter later and faster, so "
                                                 "theirs may be below it; each vehicle's own is `travel_time_lb_s`)"),
    C("lower_bound.mean_travel_time_lb_s", "s", "mean of every vehicle's own travel-time bound"),
    C("lower_bound.per_vehicle", "s", "`vehicle_id`, `exit_time_lb_s`, `travel_time_lb_s` of each vehicle"),
    C("lower_bound.vehicles_beating_their_bound", "-", "vehicles that exit before their own bound or cross a line "
                                                       "before their platoon-aware bound: always 0 (else `cosim run` "
                                                       "exits 1 and names them)"),
    C(PLATOON + "headway_s", "s", "h_min, the least crossing headway of the gap rule"),
    C(PLATOON + "vehicles", "-", "vehicles of the generated platoon"),
    C(PLATOON + "last_vehicle_id", "-", "the platoon's last vehicle"),
    C(PLATOON + "last_exit_time_lb_s", "s", "its platoon-aware exit bound"),
    C(PLATOON + "last_travel_time_lb_s", "s", "the same as a travel time"),
    C(PLATOON + "mean_travel_time_lb_s", "s", "mean platoon-aware travel-time bound"),
    C(PLATOON + "mean_excess_travel_time_s", "s", f"mean travel time over the platoon-aware bound, {FINISHED}"),
    C(PLATOON + "max_excess_travel_time_s", "s", f"largest travel time over the platoon-aware bound, {FINISHED}"),
    C(PLATOON + "last_start_exit_time_lb_s", "s", "the last vehicle's bound chained from t = 0"),
    C(PLATOON + "mean_start_exit_time_lb_s", "s", "mean bound chained from t = 0"),
    C(PLATOON + "platoon_bound_violations", "-", "lines crossed before the platoon-aware bound: always 0"),
    MEAN_FIGURES[0],
    C("mean_exit_time_s", "s", f"mean exit time {FINISHED}"),
    MEAN_FIGURES[1],
    C("mean_stops", "-", f"mean `stops` {FINISHED}"),
    C("mean_stopped_time_s", "s", f"mean `stopped_time_s` {FINISHED}"),
    C("mean_vehicle_max_decel_mps2", "m/s²", f"mean of each vehicle's own `max_decel_mps2` {FINISHED} (not the "
                                             "fleet's largest)"),
    C("max_exit_time_s", "s", "last exit (`null` unless every vehicle finished)"),
    *TOTALS[:1], *TOTALS[1:],
    C("total_platoon_bound_violations", "-", "sum of `platoon_bound_violations`: always 0"),
    C("min_gap_m", "m", "smallest `min_gap_m` of any vehicle"),
    C("min_time_gap_s", "s", "smallest `min_time_gap_s` of any vehicle"),
    C("min_time_gap_settled_s", "s", "smallest `min_time_gap_settled_s` of any vehicle"),
    *DONE,
    C("total_solver_failures", "-", "sum of `solver_failures` (`mpc` only)"),
    *RUN_TAIL))

_TAIL = {c.name: c for c in RUN_TAIL}
SUMMARY_NETWORK = Output("summary_network", "`summary.json` on a user's network", HEAD[:3] + (_TAIL["network"],) + (
    HEAD[3], *DONE, MEAN_FIGURES[0],
    C("mean_time_loss_s", "s", f"mean `time_loss_s` {FINISHED}"),
    MEAN_FIGURES[1],
    C("fuel_per_km_g", "g/km", "the finished vehicles' `fuel_sumo_g` over their `route_length_m`: fuel per km "
                               "over the finished vehicles' km"),
    C("mean_stops", "-", "mean `stops` over every vehicle"),
    C("fleet_max_decel_mps2", "m/s²", "the largest `max_decel_mps2` of any vehicle (not a mean)"),
    *TOTALS,
    C("total_solver_failures", "-", "sum of `solver_failures` (`mpc` only)"),
    *(c for c in RUN_TAIL if c.name not in ("network",))))

CLASS_FIGURES = Output("class_figures", "`summary.json` → `classes.<class>` and `network` (one vehicle class, or "
                                        "every vehicle; cosim.results.classes)", (
    C("vehicles", "-", "vehicles of the class", "vehicles", "{:.0f}"),
    C("completed_vehicles", "-", "of which finished"),
    C("mean_travel_time_s", "s", f"mean travel time {FINISHED}", "travel [s]", "{:.1f}"),
    C("mean_delay_s", "s", f"mean travel time minus the vehicle's own bound (SUMO's time loss on a user's network) "
                           f"{FINISHED}", "delay [s]", "{:.1f}"),
    C("stops_per_vehicle", "-", "mean `stops` over every vehicle of the class", "stops/veh", "{:.2f}"),
    C("hard_brakings_per_vehicle", "-", "mean `hard_brakings` over every vehicle of the class", "hard brakes/veh",
      "{:.2f}"),
    C("fuel_per_vehicle_g", "g", f"mean `fuel_sumo_g` {FINISHED} (the summary's `mean_fuel_sumo_g`)",
      "fuel HBEFA4 per finished vehicle [g]", "{:.1f}"),
    C("fuel_per_km_g", "g/km", "the finished vehicles' `fuel_sumo_g` over their distance (`route_length_m` on a "
                               "user's network, `segment_distance_m` on the corridor)",
      "fuel HBEFA4 per km, finished vehicles [g/km]", "{:.1f}"),
    C("red_light_violations", "-", "summed over every vehicle of the class", "red viol.", "{:.0f}"),
    C("collisions", "-", "summed over every vehicle of the class", "coll.", "{:.0f}"),
    C("throughput_last_light_vph", "veh/h", "(`network` on the corridor only) crossings of the last light over "
                                            "the span between its first and last crossing")))


def flat_keys(obj: dict, prefix: str = "",
              nested: tuple[str, ...] = ("lower_bound", "lower_bound.platoon")) -> list[str]:
    """The keys of a summary dict, the dicts named in ``nested`` flattened with dots (``lower_bound.platoon.
    headway_s``); other dicts and lists (``classes``, ``per_vehicle``) are one key each."""
    out = []
    for k, v in obj.items():
        name = f"{prefix}{k}"
        if isinstance(v, dict) and name in nested:
            out += flat_keys(v, f"{name}.", nested)
        else:
            out.append(name)
    return out


def undocumented(output: Output, names) -> list[str]:
    """The names (columns of a DataFrame, or keys of a dict, flattened) that ``output`` does not list."""
    names = flat_keys(names) if isinstance(names, dict) else [str(n) for n in names]
    known = set(output.names())
    return [n for n in names if n not in known]


def check(output: Output, names) -> None:
    """Raise ValueError naming every column or key that the table does not document (a producer calls
    this on what it is about to write, so that a new column cannot go out undocumented)."""
    missing = undocumented(output, names)
    if missing:
        raise ValueError(f"{output.title}: {', '.join(missing)} not in the table of output columns "
                         f"(add a row to cosim/columns*.py and run `python -m cosim.results.columns_doc`)")
