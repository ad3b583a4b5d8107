"""When SUMO drives a connected vehicle: what SUMO decides for its drivers and a speed command would
take away from it. Two rules, each measured where it bit (IntersectionZoo, Salt Lake City 10):

**1. Links SUMO shows as ``s``: stop, then go when the way is clear (a right turn on red).**

SUMO's link state ``s`` ("green right-turn arrow requires stop", sumo.dlr.de/docs/Simulation/Traffic_Lights)
lets a vehicle pass the stop line after it has come to a halt, when SUMO's junction model finds a gap
in the conflicting streams: a gap-acceptance decision that SUMO makes for its human drivers. The
planners see ``s`` as closed (the V2I windows open on ``G``/``g`` only) and so hold the vehicle, gliding
or standing, until the next green, which gives up the capacity every human behind it would use (IntersectionZoo's right-turn lanes: the connected vehicles waited through the whole ``s`` phase,
38 s a cycle, while plain SUMO's drivers left every 5.5 s).

So SUMO drives such a vehicle (its own car-following, junction model and safety checks, speed mode
31) while its next link shows ``s`` and it is where SUMO's model decides for it, as it drives every human
there, and hands it back when the link shows anything else or the light is behind it. Where: within
:func:`reach_m` of the line (one step, its Euler braking distance, the foe visibility: where SUMO's
junction model acts, as in rule 3), or on its way to reach the line while the link still shows ``s``
with nothing in between but vehicles SUMO lets through on that ``s`` (:func:`arrives_on_s`,
:func:`clear_to_line`): at free flow (its vType's accel up to the lane's speed limit) it is at the line
before the link's next green window opens, and its leader before the line is a connected vehicle rule 1
holds, or a vehicle within reach of the line or of such a leader (:func:`in_stop_queue`). Once given,
the hand-over holds while the link shows ``s``. Upstream of that, a vehicle that would reach the line
only once the green has opened (or behind a queue that does not go on ``s``) stays the planner's; until
24 Dec SUMO drove it through the whole ``s`` phase from wherever it was (IntersectionZoo SLC 10 a0 and
30 a0: connected right-turners SUMO's from 400 m out through every red and the planner's again at every
green, the planner gliding for the green after the red and IDM driving up to the queue in turn, and the
humans behind them paid for it: 30 a0 at 1/3 approach CO2 -8.3 % against plain SUMO, 100 hand-overs
and 2.04 overrides per connected vehicle; with the reach and the arrival -2.1 %, 32 and 0.47; numbers in
docs/intersectionzoo.md). A version with the reach alone left the all-connected right-turn lane of
tests/test_handover.py gliding towards the green behind its first vehicle (+8.1 s against plain SUMO).
A first version handed over only once the vehicle halted first in line; the MPC then glided towards
the next green instead of halting, and its followers lost the ``s`` phase all the same (on the test junction of tests/test_handover.py: 1
hand-over, 2 connected crossings on ``s`` against plain SUMO's 8, +4.9 s of connected travel).

**2. A lane that does not lead on along the route.** SUMO's route guidance (``getBestLanes``) gives
each lane of the vehicle's edge its offset to the best lane; where the vehicle's own lane has a
non-zero offset, a strategic lane change is due. SUMO's lane-change model makes it by adapting the
vehicle's speed to a gap in the target lane (its ``patchSpeed`` requests), which a speed command
overrides: the commanded vehicle drove to the end of its lane at the planned speed and stood there,
waiting for a gap its connected neighbours never opened, and the lane behind it stopped too (10 a1 at
100 % connected: 148 of 386 vehicles unfinished, against plain SUMO's 49). So SUMO drives such a
vehicle while its lane's offset is not 0, and hands it back once it is on a lane that leads on.
What it costs where lanes lead on anyway (seed 1, against the same code without the rule): on the
arterial at 10 % connected travel +1.2 %, all vehicles +0.2 %, fleet fuel -0.4 %; on TAVF Hamburg at
5 % connected +1.7 %, all +0.2 %, fuel +0.1 %. A narrower version, SUMO's only where its lane-change
model reported the strategic change blocked (``getLaneChangeState``), was worse: asking SUMO for that
state changes what its model does (arterial 10 %: connected travel +9 %, median +13 s per vehicle).

**3. A link where SUMO's junction model decides who goes first** (:func:`yield_link`). On a minor
link (a permissive left turn's ``g``, a yield road's ``m``, an all-way stop's ``=``, a zipper's ``w``,
a blinking light's ``o``) SUMO lets the vehicle onto the junction only when its foes leave a gap, and
a left-turner that has entered waits inside the junction, at the internal stop, for the oncoming
stream (the internal lane's own link onto the exit lane is minor, ``m``, whatever the light showed
when it crossed the line). The planners see such a link as open: the MPC asked for accel dt step after step while SUMO
held the vehicle at 0 (the arterial at 50 %: 383 of 614 overrides, 1.9 per connected vehicle, inside
a junction). So SUMO drives a connected vehicle from the moment its next link is minor and it is
within the distance SUMO's model acts on it, the vehicle's own stopping distance (one step, then its
Euler braking at decel) plus the link's foe visibility (SUMO's default connection ``visibility``,
4.5 m), and for as long as it is inside the junction it entered that way. The same holds for a
priority link (``G``, ``M``, ``O``) that SUMO does not open (libsumo's ``getNextLinks`` ``isOpen``: a
foe still inside the junction, no room behind it): on TAVF Hamburg connected vehicles stood at the
line of such a link while the MPC asked for accel dt.

Nothing else is decided here: SUMO does what SUMO does.
"""

from __future__ import annotations

import math

from cosim.results.bound import free_flow

STOP_STATE = "s"            # SUMO's link state: stop, then go when clear
LANE_CHANGE = "lane change"   # the reason logged when rule 2 hands a vehicle over
YIELD = "yield"               # the reason logged when rule 3 hands a vehicle over
# SUMO's link states on which its junction model makes the vehicle give way (sumo.dlr.de/docs/
# Simulation/Traffic_Lights, 'signal state definitions'; SUMO's LinkState for unsignalled junctions)
YIELD_STATES = frozenset("gm=wo")
PRIORITY_STATES = frozenset("GMO")   # green with priority, a priority road, a light that is off
# SUMO's default connection 'visibility' (sumo.dlr.de/docs/Networks/PlainXML, connections): within it
# a driver on a minor link sees the foes on the junction's other approaches [m]
FOE_VISIBILITY_M = 4.5
HALTING_MPS = 0.1   # SUMO's SUMO_const_haltingSpeed: below it a vehicle counts as standing [m/s]


def lane_offset(lane_id: str, best_lanes: tuple) -> int:
    """Lanes to change (sign: SUMO's, + to the left) for ``lane_id`` to lead on along the route, from
    SUMO's ``getBestLanes`` entries ``(lane, length, occupation, offset, allows continuation, next
    lanes)``; 0 also when the lane is not listed (an internal lane inside a junction)."""
    for entry in best_lanes:
        if entry[0] == lane_id:
            return int(entry[3])
    return 0


def stop_link_ahead(next_tls: tuple, reach: float = math.inf, holding: bool = False,
                    arrives_on_s: bool = False) -> str | None:
    """Rule 1: the light's id if the vehicle's next link shows ``s`` now and the vehicle is within
    ``reach`` [m] of its line (:func:`reach_m`; everywhere when not given), or rule 1 holds it already
    (``holding``), or it reaches the line on ``s`` (``arrives_on_s``: :func:`arrives_on_s` and
    :func:`clear_to_line`); else None. ``next_tls`` is SUMO's ``getNextTLS`` of the vehicle,
    ``((tls_id, link, distance_m, state), ...)`` nearest first."""
    if not next_tls:
        return None
    tls_id, _link, distance_m, state = next_tls[0]
    if state[:1] != STOP_STATE:
        return None
    return tls_id if holding or arrives_on_s or distance_m <= reach else None


def arrives_on_s(t_s: float, distance_m: float, speed_mps: float, limit_mps: float, accel_mps2: float,
                 green_start_s: float) -> bool:
    """True if a vehicle ``distance_m`` before the line at ``t_s`` [s], at free flow (accelerating at
    ``accel_mps2`` up to ``limit_mps``), is at the line before its link's next green opens at
    ``green_start_s`` [s] (``inf`` when no green is in the program's horizon)."""
    return t_s + free_flow(max(distance_m, 0.0), speed_mps, limit_mps, accel_mps2)[0] < green_start_s


def in_stop_queue(vid: str, tls_id: str, seen: dict, drives: dict, commanded, reach_of, depth: int = 0) -> bool:
    """True if ``vid`` is in the queue SUMO lets through the ``s`` link of light ``tls_id``: its next link
    is that light's and shows ``s``, and it is a connected vehicle rule 1 holds, or another vehicle
    within its reach of the line or of a leader in that queue. ``seen``: vehicle -> what the loop read
    (``next_tls``, ``leader`` ``(id, gap_m)``); ``drives``: connected vehicle -> why SUMO drives it (rule
    1: the light's id); ``commanded``: the vehicles cosim commands; ``reach_of``: seen entry -> its
    :func:`reach_m` [m]."""
    s = seen.get(vid)
    if s is None or not s.next_tls or s.next_tls[0][0] != tls_id or stop_link_ahead(s.next_tls) is None:
        return False
    if vid in drives or vid in commanded:
        return drives.get(vid) == tls_id
    reach = reach_of(s)
    if s.next_tls[0][2] <= reach:
        return True
    return s.leader is not None and s.leader[1] <= reach and depth < 64 \
        and in_stop_queue(s.leader[0], tls_id, seen, drives, commanded, reach_of, depth + 1)


def clear_to_line(s, reach: float, seen: dict, drives: dict, commanded, reach_of) -> bool:
    """True if nothing stands between the vehicle read as ``s`` and its next line but vehicles SUMO lets
    through its ``s`` link: no leader before the line, a connected leader rule 1 holds, or another
    leader within ``reach`` [m] in that queue (:func:`in_stop_queue`; the other arguments as there)."""
    if s.leader is None or s.leader[1] >= s.next_tls[0][2]:
        return True
    lead, tls_id = s.leader[0], s.next_tls[0][0]
    if lead in commanded:
        return drives.get(lead) == tls_id
    return s.leader[1] <= reach and in_stop_queue(lead, tls_id, seen, drives, commanded, reach_of)


def yield_link(lane_id: str, left_m: float, state: str, speed_mps: float, decel_mps2: float, step_s: float,
               yielding: bool, is_open: bool = True) -> bool:
    """Rule 3: True while SUMO's junction model decides for the vehicle. ``lane_id`` is its lane,
    ``left_m`` the distance to that lane's end [m], ``state`` SUMO's state of its next link (inside a
    junction the internal lane's own: 'm' where a left-turner waits at the internal junction for the
    oncoming stream, whatever its light showed at the line), ``yielding`` whether rule 3 holds it
    already, ``is_open`` SUMO's ``isOpen`` of the link. A minor next link (:data:`YIELD_STATES`), or a
    priority one (:data:`PRIORITY_STATES`) that SUMO does not open (a foe still inside the junction, no
    room behind it), counts once the vehicle is within one step, its Euler braking distance at ``decel_mps2`` and
    :data:`FOE_VISIBILITY_M` of it; a vehicle rule 3 holds stays SUMO's while it is inside the
    junction (on an internal lane, SUMO's ':' ids) or still before such a link."""
    if yielding and lane_id.startswith(":"):
        return True
    if not left_m == left_m or not (state[:1] in YIELD_STATES or (state[:1] in PRIORITY_STATES and not is_open)):
        return False
    return left_m <= reach_m(speed_mps, decel_mps2, step_s)


def held_at_priority_link(state: str, left_m: float, via_m: float, reach: float, length_m: float,
                          min_gap_m: float, leader: tuple | None, leader_mps: float, foes: tuple,
                          holding: bool, past: tuple | None = None) -> bool:
    """Rule 3's priority-link cases that ``isOpen`` misses (module docstring): True if the vehicle is
    ``left_m`` [m] before a priority link (:data:`PRIORITY_STATES`) within ``reach`` [m] (:func:`reach_m`)
    and SUMO holds it at the line: its ``leader`` ``(id, gap_m)`` (bumper to bumper, as
    :meth:`cosim.sim.plant.SumoPlant.route_read` gives it) stands (``leader_mps`` under
    :data:`HALTING_MPS`; any speed once rule 3 holds the vehicle, ``holding``) past the line with less than ``length_m + min_gap_m`` [m] between the junction's
    exit (``via_m`` [m] of internal lane past the line, 0 when there is none) and its back; or ``foes``
    holds a vehicle standing inside the junction that does not yield to it (:func:`standing_foe`, at any
    speed while ``holding``); or, from ``past`` (:meth:`cosim.sim.plant.SumoPlant.past_link`), the room
    past the junction up to a standing vehicle is less than ``length_m + min_gap_m``
    (:func:`room_past_link_m`)."""
    if not left_m == left_m or state[:1] not in PRIORITY_STATES or left_m > reach:
        return False
    if leader is not None and (holding or leader_mps < HALTING_MPS):
        back_m = leader[1] - left_m
        if back_m > 0 and back_m - (via_m if via_m < math.inf else 0.0) < length_m + min_gap_m:
            return True
    if past is not None:
        room_m, stands = room_past_link_m(*past)
        if stands and room_m < length_m + min_gap_m:
            return True
    return any(standing_foe(f, holding) for f in foes)


def room_past_link_m(inside: tuple, exit_lane: tuple) -> tuple[float, bool]:
    """SUMO's room for a vehicle past its next junction (MSVehicle::checkRewindLinkLanes with
    MSLane::getSpaceTillLastStanding) and whether a standing vehicle bounds it: from the exit lane's
    start to the back of its first standing vehicle (under :data:`HALTING_MPS`), less the length + minGap
    of each moving vehicle before that one and of each vehicle inside the junction [m]; ``inside`` and
    ``exit_lane`` as :meth:`cosim.sim.plant.SumoPlant.past_link` gives them. Without a standing vehicle
    the room is unbounded (inf, False): SUMO then lets the vehicle on."""
    used_m = sum(c[2] for c in inside)
    for back_m, speed_mps, brutto_m in exit_lane:
        if speed_mps < HALTING_MPS:
            return back_m - used_m, True
        used_m += brutto_m
    return math.inf, False


def standing_foe(foe: tuple, holding: bool = False) -> bool:
    """True for an entry of :meth:`cosim.sim.plant.SumoPlant.junction_foes`, ``(foe_lane, foe_on_lane,
    foe_mps, ego_response, foe_response)``, that stands (under :data:`HALTING_MPS`) on its internal lane
    inside the junction (``foe_on_lane`` is that lane) and does not have to yield to the vehicle (not:
    the foe must respond to it and it need not to the foe); at any speed while rule 3 holds the vehicle
    (``holding``), until the foe has left that lane."""
    foe_lane, on_lane, foe_mps, ego_response, foe_response = foe
    return on_lane == foe_lane and (holding or foe_mps < HALTING_MPS) and not (foe_response and not ego_response)


def reach_m(speed_mps: float, decel_mps2: float, step_s: float) -> float:
    """The distance before a link within which SUMO's junction model acts on a vehicle (rules 1 and 3):
    one step at its speed, its Euler braking distance at ``decel_mps2`` (SUMO's brakeGap with step
    ``step_s``) and :data:`FOE_VISIBILITY_M` [m]."""
    v = max(speed_mps, 0.0)
    red = decel_mps2 * step_s
    n = math.floor(v / red + 1e-9) if red > 0 else 0
    brake_m = max(step_s * (n * v - red * n * (n + 1.0) / 2.0), 0.0)
    return v * step_s + brake_m + FOE_VISIBILITY_M

