"""Target speed, speed window and control bounds from SPaT (eqs. 3-6 of the paper).

The paper writes eqs. 3-4 for one global clock (red first, cycle t_cy, cycle counter K_w). Here they
are generalised to the green windows that the observation carries for the vehicle's *next* light,
read from SUMO with that light's own program and offset (absolute times [start_s, end_s)):

- **Window choice.** The chosen window is the first one the vehicle can still reach: its earliest
  arrival (accelerate at a_max up to v_max, then cruise; :func:`cosim.results.bound.free_flow`) must come
  before the window's *effective end*. When the current green cannot be reached below v_max, the
  next one is taken (the paper's "otherwise" branches, K_w -> K_w + 1).
- **Effective end (a deliberate margin).** A green with no yellow ends in red, and SUMO brakes a
  vehicle that has not passed the line when the state turns red, even if that takes an impossible
  emergency stop (../shared/NOTES.md). With a yellow, SUMO also stops whoever can stop. An arrival in
  the last instant is therefore treated as infeasible: every window ends ``end_margin_s`` early
  (default :data:`END_MARGIN_S`).
- **Eq. 3, target speed.** If the chosen window opens in the future (red now, or the current green
  is missed), v_tar = d / (start - t): arrive at the green onset. If the vehicle is inside a green it
  can make, v_tar = v_max. Clipped to [v_min, v_max].
- **Eq. 4, speed window.** v_u = v_tar and v_l = d / (end_eff - t): arrive before the (effective)
  end. Clipped so that v_min <= v_l <= v_u.
- **Eq. 5-6, control bounds.** The window becomes bounds on the next speed, hence on the traction
  force per unit mass u = a - p_hat with p_hat the resistance of eq. 1 (negative).
- ``must_wait`` is True when the chosen window opens after now: the vehicle must not cross the stop
  line before ``start_s`` (the hard stop-line constraint of the MPC and the CCC stop cap).

Hand-checkable cases are in ``tests/test_window.py``: red, green reachable, green missed and the
vehicle standing at the stop line.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

from cosim.results.bound import free_flow
from cosim.sim.observation import Observation

END_MARGIN_S = 1.0    # an arrival within this time of a window's end counts as a miss [s]
_EPS_S = 1e-6


@dataclass(frozen=True)
class SpeedWindow:
    """Eqs. 3-4 for one vehicle and its next light."""

    target_mps: float     # v_tar of eq. 3 [m/s]
    lower_mps: float      # v_l of eq. 4 [m/s]
    upper_mps: float      # v_u of eq. 4 (= v_tar) [m/s]
    must_wait: bool       # the chosen window opens after now: do not cross before start_s
    start_s: float        # chosen green window, absolute [s]
    end_s: float          # its effective end (green end - margin), absolute [s]
    index: int            # position of the chosen window in the observation's list


def effective_windows(windows: Sequence[tuple[float, float]], end_margin_s: float) -> list[tuple[float, float]]:
    """Green windows with their end pulled in by ``end_margin_s``; windows that vanish are dropped [s]."""
    return [(a, b - end_margin_s) for a, b in windows if b - end_margin_s > a]


def earliest_arrival_s(t_s: float, distance_m: float, speed_mps: float, vmax_mps: float,
                       amax_mps2: float) -> float:
    """Earliest absolute time the front bumper can reach a stop line ``distance_m`` ahead [s]."""
    return t_s + free_flow(distance_m, speed_mps, vmax_mps, amax_mps2)[0]


def choose_window(t_s: float, distance_m: float, speed_mps: float, windows: Sequence[tuple[float, float]],
                  vmax_mps: float, amax_mps2: float, end_margin_s: float = END_MARGIN_S) -> int:
    """Index (in ``windows``) of the first green window still reachable before its effective end.

    Returns the last window if none is (the SPaT horizon is then too short; callers treat the
    result as a must-wait window)."""
    arrive = earliest_arrival_s(t_s, distance_m, speed_mps, vmax_mps, amax_mps2)
    for i, (a, b) in enumerate(windows):
        if b - end_margin_s > max(a, arrive) + _EPS_S:
            return i
    return len(windows) - 1


def target_speed_mps(t_s: float, distance_m: float, start_s: float, vmax_mps: float, vmin_mps: float) -> float:
    """Eq. 3: arrive at the green onset if the window opens later, else drive at v_max [m/s]."""
    if start_s > t_s + _EPS_S:
        v = distance_m / (start_s - t_s)
    else:
        v = vmax_mps
    return min(max(v, vmin_mps), vmax_mps)


def lower_speed_mps(t_s: float, distance_m: float, end_eff_s: float, vmin_mps: float, upper_mps: float) -> float:
    """Eq. 4: the slowest average speed that still arrives before the effective end [m/s]."""
    left = end_eff_s - t_s
    v = distance_m / left if left > _EPS_S else upper_mps
    return min(max(v, vmin_mps), upper_mps)


def speed_window(t_s: float, distance_m: float, speed_mps: float, windows: Sequence[tuple[float, float]],
                 vmax_mps: float, vmin_mps: float, amax_mps2: float,
                 end_margin_s: float = END_MARGIN_S) -> SpeedWindow:
    """Eqs. 3-4 from the green windows of the next light (absolute [start, end) times)."""
    if not windows:
        return SpeedWindow(vmax_mps, vmin_mps, vmax_mps, False, t_s, float("inf"), -1)
    i = choose_window(t_s, distance_m, speed_mps, windows, vmax_mps, amax_mps2, end_margin_s)
    start, end = windows[i]
    end_eff = end - end_margin_s
    v_u = target_speed_mps(t_s, distance_m, start, vmax_mps, vmin_mps)
    v_l = lower_speed_mps(t_s, distance_m, end_eff, vmin_mps, v_u)
    return SpeedWindow(v_u, v_l, v_u, start > t_s + _EPS_S, start, end_eff, i)


def target_speed_window(obs: Observation, end_margin_s: float = END_MARGIN_S) -> SpeedWindow:
    """Eqs. 3-4 for ``obs``'s next light (``obs.signal`` must not be None)."""
    sig = obs.signal
    assert sig is not None, "target_speed_window needs a light ahead"
    wins = [(w.start_s, w.end_s) for w in sig.green_windows]
    return speed_window(obs.time_s, sig.distance_m, obs.speed_mps, wins, obs.speed_limit_mps,
                        obs.min_speed_mps, obs.max_accel_mps2, end_margin_s)


def resistance_mps2(speed_mps: float, mass_kg: float, frontal_area_m2: float, drag_coefficient: float,
                    air_density_kgpm3: float, rolling_resistance: float, road_grade_rad: float = 0.0,
                    g_mps2: float = 9.81) -> float:
    """p_hat of eq. 5: -(1/2M) C_d rho A v^2 - mu g - g sin(theta) [m/s^2] (negative)."""
    import math

    return (-0.5 * drag_coefficient * air_density_kgpm3 * frontal_area_m2 * speed_mps ** 2 / mass_kg
            - rolling_resistance * g_mps2 * math.cos(road_grade_rad) - g_mps2 * math.sin(road_grade_rad))


def control_bounds(lower_mps: float, upper_mps: float, speed_prev_mps: float, step_s: float, p_hat_mps2: float,
                   u_min_mps2: float, u_max_mps2: float) -> tuple[float, float]:
    """Eq. 6: bounds on the traction force per unit mass u [m/s^2] that keep v(t) in [v_l, v_u].

    (v_l - v(t-1))/dt - p_hat <= u <= (v_u - v(t-1))/dt - p_hat, intersected with [u_min, u_max].
    If the intersection is empty (the window cannot be reached in one step), the bound nearest to
    the window is returned for both ends."""
    lo = (lower_mps - speed_prev_mps) / step_s - p_hat_mps2
    hi = (upper_mps - speed_prev_mps) / step_s - p_hat_mps2
    lo_c, hi_c = max(lo, u_min_mps2), min(hi, u_max_mps2)
    if lo_c > hi_c:
        u = u_max_mps2 if lo > u_max_mps2 else u_min_mps2
        return u, u
    return lo_c, hi_c
