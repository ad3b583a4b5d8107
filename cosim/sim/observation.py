"""Plain, frozen observations and commands: the only things controllers see and return.

Built by :mod:`cosim.sim.v2x` from plant data every step (Fig. 1 of the paper: V2I SPaT + V2V leader
state), so controllers can be unit-tested with hand-made observations and never touch SUMO.

Conventions: positions are geometric x of the front bumper along the corridor [m], x = 0 at the
start of the measured segment; times are absolute simulation times [s].
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, is_dataclass, replace
from typing import Protocol


@dataclass(frozen=True)
class GreenWindow:
    """One interval in which the stop line may be crossed, [start_s, end_s) absolute time [s].

    ``end_s`` is the start of yellow (or red when there is no yellow)."""

    start_s: float
    end_s: float


@dataclass(frozen=True)
class SignalView:
    """V2I / SPaT of the next light ahead, read from SUMO's own program logic."""

    tls_id: str
    stop_line_m: float                 # x of the stop line [m]
    distance_m: float                  # front bumper to stop line [m], >= 0
    state: str                         # 'r', 'y' or 'g' (SUMO 'G' and 'g' both give 'g')
    time_to_switch_s: float            # until the current phase ends [s]
    green_windows: tuple[GreenWindow, ...]  # current (if green) and coming windows, ascending


@dataclass(frozen=True)
class LightSpat:
    """SPaT of one light ahead, independent of the vehicle: its stop line and green windows as read
    from SUMO's own program (absolute times [start_s, end_s), ascending)."""

    tls_id: str
    stop_line_m: float
    green_windows: tuple[GreenWindow, ...]
    # J2735-like fields of the vehicle's own signal group (issue 12, cosim.sim.spat): its current state and
    # when it ends (earliest, latest, likely; absolute [s]), the likely end's confidence [0-1], the age
    # of the SPaT message these come from [s]; known = False: no valid SPaT (approach able to stop).
    state: str = ""
    min_end_s: float = float("nan")
    max_end_s: float = float("nan")
    likely_end_s: float = float("nan")
    confidence: float = float("nan")
    age_s: float = 0.0
    known: bool = True
    # J2735 ConnectionManeuverAssist of the vehicle's approach lane (``spat.queue``, cosim.sim.queue_discharge):
    # halting vehicles standing in line from the stop line [-] and the back of that line [m upstream]
    queue_vehicles: int = 0
    queue_back_m: float = 0.0


@dataclass(frozen=True)
class LeaderView:
    """V2V: the vehicle ahead on the lane."""

    vehicle_id: str
    gap_m: float                       # bumper-to-bumper gap [m]
    speed_mps: float
    accel_mps2: float
    connected: bool
    # The leader's own plan from its last step (V2V exchange), absolute front positions and speeds at
    # times plan_t0_s + k * step_s, k = 1..N. Empty if the leader is not connected or has no plan.
    plan_t0_s: float = 0.0
    plan_position_m: tuple[float, ...] = ()
    plan_speed_mps: tuple[float, ...] = ()
    message_age_s: float = 0.0         # age of the last V2V message received from it [s] (issue 12)
    # The hardest braking the follower must assume of this leader [m/s^2], positive: SUMO may brake a
    # human driver up to its vType's emergencyDecel; a commanded (connected) vehicle never brakes
    # harder than its decel. NaN = unknown (planners then assume their own braking capability).
    max_brake_mps2: float = float("nan")
    # The same message's planned crossings of the lights ahead, beyond the plan's horizon: (stop line
    # [m] in the follower's frame, window number at that light, crossing time [s]). Empty if none.
    plan_gates: tuple[tuple[float, int, float], ...] = ()


@dataclass(frozen=True)
class Observation:
    """Everything one connected vehicle knows at the start of a step."""

    time_s: float
    step_s: float
    vehicle_id: str
    index: int                         # order in the platoon, 0 = front vehicle
    position_m: float                  # front bumper x [m]
    speed_mps: float
    accel_mps2: float
    length_m: float
    speed_limit_mps: float
    min_speed_mps: float
    max_accel_mps2: float
    max_decel_mps2: float
    segment_end_m: float               # end of the measured segment [m]
    signal: SignalView | None          # None once every light is behind
    leader: LeaderView | None          # None for the front vehicle
    # Every light not yet passed, the next one first (its windows are those of ``signal``): the SPaT a
    # roadside unit broadcasts, read from SUMO's programs.
    lights_ahead: tuple[LightSpat, ...] = ()
    # The vehicle's own vType (SUMO): stand-still gap that SUMO's collision check demands (a gap below
    # minGap is a collision by SUMO's default rule) [m], and the hardest braking SUMO allows it [m/s^2]
    min_gap_m: float = float("nan")
    emergency_decel_mps2: float = float("nan")
    # ... and its car-following model, which SUMO's safe speed (speed mode 31) applies to a command
    # (cosim.sim.sumo_cf: 'Krauss', 'IDM', '' unknown), with its reaction time / IDM headway tau [s]
    follow_model: str = ""
    tau_s: float = float("nan")
    # The vehicle's next link along its route (cosim.sim.plant.next_link): the distance from the front
    # bumper to the end of its lane, where the link starts [m], the speed SUMO lets the vehicle drive on
    # the first lane past it (a turn's internal lane; its limit times the speedFactor) [m/s], and SUMO's
    # state character of the link ('' unknown or inside a junction; inf / NaN likewise), the length of
    # the lane that speed holds on (the junction's internal lane; inf onto an ordinary lane) [m], and the
    # speed SUMO lets it drive on the lane after that one (the next edge's lane) [m/s]
    next_link_m: float = float("nan")
    next_lane_speed_mps: float = float("inf")
    next_link_state: str = ""
    next_lane_length_m: float = float("inf")
    after_lane_speed_mps: float = float("inf")


@dataclass(frozen=True)
class SolveInfo:
    """Bookkeeping of one optimisation solve (eq. 7), recorded per step."""

    status: str                        # solver's return status
    success: bool
    iterations: int
    solve_ms: float
    fallback: str = ""                 # '' if the solve was used, else 'shifted' or 'brake'


@dataclass(frozen=True)
class Command:
    """A controller's decision for the coming step.

    ``speed_mps`` is the speed the vehicle should have at the end of the step; None hands control to
    SUMO's own car-following for this step."""

    speed_mps: float | None
    plan_position_m: tuple[float, ...] = ()    # own predicted front positions, k = 1..N (V2V share)
    plan_speed_mps: tuple[float, ...] = ()
    # own planned crossing of each light ahead: (stop line [m], window number, time [s]) (V2V share)
    plan_gates: tuple[tuple[float, int, float], ...] = ()
    solve: SolveInfo | None = None
    target_speed_mps: float | None = None      # v_tar of eq. 3, for the log
    window_mps: tuple[float, float] | None = None  # [v_l, v_u] of eq. 4, for the log
    # SUMO speed mode for this step (cosim.sim.plant: 31 keeps SUMO's safe speed as a net, 30 relies on the
    # controller's own gap); None = the controller family's default (ControllerSpec.speed_mode)
    speed_mode: int | None = None


class Controller(Protocol):
    """Anything with ``make_step(obs) -> Command``. One instance per vehicle."""

    def make_step(self, obs: Observation) -> Command: ...


@dataclass(frozen=True)
class ControllerSpec:
    """How the loop must drive a controller family."""

    name: str
    sumo_options: tuple[str, ...] = ()   # extra SUMO command-line options (e.g. the GLOSA device)
    commands_speed: bool = True          # False: SUMO drives (sumo, glosa baselines)
    speed_mode: int = 31                 # SUMO speed mode of commanded vehicles (see cosim.sim.plant)
    options: dict = field(default_factory=dict)


_MAKERS: dict[type, object] = {}


def frozen_new(cls, *values):
    """``cls(*values)`` for a frozen dataclass without ``__post_init__`` (:class:`SignalView`,
    :class:`LightSpat`, :class:`LeaderView`, :class:`Observation`, the SPaT provider's forecast) given
    every field, in order (a default factory's field too), without the generated ``__init__``'s one
    ``object.__setattr__`` per field. The loop builds these for every connected vehicle and step. The
    object is the same: equal, hashed, printed and ``dataclasses.replace``-d alike, still frozen."""
    make = _MAKERS.get(cls) or frozen_maker(cls)
    try:
        return make(*values)
    except TypeError:
        n = make.__code__.co_argcount
        if len(values) != n:
            raise TypeError(f"frozen_new({cls.__name__}): {len(values)} values for {n} fields") from None
        raise


def frozen_maker(cls):
    """The function ``(value, ...) -> object`` that :func:`frozen_new` calls for one frozen dataclass,
    generated once per class (a caller that builds many of one class keeps it): a new object whose
    ``__dict__`` gets one store per field, by name (an Observation in ~1.6 us on an idle core, against
    ~2.6 us filling it from ``zip`` and ~4.6 us through the dataclass's ``__init__``)."""
    make = _MAKERS.get(cls)
    if make is not None:
        return make
    if not cls.__dataclass_params__.frozen or hasattr(cls, "__post_init__"):
        raise TypeError(f"frozen_new({cls.__name__}): not a frozen dataclass without __post_init__")
    names = tuple(f.name for f in fields(cls))
    args = [f"v{i}" for i in range(len(names))]
    body = "".join(f"    d[{n!r}] = {a}\n" for n, a in zip(names, args))
    src = f"def make({', '.join(args)}):\n    o = new(cls)\n    d = o.__dict__\n{body}    return o\n"
    scope = {"new": object.__new__, "cls": cls}
    exec(src, scope)              # the source is built above from the class's own field names
    make = _MAKERS[cls] = scope["make"]
    return make


def _copyable(cls) -> bool:
    """A frozen dataclass whose instances hold exactly their fields in ``__dict__`` and whose
    ``__init__`` only stores them (no ``__post_init__``, no slots, every field in ``__init__``)."""
    return (is_dataclass(cls) and cls.__dataclass_params__.frozen and not hasattr(cls, "__post_init__")
            and not hasattr(cls, "__slots__") and all(f.init for f in fields(cls)))


_COPYABLE = frozenset(c for c in (Observation, LightSpat, SignalView) if _copyable(c))


def replaced(obj, **changes):
    """``dataclasses.replace(obj, **changes)`` for an :class:`Observation`, :class:`LightSpat` or
    :class:`SignalView` (frozen, no ``__post_init__``): a new object of the class with the old one's
    fields and ``changes``, without the generated ``__init__`` (~0.5 us against ~6 us; the same object:
    equal, hashed and printed alike, still frozen); any other class goes through
    ``dataclasses.replace``."""
    if obj.__class__ not in _COPYABLE:
        return replace(obj, **changes)
    cls = obj.__class__
    new = object.__new__(cls)
    d = new.__dict__
    d.update(obj.__dict__)
    d.update(changes)
    return new
