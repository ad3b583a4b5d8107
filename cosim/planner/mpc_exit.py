"""Exit sprint into the last light (``mpc.exit_sprint``), the reference of the leg that ends the
measured segment.

The measured segment ends at the last stop line, so the platoon's mean exit time is the front's
crossing plus the followers' time gaps *at that line*, and a time gap is t + (L + gap) / v: crossing
the last light at 11 m/s instead of ~18.5 m/s costs every follower ~0.4 s. On the leg into the last
light:

- the group front cruises, then ramps at a_max so that at the last red instant
  (onset - dt) it sits on SUMO's stop envelope x + D(v) = line - stop_margin at ``exit_launch_mps``
  (SUMO's red-light check only binds the last red move), then keeps ramping through the green
  (:func:`cosim.planner.mpc_schedule.launch_speeds`); the fastest legal crossing at that launch
  speed;
- followers cruise, then ramp so as to reach their slot at the line at v_exit =
  ``exit_speed_share`` x v_max (:func:`cosim.planner.mpc_schedule.sprint_speeds`);
- once that green is open the target ramps at a_max to v_exit (to v_max if only
  v_max still reaches the line inside the gate), and past the segment end to v_max (a leader that
  holds its speed past the line would hold its followers).

Measured on corridor8 (5 seeds): mean exit 441.95 -> 440.38 s, fuel 260.5 -> 267 g per vehicle
(crossing at v_max); v_exit = 0.94 v_max then took 0.75 g off and 0.007 s of travel (the speed
gained at the last light is spent past the segment; below v_max a follower can still close up).

Units: times absolute [s], positions front-bumper x [m], speeds [m/s], rates [m/s^2].
"""

from __future__ import annotations

import math

import numpy as np

from cosim.results.bound import free_flow
from cosim.planner.mpc_schedule import launch_point, launch_speeds, sprint_speeds

_EPS = 1e-6


def launch_speed_mps(vmax_mps: float, amax_mps2: float, decel_mps2: float) -> float:
    """v_launch = v_max b / (a_max + b): the speed on SUMO's stop envelope at the last red instant from
    which a vehicle ramping at a_max reaches a line past the light soonest after the onset (the
    minimiser of :func:`cosim.results.bound.launch_time_s` when v_max is reached on the way; 12.68 m/s for
    v_max 20, a_max 2.6, b 4.5) [m/s]. Slower starts nearer but gains speed late; faster starts
    further back (its braking distance v^2 / (2 b) before the line)."""
    return vmax_mps * decel_mps2 / (amax_mps2 + decel_mps2)


def exit_speed_mps(pl) -> float:
    """v_exit of planner ``pl``: ``mpc.exit_speed_share`` x the road's v_max [m/s]."""
    return pl.cfg.exit_speed_share * pl.vmax


def sprint_speeds_array(t0_s: float, x0_m: float, t1_s: float, x1_m: float, times_s: np.ndarray,
                        v_exit_mps: float, accel_mps2: float) -> np.ndarray | None:
    """:func:`~cosim.planner.mpc_schedule.sprint_speeds` over a numpy array of times, as an array: the same arithmetic per element
    (the planner's C path, :mod:`cosim.planner.mpc_reference_fast`) [m/s]."""
    T, D, a = t1_s - t0_s, x1_m - x0_m, accel_mps2
    if T <= _EPS or D <= 0.0 or v_exit_mps * T <= D:
        return None
    disc = a * a * T * T - 2.0 * a * (v_exit_mps * T - D)
    if disc >= 0.0:
        u = a * T - math.sqrt(disc)
        v_c = v_exit_mps - u
    else:
        v_c = (D - 0.5 * a * T * T) / T
        u = a * T
    if v_c < 0.0:
        return None
    t_ramp = t1_s - u / a
    return np.where(times_s <= t_ramp, v_c, np.minimum(v_c + a * (times_s - t_ramp), v_c + u))


def launch_speeds_array(t0_s: float, x0_m: float, onset_s: float, line_m: float, times_s: np.ndarray,
                        v_launch_mps: float, accel_mps2: float, decel_mps2: float, step_s: float,
                        stop_margin_m: float, vmax_mps: float) -> np.ndarray | None:
    """:func:`~cosim.planner.mpc_schedule.launch_speeds` over a numpy array of times, as an array (same arithmetic) [m/s]."""
    t_l, x_l = launch_point(onset_s, line_m, v_launch_mps, decel_mps2, step_s, stop_margin_m)
    sp = sprint_speeds_array(t0_s, x0_m, t_l, x_l, times_s, v_launch_mps, accel_mps2)
    if sp is None:
        return None
    return np.where(times_s <= t_l, sp, np.minimum(vmax_mps, v_launch_mps + accel_mps2 * (times_s - t_l)))


def exit_speeds(pl, t: float, x: float, v: float, dt: float, pts, gates, taus: np.ndarray,
                v_ref: np.ndarray, arrays: bool = False) -> tuple[np.ndarray, bool]:
    """(target speeds at ``taus``, sprinting) of planner ``pl``
    (:class:`cosim.planner.mpc_reference.Planner`) at (t, x, v) on the leg into the last light,
    whose taut string ends with the points ``pts`` (time [s], position [m]) at the ``gates``;
    ``v_ref`` (the taut string's speeds) is kept before the leg and where no sprint fits.
    ``sprinting``: the last green is open, and the target ramps at a_max. ``arrays``: the profiles as
    numpy arrays (:func:`sprint_speeds_array`, :func:`launch_speeds_array`: the same values; the C
    path's planner) instead of the per-stage lists."""
    cfg = pl.cfg
    (ta, xa), (tb, xb) = pts[-2], pts[-1]
    sp, g, sprint = None, gates[-1], False
    v_exit = exit_speed_mps(pl)
    if pl.slot.rank == 0 and g.onset_s > t + dt + _EPS:
        sp = (launch_speeds_array if arrays else launch_speeds)(
            ta, xa, g.onset_s, xb, taus, min(cfg.exit_launch_mps, v_exit), pl.sprint_accel, pl.decel, dt,
            cfg.stop_margin_m, v_exit)
    if sp is None:
        sp = (sprint_speeds_array if arrays else sprint_speeds)(ta, xa, tb, xb, taus, v_exit, pl.sprint_accel)
    if len(gates) == 1 and g.onset_s <= t + dt + _EPS:
        sprint = True
        # up to v_exit, unless only v_max still reaches the line inside the gate (a group passing
        # two lights per green: at v_exit the 6th of 8 missed the last one, corridor8 at green 30 s)
        T = max(g.hi_s - t, dt)
        cap = v_exit if free_flow(g.stop_line_m - x, v, v_exit, pl.go_accel)[0] <= T else pl.vmax
        sp = np.minimum(cap, v + pl.go_accel * (taus - t))
        sp = sp if arrays else list(sp)
    if sp is None:
        return v_ref, sprint
    return np.where(taus > ta, np.asarray(sp), v_ref), sprint


def exit_args(pl, t: float, x: float, v: float, dt: float, gates) -> tuple | None:
    """The exit sprint's parameters for the C kernels (``mpc_exit.c``): (mode, onset [s], v_launch [m/s],
    a_max [m/s^2], decel [m/s^2], v_exit [m/s], the open green's cap [m/s], go_accel [m/s^2],
    sprinting), as :func:`exit_speeds` decides them from planner ``pl`` at (t, x, v) and the ``gates``
    (mode 1: the group front's launch, 0: the sprint, 2: the open green's ramp); None where the Python
    raises (a zero a_max or decel)."""
    g = gates[-1]
    v_exit = exit_speed_mps(pl)
    accel = pl.sprint_accel
    mode = 1 if pl.slot.rank == 0 and g.onset_s > t + dt + _EPS else 0
    if accel == 0.0 or (mode == 1 and pl.decel == 0.0):
        return None
    cap, sprint = 0.0, False
    if len(gates) == 1 and g.onset_s <= t + dt + _EPS:
        sprint, mode = True, 2
        T = max(g.hi_s - t, dt)
        cap = v_exit if free_flow(g.stop_line_m - x, v, v_exit, pl.go_accel)[0] <= T else pl.vmax
    return mode, g.onset_s, min(pl.cfg.exit_launch_mps, v_exit), accel, pl.decel, v_exit, cap, pl.go_accel, sprint


def exit_speeds_into(lib, pl, t: float, x: float, v: float, dt: float, flat, gates, taus: np.ndarray,
                     v_ref: np.ndarray) -> bool | None:
    """:func:`exit_speeds` with ``arrays=True`` in C (``mpc_exit.c`` in the reference planner's extension
    ``lib``, :func:`cosim.planner.mpc_reference_fast.library`): the profile is written into ``v_ref``
    in place (the same doubles as the returned array of :func:`exit_speeds`), and the result is
    ``sprinting``; None (``v_ref`` untouched) where the Python raises (a zero a_max or decel), which
    then runs it. ``flat``: the taut string's points flat (t0, x0, t1, x1, ...; time [s], position [m],
    at least two); ``taus`` and ``v_ref`` are contiguous float64 arrays of one length."""
    ex = exit_args(pl, t, x, v, dt, gates)
    if ex is None:
        return None
    mode, onset, v_launch, accel, decel, v_exit, cap, go_accel, sprint = ex
    ta, xa, tb, xb = flat[-4:]
    lib.exit(taus, v_ref, ta, xa, tb, xb, mode, onset, v_launch, accel, decel, dt, pl.cfg.stop_margin_m, v_exit, cap,
             v, go_accel, t)
    return sprint
