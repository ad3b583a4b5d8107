"""Leader prediction over the horizon (the V2V input of eq. 7).

Two sources, in order of preference:

1. **The leader's own plan** (the paper's V2V exchange): positions and speeds at
   plan_t0 + j dt, j = 1..N, broadcast at the leader's previous step, so entry j = 0 is "now". The
   plan is re-anchored on the leader's measured position (SUMO may have driven it differently) and
   extended beyond its end at its last speed.
2. **Without a plan** (unconnected leader, or ``mpc.use_leader_plan = false``): a conservative
   constant-acceleration model. A braking leader (a < 0) keeps braking at its measured rate until it
   stops; an accelerating leader is held at its current speed. Both integrate with SUMO's Euler
   update. Safety never rests on the prediction alone: the braking condition of the first
   stage uses only the measured gap and speed and the leader's full braking capability.
3. **Queue discharge** (:func:`queue_departure_s`): a plan-less leader that waits, or brakes, before
   the vehicle's next stop line while that light is red is predicted to leave when the green the
   SPaT announces starts: at onset + ``QUEUE_START_LAG_S`` per queue place (its own included), then
   accelerating at ``QUEUE_LAUNCH_SHARE`` of the vehicle's acceleration. It is what every SUMO
   driver does at a green and what a driver behind sees coming; without it a stopped human ahead
   was predicted to stay put for the whole horizon, the MPC slowed down as if to queue behind it and
   crossed 2.6 s behind it instead of SUMO's 1.7 s (corridor_demand 600 veh/h, 50 %: lights J2-J10).
   Likewise a plan-less leader that accelerates (> ``LAUNCH_MIN_MPS2``) through an open green, or
   beyond the vehicle's next line, keeps accelerating at its measured rate (at most the launch share)
   up to the speed limit, instead of being held at its speed.

Positions are absolute front-bumper x [m] at t + k dt, k = 0..N.

These functions are the reference; the MPC's fast path runs the model / queue branch of
:func:`predict_leader` and :func:`brake_gap_lower_m` in C inside its parameter fill (mpc_glue.c,
the same doubles; its plan branch in mpc_leader.c), with :func:`departure` deciding rule 3 for both.
"""

from __future__ import annotations

import numpy as np

from cosim.sim.observation import Observation


def leader_front_m(obs: Observation) -> float:
    """The leader's front bumper now (both vehicles share one vType length) [m]."""
    assert obs.leader is not None
    return obs.position_m + obs.leader.gap_m + obs.length_m


def leader_to_line_m(obs: Observation) -> float:
    """The leader's front bumper to the vehicle's next stop line [m] (negative once it has crossed
    it; inf without a light ahead)."""
    assert obs.leader is not None
    if obs.signal is None:
        return float("inf")
    return obs.signal.distance_m - obs.leader.gap_m - obs.length_m


def predict_leader(obs: Observation, n: int, use_plan: bool, vmax_mps: float) -> tuple[np.ndarray, np.ndarray, str]:
    """(positions[0..n], speeds[0..n], source) of the leader; source is 'plan' or 'model'."""
    ld = obs.leader
    assert ld is not None
    dt, t = obs.step_s, obs.time_s
    x0, v0 = leader_front_m(obs), ld.speed_mps
    if use_plan and ld.connected and len(ld.plan_position_m) >= 2:
        pos = np.asarray(ld.plan_position_m, dtype=float)
        spd = np.asarray(ld.plan_speed_mps, dtype=float)
        # plan entry j is at plan_t0 + (j + 1) dt; fractional index of our stage times
        idx = (t + dt * np.arange(n + 1) - ld.plan_t0_s) / dt - 1.0
        last = len(pos) - 1
        inside = np.clip(idx, 0.0, last)
        xs = np.interp(inside, np.arange(len(pos)), pos)
        vs = np.interp(inside, np.arange(len(spd)), spd)
        beyond = np.maximum(idx - last, 0.0)
        xs = xs + beyond * dt * spd[-1]
        shift = x0 - xs[0]                     # re-anchor on the measured position
        xs = xs + shift
        vs[0] = v0
        return xs, np.clip(vs, 0.0, vmax_mps), "plan"
    a = min(ld.accel_mps2, 0.0)
    vs = np.maximum(v0 + a * dt * np.arange(n + 1), 0.0)
    vs = np.minimum(vs, vmax_mps)
    go, launch = departure(obs)
    if go is not None:                       # rule 3: the queue leaves at the announced green
        taus = t + dt * np.arange(n + 1)
        k_go = int(np.searchsorted(taus, go - 1e-9))
        for k in range(max(k_go, 1), n + 1):
            vs[k] = min(max(vs[k], vs[k - 1] + launch * dt), vmax_mps)
    xs = x0 + np.concatenate(([0.0], np.cumsum(vs[1:] * dt)))
    return xs, vs, "model" if go is None else "queue"


QUEUE_START_LAG_S = 1.0     # a queue's start-up wave: each place leaves this long after the one ahead [s]
QUEUE_LAUNCH_SHARE = 0.6    # a departing human's acceleration, as a share of the vehicle's own [-]
QUEUE_RANGE_M = 200.0       # leaders farther than this from the line are not predicted to queue there [m]
LAUNCH_MIN_MPS2 = 0.3       # a leader accelerating harder than this through a green is pulling away [m/s^2]


def departure(obs: Observation) -> tuple[float | None, float]:
    """Rule 3 for a plan-less leader: (when it leaves [s] or None, its acceleration from then on
    [m/s^2]): the queue's departure at the announced green (:func:`queue_departure_s`, at
    ``QUEUE_LAUNCH_SHARE`` of the vehicle's acceleration), else, for a leader pulling away through an
    open green, now at its measured rate (at most that share). :func:`predict_leader` and the C fill
    (mpc_glue.c) both take it from here."""
    ld = obs.leader
    go = queue_departure_s(obs)
    launch = QUEUE_LAUNCH_SHARE * obs.max_accel_mps2
    if go is None and ld.accel_mps2 > LAUNCH_MIN_MPS2 and _green_ahead_of_leader(obs):
        # rule 3 continued: a human pulling away through an open green keeps doing so
        go, launch = obs.time_s, min(ld.accel_mps2, launch)
    return go, launch


def _green_ahead_of_leader(obs: Observation) -> bool:
    """Nothing red stands between the leader and its way on: the vehicle's next light is green now,
    the leader has already crossed it, or no light is ahead."""
    sig = obs.signal
    return sig is None or sig.state == "g" or leader_to_line_m(obs) < 0.0


def queue_departure_s(obs: Observation) -> float | None:
    """When a plan-less leader waiting (or braking) before the vehicle's next red stop line will leave
    [s]: the next green onset of that light plus ``QUEUE_START_LAG_S`` per queue place (its place
    counted from the line in vehicle lengths + minGap, its own included), at the earliest the next
    step; None if the rule does not apply (a connected leader with a plan, no green window, the
    leader past the line or beyond ``QUEUE_RANGE_M``, or a leader that is neither slow nor braking)."""
    ld, sig = obs.leader, obs.signal
    if ld is None or sig is None or not sig.green_windows:
        return None
    if ld.connected and len(ld.plan_position_m) >= 2:
        return None
    d_l = leader_to_line_m(obs)
    if d_l < -0.5 or d_l > QUEUE_RANGE_M:
        return None
    if ld.speed_mps > 1.0 and ld.accel_mps2 > -0.5:          # cruising on: the light is not its concern yet
        return None
    t = obs.time_s
    if sig.state == "g":                     # the green is open: the queue is leaving (or about to)
        onset = next((w.start_s for w in sig.green_windows if w.start_s <= t + 1e-9 < w.end_s), None)
    else:
        onset = next((w.start_s for w in sig.green_windows if w.start_s >= t - 1e-9), None)
    if onset is None:
        return None
    s0 = obs.min_gap_m if np.isfinite(obs.min_gap_m) else 2.5
    place = int(max(d_l, 0.0) // (obs.length_m + s0))
    # a leader still waiting past its expected start leaves at the next step at the earliest
    return max(onset + QUEUE_START_LAG_S * (place + 1), t + obs.step_s)


def brake_gap_lower_m(v_mps: np.ndarray, decel_mps2: float, dt_s: float) -> np.ndarray:
    """SUMO's Euler braking distance of the leader (its ``brakeGapEuler`` with zero headway) [m]:
    speeds v - k b dt for k = 1..n, n = floor(v / (b dt)), each held for one step. Exact, hence
    never above what SUMO itself credits the leader with (the continuous v^2/2b - v dt/2 is a lower
    bound that is up to b dt^2 / 8 = 0.28 m short at dt = 0.5 s)."""
    v = np.maximum(np.asarray(v_mps, dtype=float), 0.0)
    red = decel_mps2 * dt_s
    n = np.floor(v / red + 1e-9)
    return np.maximum(dt_s * (n * v - red * n * (n + 1.0) / 2.0), 0.0)
