"""Crossing profile of a platoon that does not fit one green at the nominal crossing speed (issue 14).

At the nominal crossing speed v_cross = light spacing / cycle (11.1 m/s on corridor8) the hard gap
S0 + t_hw v asks a follower for h = t_hw + (L + S0) / v = 1.46 s at the line, so 9 vehicles pass a
15 s green. Crossing faster packs more: at v_fast = ``mpc.overflow_cross_share`` x v_max (18.5 m/s)
the hard-gap headway is 1.195 s. Only when the platoon overflows one green at v_cross (a platoon that
fits keeps the taut-string schedule exactly), every light is crossed so:

- **sizing** (:func:`overflow_sizing`): the group front launches on SUMO's stop envelope at
  v_max b / (a_max + b) (12.68 m/s, :func:`cosim.planner.mpc_exit.launch_speed_mps`) at the last
  red instant and ramps at ``mpc.overflow_ramp_mps2`` (2.2 m/s^2) up to v_fast: it crosses
  :func:`launch_delay_s` after the onset (0.643 s); the followers cross one hard-gap headway h
  apart at v_fast (gap margin included) plus the measured lag ``mpc.overflow_follow_lag_s``.
  Capacity = floor((green - end margin - delay) / (h + lag)) + 1, end margin dt + 0.1 s
  (:func:`cosim.planner.settings.overflow_end_margin_s`):
  12 at a 15 s green, 8 at 10 s, 9 at 12 s usable (600 m, yellow 3 s) on corridor8's road;
- **profile** (:func:`valley_speeds`): after its crossing every vehicle holds v_fast until its
  group's tail has crossed (its own crossing + ``behind`` headways), so nobody brakes a follower
  before its line, if the front's leg still fits a slow-down after that hold
  (:func:`tail_hold_fits`); else (a short leg: 400 m at a 45 s cycle) each vehicle holds only
  ``behind`` x (h - dt) (:func:`wave_hold_s`): a follower at the hard gap copies the slow-down one
  step later, so the wave reaches the tail just after it has crossed; less the slack the green leaves
  behind the group's tail (its usable end past the tail's slot: a tail that the wave reaches that
  much early still crosses in time). A group front counts its hold from its own crossing (one that
  reaches an open green late crosses on arrival, not at the onset + launch delay) and holds only for
  those of its group that still fit that green behind it; then it slows at
  ``mpc.reference_firm_decel_mps2`` to
  the cruise speed that, with the ramp at the end, meets the next crossing: the front's launch point
  (onset - dt, on the stop envelope, at the launch speed) or a follower's earliest slot at the line at
  v_fast.

Units: times absolute [s], positions front-bumper x [m], speeds [m/s], rates [m/s^2].
"""

from __future__ import annotations

import math
from bisect import bisect_left

import numpy as np

from cosim.planner.mpc_exit import exit_speed_mps
from cosim.planner.mpc_schedule import crossing_headway_s, group_capacity, launch_point

_EPS = 1e-6


def launch_delay_s(v_launch_mps: float, accel_mps2: float, decel_mps2: float, step_s: float,
                   stop_margin_m: float, v_top_mps: float) -> float:
    """Crossing time after the onset of a front that launches at ``v_launch_mps`` (:func:`launch_point`)
    and ramps at ``accel_mps2`` up to ``v_top_mps`` (continuous kinematics) [s]."""
    _, x_l = launch_point(0.0, 0.0, v_launch_mps, decel_mps2, step_s, stop_margin_m)
    d, v0, a = -x_l, v_launch_mps, accel_mps2
    t_top = max(v_top_mps - v0, 0.0) / a
    d_top = v0 * t_top + 0.5 * a * t_top ** 2
    if d <= d_top:
        t = (-v0 + math.sqrt(v0 * v0 + 2.0 * a * d)) / a
    else:
        t = t_top + (d - d_top) / max(v_top_mps, 1.0)
    return t - step_s


def overflow_sizing(vehicles: int, green_s: float, cross_mps: float, launch_mps: float, accel_mps2: float,
                    decel_mps2: float, step_s: float, stop_margin_m: float, time_headway_s: float,
                    length_m: float, min_gap_m: float, gap_margin_m: float, buffer_m: float,
                    end_margin_s: float, lag_s: float = 0.0) -> tuple[float, float, int]:
    """(front delay after the onset [s], hard-gap crossing headway at ``cross_mps`` [s], group
    capacity [-]) of an overflowing platoon (module docstring); the capacity counts each follower
    ``lag_s`` behind the hard gap (``mpc.overflow_follow_lag_s``)."""
    delay = launch_delay_s(min(launch_mps, cross_mps), accel_mps2, decel_mps2, step_s, stop_margin_m, cross_mps)
    h = crossing_headway_s(time_headway_s, length_m, min_gap_m + gap_margin_m, buffer_m, cross_mps)
    return delay, h, min(vehicles, group_capacity(green_s, h + lag_s, delay, end_margin_s))


def _bisect(f, lo: float, hi: float, iters: int = 48) -> float:
    """The point of [lo, hi] where the increasing ``f`` crosses 0 (f(lo) <= 0 <= f(hi))."""
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if f(mid) < 0.0 else (lo, mid)
    return 0.5 * (lo + hi)


def valley_speeds(t0_s: float, x0_m: float, v0_mps: float, t1_s: float, x1_m: float, v1_mps: float,
                  decel_mps2: float, accel_mps2: float, times_s, vmax_mps: float = math.inf) -> list[float] | None:
    """Speeds of a leg from (t0, x0) at ``v0`` to (t1, x1) at ``v1``: a ramp to a cruise speed c
    (at ``decel`` down, ``accel`` up), a cruise, a ramp to v1. With rates r1, r2 of the two ramps the
    leg covers D(c) = c T + (v0 - c)|v0 - c| / (2 r1) + (v1 - c)|v1 - c| / (2 r2), increasing in c
    while the ramps fit T (dD/dc = the cruise time): c by bisection, 0 <= c <= v_max. None if no
    such c exists. Before t0: v0; beyond t1: v1."""
    T, D, d, a = t1_s - t0_s, x1_m - x0_m, decel_mps2, accel_mps2
    if T <= _EPS or D <= 0.0:
        return None

    def ramps(c):                              # time of the two ramps [s]
        return (abs(v0_mps - c) / (d if c < v0_mps else a)) + (abs(v1_mps - c) / (a if v1_mps > c else d))

    def dist(c):
        r1, r2 = (d if c < v0_mps else a), (a if v1_mps > c else d)
        return c * T + (v0_mps - c) * abs(v0_mps - c) / (2 * r1) + (v1_mps - c) * abs(v1_mps - c) / (2 * r2) - D

    c_m = min((v0_mps, v1_mps), key=ramps)
    if ramps(c_m) > T + _EPS:
        return None
    top = max(v0_mps, v1_mps) + (a + d) * T
    c_hi = min(vmax_mps, _bisect(lambda c: ramps(c) - T, c_m, top))
    c_lo = max(0.0, -_bisect(lambda c: ramps(-c) - T, -c_m, top))
    if c_hi < c_lo or dist(c_lo) > _EPS or dist(c_hi) < -_EPS:
        return None
    c = _bisect(dist, c_lo, c_hi)
    r1, r2 = (d if c < v0_mps else a), (a if v1_mps > c else d)
    t_c, t_r = t0_s + abs(v0_mps - c) / r1, t1_s - abs(v1_mps - c) / r2
    s1, s2 = (1.0 if c > v0_mps else -1.0) * r1, (1.0 if v1_mps > c else -1.0) * r2
    out = []
    for t in times_s:
        if t <= t0_s:
            out.append(v0_mps)
        elif t < t_c:
            out.append(v0_mps + s1 * (t - t0_s))
        elif t <= t_r:
            out.append(c)
        elif t <= t1_s:
            out.append(c + s2 * (t - t_r))
        else:
            out.append(v1_mps)
    return out


def overflow_speeds(t_s: float, x_m: float, v_mps: float, hold: tuple[float, float] | None, target, times_s,
                    v_top_mps: float, accel_mps2: float, decel_mps2: float, vmax_mps: float,
                    step_floor_s: float = 0.5, valley=valley_speeds) -> list[float]:
    """Target speeds of an overflowing platoon's vehicle on its leg into the next crossing.

    ``hold`` = (until [s], speed [m/s]) while the vehicle still holds its crossing speed for its
    group's tail (None once done); ``target`` = (t1, x1, v1) where the leg ends: the front's launch
    point or the follower's slot at the line. Beyond t1 the ramp goes on at ``accel`` up to
    ``v_top_mps`` (a follower is already there). The cruise of a late leg may go up to ``vmax_mps``
    (the road's limit); a leg too short for the ramps cruises at its average speed (T at least
    ``step_floor_s``). ``valley``: :func:`valley_speeds` or its C twin (the same doubles)."""
    t1, x1, v1 = target
    t0, x0, v0 = t_s, x_m, v_mps
    if hold is not None and hold[0] > t_s:
        t0, v0 = hold[0], hold[1]
        x0 = x_m + v0 * (t0 - t_s)
    sp = valley(t0, x0, v0, t1, x1, v1, decel_mps2, accel_mps2, times_s, vmax_mps)
    if sp is None:
        # no such leg (too short for its ramps): cruise at the leg's average speed, then go on
        # from v1 (the hard stop-line bound still holds the vehicle behind a red line)
        pace = min(vmax_mps, max(0.0, (x1 - x0) / max(t1 - t0, step_floor_s)))
        sp = [v0 if t <= t0 else pace for t in times_s]
    return [min(v_top_mps, v1 + accel_mps2 * (t - t1)) if t > t1 else s for s, t in zip(sp, times_s)]


def top_and_launch_mps(pl, last: bool) -> tuple[float, float]:
    """(v_top, v_launch) of planner ``pl`` at a light [m/s]: the crossing speed (the exit speed at the
    segment's last light, ``last``, else v_fast) and the speed a group front launches at on the stop
    envelope (``mpc.exit_launch_mps`` at the last light, else the planner's launch speed), at most
    v_top."""
    v_top = exit_speed_mps(pl) if last else pl.v_fast
    return v_top, min(pl.cfg.exit_launch_mps if last else pl.launch_mps, v_top)


def wave_hold_s(pl, step_s: float, behind: int | None = None) -> float:
    """Time after its crossing over which a vehicle of planner ``pl``'s group holds its crossing speed
    where the tail hold does not fit [s]: ``behind`` x (h - dt), with h the hard-gap crossing headway
    and dt the control step. A follower at the hard gap S0 + t_hw v (plus ``mpc.gap_margin_m``) has no
    slack to wait: it copies its leader's slow-down within one step, so a slow-down started at t
    reaches the vehicle j places back at t + j dt while that one crosses j h after its leader
    (measured on 450 m x 16 vehicles at 25/20 s: the wave ran back 0.5 s per vehicle). Holding
    ``behind`` (h - dt) lets the group's tail cross before the wave reaches it; each vehicle's hold
    then ends one step after its leader's, which is the wave itself. Newell's copy (t_hw later, one
    jam spacing back, the earlier space hold) assumed a slack follower: the wave outran the crossings
    and the last of 16 slowed from 17.7 to 12.6 m/s before its line and met the red. ``behind``: the
    vehicles of the group still behind in this green (default: the slot's)."""
    n = pl.slot.behind if behind is None else behind
    return n * max(pl.hard_headway_s - step_s, 0.0)


def tail_hold_fits(pl, obs, gate, next_gate, v_top_mps: float, valley=valley_speeds) -> bool:
    """True if the group front of planner ``pl``'s group at ``gate`` can still hold ``v_top_mps`` until
    the group's tail has crossed (every vehicle of the group slows at once, so every gap opens) and then
    slow down into its launch at ``next_gate``: a :func:`valley_speeds` leg exists from the end of that
    hold to the launch point. Every vehicle of the group computes the same front (its gate's onset, the
    group's size, the sized front delay and headway), so the group decides alike. False: a 400 m leg
    (12 vehicles, cycle 45 s): the hold ends 244 m past the line and no slow-down reaches the launch."""
    cfg, dt = pl.cfg, obs.step_s
    size = pl.slot.rank + pl.slot.behind + 1
    t0 = gate.onset_s + pl.front_delay_s + (size - 1) * pl.hard_headway_s
    x0 = gate.stop_line_m + v_top_mps * (t0 - gate.onset_s - pl.front_delay_s)
    last = cfg.exit_sprint and next_gate.stop_line_m >= obs.segment_end_m - 0.5
    v1 = top_and_launch_mps(pl, last)[1]
    t1, x1 = launch_point(next_gate.onset_s, next_gate.stop_line_m, v1, pl.decel, dt, cfg.stop_margin_m)
    return valley(t0, x0, v_top_mps, t1, x1, v1, cfg.reference_firm_decel_mps2, pl.overflow_ramp, (),
                  pl.vmax) is not None


def leader_offset_s(pl, t: float, x_l: float, v_l: float) -> float:
    """Planner ``pl`` of an overflowing platoon: the leader's measured offset behind its window's group
    front at the last light it passed: its crossing (recorded the first step it is seen past the
    line) less the onset and the front's launch delay [s]; +inf before it has passed any. A leader
    that no longer fitted its group's window heads the next one, so its sized offset overstates it."""
    for p, lp in pl.programs.items():
        if p < x_l - _EPS and p not in pl._leader_cross:
            pl._leader_cross[p] = t - (x_l - p) / max(v_l, 1.0)
    passed = [p for p in pl._leader_cross if p < x_l - _EPS]
    if not passed:
        return math.inf
    p = max(passed)
    lp, tc = pl.programs[p], pl._leader_cross[p]
    n = math.floor((tc - lp.offset_s - lp.red_s) / lp.cycle_s + 1e-9)
    return max(0.0, tc - lp.window(n)[0] - pl.front_delay_s)


def leader_offset_bisect_s(pl, t: float, x_l: float, v_l: float) -> float:
    """:func:`leader_offset_s` with the lights the leader has passed found by bisection on the planner's
    stop lines (sorted once per new light: ``pl.programs`` only gains lines) instead of a pass over all
    of them and of the recorded crossings: every line before ``x_l - 1e-6`` gets its crossing recorded
    (the same double; the order of the records does not matter), and the last of them is the one
    :func:`leader_offset_s` takes (the recorded lines are program lines). The same value [s]."""
    progs, cross = pl.programs, pl._leader_cross
    lines = getattr(pl, "_sorted_lines", None)
    if lines is None or len(lines) != len(progs):
        lines = pl._sorted_lines = tuple(sorted(progs))
    k = bisect_left(lines, x_l - _EPS)
    if k == 0:
        return math.inf
    for p in lines[:k]:
        if p not in cross:
            cross[p] = t - (x_l - p) / max(v_l, 1.0)
    p = lines[k - 1]
    lp, tc = progs[p], cross[p]
    n = math.floor((tc - lp.offset_s - lp.red_s) / lp.cycle_s + 1e-9)
    return max(0.0, tc - lp.window(n)[0] - pl.front_delay_s)


def overflow_reference(pl, obs, gates, taus: np.ndarray, v_ref: np.ndarray, heads: bool,
                       valley=valley_speeds, speeds=None) -> np.ndarray | None:
    """Target speeds [m/s] at ``taus`` of planner ``pl`` (:class:`cosim.planner.mpc_reference.Planner`)
    in an overflowing platoon (module docstring): hold v_fast after a crossing until the group's tail
    has crossed, slow in a planned way, then launch (``heads``: no leader in this green) or sprint
    (follower, to its gate's earliest slot) into the next light at v_fast, ramping at
    ``mpc.overflow_ramp_mps2``; into the last light at the exit sprint's launch speed, up to v_exit.
    ``v_ref``: the taut string's speeds. None: keep the taut string (the last green is open).
    ``valley`` / ``speeds``: :func:`valley_speeds` / :func:`overflow_speeds` (None) or their C twins
    (cosim/planner/mpc_overflow.c, the same doubles)."""
    t, x, v, dt = obs.time_s, obs.position_m, obs.speed_mps, obs.step_s
    cfg, g = pl.cfg, gates[0]
    last = len(gates) == 1 and cfg.exit_sprint and g.stop_line_m >= obs.segment_end_m - 0.5
    if last and g.onset_s <= t + dt + _EPS:
        return None
    hold = None
    for p in [p for p in pl._holds if p < x]:     # the light just crossed: hold for the group's tail
        h = pl._holds.pop(p) if t >= pl._holds[p][0] else pl._holds[p]
        hold = h if t < h[0] else hold
    v_top, v_launch = top_and_launch_mps(pl, last)
    line = g.stop_line_m
    if heads:                                     # launch on the stop envelope at onset - dt
        v1 = v_launch
        t1, x1 = launch_point(g.onset_s, line, v1, pl.decel, dt, cfg.stop_margin_m)
        t_cross = g.onset_s + pl.front_delay_s
        if t1 <= t + _EPS or x1 <= x + _EPS:      # launched: keep ramping
            t1, x1, v1 = t, x, min(max(v, v1), v_top)
    else:                                         # the follower's slot at the line: its gate's earliest
        t_cross = t1 = g.lo_s                     # (the far edge, one SPaT tick later, cost 0.05-0.09 s each)
        x1, v1 = line, v_top
    # the group slows one after the other where the tail hold does not fit: the wave one step per
    # vehicle behind the tail, less by the slack the group's green leaves its tail (its usable end past
    # the tail's slot)
    wave = not last and len(gates) >= 2 and not tail_hold_fits(pl, obs, g, gates[1], v_top, valley)

    def hold_end(tc: float, behind: int) -> float:
        tail = tc + behind * pl.hard_headway_s
        if not wave:
            return tail
        return tc + max(wave_hold_s(pl, dt, behind) - max(g.end_s - tail, 0.0), 0.0)

    end = hold_end(t_cross, pl.slot.behind)
    # the hold past the line counts from the crossing itself: a front that reaches an open green late
    # (free flow from the start or the previous light) crosses on arrival, not at the onset + launch
    # delay; it holds for those of its group behind that still fit the green after it, one hard-gap
    # headway each, and its tail has that much less slack (450 m x 16 at 25/20 s: the hold counted
    # from the onset ended 5.7 s early and the tail met the red; a front that passes a second light
    # late in the same green has nobody of its group behind there). The step before the line, this
    # arrival is its crossing.
    t_real = max(t_cross, t + max(line - x, 0.0) / max(v, 1.0)) if heads else t_cross
    if t_real > t_cross:
        fit = math.floor(max(g.end_s - t_real, 0.0) / pl.hard_headway_s + _EPS)
        pl._holds[line] = (hold_end(t_real, min(pl.slot.behind, fit)), v_top)
    else:
        pl._holds[line] = (end, v_top)
    sp = (speeds or overflow_speeds)(t, x, v, hold, (t1, x1, v1), taus, v_top, pl.overflow_ramp,
                         cfg.reference_firm_decel_mps2, pl.vmax, dt, valley)
    out = np.asarray(sp)
    if not last:                                  # beyond this crossing: hold, then slow down
        out = np.where(taus > end, np.maximum(v_ref, v_top - cfg.reference_firm_decel_mps2 * (taus - end)),
                       out)
    return out


def overflow_args(pl, obs, gates, heads: bool) -> tuple | None:
    """The C twin's view of :func:`overflow_reference` for planner ``pl`` (mpc_overflow.c's ``over_core``):
    None where it keeps the taut string (the last green is open), else (the lights past whose hold has
    ended, to drop from ``pl._holds`` once the profile is made, and over_core's 29 arguments: the
    observation, the hold past the light just crossed, the gate and the next one, the planner's
    speeds, rates and sizing). Reads only; the hold bookkeeping is :func:`store_hold`'s."""
    t, x, dt = obs.time_s, obs.position_m, obs.step_s
    cfg, g = pl.cfg, gates[0]
    last = len(gates) == 1 and cfg.exit_sprint and g.stop_line_m >= obs.segment_end_m - 0.5
    if last and g.onset_s <= t + dt + _EPS:
        return None
    hold, done = None, ()
    for p, h in pl._holds.items():                # overflow_reference's loop, its pops left for later
        if p < x:
            if t >= h[0]:
                done += (p,)
            elif t < h[0]:
                hold = h
    slot = pl.slot
    if len(gates) >= 2:
        nxt = gates[1]
        has_next, n_line, n_onset = True, nxt.stop_line_m, nxt.onset_s
        n_last = cfg.exit_sprint and n_line >= obs.segment_end_m - 0.5
    else:
        has_next, n_line, n_onset, n_last = False, 0.0, 0.0, False
    return done, (t, x, obs.speed_mps, dt, None if hold is None else hold[0], 0.0 if hold is None else hold[1],
                  heads, last, slot.behind, slot.rank, g.stop_line_m, g.onset_s, g.lo_s, g.end_s, has_next, n_line,
                  n_onset, n_last, pl.vmax, cfg.exit_speed_share, pl.v_fast, cfg.exit_launch_mps, pl.launch_mps,
                  pl.decel, cfg.stop_margin_m, pl.front_delay_s, pl.hard_headway_s, cfg.reference_firm_decel_mps2,
                  pl.overflow_ramp)


def store_hold(pl, done: tuple, line_m: float, hold: tuple[float, float]) -> None:
    """:func:`overflow_reference`'s hold bookkeeping after its C twin made the profile: the ended holds
    (``done``, from :func:`overflow_args`) dropped, the hold past ``line_m`` ((until [s], speed [m/s]))
    stored."""
    holds = pl._holds
    for p in done:
        del holds[p]
    holds[line_m] = hold


def overflow_reference_c(lib, pl, obs, gates, block: np.ndarray, heads: bool) -> bool | None:
    """:func:`overflow_reference` with its arithmetic in one C call (``overflow_ref``, mpc_overflow.c in
    the reference planner's extension ``lib``, operation by operation: the same doubles), its profile
    written into ``block[1]`` in place (which holds the v_ref it starts from; ``block[0]``: the stage
    times). True: ``block[1]`` is the overflow profile; False: keep the taut string (its None);
    None: the C call declined (where the Python raises or may raise), nothing changed, so the caller
    runs :func:`overflow_reference`. The hold bookkeeping (``pl._holds``) stays Python
    (:func:`overflow_args`, :func:`store_hold`)."""
    args = overflow_args(pl, obs, gates, heads)
    if args is None:
        return False
    got = lib.overflow_ref(block, *args[1])
    if got is None:
        return None
    store_hold(pl, args[0], gates[0].stop_line_m, got)
    return True
