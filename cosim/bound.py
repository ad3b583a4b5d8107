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

Per-vehicle bound (``vehicles.csv``): :func:`own_exit_time_lb` starts from the vehicle's own state where
it enters the measured segment (entry time and speed at x = 0) instead of the front vehicle's start,
over the windows in which a light is not red, with the two allowances SUMO's discrete steps need. It is
a function of (entry time, entry speed, green windows, limits) only, so it holds for a platoon member
and for a vehicle of a demand flow alike. :func:`exit_time_lb` from the front vehicle's start state
is the scenario-level bound (``front_travel_time_lb_s``).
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


def not_red_windows(durations_s: Sequence[float], states: Sequence[str], phase0_start_s: float, t_from_s: float,
                    t_to_s: float) -> tuple[tuple[float, float], ...]:
    """Intervals [start, end) in which a signal program ('r', 'y', 'g' per phase) is not red [s]: a
    vehicle may cross on yellow, so the per-vehicle bound must let it."""
    cycle = float(sum(durations_s))
    out: list[tuple[float, float]] = []
    base = phase0_start_s + math.floor((t_from_s - phase0_start_s) / cycle) * cycle
    while base <= t_to_s:
        acc = base
        for dur, st in zip(durations_s, states):
            if st != "r":
                if out and abs(out[-1][1] - acc) < 1e-9:
                    out[-1] = (out[-1][0], acc + dur)
                else:
                    out.append((acc, acc + dur))
            acc += dur
        base += cycle
    return tuple(out)


def crossing_windows(windows: Sequence[tuple[float, float]], step_s: float) -> tuple[tuple[float, float], ...]:
    """When a logged crossing of a stop line can fall, given the light's not-red windows [a, b) [s].

    The log's rows are labelled on the grid k * step_s, and the first row past a stop line must be
    labelled not red (the row's label is the state the step into it ran under, :mod:`cosim.plant`). A
    crossing interpolated between rows therefore lies in [ga - dt, gb), with ga the first label >= a and
    gb the last label < b (a crossing exactly at gb would leave the first row past the line at
    gb + dt, red)."""
    out = []
    for a, b in windows:
        ga = math.ceil(a / step_s - 1e-9) * step_s
        gb = math.ceil(b / step_s - 1e-9) * step_s - step_s
        if gb >= ga:
            out.append((ga - step_s, gb))
    return tuple(out)


def own_exit_time_lb(entry_time_s: float, entry_speed_mps: float, lights: Sequence[Light], segment_end_m: float,
                     vmax_mps: float, amax_mps2: float, step_s: float) -> float:
    """A vehicle's own earliest exit [s] from its state where it enters the measured segment (x = 0 at
    ``entry_time_s`` with ``entry_speed_mps``), whatever its controller and however it entered
    (platoon or demand flow). ``lights`` carry the windows in which a crossing is allowed (not red).

    Exact for SUMO's discrete motion (step ``step_s``, Euler: each step moves at its end speed, and the
    log's crossing times interpolate linearly between rows), hence two changes to the continuous bound
    of :func:`exit_time_lb`:

    - speed: a step raises the speed by at most a_max dt, so after the entry v(t) <= v_entry + a_max dt
      + a_max (t - t_entry); the bound starts from min(v_entry + a_max dt, v_max);
    - signals: a logged crossing lies in the windows of :func:`crossing_windows` (up to dt before the
      light turns, and never in the last step before it turns red).
    """
    aligned = [Light(L.stop_line_m, crossing_windows(L.green_windows, step_s)) for L in lights]
    v0 = min(entry_speed_mps + amax_mps2 * step_s, vmax_mps)
    return exit_time_lb(0.0, v0, aligned, segment_end_m, vmax_mps, amax_mps2, entry_time_s)[0]


def beats_bound(exit_time_s: float, exit_lb_s: float, tol_s: float = 1e-6) -> bool:
    """Whether an exit is earlier than its bound (a bug in the bound or the simulation)."""
    return math.isfinite(exit_time_s) and math.isfinite(exit_lb_s) and exit_time_s < exit_lb_s - tol_s


def entry_time_lb(x0_m: float, v0_mps: float, vmax_mps: float, amax_mps2: float) -> float:
    """Earliest time the front bumper reaches x = 0 from x0 <= 0 [s]."""
    return free_flow(-x0_m, v0_mps, vmax_mps, amax_mps2)[0] if x0_m < 0 else 0.0
