"""A standing queue at a stop line and when it will have discharged (issue 28, items 1-2).

The queue of one approach lane, as a roadside unit measures it and broadcasts it beside the SPaT
(SAE J2735 ``ConnectionManeuverAssist.queueLength``): the number of halting vehicles standing in one
unbroken line from the stop line, and the back of that line [m upstream of the stop line].

**Discharge (derived from SUMO's car-following parameters, not fitted).** The queue is replayed with
SUMO's own Krauss rule (MSCFModel_Krauss, Euler update), deterministic at the mean of its dawdling:
each step a queued vehicle takes ``min(v + accel dt, lane speed, v_safe)``, where ``v_safe`` is SUMO's
``maximumSafeFollowSpeed`` (stop within the net gap to the leader plus the leader's own braking
distance after reacting ``tau``, at ``decel``), less the mean dawdle ``sigma/2 dt min(v, accel)``
(``dawdle2``). The queued vehicles start ``length + minGap`` apart, the head ``HEAD_STAND_M`` before
the line. The crossing times after the onset are a function of (tau, accel, decel, sigma, length,
minGap, lane speed, step) only, so they are replayed once per parameter set and cached.

Why not a closed form: Newell's shifted trajectories (wave delay tau, jam spacing length + minGap)
give the right saturation headway ``tau + s_j / v`` (1.54 s for SUMO's default car at 13.89 m/s), but
in the acceleration phase Krauss's safe speed lets a follower trail its leader by less than tau
(credit for the leader's braking distance): with tau = 1.5 s the closed form put the 10th vehicle
2.3 s late, the replay within 0.5 s (``tests/test_queue_spat.py``, docs/real_networks.md).

A vehicle arriving behind a queue of n crosses no earlier than vehicle n - 1 does (plus its own
headway, about ``tau + s_j / v`` at speed): :meth:`DischargeModel.clear_s` is that lower bound, the
start of its arrival window (a hard "not before" for the planners, so a bound, not an estimate).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from cosim.results.bound import free_flow


@dataclass(frozen=True)
class LaneQueue:
    """The queue of one approach lane: halting vehicles in one line from the stop line [-] and the
    distance from the stop line to the back of the last one [m] (J2735 ``queueLength``)."""

    vehicles: int = 0
    back_m: float = 0.0


@dataclass(frozen=True)
class DischargeModel:
    """The discharge of a Krauss queue from SUMO's own parameters of its vehicles (module docstring)."""

    tau_s: float              # Krauss tau of the queued vehicles [s]
    accel_mps2: float         # their vType accel [m/s^2]
    sigma: float              # their Krauss sigma (dawdling) [-]
    jam_spacing_m: float      # length + minGap [m]
    speed_mps: float          # the lane's speed the queue accelerates to [m/s]
    step_s: float = 0.5       # simulation step [s]
    decel_mps2: float = 4.5   # their vType decel [m/s^2] (Krauss's safe speed)
    min_gap_m: float = 2.5    # their minGap [m]

    @property
    def headway_s(self) -> float:
        """Saturation headway at the lane's speed, Krauss's steady state gap v tau: tau + s_j / v [s]."""
        return self.tau_s + self.jam_spacing_m / self.speed_mps

    def crossing_s(self, k: int, onset_s: float) -> float:
        """Label time vehicle k of a standing queue (0 = the head) crosses the line [s]. The step that
        leaves label ``onset - step`` already sees the green (../shared/NOTES.md: movement during (30, 30.5]
        sees green), so j Krauss steps after the onset are label ``onset + (j - 1) step``."""
        return onset_s + _offsets(self, k)[k] - self.step_s

    def clear_s(self, vehicles: int, onset_s: float) -> float:
        """The earliest a vehicle arriving behind ``vehicles`` queued ones can cross the line: when the
        last of them (vehicle n - 1) crosses; ``onset_s`` for no queue [s]. A lower bound on purpose:
        the window's start is a hard "not before" for the planners, and SUMO's car-following adds the
        follower's own headway (``headway_s``, one more at speed) in any case."""
        if vehicles <= 0:
            return onset_s
        return self.crossing_s(vehicles - 1, onset_s)


HEAD_STAND_M = 1.0        # the head of a queue stands this far before the line (../shared/NOTES.md) [m]
_MAX_STEPS = 100_000
_OFFSETS: dict[DischargeModel, list[float]] = {}


def _brake_gap_m(v: float, b: float, dt: float) -> float:
    """SUMO's Euler braking distance from v at decel b (MSCFModel::brakeGap, no reaction) [m]."""
    red = b * dt
    n = math.floor(v / red)
    return dt * (n * v - red * n * (n + 1) / 2.0)


def _safe_stop_mps(gap: float, b: float, tau: float, dt: float) -> float:
    """SUMO's maximumSafeStopSpeedEuler: the speed that can stop within ``gap`` after reacting tau [m/s]."""
    g = gap - 1e-5
    if g <= 0:
        return 0.0
    bs = b * dt
    n = math.floor(0.5 - (tau - 0.5 * math.sqrt(dt * dt + 4.0 * (dt * (2.0 * g / bs - tau) + tau * tau))) / dt)
    h = 0.5 * n * (n - 1) * bs * dt + n * bs * tau
    return n * bs + (g - h) / (n * dt + tau)


def replay_queue(n: int, spacing_m: float, dt: float, speeds) -> list[float]:
    """Crossing times [s] after the onset of the ``n`` vehicles of a queue standing ``spacing_m`` [m]
    apart front to front, the head :data:`HEAD_STAND_M` before the line, stepped with the Euler update
    every ``dt`` [s]: ``speeds(v, x)`` gives every vehicle's next speed [m/s] from all speeds and
    positions [m] (0 at the line), head first. NaN for a vehicle that has not crossed in
    :data:`_MAX_STEPS` steps. The car-following rule is the caller's (Krauss here,
    cosim.sim.stop_window's IDM)."""
    x = [-HEAD_STAND_M - i * spacing_m for i in range(n)]
    v = [0.0] * n
    out = [math.nan] * n
    t, left = 0.0, n
    for _ in range(_MAX_STEPS):
        new = speeds(v, x)
        t += dt
        for i in range(n):
            v[i] = new[i]
            x[i] += v[i] * dt
            if math.isnan(out[i]) and x[i] > 0.0:
                out[i], left = t, left - 1
        if not left:
            break
    return out


def _offsets(m: DischargeModel, k: int) -> list[float]:
    """Crossing times after the onset of vehicles 0..k of a standing queue [s]: SUMO's Krauss rule
    (safe speed of MSCFModel::maximumSafeFollowSpeed, accel limit, lane speed, mean dawdling
    sigma/2 of dawdle2) stepped with the Euler update, the head HEAD_STAND_M before the line."""
    have = _OFFSETS.get(m)
    if have is not None and len(have) > k:
        return have
    n, dt = max(k + 1, 2 * len(have or ()), 8), m.step_s

    def krauss(v, x):
        new = []
        for i in range(n):
            vmax = min(v[i] + m.accel_mps2 * dt, m.speed_mps)
            if i:
                gap = x[i - 1] - x[i] - m.jam_spacing_m
                vmax = min(vmax, _safe_stop_mps(gap + _brake_gap_m(v[i - 1], m.decel_mps2, dt), m.decel_mps2,
                                                m.tau_s, dt))
            vmax -= 0.5 * m.sigma * dt * min(vmax, m.accel_mps2)
            new.append(max(vmax, 0.0, v[i] - m.decel_mps2 * dt))
        return new

    out = replay_queue(n, m.jam_spacing_m, dt, krauss)
    _OFFSETS[m] = out
    return out


def vehicles_ahead(queue: LaneQueue, distance_m: float, jam_spacing_m: float) -> int:
    """Queued vehicles ahead of a vehicle ``distance_m`` before the line: all of them when it is
    behind the back of the queue, else those within its distance (it stands in the queue) [-]."""
    if queue.vehicles <= 0:
        return 0
    if distance_m >= queue.back_m - 1e-6:
        return queue.vehicles
    return min(queue.vehicles, max(int(math.floor((distance_m + 1e-6) / max(jam_spacing_m, 1e-3))), 0))


def link_lanes(lane_links) -> list[str]:
    """The approach lane of every link index of a light ('' for a link without one), from
    ``(link index, incoming lane)`` pairs."""
    width = max((i for i, _lane in lane_links), default=-1) + 1
    lanes = [""] * width
    for i, lane in lane_links:
        lanes[i] = lane
    return lanes


def read_queues(plant, lanes, step_s: float) -> tuple:
    """Per link: ``(LaneQueue, DischargeModel or None)`` of its approach lane as the plant measures it
    now (the head vehicle's vType gives the discharge parameters; lanes read once each)."""
    by_lane, out = {}, []
    for lane in lanes:
        got = by_lane.get(lane)
        if got is None:
            got = (LaneQueue(), None)
            if lane:
                n, back, vt = plant.lane_queue(lane)
                if n:
                    length, min_gap, accel, decel = plant.vtype_params(vt)[:4]
                    tau, sigma = plant.vtype_follow(vt)
                    got = (LaneQueue(n, back), DischargeModel(tau, accel, sigma, length + min_gap,
                                                              plant.lane_speed_mps(lane), step_s, decel, min_gap))
            by_lane[lane] = got
        out.append(got)
    return tuple(out)


def discharged_windows(windows, ahead: int, model: DischargeModel | None, t_s: float) -> tuple:
    """The green windows (``GreenWindow``, ascending) with the first one, if it opens later, starting when
    the ``ahead`` queued vehicles will have discharged from its onset (:meth:`DischargeModel.clear_s`).
    An open green is left as it is: a start moved past now there reads as "no green now", which the
    MPC's rolling-green rule (cosim.planner.mpc_traffic, rule 5) turned into a 3 s window followed by a
    red until the moved start (IntersectionZoo 10/a1: connected travel +5 % against mpc without it).
    A queue that would fill the window entirely leaves the windows as they are: an actuated green's
    forecast end is its earliest end (minEndTime), which its queue extends (dropping that green sent
    vehicles to the next cycle; arterial, 10 %), and at a fixed-time light the planner's own reach test
    is then no worse than without the queue."""
    if ahead <= 0 or model is None or not windows:
        return tuple(windows)
    w = windows[0]
    start = model.clear_s(ahead, w.start_s)
    if w.start_s <= t_s or start >= w.end_s:
        return tuple(windows)
    return (type(w)(start, w.end_s),) + tuple(windows[1:])
