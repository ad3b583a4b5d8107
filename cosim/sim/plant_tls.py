"""The plant's traffic-light, detector and lane reads: the half of :class:`cosim.sim.plant.SumoPlant`
that reads SUMO's signals (programs, phases, states), its induction loops, its lanes' queues and what a
roadside unit sees.

:class:`TlsReads` is a mixin of :class:`~cosim.sim.plant.SumoPlant` and works on the plant's session and
caches (``tls_ids``, ``_logics``, ``_logic_rows``, ``_link_rows``, ``_tls_step``, ``queue_sensors``,
``vtype_params``, set up in ``SumoPlant.__init__``). With ``cosim/sim/plant.py`` it is the only code that
talks to libsumo (tests/test_libsumo_boundary.py); controllers see plain observations only.
"""

from __future__ import annotations

import math

import libsumo as ls
from libsumo import _libsumo as _ls

from cosim.sim.signal_program import SignalProgram

# The per-light getters read for every light and step (the SPaT provider's snapshot, the signal log), bound
# once: libsumo's own functions, which its ``trafficlight.getPhase`` etc. only forward to (as cosim.sim.plant)
_getPhase, _getNextSwitch, _getSpentDuration = (_ls.trafficlight_getPhase, _ls.trafficlight_getNextSwitch,
                                                _ls.trafficlight_getSpentDuration)
_getProgram, _getState = _ls.trafficlight_getProgram, _ls.trafficlight_getRedYellowGreenState


def along_x_link(tls_id: str) -> int:
    """The first link of a light whose incoming lane ends heading +x (the generated corridor's link at a
    junction with a cross street); 0 when there is none (a plain corridor light has one link)."""
    for i, links in enumerate(ls.trafficlight.getControlledLinks(tls_id)):
        if links:
            shape = ls.lane.getShape(links[0][0])
            dx, dy = shape[-1][0] - shape[-2][0], shape[-1][1] - shape[-2][1]
            if dx > abs(dy):
                return i
    return 0


def simple_state(s: str) -> str:
    """'g' for a green state character (G or g) at the front of ``s``, 'y' for yellow, else 'r'."""
    ch = s[0]
    return "g" if ch in "Gg" else ("y" if ch in "yY" else "r")


class TlsReads:
    """Signal, detector and lane reads of the plant (a mixin of :class:`~cosim.sim.plant.SumoPlant`)."""

    def queue_readings(self) -> dict[str, tuple[int, float]]:
        """Per lane with a queue sensor: (halting vehicles, jam length [m]) seen by its E2 detector in the
        last step ({} when the run has none)."""
        dets = self.queue_sensors.detectors if self.queue_sensors else ()
        return {d.lane_id: (ls.lanearea.getLastStepHaltingNumber(d.detector_id),
                            ls.lanearea.getJamLengthMeters(d.detector_id)) for d in dets}

    # ---- signals -----------------------------------------------------------------------------
    def signal_programs(self) -> dict[str, SignalProgram]:
        """Read every light's program, current phase and next switch from SUMO (call after step 1)."""
        progs = {}
        for tid in self.tls_ids:
            logic = ls.trafficlight.getAllProgramLogics(tid)[0]
            durs = tuple(float(p.duration) for p in logic.phases)
            link = along_x_link(tid)
            states = tuple(simple_state(p.state[link]) for p in logic.phases)
            phase = ls.trafficlight.getPhase(tid)
            # The phase readable now ends at getNextSwitch, which is already in our label clock: the
            # switch at SUMO time T is applied before the vehicles move in the step labelled T.
            end = ls.trafficlight.getNextSwitch(tid)
            start0 = end - sum(durs[: phase + 1])
            lane = ls.trafficlight.getControlledLinks(tid)[link][0][0]
            shape = ls.lane.getShape(lane)
            progs[tid] = SignalProgram(tid, float(shape[-1][0]), durs, states, float(start0))
        return progs

    def link_program(self, tls_id: str, link_index: int) -> SignalProgram:
        """The program of one signal link (a vehicle's own movement at the light), anchored on the phase
        running now: its states per phase and the absolute start of phase 0 [s].

        The running phase ends at ``getNextSwitch``: exact for a static program; for an actuated one it
        is the earliest end (J2735 ``minEndTime``), so the coming windows are a forecast that is
        re-anchored whenever the phase or its switch time changes. ``stop_line_m`` is not known here
        (it depends on the vehicle's route) and is NaN. Durations and states come from :meth:`tls_logic`
        (read once per program; SWIG's phase objects are slow to read), kept per program and link."""
        rows = self.tls_logic(tls_id)
        key = (id(rows), link_index)
        got = self._link_rows.get(key)
        if got is None or got[0] is not rows:
            got = self._link_rows[key] = (rows, tuple(r[1] for r in rows),
                                          tuple(simple_state(r[0][link_index]) for r in rows))
        _rows, durs, states = got
        phase, end = self.phase_key(tls_id)
        return SignalProgram(tls_id, math.nan, durs, states, float(end - sum(durs[: phase + 1])))

    def _logic(self, tls_id: str):
        key = self._tls_step.get(("program", tls_id))
        if key is None:
            key = self._tls_step[("program", tls_id)] = (tls_id, _getProgram(tls_id))
        program = key[1]
        logic = self._logics.get(key)
        if logic is None:
            logic = next((lg for lg in ls.trafficlight.getAllProgramLogics(tls_id) if lg.programID == program),
                         ls.trafficlight.getAllProgramLogics(tls_id)[0])
            self._logics[key] = logic
        return logic

    def phase_key(self, tls_id: str) -> tuple[int, float]:
        """(running phase index, its switch time [s]): changes exactly when a link program must be
        re-anchored (read once per step)."""
        got = self._tls_step.get(tls_id)
        if got is None:
            got = self._tls_step[tls_id] = (_getPhase(tls_id), _getNextSwitch(tls_id))
        return got

    def signal_strings(self) -> dict[str, str]:
        """Every light's full state string now (one character per link)."""
        g = _getState
        return {tid: g(tid) for tid in self.tls_ids}

    def link_state(self, tls_id: str, link_index: int) -> str:
        """SUMO's own state character of one link now ('r', 'u', 'y', 'Y', 'G', 'g', 's', 'o', 'O')."""
        return ls.trafficlight.getRedYellowGreenState(tls_id)[link_index]

    def signal_state(self, tls_id: str) -> tuple[str, float]:
        """Current simple state ('r', 'y', 'g') and time to the next switch [s]."""
        st = simple_state(ls.trafficlight.getRedYellowGreenState(tls_id))
        return st, ls.trafficlight.getNextSwitch(tls_id) - self.time_s

    # ---- what a roadside unit knows (SPaT provider, cosim.sim.spat) ---------------------------------
    def tls_logic(self, tls_id: str) -> tuple[tuple[str, float, float, float], ...]:
        """The running program's phases: (state string, duration, minDur, maxDur) [s] each; the same
        tuple object for as long as the light runs the same program (read once)."""
        logic = self._logic(tls_id)
        got = self._logic_rows.get(id(logic))
        if got is None or got[0] is not logic:
            rows = tuple((p.state, float(p.duration), float(p.minDur), float(p.maxDur)) for p in logic.phases)
            got = self._logic_rows[id(logic)] = (logic, rows)
        return got[1]

    def tls_next(self, tls_id: str) -> tuple[int, ...]:
        """The phase that follows each phase of the running program: its ``next`` attribute (the first
        one), else the next index; the same tuple object while the light runs the same program."""
        logic = self._logic(tls_id)
        got = self._logic_rows.get(("next", id(logic)))
        if got is None or got[0] is not logic:
            n = len(logic.phases)
            nxt = tuple(int(p.next[0]) if p.next and 0 <= int(p.next[0]) < n else (i + 1) % n
                        for i, p in enumerate(logic.phases))
            got = self._logic_rows[("next", id(logic))] = (logic, nxt)
        return got[1]

    def tls_is_actuated(self, tls_id: str) -> bool:
        return self._logic(tls_id).type != 0     # libsumo: 0 = static, 3 = actuated, 4 = delay_based, ...

    def tls_now(self, tls_id: str) -> tuple[int, float, float]:
        """(running phase, getNextSwitch [s, label clock], time spent in the phase [s])."""
        return (*self.phase_key(tls_id), _getSpentDuration(tls_id))

    def tls_max_gap_s(self, tls_id: str) -> float:
        """The actuated logic's ``max-gap`` (SUMO default 3 s) [s]."""
        raw = ls.trafficlight.getParameter(tls_id, "max-gap")
        return float(raw) if raw else 3.0

    def tls_lane_links(self, tls_id: str) -> tuple[tuple[int, str], ...]:
        """(link index, incoming lane) of every link of a light."""
        return tuple((i, links[0][0]) for i, links in enumerate(ls.trafficlight.getControlledLinks(tls_id))
                     if links)

    def loops_by_lane(self) -> dict[str, tuple[str, float]]:
        """Every induction loop: lane -> (loop id, distance upstream of the lane's end [m])."""
        il = ls.inductionloop
        out = {}
        for d in il.getIDList():
            lane = il.getLaneID(d)
            out.setdefault(lane, (d, ls.lane.getLength(lane) - il.getPosition(d)))
        return out

    def loop_reading(self, loop_id: str) -> tuple[float, int]:
        """(time since the last detection [s], vehicles that entered the loop in the last step).
        getLastStepVehicleNumber counts every vehicle on the loop, so a vehicle standing on it was
        counted once per step; a vehicle's entry time (getVehicleData) lies in the last step once."""
        il = ls.inductionloop
        since = il.getTimeSinceDetection(loop_id)
        if since > self.step_s:                 # nothing on the loop since before the last step
            return since, 0
        after_s = ls.simulation.getTime() - self.step_s
        return since, sum(1 for row in il.getVehicleData(loop_id) if row[2] > after_s + 1e-9)

    def approach_radar(self, lane_id: str, range_m: float) -> tuple[tuple[float, float], ...]:
        """Vehicles on an incoming lane within ``range_m`` of its end: (distance to the end [m], speed
        [m/s]), nearest first (a roadside radar; a lane-area detector on the lane's last metres)."""
        length = ls.lane.getLength(lane_id)
        v = ls.vehicle
        out = []
        for vid in ls.lane.getLastStepVehicleIDs(lane_id):
            d = length - v.getLanePosition(vid)
            if d <= range_m:
                out.append((d, v.getSpeed(vid)))
        out.sort()
        return tuple(out)

    def lane_speed_mps(self, lane_id: str) -> float:
        return ls.lane.getMaxSpeed(lane_id)

    def lane_queue(self, lane_id: str, halt_mps: float = 0.1) -> tuple[int, float, str]:
        """The standing queue of an incoming lane (J2735 queueLength): halting vehicles (SUMO's halting
        speed, 0.1 m/s) in one unbroken line from the lane's end, the distance from the lane's end to
        the back of the last one [m], and the vType of the head vehicle ('' without a queue). A moving
        vehicle or a gap above twice the vType's minGap ends the line."""
        length = ls.lane.getLength(lane_id)
        v = ls.vehicle
        cars = sorted((length - v.getLanePosition(vid), vid) for vid in ls.lane.getLastStepVehicleIDs(lane_id))
        n, back, head = 0, 0.0, ""
        for d, vid in cars:
            if v.getSpeed(vid) > halt_mps:
                break
            vt = v.getTypeID(vid)
            par = self.vtype_params(vt)
            if d - back > 2.0 * par[1] + 1.5:          # the line is broken (1.5 m: SUMO's stop offset)
                break
            n, back, head = n + 1, d + par[0], head or vt
        return n, back, head
