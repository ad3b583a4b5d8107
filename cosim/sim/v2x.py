"""V2I (SPaT) and V2V views built from plant data: the inputs of eqs. 3-7.

Pure functions of arrays and :class:`~cosim.sim.signal_program.SignalProgram` objects read back from SUMO; no
simulator import, so they are tested with hand-made data.

Route frame. Every vehicle sees the road along its own route: a position is the distance driven
(SUMO's odometer) plus a per-vehicle offset chosen so that the first observation equals the vehicle's
geometric x (on a straight corridor along +x the frame *is* x; elsewhere the origin is arbitrary and
only differences matter). A stop line's position is fixed when the light first appears on the
vehicle's route (position + distance from ``getNextTLS``), so it is the same number every step. The
leader's V2V plan is shifted into the follower's frame through the measured gap
(:func:`leader_view_route`).
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass

from cosim.sim.observation import GreenWindow, LeaderView, LightSpat, Observation, SignalView, frozen_maker
from cosim.sim.signal_program import SignalProgram

WINDOW_HORIZON_S = 400.0   # SPaT look-ahead carried in each observation [s]
_new_leader = frozen_maker(LeaderView)      # observation.frozen_new, kept


@dataclass(frozen=True)
class Corridor:
    """What the loop knows about the road: stop lines (ascending) and their programs."""

    programs: tuple[SignalProgram, ...]
    segment_end_m: float
    stop_lines_m: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "stop_lines_m", tuple(p.stop_line_m for p in self.programs))

    @classmethod
    def from_programs(cls, programs: dict[str, SignalProgram], segment_end_m: float) -> "Corridor":
        return cls(tuple(sorted(programs.values(), key=lambda p: p.stop_line_m)), segment_end_m)

    def next_index(self, x_m: float) -> int:
        """Index of the first light whose stop line the front bumper has not passed (x <= stop line);
        ``len(programs)`` once every light is behind."""
        return bisect.bisect_left(self.stop_lines_m, x_m - 1e-9)

    def next_light(self, x_m: float) -> SignalProgram | None:
        i = self.next_index(x_m)
        return self.programs[i] if i < len(self.programs) else None


def green_windows(prog: SignalProgram, t_s: float) -> tuple[GreenWindow, ...]:
    """The current (if green) and coming green windows of ``prog``: at least WINDOW_HORIZON_S of
    look-ahead for as long as the first window has not ended."""
    horizon = WINDOW_HORIZON_S + 2.0 * prog.cycle_s
    return tuple(GreenWindow(a, b) for a, b in prog.green_windows(t_s, horizon) if b > t_s)


def signal_view(prog: SignalProgram, x_m: float, state: str, time_to_switch_s: float,
                windows: tuple[GreenWindow, ...]) -> SignalView:
    """SPaT of ``prog`` seen from x; ``state`` and switch time as read from SUMO this step."""
    return SignalView(prog.tls_id, prog.stop_line_m, max(prog.stop_line_m - x_m, 0.0), state,
                      time_to_switch_s, windows)


def leader_view(vid: str, gap_m: float, speed_mps: float, accel_mps2: float, connected: bool,
                plan: tuple | None, max_brake_mps2: float = float("nan"), message_age_s: float = 0.0) -> LeaderView:
    """The leader with its V2V plan ``(t0, positions, speeds[, gates])`` as sent (no frame shift) and the
    age of its last message [s]."""
    if plan is None or not connected:
        return _new_leader(vid, gap_m, speed_mps, accel_mps2, connected, 0.0, (), (), message_age_s,
                           max_brake_mps2, ())
    t0, pos, spd = plan[:3]
    return _new_leader(vid, gap_m, speed_mps, accel_mps2, connected, t0, pos, spd, message_age_s,
                       max_brake_mps2, plan[3] if len(plan) > 3 else ())


def power_demand_w(speed_mps, accel_mps2, mass_kg: float, frontal_area_m2: float, drag_coefficient: float,
                   rolling_resistance: float, air_density_kgpm3: float, mass_factor: float,
                   road_grade_rad: float = 0.0, g_mps2: float = 9.81):
    """Eq. 11 in SI units [W]: v (delta M a + 1/2 rho C_d A v^2 + M g (mu cos(theta) + sin(theta))).

    The paper's ``C_d A v^3 / 21.15`` is the km/h-and-kW textbook form; with v in m/s it would
    underestimate aerodynamic power 12.96x (../shared/NOTES.md). Works on scalars and arrays."""
    import numpy as np

    aero = 0.5 * air_density_kgpm3 * drag_coefficient * frontal_area_m2 * speed_mps ** 2
    grade = mass_kg * g_mps2 * (rolling_resistance * np.cos(road_grade_rad) + np.sin(road_grade_rad))
    return speed_mps * (mass_factor * mass_kg * accel_mps2 + aero + grade)


def make_observation(*, t_s: float, step_s: float, vid: str, index: int, x_m: float, v_mps: float,
                     a_mps2: float, sc, signal: SignalView | None, leader: LeaderView | None,
                     lights_ahead: tuple[LightSpat, ...] = ()) -> Observation:
    veh, cor = sc.vehicle, sc.corridor
    return Observation(t_s, step_s, vid, index, x_m, v_mps, a_mps2, veh.length_m, cor.speed_limit_mps,
                       cor.min_speed_mps, veh.max_accel_mps2, veh.max_decel_mps2, sc.segment_end_m,
                       signal, leader, lights_ahead)


@dataclass
class RouteFrame:
    """One vehicle's route frame: ``position = odometer + offset_m``; stop lines by (tls, link) [m]."""

    offset_m: float
    stop_lines_m: dict = None
    last_light_m: float = float("inf")      # stop line of the last light on the route seen so far

    def __post_init__(self) -> None:
        if self.stop_lines_m is None:
            self.stop_lines_m = {}

    def stop_line(self, tls_id: str, link: int, position_m: float, distance_m: float) -> float:
        key = (tls_id, link)
        line = self.stop_lines_m.get(key)
        if line is None:
            line = self.stop_lines_m[key] = position_m + distance_m
        return line


def leader_view_route(vid: str, gap_m: float, speed_mps: float, accel_mps2: float, connected: bool,
                      plan: tuple | None, leader_position_m: float, own_position_m: float,
                      own_length_m: float, max_brake_mps2: float = float("nan"),
                      message_age_s: float = 0.0) -> LeaderView:
    """The leader as the follower sees it. A V2V plan ``(t0, positions, speeds[, gates])`` (absolute
    front positions and gate stop lines in the *leader's* frame) is shifted into the follower's frame
    so that the leader's front now sits at ``own_position + gap + own_length`` (the planners place it
    there: one vType length for both)."""
    shift = own_position_m + gap_m + own_length_m - leader_position_m
    if plan is not None and connected and shift != 0.0:
        t0, pos, spd = plan[:3]
        gates = plan[3] if len(plan) > 3 else ()
        # list comprehensions, then tuples: the same additions as the generators they replace, cheaper
        return _new_leader(vid, gap_m, speed_mps, accel_mps2, connected, t0, tuple([p + shift for p in pos]), spd,
                           message_age_s, max_brake_mps2, tuple([(line + shift, n, tc) for line, n, tc in gates]))
    return leader_view(vid, gap_m, speed_mps, accel_mps2, connected, plan, max_brake_mps2, message_age_s)
