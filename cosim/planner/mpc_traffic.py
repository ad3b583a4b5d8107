"""Safety rules of the MPC among human drivers and at actuated lights (issues 11 and 13).

Safety rules 1-3 and traffic rules 4-6, each a pure function of the observation (hand-checked in
tests/test_mpc_traffic.py):

1. **Leader without a plan** (a human, or a connected vehicle whose V2V plan is lost): the MPC cannot
   see its braking over V2V, so the one-step reaction of the exact Euler stopping check does not hold.
   The braking condition then uses SUMO's reaction time (``vehicle.tau_s``) and SUMO's Krauss safe
   speed stays on as the net for that step (speed mode 31, :data:`SAFETY_NET_MODE`), which is the rule
   every SUMO driver follows behind a human; where SUMO cuts the command the step log counts an
   override. A fallback step (the solver failed) also runs under the net, whatever the leader, and so
   does every step in traffic mode (``mpc.traffic``): SUMO's safe speed also plans the approach to a
   yielding link (a permissive left turn, lowercase 'g', that the SPaT and the MPC see as green);
   without it a connected left-turner reached the junction at 17.8 m/s, SUMO's right-of-way check
   stopped it there in one step and its connected follower ran into it (arterial, 50 %). Whenever
   the net is on, the braking condition uses the vType's tau as SUMO's safe speed does
   (:func:`reaction_s`), behind a connected leader too: the plan then never asks for more than SUMO
   lets the vehicle drive behind its leader.
2. **The leader's braking** (:func:`leader_brake_mps2`): a connected leader never brakes harder than
   its decel (the observation's ``max_brake_mps2``); behind a human, ``mpc.human_leader_brake``
   chooses between the vehicle's own decel (``"decel"``, the default: the assumption SUMO's own
   safe speed makes of every leader) and the human's emergencyDecel (``"emergency"``: a gap that
   holds for SUMO's hardest braking, ~v^2/2 (1/b - 1/b_e) longer, 11 m at 14 m/s).
3. **Dilemma zone** (:func:`hold_line`): while the next light is green and the vehicle can still stop
   before its line at its decel, it goes only if it surely crosses before the green ends: its own
   free-flow arrival at its acceleration (what the schedule assumes) and, behind a leader, the
   leader's arrival (``LEADER_ACCEL_SHARE`` of that acceleration, none if the leader brakes) plus
   one step, both at least ``HOLD_MARGIN_S`` before the end (a half share cost 6 s of mean delay on
   corridor_demand 600 veh/h, 50 %). Otherwise the red-light bound of the NLP holds it behind the
   line for this step (decided again every step: a queue that starts to move at a green's onset is
   released as soon as its leader's arrival estimate allows). Without this, a follower held back by
   a slower human came to the line just after the green ended and SUMO's red-light check stopped it from 13 m/s in one step (26 m/s^2), which
   its own follower could not survive. An actuated light's forecast window ends at its earliest end
   (getNextSwitch = minEndTime), so the rule errs on the side of stopping. In traffic mode, where the
   schedule's gate there already lies past that green (:func:`given_up`), the reference stands.

Rules 4-6 (traffic mode) shape the target: keep up through an open green (:func:`keep_up`), a
rolling green where the SPaT lists none (:func:`rolling_green`), and, behind a leader without a plan,
a target that asks for no more road than that leader leaves by the horizon's end
(:func:`queue_cap_mps`).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from cosim.sim.observation import GreenWindow, Observation, frozen_new, replaced
from cosim.sim.sumo_cf import free_speed_mps, idm_free_mps, idm_free_speed_mps, idm_speed_mps
from cosim.planner.mpc_predict import leader_to_line_m

SAFETY_NET_MODE = 31      # SUMO speed mode: safe speed, accel/decel limits, right of way, red light
HOLD_MARGIN_S = 0.5       # a go decision must cross at least this long before the green's end [s]
LEADER_ACCEL_SHARE = 1.0  # share of the vehicle's acceleration credited to its leader in the go decision
_EPS = 1e-9


def plan_less_leader(obs: Observation) -> bool:
    """True if the leader is human or a connected vehicle without a (received) plan."""
    ld = obs.leader
    return ld is not None and not (ld.connected and len(ld.plan_position_m) >= 2)


def reaction_s(ctl) -> float:
    """The reaction time of this step's braking condition [s] (rule 1): the vType's Krauss tau
    whenever SUMO's safe speed is the net of the step (speed mode 31: behind a leader without a plan,
    and on every step in traffic mode), else the controller's own (one step, the exact Euler stopping
    check). Call after ``ctl.mode`` is set. SUMO's safe speed is maximumSafeStopSpeedEuler(gap - minGap
    + brakeGap(v_l)) with headway tau: tau v + D(v) <= gap - S0 + D_l(v_l), the braking condition with
    r = tau, so a plan built with r = dt behind a connected leader in traffic was cut by SUMO to that
    speed on every step it came closer than S0 + tau v (arterial 50 %, first 200 s: 457 of the 489
    overridden steps behind a leader matched SUMO's formula to 1 mm/s)."""
    return ctl.veh.tau_s if ctl.mode == SAFETY_NET_MODE else ctl.react_s


def clip_kinds(ctl, obs: Observation) -> tuple[bool, bool]:
    """Which of :func:`net_clip`'s caps can act this step: (SUMO's IDM speed, the lane past the next
    link); neither outside speed mode 31."""
    if ctl.mode != SAFETY_NET_MODE:
        return False, False
    return (obs.follow_model == "IDM" and math.isfinite(obs.tau_s),
            math.isfinite(obs.next_lane_speed_mps) and math.isfinite(obs.next_link_m))


def net_clip_reference(ctl, obs: Observation, s_rel_m: np.ndarray, v_mps: np.ndarray):
    """:func:`net_clip` as issue 28 left it: the Python stage loop on every call it reaches, no early
    exit (the reference of tests/test_net_clip_fast.py and bench/net_clip_cost.py)."""
    idm, turn = clip_kinds(ctl, obs)
    if not (idm or turn):
        return s_rel_m, v_mps, ""
    return clip_stages(ctl, obs, s_rel_m, v_mps, idm, turn)


def net_clip(ctl, obs: Observation, s_rel_m: np.ndarray, v_mps: np.ndarray) -> tuple[np.ndarray, np.ndarray, str]:
    """The plan (positions relative to now [m] and speeds at labels k = 1..N [m/s]) as SUMO's safe
    speed (speed mode 31, rule 1) will let the vehicle drive it, and what bound: '' (the plan as it
    is), 'idm clip', 'turn clip' or 'idm+turn clip' (the step log's status carries it). Stage by
    stage each speed is at most SUMO's from the clipped state, and at least a full ``decel`` step
    below the previous one (speed mode 31 keeps the decel limit):

    - **IDM** (``follow_model == 'IDM'``; IntersectionZoo's connected vType): SUMO's IDM speed, min(free
      road toward the allowed speed, behind the predicted leader at its predicted speed), as
      MSCFModel_IDM computes it (:mod:`cosim.sim.sumo_cf`). The NLP's braking condition is Krauss's;
      IDM asks for more: its (s*/s)^2 term and its free-road term a (1 - (v/v0)^4) cut every
      acceleration short of the full one. Without it the MPC's command was cut 109 times per connected
      vehicle on IntersectionZoo 10/a0 at 1/3, by a median 0.12 m/s, behind a human leader 17 m ahead.
    - **The lane past the next link** (any model): SUMO's freeSpeed towards the speed the vehicle may
      drive there (a turn's internal lane: 6-10 m/s on the arterial), which the observation's lane
      limit does not show: Krauss's (:func:`turn_cap_mps`) brakes late at decel, IDM's
      (:func:`cosim.sim.sumo_cf.idm_free_speed_mps`) gently from 200 m out; held only while the front is
      on that lane (``next_lane_length_m``), then to the lane after it (``after_lane_speed_mps``): a plan
      held at the turn's speed for the rest of the horizon was slower than the vehicle drives, and its
      followers planned behind that slower plan. Without it: 0.86 overrides
      per connected vehicle on the arterial at 50 %; on IntersectionZoo 10/a0 most of the 3.4 left
      after the IDM clip, a median 0.02 m/s off.

    The clipped plan is what the vehicle drives and what it broadcasts (every speed at most the planned
    one, so every gap and every stop-line room at least the planned one).

    Cost (issue 29): under Krauss with no planned speed above the lanes' the plan stands (a turn cap is
    never below its lane's speed: exact); else the stage loop runs: in C (``mpc_clip.c``, the same
    doubles, the early exit too) with ``ctl.lib`` (``MPCController.fast_glue``), else
    :func:`clip_stages`, the reference."""
    idm, turn = clip_kinds(ctl, obs)
    if not (idm or turn):
        return s_rel_m, v_mps, ""
    lib = getattr(ctl, "lib", None)
    if lib is not None and obs.step_s > 0.0 and obs.max_decel_mps2 > 0.0 and (obs.max_accel_mps2 > 0.0 or not idm):
        lead = ctl.p[ctl.ix["leader_s"]] if (idm and obs.leader is not None) else None
        mg = obs.min_gap_m if math.isfinite(obs.min_gap_m) else ctl.veh.min_gap_m
        n = len(v_mps)
        out = np.empty(2 * n)
        flags = lib.net_clip(v_mps, lead, idm, turn, obs.step_s, obs.max_accel_mps2, obs.max_decel_mps2,
                             obs.speed_limit_mps, obs.tau_s, mg, obs.length_m, max(obs.speed_mps, 0.0),
                             obs.leader.speed_mps if lead is not None else 0.0, obs.next_link_m,
                             obs.next_lane_length_m, obs.next_lane_speed_mps, obs.after_lane_speed_mps, out)
        if flags >= 0:                     # -1: the Python raises (it runs below)
            return (out[:n], out[n:], _CLIP_LABELS[flags]) if flags else (s_rel_m, v_mps, "")
    if (not idm and obs.step_s > 0.0 and obs.max_decel_mps2 >= 0.0    # freeSpeed >= its target speed
            and float(np.max(v_mps, initial=-math.inf)) <= min(obs.next_lane_speed_mps, obs.after_lane_speed_mps)):
        return s_rel_m, v_mps, ""             # the early exit (mpc_clip.c makes it too)
    return clip_stages(ctl, obs, s_rel_m, v_mps, idm, turn)


_CLIP_LABELS = ("", "idm clip", "turn clip", "idm+turn clip")   # by mpc_clip.c's flags


def clip_stages(ctl, obs: Observation, s_rel_m: np.ndarray, v_mps: np.ndarray, idm: bool,
                turn: bool) -> tuple[np.ndarray, np.ndarray, str]:
    """:func:`net_clip`'s stage loop in Python (the reference of ``mpc_clip.c``): ``idm`` and ``turn``
    say which of its two clips apply (at least one); the same return as :func:`net_clip`."""
    dt, a, b = obs.step_s, obs.max_accel_mps2, obs.max_decel_mps2
    v0, tau = obs.speed_limit_mps, obs.tau_s
    mg = obs.min_gap_m if math.isfinite(obs.min_gap_m) else ctl.veh.min_gap_m
    lead = ctl.p[ctl.ix["leader_s"]] if (idm and obs.leader is not None) else None
    s_prev, v_prev = 0.0, max(obs.speed_mps, 0.0)
    by_idm = by_turn = False
    s_out, v_out = [], []
    for k, vk in enumerate(v_mps.tolist()):
        cap = math.inf
        if idm:
            cap = idm_free_mps(v_prev, v0, a, b, tau, dt)
            if lead is not None:
                gap = float(lead[k]) - obs.length_m - s_prev
                v_l = obs.leader.speed_mps if k == 0 else (float(lead[k]) - float(lead[k - 1])) / dt
                cap = min(cap, idm_speed_mps(v_prev, gap, max(v_l, 0.0), v0, a, b, tau, mg, dt))
            by_idm = by_idm or vk > max(cap, v_prev - b * dt) + 1e-9
        if turn:
            # SUMO holds the vehicle to the lane's speed while its front is on that lane (a turn's
            # internal lane), and beyond it to the speed of the lane after (the next edge's)
            d_m = obs.next_link_m - s_prev
            cap_t = math.inf
            d_after_m = d_m + obs.next_lane_length_m          # to the lane after the internal one (inf: none)
            lanes = ((d_after_m, obs.after_lane_speed_mps),) if d_after_m <= 0.0 else \
                ((d_m, obs.next_lane_speed_mps), (d_after_m, obs.after_lane_speed_mps))
            for dist_m, lane_mps in lanes:
                if not (math.isfinite(lane_mps) and math.isfinite(dist_m)):
                    continue
                if idm:
                    c = lane_mps if dist_m <= 0.0 else idm_free_speed_mps(v_prev, dist_m, lane_mps, v0, a, b, tau, dt)
                else:
                    c = turn_cap_mps(dist_m, lane_mps, b, dt)
                cap_t = min(cap_t, c)
            by_turn = by_turn or vk > max(cap_t, v_prev - b * dt) + 1e-9
            cap = min(cap, cap_t)
        v_new = min(vk, max(cap, v_prev - b * dt))
        s_prev, v_prev = s_prev + v_new * dt, v_new
        s_out.append(s_prev)
        v_out.append(v_new)
    label = "+".join(n for n, on in (("idm", by_idm), ("turn", by_turn)) if on)
    if not label:
        return s_rel_m, v_mps, ""
    return np.asarray(s_out), np.asarray(v_out), label + " clip"


def turn_cap_mps(dist_m: float, lane_speed_mps: float, decel_mps2: float, step_s: float) -> float:
    """The most SUMO lets a vehicle drive in the next step ``dist_m`` before a lane on which it may drive
    ``lane_speed_mps`` (MSCFModel::freeSpeed, :func:`cosim.sim.sumo_cf.free_speed_mps`; past the lane's
    start, that lane's speed) [m/s]; never below ``lane_speed_mps`` (net_clip's early exit relies on it).
    mpc_clip.c repeats it."""
    if dist_m <= 0.0:
        return lane_speed_mps
    return free_speed_mps(dist_m, lane_speed_mps, decel_mps2, step_s)


def leader_brake_mps2(ctl, obs: Observation) -> float:
    """The leader's braking to assume in the braking condition [m/s^2] (rule 2)."""
    ld = obs.leader
    own = ctl.decel
    if ld is None or not math.isfinite(ld.max_brake_mps2) or ld.max_brake_mps2 <= 0:
        return own
    if ld.connected:
        return ld.max_brake_mps2
    return ld.max_brake_mps2 if ctl.cfg.human_leader_brake == "emergency" else own


def arrival_s(t_s: float, d_m: float, v_mps: float, accel_mps2: float, vmax_mps: float) -> float:
    """Time of reaching ``d_m`` ahead from speed v, accelerating at ``accel`` up to v_max [s]."""
    if d_m <= 0:
        return t_s
    v0 = min(max(v_mps, 0.0), vmax_mps)
    if accel_mps2 <= 0:
        return t_s + d_m / v0 if v0 > _EPS else math.inf
    d_acc = (vmax_mps ** 2 - v0 ** 2) / (2.0 * accel_mps2)
    if d_m >= d_acc:
        return t_s + (vmax_mps - v0) / accel_mps2 + (d_m - d_acc) / vmax_mps
    return t_s + (math.sqrt(v0 ** 2 + 2.0 * accel_mps2 * d_m) - v0) / accel_mps2


def can_stop(d_m: float, v_mps: float, decel_mps2: float, step_s: float, margin_m: float) -> bool:
    """SUMO's Euler stop before ``d_m - margin``: one step at v, then the exact Euler braking distance."""
    red = decel_mps2 * step_s
    n = math.floor(max(v_mps, 0.0) / red + 1e-9)
    brake = max(step_s * (n * v_mps - red * n * (n + 1.0) / 2.0), 0.0)
    return v_mps * step_s + brake <= d_m - margin_m + 1e-9


def go_decision(obs: Observation, decel_mps2: float, accel_mps2: float, vmax_mps: float, stop_margin_m: float,
                end_s: float) -> bool:
    """Rule 3 at one green that ends at ``end_s``: True = cross it, False = give it up (stop)."""
    line_d = obs.signal.distance_m if obs.signal is not None else math.inf
    t, v, dt = obs.time_s, obs.speed_mps, obs.step_s
    if not can_stop(line_d, v, decel_mps2, dt, stop_margin_m):
        return True                                     # committed: it can no longer stop
    t_go = arrival_s(t, line_d, v, accel_mps2, vmax_mps)
    ld = obs.leader
    if ld is not None:
        d_l = leader_to_line_m(obs)
        if d_l > 0:                                     # a braking leader is credited no acceleration
            a_l = LEADER_ACCEL_SHARE * accel_mps2 if ld.accel_mps2 > -0.5 else 0.0
            t_go = max(t_go, arrival_s(t, d_l, ld.speed_mps, a_l, vmax_mps) + dt)
    return t_go <= end_s - HOLD_MARGIN_S


def hold_line(ctl, obs: Observation, ref):
    """The reference with the next light's red-light bound over the green given up (rule 3)."""
    lights = obs.lights_ahead
    sig = obs.signal
    ctl.held_now = False
    if not lights or sig is None or sig.distance_m <= 0:
        return ref
    lp = lights[0]
    line, t = lp.stop_line_m, obs.time_s
    if sig.state == "r":
        return red_bound(ctl, obs, ref)
    if is_actuated(lp):
        return _yellow(ctl, obs, ref) if sig.state == "y" else ref
    win = next((w for w in lp.green_windows if w.start_s <= t + _EPS < w.end_s), None)
    if win is None or go_decision(obs, ctl.decel, ctl.accel, ctl.vmax, ctl.cfg.stop_margin_m, win.end_s):
        return ref
    ctl.holds += 1
    ctl.held_now = True
    if ctl.planner.traffic and given_up(ref, line, win.end_s):
        return ref                  # the schedule aims past this green already: its bound is in ref
    end = win.end_s
    nxt = next((w.start_s for w in lp.green_windows if w.start_s >= end - _EPS), math.inf)
    taus = t + obs.step_s * np.arange(1, len(ref.stop_ub) + 1)
    closed = taus < nxt - _EPS
    bound = line - ctl.cfg.stop_margin_m
    stop_ub = np.where(closed, np.minimum(ref.stop_ub, bound), ref.stop_ub)
    stop_env = np.where(closed, 1.0, ref.stop_env)
    v_ref = np.where(closed, np.minimum(ref.v_ref, max(obs.speed_mps, 0.0)), ref.v_ref)
    return dataclasses.replace(ref, stop_ub=stop_ub, stop_env=stop_env, v_ref=v_ref)


def red_bound(ctl, obs: Observation, ref):
    """Rule 3 at a red: the reference with the next light's red-light bound up to its next listed green,
    where the reference has none now and the vehicle can still stop before it (SUMO's red-light check,
    speed mode bit 4, holds it there anyway). A vehicle already inside the margin is held where it
    stands. Without it a vehicle that SUMO stopped at a yellow the plan meant to cross (``_yellow``
    drops the bound of a committed vehicle) asked for accel dt on every step of the red: 447 overrides
    in 5 vehicles on TAVF Hamburg at 5 %."""
    lp = obs.lights_ahead[0]
    bound = lp.stop_line_m - ctl.cfg.stop_margin_m
    if ref.stop_ub[0] <= max(bound, obs.position_m) + 1e-6:
        return ref                                        # the reference holds it there already
    if not can_stop(obs.signal.distance_m, obs.speed_mps, ctl.decel, obs.step_s, ctl.cfg.stop_margin_m) \
            and obs.speed_mps > _EPS:
        return ref                                        # committed: SUMO's own check decides
    t = obs.time_s
    nxt = next((w.start_s for w in lp.green_windows if w.start_s > t + _EPS), math.inf)
    taus = t + obs.step_s * np.arange(1, len(ref.stop_ub) + 1)
    closed = taus < nxt - _EPS
    inside = bound <= obs.position_m                      # within the margin: hold in place
    ub = max(bound, obs.position_m)
    stop_ub = np.where(closed, np.minimum(ref.stop_ub, ub), ref.stop_ub)
    stop_env = np.where(closed, 0.0 if inside else 1.0, ref.stop_env)
    v_ref = np.where(closed, np.minimum(ref.v_ref, max(obs.speed_mps, 0.0)), ref.v_ref)
    return dataclasses.replace(ref, stop_ub=stop_ub, stop_env=stop_env, v_ref=v_ref)


def given_up(ref, line_m: float, end_s: float) -> bool:
    """The reference's gate at the light ``line_m`` opens at or after ``end_s`` (the open green's end):
    the schedule has already given that green up, so the reference carries the red-light bound up to
    the next onset and its own approach to it (rule 3 then holds nothing back: freezing the target at
    the current speed stopped a vehicle 740 m before the line, in a spillback queue, for the whole
    green; corridor_demand 900 veh/h, 10 %)."""
    g = ref.gates[0] if ref.gates else None
    return g is not None and abs(g.stop_line_m - line_m) < 1e-6 and g.onset_s >= end_s - _EPS


def queue_cap_mps(obs: Observation, leader_x_m: np.ndarray, leader_v_mps: np.ndarray, v_ref: np.ndarray,
                  s0_m: float, t_hw_s: float, decel_mps2: float) -> np.ndarray:
    """Rule 6: the target speeds [m/s] cut so that the target's own path can always stop, at
    ``decel_mps2`` = b, behind where the leader is predicted to stand at the horizon's end: at stage k
    (label t + (k+1) dt) the largest v with t_hw v + v^2 / (2 b) <= room_k + v_N^2 / (2 b), room_k =
    x_l,N - L - S0 - x_k (the leader's predicted front at the horizon's end, less a length and the
    stand-still gap, less the target's position after stage k-1), v_N the leader's predicted speed
    there (its own stopping room). Behind a moving leader it does not bind; behind a standing one
    it is a slow-down at b to S0 behind its tail. The MPC passes its own decel as b, the braking
    condition's: the target then asks for no more road than the hard constraints leave, and how gently
    the vehicle closes up stays the cost's choice (with a comfortable 1 m/s^2 instead, the connected
    vehicles burnt 1-5 % more fuel at 900 veh/h and 10 %, seeds 3-5).

    Without it the target behind a human standing in a spillback queue (predicted to stay put, 670 m
    from the line) ramped to 13 m/s: the hard gap left the MPC a fixed distance to cover within the
    horizon, which costs least tracking late (the target is highest there), so the plan's start slid
    one step every step and the vehicle stood 60-100 m behind its leader, then crept and stopped with
    every metre the queue moved (29 stops for one vehicle; corridor_demand 900 veh/h, 10 %).

    Cost (issue 29): where the cap at the farthest the target could reach (x + dt sum |v_ref|, plus a
    margin far above the sum's rounding) is no lower than the largest target, no stage binds (the cap
    only falls as x grows: every operation is monotone in floating point too) and the targets come back
    as they are, without the stage loop (:func:`queue_cap_reference`, the reference): the same doubles."""
    n, dt, b = len(v_ref), obs.step_s, decel_mps2
    end = float(leader_x_m[n] - obs.length_m - s0_m)
    spare = float(leader_v_mps[n] ** 2 / (2.0 * b))
    x = obs.position_m
    if b > 0.0 and dt >= 0.0 and v_ref.dtype == np.float64 and v_ref.ndim == 1 and n:
        vals = v_ref.tolist()
        reach = sum(map(abs, vals))          # nan or inf: no shortcut (the comparison below fails)
        far = x + dt * reach + 1e-6 + 1e-9 * abs(x)
        low = b * (-t_hw_s + math.sqrt(t_hw_s ** 2 + 2.0 * (max(end - far, 0.0) + spare) / b))
        if math.isfinite(reach) and low >= max(vals):
            return np.array(vals)
    return _queue_cap_stages(v_ref, dt, b, end, spare, x, t_hw_s)


def queue_cap_reference(obs: Observation, leader_x_m: np.ndarray, leader_v_mps: np.ndarray, v_ref: np.ndarray,
                        s0_m: float, t_hw_s: float, decel_mps2: float) -> np.ndarray:
    """:func:`queue_cap_mps` as issue 28 left it (the stage loop at every call), the reference its
    shortcut is tested against [m/s]."""
    n, b = len(v_ref), decel_mps2
    end = float(leader_x_m[n] - obs.length_m - s0_m)
    spare = float(leader_v_mps[n] ** 2 / (2.0 * b))
    return _queue_cap_stages(v_ref, obs.step_s, b, end, spare, obs.position_m, t_hw_s)


def _queue_cap_stages(v_ref: np.ndarray, dt: float, b: float, end: float, spare: float, x: float,
                      t_hw_s: float) -> np.ndarray:
    """The stage loop of :func:`queue_cap_mps`: ``end`` the leader's stand-still line less S0 [m],
    ``spare`` its stopping room [m], ``x`` the target's position [m]."""
    h2 = t_hw_s ** 2
    out = []
    for v in v_ref.tolist():                 # plain floats: the loop runs per vehicle and step
        rhs = max(end - x, 0.0) + spare
        v = min(v, b * (-t_hw_s + math.sqrt(h2 + 2.0 * rhs / b)))
        out.append(v)
        x += v * dt
    return np.asarray(out)


def is_actuated(spat) -> bool:
    """An actuated light's open phase: its latest end lies beyond its earliest (cosim.sim.spat)."""
    return math.isfinite(spat.max_end_s) and spat.max_end_s > spat.min_end_s + 0.5


def _yellow(ctl, obs: Observation, ref):
    """Rule 3 at an actuated light: its green may end at any moment, so the decision is SUMO's own at
    the yellow: stop if the vehicle still can (the schedule has moved its gate to the next green and
    the red-light bound holds it), else go on through the yellow at no less than its current speed
    (the bound of that light is dropped: a committed vehicle that braked would cross on red)."""
    line = obs.lights_ahead[0].stop_line_m
    if can_stop(obs.signal.distance_m, obs.speed_mps, ctl.decel, obs.step_s, ctl.cfg.stop_margin_m):
        return ref
    bound = line - ctl.cfg.stop_margin_m
    mine = np.isclose(ref.stop_ub, bound)
    taus = obs.step_s * np.arange(1, len(ref.stop_ub) + 1)
    before = obs.position_m + obs.speed_mps * taus < line + obs.length_m
    v_ref = np.where(before, np.maximum(ref.v_ref, obs.speed_mps), ref.v_ref)
    v_lo = np.where(before, np.maximum(ref.v_lo, obs.speed_mps), ref.v_lo)
    return dataclasses.replace(ref, stop_ub=np.where(mine, math.inf, ref.stop_ub),
                               stop_env=np.where(mine, 0.0, ref.stop_env), v_ref=v_ref, v_lo=v_lo,
                               v_hi=np.maximum(ref.v_hi, v_lo))


def keep_up(ctl, obs: Observation, ref) -> bool:
    """Rule 4 (traffic mode): the window's lower bound keeps up with the leader (its predicted speed plus
    the speed that closes any surplus gap in half the horizon, :func:`cosim.planner.settings.close_gap_s`)
    while the vehicle goes through the
    open green of its next light: SUMO's drivers discharge a queue at ~1.9 s per vehicle, and a
    connected vehicle that let its gap grow there (the fuel term favours a late arrival inside a
    wide window) cost the humans behind it the end of the green (2.9 s per connected vehicle)."""
    if not ctl.planner.traffic or obs.leader is None or ctl.held_now or not ref.gates:
        return False
    sig = obs.signal
    return sig is not None and sig.state == "g" and ref.gates[0].onset_s <= obs.time_s + _EPS


ROLLING_GREEN_S = 3.0     # an open green the SPaT no longer lists lasts this long [s] (SUMO's max-gap)


def rolling_green(obs: Observation, replace=replaced) -> Observation:
    """Rule 5: the vehicle's own link shows green but no SPaT window of its next light contains now
    (an actuated green extended past its forecast end, getNextSwitch = minEndTime), or the light is
    actuated and its open green is forecast to end within ``ROLLING_GREEN_S``: the open green is
    taken to last ``ROLLING_GREEN_S`` more (an actuated one: until its latest end, as a driver who sees
    green drives on), re-extended every step while it stays green. Where it ends earlier, the yellow
    decides (:func:`_yellow`): stop if still possible, else through on yellow. Without it the
    planner aimed at the next listed window, a cycle away, and crawled at 0.1 m/s towards a green
    line (arterial, 50 %). The dilemma-zone hold (rule 3) decides whether that short window is used.
    The new objects are made by ``replace`` (default :func:`cosim.sim.observation.replaced`, a field
    copy; ``dataclasses.replace`` gives equal objects, tests/test_batch_glue.py checks it on real steps)."""
    sig, lights = obs.signal, obs.lights_ahead
    if sig is None or sig.state != "g" or not lights:
        return obs
    t = obs.time_s
    first = lights[0]
    wins = first.green_windows
    te = t + _EPS
    now = None
    for w in wins:
        if w.start_s <= te < w.end_s:
            now = w
            break
    # an actuated green (its latest end beyond its earliest) is forecast to end at its earliest end,
    # which moves on while vehicles keep arriving: a vehicle near the line waited for it step after step
    actuated = is_actuated(first)
    end = max(t + ROLLING_GREEN_S, first.max_end_s) if actuated else t + ROLLING_GREEN_S
    if now is not None and (not actuated or now.end_s >= end - _EPS):
        return obs
    start = now.start_s if now is not None else t - obs.step_s
    later = tuple([w for w in wins if w.start_s > te])
    if later and later[0].start_s <= end + _EPS:          # the next listed green follows on: merge
        end, later = max(end, later[0].end_s), later[1:]
    new = (frozen_new(GreenWindow, start, end),) + later
    lights = (replace(first, green_windows=new),) + tuple(lights[1:])
    return replace(obs, lights_ahead=lights, signal=replace(sig, green_windows=new))
