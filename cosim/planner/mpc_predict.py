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

Positions are absolute front-bumper x [m] at t + k dt, k = 0..N.
"""

from __future__ import annotations

import numpy as np

from cosim.observation import Observation


def leader_front_m(obs: Observation) -> float:
    """The leader's front bumper now (both vehicles share one vType length) [m]."""
    assert obs.leader is not None
    return obs.position_m + obs.leader.gap_m + obs.length_m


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
    xs = x0 + np.concatenate(([0.0], np.cumsum(vs[1:] * dt)))
    return xs, vs, "model"


def brake_gap_lower_m(v_mps: np.ndarray, decel_mps2: float, dt_s: float) -> np.ndarray:
    """SUMO's Euler braking distance of the leader (its ``brakeGapEuler`` with zero headway) [m]:
    speeds v - k b dt for k = 1..n, n = floor(v / (b dt)), each held for one step. Exact, hence
    never above what SUMO itself credits the leader with (the continuous v^2/2b - v dt/2 is a lower
    bound that is up to b dt^2 / 8 = 0.28 m short at dt = 0.5 s)."""
    v = np.maximum(np.asarray(v_mps, dtype=float), 0.0)
    red = decel_mps2 * dt_s
    n = np.floor(v / red + 1e-9)
    return np.maximum(dt_s * (n * v - red * n * (n + 1.0) / 2.0), 0.0)
