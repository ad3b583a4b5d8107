"""The co-simulation loop, as Fig. 1 of the paper: observe -> plan (higher level) -> apply -> step -> log.

One code path for every network: each commanded vehicle's observation is built from its own route
(lights ahead from ``getNextTLS``, the leader from ``getLeader``, the lane's speed limit), in the route
frame of :mod:`cosim.sim.v2x`. The generated corridor is one scenario among others.

Controllers see only :class:`~cosim.sim.observation.Observation` objects, through a *fleet* (one per
controller family, :func:`cosim.planner.registry.make_fleet`) that plans every commanded vehicle of a
step in one call. Every row of the log is the state at a label time t plus the command applied during
the step from t to t + dt. Stop-line crossings are detected from the route (a light that was ahead
and no longer is) and logged with the state of the vehicle's own link at the label of the crossing,
so red-light violations are checked on any network and any signal logic.
"""

from __future__ import annotations

import contextlib
import gc
import math
import time
from dataclasses import dataclass, field

import numpy as np

from cosim.settings.config import Scenario
from cosim.interrupts import check as check_interrupt
from cosim.sim.observation import Command, ControllerSpec, Observation, SignalView, frozen_maker
from cosim.sim.plant import OVERRIDE_TOL_MPS, SumoPlant
from cosim.sim.handover_coop import COOPERATE, cooperating, cooperating_blinking
from cosim.sim.loop_handover import SumosTurn
from cosim.sim.loop_fast import NO_CMD as _NO_CMD, Seen, apply_commands, log_rows, observe_commanded, read_all
from cosim.sim.spat_board import SpatBoard
from cosim.sim.stop_window import Traffic
from cosim.sim.v2x import Corridor, RouteFrame, leader_view_route, power_demand_w
from cosim.sim.v2x_info import InfoLayer

LOG_COLUMNS = ("time_s", "vehicle_id", "index", "x_m", "speed_mps", "accel_mps2", "command_mps", "gap_m",
               "leader_id", "tls_id", "signal_state", "signal_distance_m", "fuel_sumo_mg",
               "target_speed_mps", "window_lo_mps", "window_hi_mps", "solve_ms", "solve_status",
               "solve_iterations", "fallback", "overridden", "route_m", "connected")
# state: SUMO's own character for the vehicle's link at the label of the crossing ('r'/'u' = red)
CROSSING_COLUMNS = ("time_s", "vehicle_id", "tls_id", "link_index", "state", "connected")
# Every change of a light's state string (one character per link), from the label it first shows
SIGNAL_COLUMNS = ("time_s", "tls_id", "state")

_new_observation, _new_signal = frozen_maker(Observation), frozen_maker(SignalView)   # observation.frozen_new


@dataclass
class LoopResult:
    rows: list[tuple] = field(default_factory=list)      # one tuple per vehicle and step, LOG_COLUMNS order
    corridor: Corridor | None = None                      # every light's program (stop line by lane end x)
    collisions: list[tuple[float, str, str]] = field(default_factory=list)
    crossings: list[tuple] = field(default_factory=list)  # CROSSING_COLUMNS order
    teleports: list[tuple[float, str]] = field(default_factory=list)
    signals: list[tuple[float, str, str]] = field(default_factory=list)   # SIGNAL_COLUMNS order
    steps: int = 0
    controller_s: float = 0.0       # wall time inside the fleet's make_steps [s]
    spat: list[list] = field(default_factory=list)        # cosim.sim.spat.SPAT_COLUMNS order (issue 12)
    spat_model: dict = field(default_factory=dict)        # the statistical forecast's learned model
    channel: dict = field(default_factory=dict)           # V2X channel counters (cosim.sim.v2x_info)
    stop_link_handovers: list[tuple[float, str, str]] = field(default_factory=list)  # (t, vehicle, light): SUMO drove
    lane_change_handovers: list[tuple[float, str, str]] = field(default_factory=list)  # (t, vehicle, ''): the same
    yield_handovers: list[tuple[float, str, str]] = field(default_factory=list)  # (t, vehicle, lane): the same
    cooperation_handovers: list[tuple[float, str, str]] = field(default_factory=list)  # (t, vehicle, why): the same


def _command_fields(cmd: Command) -> tuple:
    """command_mps, target, window lo/hi, solve_ms, status, iterations, fallback of a command."""
    nan = math.nan
    lo, hi = cmd.window_mps if cmd.window_mps else (nan, nan)
    s = cmd.solve
    return (nan if cmd.speed_mps is None else cmd.speed_mps,
            nan if cmd.target_speed_mps is None else cmd.target_speed_mps, lo, hi,
            s.solve_ms if s else nan, s.status if s else "", s.iterations if s else 0, s.fallback if s else "")


class CoSimLoop(SumosTurn):
    """One run's loop state. ``observe`` -> fleet ``make_steps`` -> ``apply`` -> ``advance``.

    ``connected`` are the vehicles cosim commands (when the family commands speeds) and whose plans
    are shared over V2V; ``order`` numbers vehicles for the log (route-file order), others get -1.
    When SUMO drives a connected vehicle instead is decided by the inherited
    :class:`~cosim.sim.loop_handover.SumosTurn`; the links' green windows come from a
    :class:`~cosim.sim.spat_board.SpatBoard`.

    ``fast_observe`` False: each commanded vehicle through :meth:`_sumos_turn` and :meth:`_observation`
    (the reference of :func:`cosim.sim.loop_fast.observe_commanded`, which fuses them); ``fast_glue``
    False: :meth:`apply` and :meth:`_log` run their own bodies (the reference of
    :func:`cosim.sim.loop_fast.apply_commands` and :func:`~cosim.sim.loop_fast.log_rows`)."""

    fast_observe = True
    fast_glue = True

    def __init__(self, plant: SumoPlant, sc: Scenario, spec: ControllerSpec, fleet, connected: set[str],
                 order: dict[str, int] | None = None, end_s: float | None = None):
        self.plant, self.sc, self.spec, self.fleet = plant, sc, spec, fleet
        self.end_s = sc.sim.duration_s if end_s is None else end_s
        self.connected, self.order = set(connected), dict(order or {})
        self.dt = sc.sim.step_s
        self.res = LoopResult()
        self.spat = SpatBoard(plant)
        self._frames: dict[str, RouteFrame] = {}
        self._prev_speed: dict[str, float] = {}
        self._prev_tls: dict[str, frozenset] = {}
        self._last_cmd: dict[str, float] = {}
        self._plans: dict[str, tuple] = {}
        self._new_plans: dict[str, tuple] = {}
        self._mode: dict[str, int] = {}            # SUMO speed mode set on each commanded vehicle
        self._sumo_drives: dict[str, str] = {}     # vehicle -> why SUMO drives it (handover)
        self._coop: dict[str, str] = {}            # vehicle -> the changer it makes room for (handover_coop)
        self._links: dict[str, tuple] = {}         # vehicle -> plant.next_link at this label
        self._seen: dict[str, Seen] = {}
        self._signal_now: dict[str, str] = {}
        self._ids: list[str] = []
        self._raw_ids: tuple[str, ...] | None = None   # SUMO's id list at the last label, and its sorted copy
        self._sorted_ids: list[str] = []
        self._fields: dict[str, tuple] = {}
        self._log_keys: tuple | None = None         # (id list, its cosim.sim.loop_fast.log_keys)
        self._vtype_rows: dict[str, tuple] = {}     # vType -> cosim.sim.loop_fast.vtype_row
        self._follow_models: dict[str, str] = {}   # vType -> plant.follow_model, once known
        self.t_s = math.nan
        self.info: InfoLayer | None = None      # SPaT forecasts + V2X channel (issue 12), built in start()
        # cross-street vehicles of a generated corridor are SUMO's own business: not read or logged
        self._skip = "xs" if (not sc.network.external and (sc.signals.type == "actuated"
                                                             or sc.demand.cross_flow_vph > 0)) else None

    # ---- Fig. 1 -------------------------------------------------------------------------------
    def start(self) -> None:
        """First SUMO step: inserts the vehicles that depart at t = 0 (their state at label 0)."""
        self.plant.step()
        self.res.corridor = Corridor.from_programs(self.plant.signal_programs(), self.sc.segment_end_m)
        self.info = InfoLayer(self.plant, self.sc)

    @property
    def finished(self) -> bool:
        return self.plant.expected_vehicles() <= 0 or self.plant.time_s > self.end_s + 1e-9

    def observe(self) -> dict[str, Observation]:
        """Read every vehicle; return the observations of the commanded ones (vehicle id -> obs)."""
        plant, t = self.plant, self.plant.time_s
        self.t_s = t
        self.spat.new_step(t)
        self.info.new_step(t)
        for tls_id, state in self.plant.signal_strings().items():
            if self._signal_now.get(tls_id) != state:
                self._signal_now[tls_id] = state
                self.res.signals.append((t, tls_id, state))
        raw = plant.vehicle_ids()
        if raw != self._raw_ids:          # the log's order (route-file order) changes only with the id list
            order = self.order
            ids = sorted(raw, key=lambda v: (order.get(v, len(order)), v))
            if self._skip:
                ids = [v for v in ids if not v.startswith(self._skip)]
            self._raw_ids, self._sorted_ids = raw, ids
        ids = self._ids = self._sorted_ids
        # the lane's speed limit is read for the vehicles that get an observation only
        planned = self.connected if self.spec.commands_speed else ()
        if self.fast_observe:
            speeds = read_all(self, ids, planned, t)
        else:
            speeds = self._read_all(ids, planned, t)
        if self.info.stop_on:       # the right turn on red reads the column (cosim.sim.stop_window)
            self.info.traffic = Traffic(self._seen, self.connected, self._follow_models)
        obs = {}
        if self.spec.commands_speed:
            chain: dict[str, int] = {}
            holding = {v for v, why in self._sumo_drives.items() if why == COOPERATE}
            self._coop = cooperating_blinking(plant, plant.blinking(ids) if planned else (), planned, speeds, holding) \
                if self.fast_glue else cooperating(plant, ids, planned, speeds, holding)
            if self.fast_observe:
                return observe_commanded(self, ids, planned, t)
            sumos_turn, observation, seen = self._sumos_turn, self._observation, self._seen
            for vid in ids:
                if vid in planned:
                    s = seen[vid]
                    # a vehicle on no lane (parked at a stop, teleporting) is SUMO's until it is back
                    if s.speed_limit_mps == s.speed_limit_mps and not sumos_turn(vid, s, t):
                        obs[vid] = observation(vid, t, chain)
        return obs

    def _read_all(self, ids: list[str], planned, t: float) -> dict[str, float]:
        """Every vehicle's :class:`Seen` at this label into ``_seen``, crossings logged; returns the speeds
        [m/s] by vehicle (the reference of :func:`cosim.sim.loop_fast.read_all`)."""
        plant = self.plant
        xs, vs, fuels = plant.read(ids)
        seen = self._seen = {}
        route_read, frames, prev_speed, last_cmd, prev_tls, dt = plant.route_read, self._frames, self._prev_speed, \
            self._last_cmd, self._prev_tls, self.dt
        for j, vid in enumerate(ids):
            odo, tls, lead, vlim, length, _vt = route_read(vid, vid in planned)
            frame = frames.get(vid)
            if frame is None:
                frame = frames[vid] = RouteFrame(xs[j] - odo)
            v = vs[j]
            prev = prev_speed.get(vid)
            a = (v - prev) / dt if prev is not None else 0.0
            prev_speed[vid] = v
            last = last_cmd.get(vid)
            seen[vid] = Seen(xs[j], v, fuels[j], a, odo + frame.offset_m, tls, lead, vlim, length, _vt,
                              last is not None and abs(v - last) > OVERRIDE_TOL_MPS)
            before = prev_tls.get(vid)
            prev_tls[vid] = (odo, tls)
            if before is not None and len(tls) < len(before[1]):
                self._check_crossings(vid, before, tls, odo, t)
        return dict(zip(ids, vs))

    def apply(self, commands: dict[str, Command]) -> None:
        """Send each command to SUMO (None hands the vehicle back to SUMO for this step)."""
        if self.fast_glue:
            return apply_commands(self, commands)
        plant = self.plant
        self._fields = {}
        for vid, cmd in commands.items():
            mode = self.spec.speed_mode if cmd.speed_mode is None else cmd.speed_mode
            if self._mode.get(vid) != mode:
                plant.take_control(vid, mode)
                self._mode[vid] = mode
            if cmd.speed_mps is None:
                plant.release(vid)
                self._last_cmd.pop(vid, None)
            else:
                plant.set_speed(vid, cmd.speed_mps)
            if cmd.plan_position_m:
                self._new_plans[vid] = (self.t_s, cmd.plan_position_m, cmd.plan_speed_mps, cmd.plan_gates)
                self.info.put_plan(vid, self.t_s, self._new_plans[vid])
            self._fields[vid] = _command_fields(cmd)

    def advance(self) -> None:
        """Log the label's rows, step SUMO, and forget vehicles that left."""
        self._log()
        for vid, f in self._fields.items():
            if not math.isnan(f[0]):
                self._last_cmd[vid] = f[0]
        self._plans, self._new_plans = self._new_plans, {}
        self.plant.step()
        self.res.steps += 1
        t = self.plant.time_s
        for vid in self.plant.teleported_ids():
            self.res.teleports.append((t, vid))
        for vid in self.plant.arrived_ids():
            self._forget(vid)

    def result(self) -> LoopResult:
        self.res.collisions = list(self.plant.collisions)
        if self.info is not None:
            self.res.spat, self.res.channel = self.info.provider.rows, self.info.stats()
            self.res.spat_model = self.info.provider.model() if self.sc.spat.forecast == "statistical" else {}
        return self.res

    # ---- parts --------------------------------------------------------------------------------
    def _observation(self, vid: str, t: float, chain: dict[str, int]) -> Observation:
        s, sc = self._seen[vid], self.sc
        frame = self._frames[vid]
        link = self._links.get(vid) or ("", math.nan, "", math.inf, True)
        lights = self.info.lights(vid, frame, s.position_m, s.next_tls, self.spat.windows)
        signal = None
        if lights:
            tls_id, _link, dist, state = s.next_tls[0]
            switch = self.spat.phase_key(tls_id)[1] - t
            signal = _new_signal(tls_id, lights[0].stop_line_m, max(dist, 0.0), _simple(state), switch,
                                 lights[0].green_windows)
        leader = None
        if s.leader is not None:
            lid, gap = s.leader
            ls_ = self._seen.get(lid)
            if ls_ is not None:
                conn = lid in self.connected
                decel, emergency = self.plant.vtype_brakes(ls_.vtype)
                commanded = conn and self.spec.commands_speed
                plan, age = self.info.leader_plan(lid, vid, gap, self._plans.get(lid)) if conn else (None, 0.0)
                heard = conn and (plan is not None or not self.info.plan_lost(lid))   # V2V plan not lost/stale
                leader = leader_view_route(lid, gap, ls_.speed_mps, ls_.accel_mps2, heard, plan,
                                           ls_.position_m, s.position_m, s.length_m,
                                           decel if commanded else emergency, age if age else 0.0)
        index = self._chain_index(vid, chain)
        end = frame.last_light_m if math.isfinite(frame.last_light_m) else s.position_m + 1e9
        _len, min_gap, accel, decel, emergency = self.plant.vtype_params(s.vtype)
        return _new_observation(t, self.dt, vid, index, s.position_m, s.speed_mps, s.accel_mps2, s.length_m,
                                s.speed_limit_mps, sc.corridor.min_speed_mps, accel, decel,
                                end, signal, leader, lights, min_gap, emergency,
                                self.plant.follow_model(vid, s.vtype, s.speed_limit_mps),
                                self.plant.vtype_follow(s.vtype)[0], link[1], link[3], link[2], link[5], link[6])

    def _chain_index(self, vid: str, chain: dict[str, int]) -> int:
        """Position in the chain of consecutive connected vehicles: 0 when the leader is human or none."""
        if vid in chain:
            return chain[vid]
        path, cur = [], vid
        while True:
            lead = self._seen[cur].leader
            lid = lead[0] if lead is not None else None
            if lid is None or lid not in self.connected or lid not in self._seen or lid in path or lid == vid:
                base = 0
                break
            if lid in chain:
                base = chain[lid] + 1
                break
            path.append(cur)
            cur = lid
        chain[cur] = base
        for p in reversed(path):
            chain[p] = chain[self._seen[p].leader[0]] + 1
        return chain[vid]

    def _check_crossings(self, vid: str, prev: tuple, next_tls: tuple, odometer_m: float, t: float) -> None:
        """Lights crossed during the move into this label, logged with the state of the vehicle's own
        link (its lane's link at the previous label) at this label; ``prev`` is (odometer, lights ahead)
        at the previous label, called when the list is shorter now.

        The lights ahead on a route only ever drop off the front, so when the list is shorter than at
        the previous label its first entries were crossed. A lane change changes the link index, not
        the count; a light counts as crossed only if it was within the distance driven (+ 1 m)."""
        moved = odometer_m - prev[0]
        for tls_id, link, dist, _state in prev[1][: len(prev[1]) - len(next_tls)]:
            if dist <= moved + 1.0:
                state = self.plant.link_state(tls_id, link)
                self.res.crossings.append((t, vid, tls_id, link, state, vid in self.connected))

    def _log(self) -> None:
        if self.fast_glue:
            return log_rows(self)
        rows, t, nan, dt = self.res.rows, self.t_s, math.nan, self.dt
        seen, fields, order, connected, append = self._seen, self._fields, self.order, self.connected, rows.append
        for vid in self._ids:
            s = seen[vid]
            f = fields.get(vid, _NO_CMD)
            lid, gap = s.leader if s.leader is not None else ("", nan)
            if s.next_tls:
                tls, _link, dist, state = s.next_tls[0]
                state = _simple(state)
            else:
                tls, state, dist = "", "", nan
            append((t, vid, order.get(vid, -1), s.x_m, s.speed_mps, s.accel_mps2, f[0], gap, lid, tls,
                    state, dist, s.fuel_mgps * dt, *f[1:], s.overridden, s.position_m, vid in connected))

    def _forget(self, vid: str) -> None:
        for d in (self._frames, self._prev_speed, self._prev_tls, self._last_cmd, self._plans, self._sumo_drives,
                  self._links):
            d.pop(vid, None)
        if self.info is not None:
            self.info.forget(vid)
        self._mode.pop(vid, None)
        if hasattr(self.fleet, "remove"):
            self.fleet.remove(vid)


def _simple(ch: str) -> str:
    c = ch[:1]
    return "g" if c in ("G", "g") else ("y" if c in ("y", "Y") else "r")


def run_loop(plant: SumoPlant, sc: Scenario, spec: ControllerSpec, fleet, order: dict[str, int] | None,
             connected: set[str], end_s: float | None = None) -> LoopResult:
    """Drive ``plant`` until every vehicle has left or ``end_s`` (default ``sim.duration_s``); return the
    step log."""
    loop = CoSimLoop(plant, sc, spec, fleet, connected, order, end_s)
    loop.start()
    clock = time.perf_counter
    with rare_collections():
        while not loop.finished:
            check_interrupt()                                           # Ctrl-C (cosim.interrupts)
            observations = loop.observe()                               # V2I + V2V, per route
            t0 = clock()
            commands = fleet.make_steps(observations) if observations else {}   # higher level
            loop.res.controller_s += clock() - t0
            loop.apply(commands)
            loop.advance()                                              # log, SUMO step
    return loop.result()


GC_GEN0_OBJECTS = 50_000     # allocations between young collections inside the step loop (CPython: 700)


@contextlib.contextmanager
def rare_collections():
    """CPython's cyclic garbage collector, run less often while the step loop runs, and as before after
    it. Each step allocates thousands of short-lived frozen observations, plans and log rows, none in a
    reference cycle, so at CPython's default threshold (700) the collector ran ~1,100 times in an
    arterial run at 50 % connected, 3.0 s of it; at 50,000 it ran 11 times, 0.7 s, with byte-identical
    outputs (reference counting frees the objects either way; the collector only finds cycles)."""
    old = gc.get_threshold()
    gc.set_threshold(GC_GEN0_OBJECTS, old[1], old[2])
    try:
        yield
    finally:
        gc.set_threshold(*old)


def add_power_demand(df, sc: Scenario) -> None:
    """Add ``power_demand_w`` (eq. 11, SI) and ``in_segment`` columns to a step-log DataFrame."""
    v = sc.vehicle
    df["power_demand_w"] = power_demand_w(df["speed_mps"].to_numpy(), df["accel_mps2"].to_numpy(), v.mass_kg,
                                          v.frontal_area_m2, v.drag_coefficient, v.rolling_resistance,
                                          v.air_density_kgpm3, v.mass_factor, v.road_grade_rad)
    x = df["x_m"].to_numpy()
    # The measured segment: x in [0, last stop line] on the corridor, the whole trip on a user's network
    df["in_segment"] = True if sc.network.external else (x >= 0.0) & (x <= sc.segment_end_m)
    df["power_demand_w"] = df["power_demand_w"].astype(np.float64)
