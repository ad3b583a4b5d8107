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

Platoon-aware bound (:func:`platoon_exit_times_lb`, ``platoon_exit_time_lb_s`` in ``vehicles.csv``):
vehicle i crosses each line (every stop line, then the segment end) no earlier than its own chain
allows, nor before vehicle i-1 crosses the same line plus h_min, the smallest crossing headway of the
gap rule gap >= S0 + t_hw v (bumper to bumper, v the follower's speed; :func:`min_crossing_headway_s`).
The chain starts from each vehicle's own logged entry (time, speed) like :func:`own_exit_time_lb` and
is applied in platoon order. Which rule, and why it bounds every controller:

- ``mpc``: S0 + t_hw v (``vehicle.min_gap_m``, ``mpc.time_headway_s``) is the MPC's hard safe gap
  (:mod:`cosim.planner.mpc_problem`; the NLP adds ``mpc.gap_margin_m`` to S0 for the one-step-old
  V2V plan). Relaxation 1: the bound takes S0 - :data:`GAP_TOLERANCE_M`, so it holds up to half a
  metre of plan deviation (measured: the gap came at most 6.5 cm inside S0 + t_hw v, behind groups
  launching at an onset, on the overflowing plans of tests/test_bound_platoon.py in full length);
- Krauss (``sumo``, ``glosa``, the net under ``ccc``, unconnected platoon members): at equal speeds the
  Krauss safe speed needs gap >= minGap + tau v (``vehicle.tau_s``, 1 s), so the bound uses
  t_hw = min(mpc.time_headway_s, vehicle.tau_s) and the same S0 (the vType's minGap). Krauss lets a
  follower sit closer than that behind a faster leader (queue discharge: 3.2 m inside on corridor8 at
  green 10 s), but only while the follower is slow, where its crossing headway is long (from a stand
  it needs sqrt(2 (L + S0) / a_max) ~ 2.4 s); this is measured, not proven: the smallest Krauss crossing
  headway over corridor8 with 8, 12, 16 and 14 vehicles (600 m, yellow 3 s) and greens of 10, 15 and
  30 s (sumo, glosa at 100/300/500 m, ccc; seed 1) is 1.205 s (the MPC's: 1.164 s) against h_min =
  1.05 s, and every run counts the vehicles that beat the bound
  (``platoon_bound_violations``), so a transient that does is reported, never hidden.

h_min is exact for SUMO's Euler steps (the log interpolates crossings linearly between rows, each step
moving at its end speed): when the leader crosses inside a step, the gap there interpolates the gaps
of the two rows, and the follower's speed rises by at most a_max dt per step; the least time for the
follower to cover L plus that gap, over every speed and every instant of the leader's crossing inside
the step, is h_min. Defaults (L = 5 m, S0 = 2 m - 0.5 m, t_hw 0.8 s, v_max 20 m/s, a_max 2.6 m/s^2,
dt 0.5 s): h_min = 1.05 s, from a follower at 17.4 m/s that reaches v_max within two steps (continuous
time at the full S0 would give t_hw + (L + S0) / v_max - a_max t_hw^2 / (2 v_max) = 1.11 s).

Between lines the chain is :func:`own_exit_time_lb`'s free flow over the not-red windows, never
earlier than the own bound at each line, from the fastest the vehicle can be after a crossing at x:
SUMO's rows keep v_{k+1}^2 - v_k^2 <= 2 a_max (x_{k+1} - x_k), so v <= sqrt(v_entry^2 + 2 a_max x) +
a_max dt through the crossing step, and the free flow starts one more a_max dt higher (the next step's
jump), as the own bound does at the entry. On corridor8 that is v_max at every light, waited or not.
SUMO's red-light rule at an onset (the
launch envelope, :func:`launch_time_s`, with the vType's decel b): at the last red decision every
approaching vehicle is at least v^2 / (2 b) short of the line for its next-step speed v, so a vehicle
that waited cannot be at v_max on the line at the onset; the bound still lets it cross the light
itself dt before the onset (like the own bound) but reaches the next line no earlier than the best
launch allows (on corridor8: 500 m / 20 + 20 / (2 (2.6 + 4.5)) = 26.41 s after the last red
decision instead of 25 s after the onset). This holds for every driver that obeys SUMO's rule with
its decel (Krauss, and the MPC, whose commanded speed SUMO holds to the same rule); measured: no vehicle
of any controller beats it in the platoon sweeps. Not modelled (relaxations 3 and 4, so the bound
can only be lower than the truth): the crossing speed at the light a vehicle waited at (the bound
credits v_max there, so its followers' headway is the least one), and the decel limit (a follower
held back by its leader is credited as if it could brake freely).
Only the generated platoon (``v0`` .. ``v{n-1}``, one lane: the order cannot change) is chained; a
vehicle of a demand flow keeps its own bound.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

GAP_TOLERANCE_M = 0.5   # S0 taken this much lower by the platoon-aware bound (relaxation 1) [m]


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
    labelled not red (the row's label is the state the step into it ran under, :mod:`cosim.sim.plant`). A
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


def min_crossing_headway_s(length_m: float, min_gap_m: float, time_headway_s: float, vmax_mps: float,
                           amax_mps2: float, step_s: float) -> float:
    """h_min [s]: the least time between two front bumpers crossing one line under the gap rule
    gap >= S0 + t_hw v at SUMO's Euler steps (module docstring; ``min_gap_m`` is S0 as used, the caller
    subtracts :data:`GAP_TOLERANCE_M`).

    The leader crosses r in [0, dt] before the end of a step in which the follower moves at v. The gap
    then interpolates the two rows' gaps, so it is >= S0 + t_hw (v - a r) (the row before had at least
    v - a dt); the follower covers L + that gap moving at v for r, then at min(v_max, v + j a dt) in
    step j = 1, 2, .... The time is piecewise linear in r and in v; its minimum is taken on a grid of
    0.01 m/s x dt / 100 (plus v_max - j a dt, where the cap sets in) less 2 ms for the resolution."""
    dv = amax_mps2 * step_s
    v = np.unique(np.concatenate([np.linspace(0.0, vmax_mps, int(vmax_mps * 100) + 1),
                                  np.clip(vmax_mps - dv * np.arange(int(vmax_mps / dv) + 1), 0.0, None)]))
    v, r = (a.ravel() for a in np.meshgrid(v, np.linspace(0.0, step_s, 101)))
    need = length_m + max(min_gap_m, 0.0) + time_headway_s * np.maximum(0.0, v - amax_mps2 * r)
    first = v * r
    t = np.where(first >= need, need / np.maximum(v, 1e-12), np.inf)
    dist, clock, s = first, r.copy(), v.copy()
    for _ in range(int(math.ceil((length_m + max(min_gap_m, 0.0) + time_headway_s * vmax_mps) / (dv * step_s))) + 2):
        open_ = ~np.isfinite(t)
        if not open_.any():
            break
        s = np.minimum(vmax_mps, s + dv)
        done = open_ & (dist + s * step_s >= need)
        t[done] = clock[done] + (need[done] - dist[done]) / s[done]
        dist, clock = dist + s * step_s, clock + step_s
    return max(0.0, float(t.min()) - 2e-3)


def launch_time_s(distance_m: float, decel_mps2: float, vmax_mps: float, amax_mps2: float) -> float:
    """Least time [s] from the last red decision at a light to a line ``distance_m`` past it.

    At that instant SUMO's red-light rule holds every approaching vehicle to a next-step speed v_e it
    could still stop from before the line braking at its decel b (Euler's stop speed, itself below the
    continuous sqrt(2 b d)), so the vehicle is at least v_e^2 / (2 b) short of the line; from there its
    speed is at most min(v_max, v_e + a_max t) (a step moves at its end speed, so this is an upper
    envelope of the Euler motion). The time is the least, over v_e in [0, v_max], of the free flow over
    v_e^2 / (2 b) + distance from v_e: too slow a launch is late at the line ahead, too fast a one
    starts far back. When v_max is reached on the way the best v_e is v_max b / (a_max + b) (12.68 m/s
    for b = 4.5, a_max = 2.6, v_max = 20) and the time distance / v_max + v_max / (2 (a_max + b)).
    Minimum taken on a grid of 0.005 m/s, less 2 ms for the resolution."""
    if not math.isfinite(decel_mps2) or distance_m < 0.0:
        return 0.0
    v = np.linspace(0.0, vmax_mps, int(vmax_mps * 200) + 1)
    d = v ** 2 / (2.0 * decel_mps2) + distance_m
    d_acc = (vmax_mps ** 2 - v ** 2) / (2.0 * amax_mps2)
    t = np.where(d >= d_acc, (vmax_mps - v) / amax_mps2 + (d - d_acc) / vmax_mps,
                 (np.sqrt(v ** 2 + 2.0 * amax_mps2 * d) - v) / amax_mps2)
    return max(0.0, float(t.min()) - 2e-3)


def platoon_exit_times_lb(entries: Sequence[tuple[float, float]], lights: Sequence[Light], segment_end_m: float,
                          vmax_mps: float, amax_mps2: float, step_s: float,
                          headway_s: float, start_m: Sequence[float] | None = None,
                          decel_mps2: float = math.inf) -> list[tuple[float, list[float]]]:
    """Platoon-aware earliest exit [s] and crossing of each light ahead [s] of every vehicle, front first.

    ``entries``: (entry time [s], entry speed [m/s]) of each vehicle at x = 0 in platoon order (NaN for
    one that never entered: its bound is NaN and the next vehicle chains to the last one before it), or
    at ``start_m`` [m] (<= 0, e.g. every vehicle's state at t = 0: the platoon's scenario-level bound);
    ``lights`` as for :func:`own_exit_time_lb` (not-red windows); ``headway_s``: h_min of
    :func:`min_crossing_headway_s`. Each line (the lights with x > 0, then the segment end) is crossed
    at the earliest time in a window of :func:`crossing_windows` that is no earlier than the vehicle's
    own bound there, the free-flow arrival from its previous line, and the leader's crossing plus
    ``headway_s``; and, with a finite ``decel_mps2`` (the vType's decel b), no earlier than the launch
    envelope of the window in which it crossed the light before (:func:`launch_time_s`, counted from
    one step before that window's first logged crossing, one step earlier than the last red decision
    can be, and only from t >= 0, when the platoon is on the road): a vehicle that waited at a red
    cannot be at v_max on the line at the onset."""
    ahead = [Light(L.stop_line_m, crossing_windows(L.green_windows, step_s)) for L in lights if L.stop_line_m > 0.0]
    lines: list[tuple[float, tuple[tuple[float, float], ...] | None]] = [(L.stop_line_m, L.green_windows)
                                                                          for L in ahead]
    if not lines or segment_end_m > lines[-1][0]:
        lines.append((segment_end_m, None))
    out: list[tuple[float, list[float]]] = []
    prev: list[float] | None = None
    for i, (t0, v_entry) in enumerate(entries):
        x0 = 0.0 if start_m is None else min(float(start_m[i]), 0.0)
        if not (math.isfinite(t0) and math.isfinite(v_entry) and math.isfinite(x0)):
            out.append((math.nan, [math.nan] * len(ahead)))
            continue
        v0 = min(v_entry + amax_mps2 * step_s, vmax_mps)
        own_exit, own = exit_time_lb(x0, v0, ahead, segment_end_m, vmax_mps, amax_mps2, t0)
        own = own + [own_exit] * (len(lines) - len(own))
        t, x, times = t0, x0, []
        launch_s = -math.inf     # last red decision (conservative) of the window crossed at the line before
        for j, (line, windows) in enumerate(lines):
            # speed cap after the previous line: v^2 <= v_entry^2 + 2 a (x - x0) per row, one step of jump
            # (a dt) into the crossing step and one more from the crossing instant on (module docstring)
            v = v0 if x == x0 else min(vmax_mps, math.sqrt(v_entry ** 2 + 2.0 * amax_mps2 * (x - x0))
                                       + 2.0 * amax_mps2 * step_s)
            t = max(t + free_flow(line - x, v, vmax_mps, amax_mps2)[0], own[j])
            if math.isfinite(launch_s):
                t = max(t, launch_s + launch_time_s(line - x, decel_mps2, vmax_mps, amax_mps2))
            if prev is not None:
                t = max(t, prev[j] + headway_s)
            launch_s = -math.inf
            if windows is not None:
                t = earliest_crossing(t, windows)[0]
                if math.isfinite(decel_mps2):
                    # the platoon is on the road from t = 0: a red decided before that held nobody
                    w0 = next(a for a, b in windows if t < b)
                    launch_s = w0 - step_s if w0 - step_s >= 0.0 else -math.inf
            x = line
            times.append(t)
        prev = times
        out.append((times[-1], times[:len(ahead)]))
    return out
