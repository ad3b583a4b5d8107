"""A right turn on red in the arrival window: ``s`` as a green of low capacity (issue 28, S8's step 2).

SUMO's link state ``s`` (stop, then go when the way is clear) lets a vehicle pass the line after it has
halted there, one after the other: SUMO's drivers turn on red at one vehicle per stand-to-stand time
(:func:`turn_s`). The V2I windows open on ``G``/``g`` only, so a connected right-turner's arrival window
is the next green: it glides towards that green from far out, the vehicles behind it glide too, and the
line stands empty while ``s`` shows (IntersectionZoo SLC 25 a1 at 1/3: 375.5 s against plain SUMO's 281.5
s; right turns on ``s`` lost, the queue grows, throughput falls; docs/intersectionzoo.md, S8 and X7).

Where the glide costs nothing, it stays: a green that clears the column anyway (SLC 10 a0, far from
capacity, where the glide to the green is the gain). So the ``s`` run just before a green counts as part
of that green's window for a vehicle only when the coming green will not clear its column
(:func:`column_exceeds`): the vehicles ahead of it (the queue standing at the line, J2735 ``queueLength``,
and the connected vehicles ahead that broadcast their positions), itself and its followers bound for the
same link that at free flow still reach the line inside that green (across the lights before it: the
zoo's scored light stands behind a ghost light, and the glide starts before that one). Vehicle k of the
column crosses as vehicle k of a standing queue of its own vType would: SUMO's IDM replayed
(:class:`IdmQueue`) or Krauss's (:class:`cosim.sim.queue_discharge.DischargeModel`). Its window then opens
when the vehicles ahead of it will have turned on ``s``, one per :func:`turn_s` from the ``s`` run's start
(:func:`low_capacity_windows`); a window that would open only at the green onset is left as it is. The
windows change in the SPaT the vehicle receives (:meth:`cosim.sim.v2x_info.InfoLayer._stop_first`), so
the Python and C planners and the traffic rules read the same ones.

Every number comes from the signal program, the vType and the lane: nothing fitted. Only static
programs (a fixed ``s`` run); times absolute [s].
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from cosim.results.bound import free_flow
from cosim.sim.queue_discharge import HEAD_STAND_M, DischargeModel, LaneQueue, replay_queue, vehicles_ahead
from cosim.sim.sumo_cf import idm_free_mps, idm_speed_mps

STOP_CHAR = "s"
_CAP_MAX = 512     # followers walked at most [-]


def stop_before(states: tuple[str, ...], durations_s: tuple[float, ...], link: int) -> tuple[float, ...]:
    """Per phase index: the length [s] of the run of ``s`` phases of ``link`` that ends right where the
    phase starts (cyclic), when the phase is green (``G``/``g``) for the link and the phase before it is
    not; 0 otherwise."""
    n = len(states)
    out = []
    for i in range(n):
        run = 0.0
        if states[i][link] in "Gg" and states[(i - 1) % n][link] not in "Gg":
            j = (i - 1) % n
            for _ in range(n - 1):
                if states[j][link] != STOP_CHAR:
                    break
                run += durations_s[j]
                j = (j - 1) % n
        out.append(run)
    return tuple(out)


def has_stop(states: tuple[str, ...], link: int) -> bool:
    """True if ``link`` shows ``s`` in some phase of the program."""
    return any(len(st) > link and st[link] == STOP_CHAR for st in states)


def turn_s(length_m: float, min_gap_m: float, accel_mps2: float, decel_mps2: float, step_s: float) -> float:
    """One vehicle's turn on ``s`` [s]: moving up by length + minGap from a stand to a stand, at its
    vType's accel then decel (sqrt(2 s (1/a + 1/b))), plus the one step SUMO holds it at the line."""
    return math.sqrt(2.0 * (length_m + min_gap_m) * (1.0 / accel_mps2 + 1.0 / decel_mps2)) + step_s


@dataclass(frozen=True)
class IdmQueue:
    """The discharge of a standing queue of SUMO IDM vehicles of one vType (MSCFModel_IDM, Euler update,
    :func:`cosim.sim.sumo_cf.idm_speed_mps`), the head :data:`HEAD_STAND_M` before the line: what
    :class:`DischargeModel` is for Krauss. IDM's smooth start lets its queue leave later than Krauss's
    (the zoo's calibrated humans, accel 0.74 m/s^2: about 2.5-3 s a vehicle). SUMO's IDM queue stands
    closer than minGap (1.5 m for the zoo's human, minGap 2.04 m), and each follower waits until its
    leader has opened the gap to minGap, so the standing gap is the one the queue message measures
    (:func:`stand_gap_m`), not minGap."""

    accel_mps2: float
    decel_mps2: float
    tau_s: float
    length_m: float
    min_gap_m: float
    speed_mps: float          # the lane's speed (IDM's v0)
    step_s: float = 0.5
    stand_gap_m: float = math.nan   # bumper gap in the standing queue [m] (NaN: minGap, IDM's equilibrium)

    def crossing_s(self, k: int, onset_s: float) -> float:
        """Label time vehicle k (0 = the head) crosses the line [s] (as :meth:`DischargeModel.crossing_s`)."""
        return onset_s + _idm_offsets(self, k)[k] - self.step_s


_IDM: dict[IdmQueue, list[float]] = {}


def _idm_offsets(m: IdmQueue, k: int) -> list[float]:
    """Crossing times after the onset of vehicles 0..k of a standing IDM queue [s] (as
    :func:`cosim.sim.queue_discharge._offsets` for Krauss)."""
    have = _IDM.get(m)
    if have is not None and len(have) > k:
        return have
    gap = m.stand_gap_m if m.stand_gap_m == m.stand_gap_m else m.min_gap_m
    n, dt = max(k + 1, 2 * len(have or ()), 8), m.step_s

    def idm(v, x):
        new = [idm_free_mps(v[0], m.speed_mps, m.accel_mps2, m.decel_mps2, m.tau_s, dt)]
        for i in range(1, n):
            new.append(max(idm_speed_mps(v[i], x[i - 1] - m.length_m - x[i], v[i - 1], m.speed_mps, m.accel_mps2,
                                         m.decel_mps2, m.tau_s, m.min_gap_m, dt), 0.0))
        return new

    out = replay_queue(n, m.length_m + gap, dt, idm)
    _IDM[m] = out
    return out


def stand_gap_m(vehicles: int, back_m: float, length_m: float) -> float:
    """The bumper gap of a standing queue of ``vehicles`` from its back ``back_m`` [m] (J2735
    queueLength) with the head :data:`HEAD_STAND_M` before the line and each vehicle ``length_m`` long
    [m]; NaN for fewer than two."""
    if vehicles < 2:
        return math.nan
    return max((back_m - HEAD_STAND_M - vehicles * length_m) / (vehicles - 1), 0.0)


def window_stop_s(start_s: float, phase0_start_s: float, cycle_s: float, phase_starts_s: tuple[float, ...],
                  before_s: tuple[float, ...]) -> float:
    """The ``s`` run [s] that ends where a green window opening at ``start_s`` starts (the window's
    phase found by its start in the cycle, phase 0 starting at ``phase0_start_s``); 0 when none."""
    if not cycle_s > 0:
        return 0.0
    tau = (start_s - phase0_start_s) % cycle_s
    for i, a in enumerate(phase_starts_s):
        if abs(a - tau) < 1e-6 or abs(a + cycle_s - tau) < 1e-6:
            return before_s[i]
    return 0.0


def low_capacity_windows(windows, stops_s, wait_s: float) -> tuple:
    """The green windows (``GreenWindow``, ascending) with each window that follows an ``s`` run
    (``stops_s`` per window [s], 0 for none) opening ``wait_s`` after the run's start (the vehicles ahead
    turning on ``s`` one after the other); a window whose run does not serve them before its onset is
    left as it is. The same shift for every window: the program the planner reads off the first two
    windows (:meth:`cosim.planner.mpc_schedule.LightProgram.from_windows`) keeps its cycle."""
    out = []
    for w, run in zip(windows, stops_s):
        start = w.start_s - run + wait_s
        out.append(type(w)(start, w.end_s) if run > 0 and start < w.start_s else w)
    return tuple(out)


def column_exceeds(column, green_s: float) -> bool:
    """True when the coming green (``green_s`` [s] from its onset, or from now when open) does not clear
    the column: ``column`` lists each vehicle's :class:`DischargeModel` in its order at the line, and
    vehicle k crosses as vehicle k of a standing queue of its own vType would
    (:meth:`DischargeModel.crossing_s`)."""
    return any(m.crossing_s(k, 0.0) >= green_s for k, m in enumerate(column))


@dataclass(frozen=True)
class Traffic:
    """The vehicles at this label as the loop read them, handed to the V2X layer each step while a
    static program shows ``s`` (:attr:`cosim.sim.v2x_info.InfoLayer.traffic`): ``seen`` (vehicle id ->
    :class:`cosim.sim.loop_fast.Seen`), ``connected`` (ids) and ``follow_models`` (vType -> SUMO's
    car-following model, e.g. ``"IDM"``; shared with the loop and filled as vTypes are probed)."""

    seen: dict
    connected: set
    follow_models: dict


class StopLinks:
    """The ``s`` links of a run's static programs and, per step, the column of each vehicle before one
    (module docstring). ``plant`` is the :class:`cosim.sim.plant.SumoPlant`; the loop's reads of this
    label come in with each call as a :class:`Traffic`."""

    def __init__(self, plant, step_s: float):
        self.plant, self.dt = plant, step_s
        self._links: dict[tuple[str, int], tuple | None] = {}
        self._lanes: dict[str, dict[int, str]] = {}
        self.any = False
        for tid in plant.tls_ids:
            rows = plant.tls_logic(tid)
            if not rows or any(hi > lo for _s, _d, lo, hi in rows):
                continue          # an actuated program: its 's' run has no fixed length
            states = tuple(r[0] for r in rows)
            if any(STOP_CHAR in st for st in states):
                self.any = True
                self._lanes[tid] = dict(plant.tls_lane_links(tid))
        self._t = math.nan
        self._step: dict = {}

    def new_step(self, t_s: float) -> None:
        self._t, self._step = t_s, {}

    def _link(self, tls_id: str, link: int) -> tuple | None:
        """(durations, phase starts in the cycle, the ``s`` run before each phase, cycle [s], lane) of an
        ``s`` link of a static program; None for any other link."""
        key = (tls_id, link)
        if key in self._links:
            return self._links[key]
        got = None
        lanes = self._lanes.get(tls_id)
        if lanes is not None and link in lanes:
            rows = self.plant.tls_logic(tls_id)
            states, durs = tuple(r[0] for r in rows), tuple(r[1] for r in rows)
            if has_stop(states, link):
                starts, acc = [], 0.0
                for d in durs:
                    starts.append(acc)
                    acc += d
                got = (durs, tuple(starts), stop_before(states, durs, link), acc, lanes[link])
        self._links[key] = got
        return got

    def first(self, next_tls: tuple) -> int | None:
        """Index in ``next_tls`` (``getNextTLS``) of the first link that shows ``s`` in a static program."""
        for i, (tls_id, link, _dist, _state) in enumerate(next_tls):
            if self._link(tls_id, link) is not None:
                return i
        return None

    def _queue(self, lane: str) -> tuple[LaneQueue, str]:
        """(LaneQueue, its head's vType, '' without a queue) of an approach lane now, read once per step."""
        got = self._step.get(("q", lane))
        if got is None:
            n, back, vt = self.plant.lane_queue(lane)
            got = self._step[("q", lane)] = (LaneQueue(n, back), vt)
        return got

    def _index(self, traffic: Traffic) -> tuple[dict, dict]:
        """This label's (follower of each vehicle, connected vehicles' distances per (light, link))."""
        got = self._step.get("index")
        if got is None:
            seen, connected = traffic.seen, traffic.connected
            follower, ahead = {}, {}
            for vid, s in seen.items():
                if s.leader is not None:
                    follower[s.leader[0]] = vid
                if vid in connected:
                    for tls_id, link, dist, _state in s.next_tls:
                        ahead.setdefault((tls_id, link), []).append((dist, s.vtype, vid))
            got = self._step["index"] = (follower, ahead)
        return got

    def _model(self, vtype: str, lane_speed_mps: float, idm: bool, gap_m: float = math.nan) -> tuple:
        """(queue discharge: :class:`IdmQueue` for SUMO's IDM standing at ``gap_m`` [m] (the measured
        queue's, NaN: minGap), else Krauss's :class:`DischargeModel`; turn time on 's' [s]) of a vType
        on a lane."""
        key = ("m", vtype, lane_speed_mps, idm, round(gap_m, 1) if gap_m == gap_m else None)
        got = self._links.get(key)
        if got is None:
            length, min_gap, accel, decel = self.plant.vtype_params(vtype)[:4]
            tau, sigma = self.plant.vtype_follow(vtype)
            g = round(gap_m, 1) if gap_m == gap_m else math.nan
            model = IdmQueue(accel, decel, tau, length, min_gap, lane_speed_mps, self.dt, g) if idm else \
                DischargeModel(tau, accel, sigma, length + min_gap, lane_speed_mps, self.dt, decel, min_gap)
            got = self._links[key] = (model, turn_s(length, min_gap, accel, decel, self.dt))
        return got

    def _is_idm(self, traffic: Traffic, vid: str, vtype: str, v0_mps: float) -> bool:
        """Whether SUMO drives a vType with its IDM (the loop's probe per vType, else the plant's)."""
        kind = traffic.follow_models.get(vtype)
        if kind is None and vid:
            kind = traffic.follow_models[vtype] = self.plant.follow_model(vid, vtype, v0_mps) \
                if math.isfinite(v0_mps) and v0_mps > 0 else None
        return kind == "IDM"

    def windows(self, vid: str, next_tl: tuple, wins: tuple, traffic: Traffic) -> tuple | None:
        """The windows of the light of ``next_tl`` (``vid``'s ``getNextTLS`` entry of it, ``wins`` the
        windows it received) opening on the ``s`` runs for it, or None where they stay as they are: not
        an ``s`` link, its link open now, no ``s`` run before the coming green, or a coming green that
        clears the column (module docstring)."""
        tls_id, link, dist, state = next_tl
        if state[:1] in "Gg" or not wins:
            return None
        info = self._link(tls_id, link)
        if info is None:
            return None
        durs, starts, before, cycle, lane = info
        phase, end = self.plant.phase_key(tls_id)
        phase0 = end - sum(durs[: phase + 1])
        stops = tuple(window_stop_s(w.start_s, phase0, cycle, starts, before) for w in wins)
        if not stops[0] > 0:
            return None
        seen = traffic.seen
        me = seen.get(vid)
        if me is None:
            return None
        speed = self.plant.lane_speed_mps(lane)
        own_idm = self._is_idm(traffic, vid, me.vtype, me.speed_limit_mps)
        w0, t = wins[0], self._t
        dist = max(dist, 0.0)
        # ahead: the queue standing at the line (its head's vType; its model, the vehicle's own where the
        # loop has not probed it), and the connected vehicles ahead beyond its back
        q, head = self._queue(lane)
        head_len_m, head_gap_m = self.plant.vtype_params(head)[:2] if q.vehicles else (math.nan, math.nan)
        gap = stand_gap_m(q.vehicles, q.back_m, head_len_m) if q.vehicles else math.nan
        own, own_turn = self._model(me.vtype, speed, own_idm, gap)
        qmodel, q_turn = self._model(head, speed, self._is_idm(traffic, "", head, speed) or own_idm, gap) \
            if q.vehicles else (own, own_turn)
        s_j = head_len_m + head_gap_m if q.vehicles else 1.0
        in_queue = vehicles_ahead(q, dist, s_j) if q.vehicles else 0
        follower, conn = self._index(traffic)
        back = q.back_m if in_queue else 0.0
        moving = sorted((d, vt, c) for d, vt, c in conn.get((tls_id, link), ()) if back < d < dist - 1e-6)
        models = [self._model(vt, speed, self._is_idm(traffic, c, vt, speed), gap) for _d, vt, c in moving]
        # the column in its order at the line: the queue, the connected vehicles ahead, the vehicle itself
        # and the followers bound for the same link that reach the line inside the coming green; each
        # discharges as vehicle k of a standing queue of its own vType would
        column = [qmodel] * in_queue + [m for m, _turn in models] + [own]
        cur = follower.get(vid)
        for _ in range(_CAP_MAX):
            if cur is None:
                break
            s = seen.get(cur)
            at = next((e for e in s.next_tls if e[0] == tls_id), None) if s is not None else None
            if at is None:                 # not bound for this light (upstream lights on the way do not count)
                break
            if at[1] == link:
                accel = self.plant.vtype_params(s.vtype)[2]
                if t + free_flow(max(at[2], 0.0), s.speed_mps, s.speed_limit_mps, accel)[0] < w0.end_s:
                    column.append(self._model(s.vtype, speed, self._is_idm(traffic, cur, s.vtype, s.speed_limit_mps),
                                              gap)[0])
            cur = follower.get(cur)
        if not column_exceeds(column, w0.end_s - max(w0.start_s, t)):
            return None
        wait = in_queue * q_turn + sum(turn for _m, turn in models)
        new = low_capacity_windows(wins, stops, wait)
        return new if new != wins else None
