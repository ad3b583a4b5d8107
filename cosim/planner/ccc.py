"""The paper's baseline: V2I target speed (eq. 3) tracked by connected cruise control (CCC).

CCC law (Orosz, "Connected cruise control: modelling, delay effects, and nonlinear behaviour",
Vehicle System Dynamics 54(8):1147-1176, 2016; Zhang & Orosz, IEEE T-ITS 17(6), 2016):

    a = alpha * (V(h) - v) + beta * (W(v_L) - v)

with the range policy V(h) = 0 for h <= h_st, v_max (1 - cos(pi (h - h_st) / (h_go - h_st))) / 2 for
h_st < h < h_go and v_max beyond, the saturation W(v_L) = min(v_L, v_max), h the bumper-to-bumper
gap [m]. The V2I part replaces v_max in V by the eq. 3 target speed v_tar of the next light, so the
vehicle aims to arrive at a green; the front vehicle tracks v_tar alone (a = alpha (v_tar - v)).

Safety at the stop line: when the next light will not be green on arrival, the command is capped so
that the vehicle can still stop before the line at a comfortable deceleration,
v <= sqrt(2 b (d - 1.5 m)). A baseline may stop at a red; it never crosses one.
"""

from __future__ import annotations

import math

from cosim.sim.observation import Command, Observation
from cosim.planner.context import ControllerContext
from cosim.planner.window import target_speed_window

COMFORT_DECEL_FRACTION = 0.6   # share of max_decel used by the stop-line cap [-]
STOP_MARGIN_M = 1.5            # the cap stops the front bumper this far before the line [m]; inside it
                               # SUMO's own red-light stop takes over, so the cap must not creep there


def range_policy(h_m: float, vmax_mps: float, h_stop_m: float, h_go_m: float) -> float:
    """V(h) of the CCC law [m/s]."""
    if h_m <= h_stop_m:
        return 0.0
    if h_m >= h_go_m:
        return vmax_mps
    return 0.5 * vmax_mps * (1.0 - math.cos(math.pi * (h_m - h_stop_m) / (h_go_m - h_stop_m)))


class CCCController:
    """One vehicle's V2I target speed + CCC controller: gains from ``ctx.ccc``, everything else (speed
    limit, accel/decel limits, SPaT, leader, step) from the observation."""

    def __init__(self, ctx: ControllerContext, index: int):
        self.cfg = ctx.ccc
        self.index = index

    def make_step(self, obs: Observation) -> Command:
        c, dt = self.cfg, obs.step_s
        vmax, v = obs.speed_limit_mps, obs.speed_mps
        v_tar, window, must_wait = vmax, None, False
        if obs.signal is not None:
            win = target_speed_window(obs)
            v_tar, window, must_wait = win.target_mps, (win.lower_mps, win.upper_mps), win.must_wait
        if obs.leader is None:
            a = c.alpha_per_s * (v_tar - v)
        else:
            v_des = min(range_policy(obs.leader.gap_m, vmax, c.h_stop_m, c.h_go_m), v_tar)
            a = c.alpha_per_s * (v_des - v) + c.beta_per_s * (min(obs.leader.speed_mps, vmax) - v)
        a = min(max(a, -obs.max_decel_mps2), obs.max_accel_mps2)
        v_next = min(max(v + a * dt, obs.min_speed_mps), vmax)
        if must_wait and obs.signal is not None:
            b = COMFORT_DECEL_FRACTION * obs.max_decel_mps2
            room = max(obs.signal.distance_m - STOP_MARGIN_M, 0.0)
            # Euler plant: x' = x + v' dt, then brake at b: stopping distance v'dt + v'^2/(2b) <= room.
            cap = -b * dt + math.sqrt((b * dt) ** 2 + 2.0 * b * room)
            v_next = min(v_next, max(cap, v - obs.max_decel_mps2 * dt, 0.0))
        if obs.leader is not None:
            # Never close the gap below the vehicle's own minGap (SUMO's collision rule) within one step,
            # whatever the gains do; SUMO's safe speed (speed mode 31) stays on as the net.
            s0 = obs.min_gap_m if math.isfinite(obs.min_gap_m) else 0.5
            v_next = min(v_next, max(obs.leader.speed_mps + (obs.leader.gap_m - s0) / dt, 0.0))
        return Command(speed_mps=v_next, target_speed_mps=v_tar, window_mps=window)
