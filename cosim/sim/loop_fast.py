"""The commanded vehicles' part of :meth:`cosim.sim.loop.CoSimLoop.observe` in one pass (issue 29 item 3).

:func:`observe_commanded` is :meth:`~cosim.sim.loop.CoSimLoop._sumos_turn` followed by
:meth:`~cosim.sim.loop.CoSimLoop._observation` for each commanded vehicle, in the same order and with
the same calls into the plant, the hand-over rules (:mod:`cosim.sim.handover`) and the information layer
(:mod:`cosim.sim.v2x_info`), so the observations, hand-overs and logs are the same object for object
(tests/test_loop_fast.py runs both on the shipped arterial). What it saves is the glue between them,
per vehicle and step: two method calls and their lookups of the loop's dictionaries, six calls into the
plant for a vType's fixed parameters (one row per vType here: :func:`vtype_row`), the rule-1 check of
a link that does not show ``s`` made twice, the rule-3 priority-link check's call when the link is not
a priority one within reach, the information layer's dispatch on its channel (once per step), and the
chain walk for a vehicle without a connected leader (index 0).
``CoSimLoop.fast_observe = False`` runs the two methods instead (the reference).

:func:`apply_commands` and :func:`log_rows` are :meth:`~cosim.sim.loop.CoSimLoop.apply` and
:meth:`~cosim.sim.loop.CoSimLoop._log` with their per-command and per-row calls inlined (the command's
log fields, the ideal channel's no-op ``put_plan``, the signal state's simplification) and each
vehicle's log index and connected flag kept per id list (``CoSimLoop.fast_glue = False``: the methods'
own bodies, the reference).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from cosim.sim.handover import (LANE_CHANGE, PRIORITY_STATES, STOP_STATE, YIELD, lane_offset, reach_m,
                                stop_link_ahead, yield_link)
from cosim.sim.handover_coop import COOPERATE
from cosim.sim.observation import LightSpat, Observation, SignalView, frozen_maker
from cosim.sim.plant import OVERRIDE_TOL_MPS
from cosim.sim.v2x import RouteFrame, leader_view_route

_new_observation, _new_signal = frozen_maker(Observation), frozen_maker(SignalView)
_NOT_HOLDING = (LANE_CHANGE, YIELD, COOPERATE)
# a vehicle without a command this step: command_mps, target, window lo / hi, solve_ms, status, iterations,
# fallback (cosim.sim.loop._command_fields)
NO_CMD = (math.nan, math.nan, math.nan, math.nan, math.nan, "", 0, "")
# cosim.sim.loop._simple as a table: SUMO's state character -> the log's 'g' / 'y' (else 'r')
_SIMPLE = {"G": "g", "g": "g", "y": "y", "Y": "y"}


@dataclass(slots=True)
class Seen:
    """What the loop read of one vehicle at one label."""

    x_m: float
    speed_mps: float
    fuel_mgps: float
    accel_mps2: float
    position_m: float        # route frame
    next_tls: tuple
    leader: tuple | None     # (leader_id, gap_m)
    speed_limit_mps: float
    length_m: float
    vtype: str
    overridden: bool         # SUMO's speed differs from the command sent at the previous label


def read_all(loop, ids: list[str], planned, t: float) -> dict[str, float]:
    """:meth:`cosim.sim.loop.CoSimLoop._read_all` with the plant's reads of every vehicle in one call
    (:meth:`cosim.sim.plant.SumoPlant.reads`): each vehicle's :class:`Seen` into ``loop._seen``, the
    lights it crossed into the log; returns the speeds [m/s] by vehicle."""
    seen: dict[str, Seen] = {}
    loop._seen = seen
    speeds: dict[str, float] = {}
    frames, prev_speed, last_cmd, prev_tls, dt = loop._frames, loop._prev_speed, loop._last_cmd, loop._prev_tls, \
        loop.dt
    crossings = loop._check_crossings
    for vid, (x, v, fuel, odo, tls, lead, vlim, length, vt) in zip(ids, loop.plant.reads(ids, planned)):
        frame = frames.get(vid)
        if frame is None:
            frame = frames[vid] = RouteFrame(x - odo)
        prev = prev_speed.get(vid)
        prev_speed[vid] = speeds[vid] = v
        last = last_cmd.get(vid)
        seen[vid] = Seen(x, v, fuel, (v - prev) / dt if prev is not None else 0.0, odo + frame.offset_m, tls, lead,
                          vlim, length, vt, last is not None and abs(v - last) > OVERRIDE_TOL_MPS)
        before = prev_tls.get(vid)
        prev_tls[vid] = (odo, tls)
        if before is not None and len(tls) < len(before[1]):
            crossings(vid, before, tls, odo, t)
    return speeds


def vtype_row(plant, vtype: str) -> tuple[float, float, float, float, float, float]:
    """(length [m], minGap [m], accel, decel, emergencyDecel [m/s^2], tau [s]) of a vType: the plant's
    ``vtype_params`` and ``vtype_follow`` tau (each read once per run, nothing in cosim sets a vType)."""
    return (*plant.vtype_params(vtype), plant.vtype_follow(vtype)[0])


def observe_commanded(loop, ids, planned, t: float) -> dict[str, Observation]:
    """The observations of the commanded vehicles of ``ids`` (those in ``planned``, on a lane and not
    SUMO's to drive this step), as :meth:`CoSimLoop.observe` builds them through ``_sumos_turn`` and
    ``_observation``."""
    obs: dict[str, Observation] = {}
    chain: dict[str, int] = {}
    plant, info, spat, dt = loop.plant, loop.info, loop.spat, loop.dt
    seen, frames, drives, links, coop = loop._seen, loop._frames, loop._sumo_drives, loop._links, loop._coop
    plans, connected, rows, models = loop._plans, loop.connected, loop._vtype_rows, loop._follow_models
    best_lanes, next_link, windows, phase_key = plant.best_lanes, plant.next_link, spat.windows, spat.phase_key
    ideal = info.channel is None and not info.queue_on and not info.stop_on   # InfoLayer.lights' own dispatch
    lights_ideal, lights_any, leader_plan, plan_lost = info._lights_ideal, info.lights, info.leader_plan, \
        info.plan_lost
    min_speed = loop.sc.corridor.min_speed_mps
    arrives_on_s, held_at_link, chain_index, hand_over = loop._arrives_on_s, loop._held_at_link, \
        loop._chain_index, loop._hand_over
    isfinite = math.isfinite
    for vid in ids:
        if vid not in planned:
            continue
        s = seen[vid]
        vlim = s.speed_limit_mps
        if vlim != vlim:               # on no lane (parked at a stop, teleporting): SUMO's until it is back
            continue
        # ---- CoSimLoop._sumos_turn
        vt = s.vtype
        row = rows.get(vt)
        if row is None:
            row = rows[vt] = vtype_row(plant, vt)
        decel = row[3]
        v = s.speed_mps
        reach = reach_m(v, decel, dt)
        held = drives.get(vid)
        nt = s.next_tls
        if nt and nt[0][3][:1] == STOP_STATE:        # else stop_link_ahead is None and _arrives_on_s False
            why = stop_link_ahead(nt, reach, held is not None and held not in _NOT_HOLDING,
                                  arrives_on_s(s, t, reach))
        else:
            why = None
        if why is None and lane_offset(*best_lanes(vid)) != 0:
            why = LANE_CHANGE
        if why is None:
            # the next link only for a vehicle rules 1 and 2 leave to the controller: of one they hand over,
            # nothing reads it (no rule after them runs, no observation is built, it is not logged)
            link = links[vid] = next_link(vid)
            if yield_link(link[0], link[1], link[2], v, decel, dt, held == YIELD, link[4]):
                why = YIELD
            # _held_at_link's own first test, made here
            elif link[2][:1] in PRIORITY_STATES and link[1] <= reach and held_at_link(vid, s, link, reach):
                why = YIELD
            elif vid in coop:
                why = COOPERATE
        if why is not None:
            if held != why:
                hand_over(vid, why, t)
            continue
        if held is not None:
            del drives[vid]            # the controller has it again
        # ---- CoSimLoop._observation
        frame = frames[vid]
        pos = s.position_m
        lights = lights_ideal(frame, pos, nt, windows) if ideal else lights_any(vid, frame, pos, nt, windows)
        signal = None
        if lights:
            tls_id, _link, dist, state = nt[0]
            first: LightSpat = lights[0]
            c = state[:1]
            signal = _new_signal(tls_id, first.stop_line_m, max(dist, 0.0),
                                 "g" if c in ("G", "g") else ("y" if c in ("y", "Y") else "r"),
                                 phase_key(tls_id)[1] - t, first.green_windows)
        leader = None
        index = -1
        lead = s.leader
        if lead is not None:
            lid, gap = lead
            ls_ = seen.get(lid)
            if ls_ is not None:
                lrow = rows.get(ls_.vtype)
                if lrow is None:
                    lrow = rows[ls_.vtype] = vtype_row(plant, ls_.vtype)
                if lid in connected:       # commanded too: observe runs this only when the family commands
                    plan, age = leader_plan(lid, vid, gap, plans.get(lid))
                    heard = plan is not None or not plan_lost(lid)
                    leader = leader_view_route(lid, gap, ls_.speed_mps, ls_.accel_mps2, heard, plan, ls_.position_m,
                                               pos, s.length_m, lrow[3], age if age else 0.0)
                    index = chain_index(vid, chain)
                else:
                    leader = leader_view_route(lid, gap, ls_.speed_mps, ls_.accel_mps2, False, None, ls_.position_m,
                                               pos, s.length_m, lrow[4], 0.0)
        if index < 0:
            # no connected leader on the road: the head of a chain, what _chain_index's first test finds (and
            # keeps); a vehicle is in ``chain`` with a non-zero index only behind a connected leader it saw
            index = chain[vid] = 0
        last = frame.last_light_m
        model = models.get(vt)
        if model is None:
            model = plant.follow_model(vid, vt, vlim)
            if isfinite(vlim) and vlim > 0:          # read (and kept by the plant) once v0 is known
                models[vt] = model
        obs[vid] = _new_observation(t, dt, vid, index, pos, v, s.accel_mps2, s.length_m, vlim, min_speed,
                                    row[2], decel, last if isfinite(last) else pos + 1e9, signal, leader, lights,
                                    row[1], row[4], model, row[5], link[1], link[3], link[2], link[5], link[6])
    return obs


def apply_commands(loop, commands: dict) -> None:
    """:meth:`cosim.sim.loop.CoSimLoop.apply`: each command to SUMO (None hands the vehicle back for this
    step), the plan kept for V2V, the log's command fields (``_command_fields``) per vehicle."""
    plant, t, nan = loop.plant, loop.t_s, math.nan
    fields = loop._fields = {}
    modes, last_cmd, new_plans, default_mode = loop._mode, loop._last_cmd, loop._new_plans, loop.spec.speed_mode
    set_speed = plant.set_speed
    info = loop.info
    put_plan = info.put_plan if info.channel is not None else None   # put_plan keeps nothing on the ideal channel
    for vid, cmd in commands.items():
        mode = default_mode if cmd.speed_mode is None else cmd.speed_mode
        if modes.get(vid) != mode:
            plant.take_control(vid, mode)
            modes[vid] = mode
        speed = cmd.speed_mps
        if speed is None:
            plant.release(vid)
            last_cmd.pop(vid, None)
        else:
            set_speed(vid, speed)
        if cmd.plan_position_m:
            plan = new_plans[vid] = (t, cmd.plan_position_m, cmd.plan_speed_mps, cmd.plan_gates)
            if put_plan is not None:
                put_plan(vid, t, plan)
        w, s, target = cmd.window_mps, cmd.solve, cmd.target_speed_mps
        lo, hi = w if w else (nan, nan)
        if s:
            fields[vid] = (nan if speed is None else speed, nan if target is None else target, lo, hi,
                           s.solve_ms, s.status, s.iterations, s.fallback)
        else:
            fields[vid] = (nan if speed is None else speed, nan if target is None else target, lo, hi, nan, "", 0,
                           "")


def log_keys(loop) -> list[tuple[str, int, bool]]:
    """(vehicle, log index, connected) of each vehicle of the label's id list, in its order: computed when
    the id list is a new one (``order`` and ``connected`` are fixed for the run)."""
    ids = loop._ids
    got = loop._log_keys
    if got is None or got[0] is not ids:
        order, connected = loop.order, loop.connected
        got = loop._log_keys = (ids, [(vid, order.get(vid, -1), vid in connected) for vid in ids])
    return got[1]


def log_rows(loop) -> None:
    """:meth:`cosim.sim.loop.CoSimLoop._log`: the label's row of every vehicle (LOG_COLUMNS order)."""
    t, nan, dt = loop.t_s, math.nan, loop.dt
    seen, fields, append, simple = loop._seen, loop._fields, loop.res.rows.append, _SIMPLE.get
    get_fields = fields.get
    for vid, index, conn in log_keys(loop):
        s = seen[vid]
        f = get_fields(vid, NO_CMD)
        lead = s.leader
        if lead is None:
            lid, gap = "", nan
        else:
            lid, gap = lead
        nt = s.next_tls
        if nt:
            tls, _link, dist, state = nt[0]
            state = simple(state[:1], "r")
        else:
            tls, state, dist = "", "", nan
        append((t, vid, index, s.x_m, s.speed_mps, s.accel_mps2, f[0], gap, lid, tls, state, dist, s.fuel_mgps * dt,
                *f[1:], s.overridden, s.position_m, conn))
