"""Travel-time lower bound: the earliest a vehicle can reach the end of the measured segment.

Given the signal plan (green windows), the speed limit v_max, the acceleration limit a_max and the
vehicle's start state (x0, v0) at t = 0, the bound propagates light by light:

1. from the current state, the free-flow arrival at the next stop line accelerates at a_max up to
   v_max and cruises (exact kinematics);
2. if that arrival falls inside a green window, the vehicle crosses then, with the speed it reached;
3. otherwise it crosses at the next green onset, and is credited with v_max there.

Step 3 relaxes the braking/acceleration needed to arrive at the onset at full speed, so the result
is a true lower bound (never later than any feasible trajectory), and it is tight whenever the
vehicle has time to pre-position, which on signalised corridors is nearly always. Other vehicles
are ignored: each vehicle's bound is its own. A crossing at the exact end of a green counts as
missed, matching SUMO: state at the end instant is already red.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence


@dataclass(frozen=True)
class Light:
    stop_line_m: float
    green_windows: tuple[tuple[float, float], ...]   # absolute [start, end) [s], ascending, covering the horizon


def free_flow(d_m: float, v0_mps: float, vmax_mps: float, amax_mps2: float) -> tuple[float, float]:
    """Time [s] to cover d from speed v0 accelerating at amax to vmax, and the speed at arrival."""
    if d_m <= 0:
        return 0.0, v0_mps
    v0 = min(v0_mps, vmax_mps)
    d_acc = (vmax_mps ** 2 - v0 ** 2) / (2 * amax_mps2)
    if d_m >= d_acc:
        t_acc = (vmax_mps - v0) / amax_mps2
        return t_acc + (d_m - d_acc) / vmax_mps, vmax_mps
    v_end = math.sqrt(v0 ** 2 + 2 * amax_mps2 * d_m)
    return (v_end - v0) / amax_mps2, v_end


def earliest_crossing(t_arrive_s: float, windows: Sequence[tuple[float, float]]) -> tuple[float, bool]:
    """The earliest time >= t_arrive inside a green window; and whether it is the arrival itself."""
    for a, b in windows:
        if t_arrive_s < b:
            if t_arrive_s >= a:
                return t_arrive_s, True
            return a, False
    raise ValueError("the green windows do not reach far enough ahead for the bound")


def exit_time_lb(x0_m: float, v0_mps: float, lights: Sequence[Light], segment_end_m: float,
                 vmax_mps: float, amax_mps2: float, t0_s: float = 0.0) -> tuple[float, list[float]]:
    """Earliest time the front bumper reaches ``segment_end_m`` and the crossing time of each light."""
    t, x, v = t0_s, x0_m, v0_mps
    crossings = []
    for light in lights:
        if light.stop_line_m < x:
            continue
        dt, v_arr = free_flow(light.stop_line_m - x, v, vmax_mps, amax_mps2)
        tc, on_time = earliest_crossing(t + dt, light.green_windows)
        t, x, v = tc, light.stop_line_m, (v_arr if on_time else vmax_mps)
        crossings.append(t)
    if segment_end_m > x:
        dt, v = free_flow(segment_end_m - x, v, vmax_mps, amax_mps2)
        t += dt
    return t, crossings


def entry_time_lb(x0_m: float, v0_mps: float, vmax_mps: float, amax_mps2: float) -> float:
    """Earliest time the front bumper reaches x = 0 from x0 <= 0 [s]."""
    return free_flow(-x0_m, v0_mps, vmax_mps, amax_mps2)[0] if x0_m < 0 else 0.0
