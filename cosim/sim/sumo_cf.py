"""SUMO's own car-following speeds, written as SUMO 1.28 computes them (semi-implicit Euler step).

What SUMO's safe speed (speed mode bit 0) lets a commanded vehicle drive in the next step depends on
its vType's carFollowModel:

- **Krauss** (SUMO's default; MSCFModel::maximumSafeFollowSpeed): the largest v that stops behind a
  leader braking at max(decel, the leader's) after reacting tau; the MPC's braking condition with
  r = tau is that rule (:func:`cosim.planner.mpc_traffic.reaction_s`).
- **IDM** (MSCFModel_IDM::_v, IntersectionZoo's vTypes): Treiber's acceleration
  a (1 - (v / v0)^delta - (s* / s)^2), s* = minGap + v tau + v (v - v_l) / (2 sqrt(a b)), integrated
  in ``iterations`` sub-steps of dt (``stepping`` 0.25 s: 2 at dt = 0.5 s), v0 the lane's speed for
  the vehicle (getAllowedSpeed). Its free-road term binds even without a leader: an IDM vehicle never
  accelerates at its full ``accel`` short of v0.

:func:`follow_model` tells the two apart from one call of SUMO's own cf model (libsumo's
getFollowSpeed on a free road, done by the plant), so nothing here is fitted: every input is a vType
parameter SUMO reports. Speeds [m/s], gaps bumper to bumper [m], accelerations [m/s^2], times [s].

cosim/planner/mpc_clip.c repeats :func:`free_speed_mps`, :func:`idm_speed_mps`, :func:`idm_free_mps`
and :func:`idm_free_speed_mps` operation by operation (the C path of
:func:`cosim.planner.mpc_traffic.net_clip`, issue 29): a change here is a change there, and
tests/test_net_clip_fast.py compares the two bit for bit.
"""

from __future__ import annotations

import math

IDM_DELTA = 4.0           # SUMO's default IDM exponent delta [-]
IDM_STEPPING_S = 0.25     # SUMO's default IDM integration step ('stepping') [s]

_EPS = 1e-6


def idm_iterations(dt_s: float) -> int:
    """SUMO's IDM sub-steps per step: max(1, int(dt / stepping + 0.5))."""
    return max(1, int(dt_s / IDM_STEPPING_S + 0.5))


def idm_speed_mps(v_mps: float, gap_m: float, v_leader_mps: float, v0_mps: float, accel_mps2: float,
                  decel_mps2: float, tau_s: float, min_gap_m: float, dt_s: float) -> float:
    """MSCFModel_IDM::_v with respectMinGap: the IDM speed after one step behind a leader at bumper gap
    ``gap_m`` (minGap included) driving at ``v_leader_mps`` (held constant over the step) [m/s]."""
    it = idm_iterations(dt_s)
    two_sqrt_ab = 2.0 * math.sqrt(accel_mps2 * decel_mps2)
    v, gap = v_mps, gap_m
    for _ in range(it):
        s = max(0.0, v * tau_s + v * (v - v_leader_mps) / two_sqrt_ab) + min_gap_m
        gap = max(_EPS, gap)
        acc = accel_mps2 * (1.0 - (v / max(_EPS, v0_mps)) ** IDM_DELTA - (s * s) / (gap * gap))
        v = max(0.0, v + acc * dt_s / it)
        gap -= max(0.0, (v - v_leader_mps) * dt_s / it)
    return max(0.0, v)


def idm_free_mps(v_mps: float, v0_mps: float, accel_mps2: float, decel_mps2: float, tau_s: float,
                 dt_s: float) -> float:
    """MSCFModel_IDM::freeSpeed below v0: _v on an empty road without minGap (gap 1e6 m, the 'leader'
    at v0) [m/s]; above v0 SUMO brakes towards it, which the MPC's speed bound already does."""
    if v_mps > v0_mps:
        return v0_mps
    return idm_speed_mps(v_mps, 1.0e6, v0_mps, v0_mps, accel_mps2, decel_mps2, tau_s, 0.0, dt_s)


PROBE_GAP_M = 1.0e5       # the probe's gap to a leader at the same speed: a free road [m]


def follow_model(probe_mps: float, v_mps: float, v0_mps: float, accel_mps2: float, decel_mps2: float,
                 tau_s: float, min_gap_m: float, dt_s: float) -> str:
    """Which model SUMO's getFollowSpeed(v, PROBE_GAP_M, v, decel) answered ``probe_mps`` with, from
    ``v_mps`` strictly between 0 and v0: 'Krauss' (the Krauss family: the full acceleration v + accel
    dt on a free road), 'IDM' (SUMO's IDM speed of that state), else '' (another model)."""
    if abs(probe_mps - (v_mps + accel_mps2 * dt_s)) < 1e-6:
        return "Krauss"
    idm = idm_speed_mps(v_mps, PROBE_GAP_M + min_gap_m, v_mps, v0_mps, accel_mps2, decel_mps2, tau_s,
                        min_gap_m, dt_s)
    return "IDM" if abs(probe_mps - idm) < 1e-6 else ""


def free_speed_mps(dist_m: float, target_mps: float, decel_mps2: float, dt_s: float) -> float:
    """MSCFModel::freeSpeed (semi-implicit Euler, not on insertion): the largest speed for the next
    step from which the vehicle, braking ``decel`` dt per step, drives at most ``target_mps`` once it
    has covered ``dist_m`` [m/s]. SUMO applies it to every lane ahead whose allowed speed is lower than
    the vehicle's (a turn's internal lane), with no reaction time."""
    v = target_mps * dt_s
    if dist_m < v:
        return target_mps
    b = decel_mps2 * dt_s * dt_s
    y = max(0.0, ((math.sqrt((b + 2.0 * v) * (b + 2.0 * v) + 8.0 * b * dist_m) - b) * 0.5 - v) / b)
    y_full = math.floor(y)
    exact_gap = (y_full * y_full + y_full) * 0.5 * b + y_full * v + (v if y > y_full else 0.0)
    return max(0.0, dist_m - exact_gap) / (y_full + 1.0) / dt_s + y_full * decel_mps2 * dt_s + target_mps


def idm_free_speed_mps(v_mps: float, dist_m: float, target_mps: float, v0_mps: float, accel_mps2: float,
                       decel_mps2: float, tau_s: float, dt_s: float) -> float:
    """MSCFModel_IDM::freeSpeed: IDM's speed after one step ``dist_m`` before a lane on which it may drive
    ``target_mps``, ``v0_mps`` its own lane's (the IDM desired speed) [m/s]. Below the target it is the
    free road; above it IDM brakes as behind a standing leader at max(dist, secure gap) (no minGap),
    from far away and gently, where Krauss brakes late at decel; within the secure gap at most the
    target."""
    sec_gap_m = max(0.0, target_mps * tau_s + target_mps * target_mps / (2.0 * math.sqrt(accel_mps2 * decel_mps2)))
    if v_mps <= target_mps:
        v = idm_speed_mps(v_mps, 1.0e6, target_mps, v0_mps, accel_mps2, decel_mps2, tau_s, 0.0, dt_s)
    else:
        v = idm_speed_mps(v_mps, max(dist_m, sec_gap_m), 0.0, v0_mps, accel_mps2, decel_mps2, tau_s, 0.0, dt_s)
    return min(v, target_mps) if dist_m < sec_gap_m else v
