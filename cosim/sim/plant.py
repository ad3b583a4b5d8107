"""The plant: with its signal half :mod:`cosim.sim.plant_tls`, the only code that talks to libsumo.

:class:`SumoPlant` owns one libsumo session as a context manager (libsumo allows one simulation per
process, so parallel sweeps use processes). It reads raw vehicle data (its signal, detector and lane
reads are :class:`cosim.sim.plant_tls.TlsReads`), applies speed commands and steps the simulation; :mod:`cosim.sim.v2x` turns its data into observations.

Time convention: SUMO labels its outputs (fcd, tripinfo) with the *start* of the step that produced
them, so after a ``simulationStep()`` that moved the clock to T the state read back is the state at
``T - step`` — the time we report everywhere (:attr:`time_s`). In those labels, a vehicle whose
position at label t is past a stop line crossed it under the signal state read at the same label.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import libsumo as ls
from libsumo import _libsumo as _ls

from cosim.sim import sumo_cf
from cosim.sim.plant_tls import TlsReads
from sumo_net import detectors as queue_sensors
from sumo_net.build import SumoFiles, sumo_binary

# Speed mode 31 (SUMO's default): safe speed, max accel, max decel, right of way, brake at red. We keep
# every check as a safety net under our controllers and count each step where it overrides a command.
SPEED_MODE_SAFETY_NET = 31
# Speed mode 30: the same without SUMO's car-following safe speed (bit 0), for a controller that
# enforces its own hard safe gap; accel/decel limits and the red-light check stay.
SPEED_MODE_OWN_GAP = 30
OVERRIDE_TOL_MPS = 0.01
# The GLOSA option that reads queues: a run that sets it gets its network's queue sensors
# (sumo_net.detectors: E2 detectors and delay_based copies of the static programs) in its sumo folder.
GLOSA_USE_QUEUE = "--device.glosa.use-queue"
# How far ahead a vehicle looks for its leader along its own lanes [m]; beyond it the road is free. Long
# enough that a platoon split into groups one cycle apart keeps its V2V chain.
LEADER_RANGE_M = 3000.0

# The per-vehicle getters the loop calls for every vehicle and step, bound once: libsumo's own functions
# (its ``vehicle.getSpeed`` etc. are Python wrappers that only forward to these, one Python call each;
# ``getLeader``'s wrapper maps an empty leader id to None, done here by the caller)
_getPosition, _getSpeed, _getFuel = _ls.vehicle_getPosition, _ls.vehicle_getSpeed, _ls.vehicle_getFuelConsumption
_getTypeID, _getLeader, _getNextTLS = _ls.vehicle_getTypeID, _ls.vehicle_getLeader, _ls.vehicle_getNextTLS
_getDistance, _getLaneID, _getAllowedSpeed = _ls.vehicle_getDistance, _ls.vehicle_getLaneID, _ls.vehicle_getAllowedSpeed
_getLanePosition, _getNextLinks, _getBestLanes = (_ls.vehicle_getLanePosition, _ls.vehicle_getNextLinks,
                                                  _ls.vehicle_getBestLanes)
_getSpeedFactor, _getSignals = _ls.vehicle_getSpeedFactor, _ls.vehicle_getSignals
_setSpeed = _ls.vehicle_setSpeed




# SUMO reads a device's ``explicit`` id list once per process and keeps it for every later simulation
# (MSDevice::myExplicitIDs is static; libsumo's close does not clear it), so a second run in the same
# process with other equipped ids would silently equip the first run's. This records the first list.
_GLOSA_EXPLICIT: frozenset[str] | None = None


def _note_glosa_explicit(options) -> None:
    global _GLOSA_EXPLICIT
    opts = list(options)
    if "--device.glosa.explicit" in opts and _GLOSA_EXPLICIT is None:
        _GLOSA_EXPLICIT = frozenset(opts[opts.index("--device.glosa.explicit") + 1].split(","))


def glosa_explicit_fits(vehicle_ids, equipped) -> bool:
    """Whether this process's libsumo would equip exactly ``equipped`` among ``vehicle_ids`` through
    ``--device.glosa.explicit`` (see ``_GLOSA_EXPLICIT``); if not, the run needs a fresh process."""
    if _GLOSA_EXPLICIT is None or not equipped:
        return True
    return (_GLOSA_EXPLICIT & set(vehicle_ids)) == set(equipped)




class SumoPlant(TlsReads):
    """One SUMO run through libsumo. Use as ``with SumoPlant(files, dt, ...) as plant:``.

    ``best_lanes_once`` False: :meth:`best_lanes` calls ``getBestLanes`` at every call (the reference of
    its one read per vehicle and label)."""

    best_lanes_once = True

    def __init__(self, files: SumoFiles, step_s: float, out_dir: Path, extra_options: tuple[str, ...] = (),
                 write_outputs: bool = True, gui: bool = False):
        self.files, self.step_s, self.out_dir = files, step_s, out_dir
        self.extra_options, self.write_outputs = extra_options, write_outputs
        self.collisions: list[tuple[float, str, str]] = []
        self.queue_sensors: queue_sensors.QueueSensors | None = None
        self._open = False
        self._logics: dict = {}
        self._logic_rows: dict[int, tuple] = {}      # id of a cached logic -> (logic, tls_logic rows)
        self._link_rows: dict[tuple, tuple] = {}     # (id of rows, link) -> (rows, durations, link states)
        # what a light shows until the next simulation step, read once per step: tls id -> (phase, next
        # switch) and ('program', tls id) -> the running program's id (nothing in cosim sets a light)
        self._tls_step: dict = {}
        self._vtype_cache: dict[str, tuple[float, float, float, float, float]] = {}
        self._cf_models: dict[str, str] = {}         # vType -> its carFollowModel as sumo_cf tells it
        self._vtype_vmax: dict[str, float] = {}       # vType -> its maxSpeed [m/s]
        self._lane_len: dict[str, float] = {}         # lane -> its length [m] (fixed by the net)
        self._vtype_tau: dict[str, tuple[float, float]] = {}   # vType -> (tau, sigma), read once as vtype_params
        self._clear_vehicle_caches()

    def _clear_vehicle_caches(self) -> None:
        """What the reading functions keep of a vehicle while it is in the network (nothing in cosim sets
        a vehicle's type, speedFactor or a lane's limit, so these hold for its whole stay): its vType and
        that vType's (length, minGap) (:meth:`route_read`), its speedFactor, and its next link's static
        part (the link's lanes, the internal lane's length and the speeds allowed on them,
        :meth:`next_link`); dropped when it leaves (:meth:`arrived_ids`). ``_lane_now``: each vehicle's
        lane as read at this label, ``_best_now`` its :meth:`best_lanes` (both cleared by :meth:`step`)."""
        self._veh_type: dict[str, tuple[str, tuple]] = {}
        self._veh_factor: dict[str, float] = {}
        self._veh_link: dict[str, tuple] = {}
        self._lane_vmax: dict[str, float] = {}
        self._lane_now: dict[str, str] = {}
        self._best_now: dict[str, tuple] = {}

    # ---- session -----------------------------------------------------------------------------
    def __enter__(self) -> "SumoPlant":
        _note_glosa_explicit(self.extra_options)
        ls.start(self._command())
        self._open = True
        self.tls_ids: tuple[str, ...] = tuple(ls.trafficlight.getIDList())
        return self

    def reload(self, files: SumoFiles, out_dir: Path | None = None, extra_options: tuple[str, ...] | None = None):
        """Load another simulation into the open session (``libsumo.load``: one SUMO per process), e.g. a
        gymnasium reset; the plant's per-run state is cleared."""
        self.files = files
        self.out_dir = self.out_dir if out_dir is None else out_dir
        self.extra_options = self.extra_options if extra_options is None else extra_options
        self.collisions, self._logics, self._logic_rows, self._link_rows, self._vtype_cache = [], {}, {}, {}, {}
        self._cf_models = {}                          # a new load may bring the same vType ids with other models
        self._vtype_vmax, self._lane_len, self._vtype_tau = {}, {}, {}
        self._tls_step = {}
        self._clear_vehicle_caches()
        ls.load(self._command()[1:])
        self.tls_ids = tuple(ls.trafficlight.getIDList())

    def _command(self) -> list[str]:
        # The configs cosim writes name no outputs (sumo_net.build.write_sumocfg, sumo_net.external): the
        # run's go here, and a config's output-prefix (kept for reruns by hand) is cleared.
        cmd = [sumo_binary("sumo"), "-c", str(self.files.config), "--no-warnings", "true",
               "--no-step-log", "true", "--output-prefix", ""]
        for option, name in getattr(self.files, "outputs", ()):      # sumo_net.external.ExternalFiles
            cmd += [f"--{option}", str(self.out_dir / name)]
        if self.write_outputs:
            cmd += ["--fcd-output", str(self.out_dir / "fcd.xml"), "--fcd-output.acceleration", "true",
                    "--tripinfo-output", str(self.out_dir / "tripinfo.xml")]
        else:
            # No fcd; tripinfo is small and the metrics of a user's network read it, so it is kept.
            cmd += ["--fcd-output", os.devnull, "--tripinfo-output", str(self.out_dir / "tripinfo.xml")]
        return cmd + self._queue_sensor_options() + list(self.extra_options)

    def _queue_sensor_options(self) -> list[str]:
        """:func:`sumo_net.detectors.sensor_options` when the options turn on ``device.glosa.use-queue``
        (the sensors file in the run's sumo folder); :attr:`queue_sensors` keeps what it holds."""
        opts = list(self.extra_options)
        self.queue_sensors = None
        if GLOSA_USE_QUEUE not in opts or opts[opts.index(GLOSA_USE_QUEUE) + 1] != "true":
            return []
        try:
            self.queue_sensors, cmd = queue_sensors.sensor_options(self.files.config, self.files.net)
        except queue_sensors.InputError as exc:
            from cosim.settings.config import ScenarioError
            raise ScenarioError(str(exc)) from None
        return cmd

    def __exit__(self, *exc) -> None:
        if self._open:
            ls.close()
            self._open = False

    # ---- clock -------------------------------------------------------------------------------
    def step(self) -> None:
        ls.simulationStep()
        self._tls_step = {}
        self._lane_now = {}
        self._best_now = {}
        for c in ls.simulation.getCollisions():
            self.collisions.append((self.time_s, c.collider, c.victim))

    @property
    def time_s(self) -> float:
        """Label of the state currently readable (see module docstring) [s]."""
        return ls.simulation.getTime() - self.step_s

    def expected_vehicles(self) -> int:
        return ls.simulation.getMinExpectedNumber()

    # ---- vehicles ----------------------------------------------------------------------------
    def vehicle_ids(self) -> tuple[str, ...]:
        return ls.vehicle.getIDList()

    def read(self, ids) -> tuple[list[float], list[float], list[float]]:
        """Front-bumper x [m], speed [m/s] and fuel rate [mg/s] of ``ids``."""
        gp, gs, gf = _getPosition, _getSpeed, _getFuel
        return [gp(v, False)[0] for v in ids], [gs(v) for v in ids], [gf(v) for v in ids]

    def route_read(self, vid: str, speed_limit: bool = True) -> tuple[float, tuple, tuple | None, float, float, str]:
        """What one vehicle's own route tells: odometer [m] (distance driven since insertion), the
        lights ahead on its route ``((tls_id, link_index, distance_m, state), ...)`` nearest first, the
        leader on its lane ``(leader_id, gap_m)`` within ``LEADER_RANGE_M`` or None (the gap is
        bumper to bumper: SUMO's value excludes the follower's minGap, added back here), the speed
        it may drive on its lane [m/s] (SUMO's ``getAllowedSpeed``: the lane's limit times the
        vehicle's own speedFactor, at most its vType's maxSpeed, which is what SUMO lets it drive
        whatever it is commanded; NaN while the vehicle is on no lane: parked at a stop,
        teleporting; NaN too, unread, with ``speed_limit=False``), its length [m] and its vType id."""
        got = self._veh_type.get(vid)
        if got is None:
            vt = _getTypeID(vid)
            got = self._veh_type[vid] = (vt, self._vtype_cache.get(vt) or self.vtype_params(vt))
        vt, par = got
        lead = _getLeader(vid, LEADER_RANGE_M)
        lead = (lead[0], lead[1] + par[1]) if lead[0] else None
        if speed_limit:
            lane = self._lane_now[vid] = _getLaneID(vid)
            vlim = _getAllowedSpeed(vid) if lane else math.nan
        else:
            vlim = math.nan
        return _getDistance(vid), tuple(_getNextTLS(vid)), lead, vlim, par[0], vt

    def reads(self, ids, planned) -> list[tuple]:
        """:meth:`read` and :meth:`route_read` of each vehicle of ``ids`` in one pass (issue 29 item 3), the
        lane's speed limit for those in ``planned``: per vehicle ``(x [m], speed [m/s], fuel rate [mg/s],
        odometer [m], lights ahead, leader, speed limit [m/s], length [m], vType)`` with the values of
        those two methods (the same getters; each is a read of the state at this label)."""
        gp, gs, gf, gt, glead, gd, gtls, glane, gallow = (_getPosition, _getSpeed, _getFuel, _getTypeID, _getLeader,
                                                         _getDistance, _getNextTLS, _getLaneID, _getAllowedSpeed)
        types, params, lane_now, nan, out = self._veh_type, self._vtype_cache, self._lane_now, math.nan, []
        append = out.append
        for vid in ids:
            got = types.get(vid)
            if got is None:
                vt = gt(vid)
                got = types[vid] = (vt, params.get(vt) or self.vtype_params(vt))
            vt, par = got
            lead = glead(vid, LEADER_RANGE_M)
            lead = (lead[0], lead[1] + par[1]) if lead[0] else None
            if vid in planned:
                lane = lane_now[vid] = glane(vid)
                vlim = gallow(vid) if lane else nan
            else:
                vlim = nan
            append((gp(vid, False)[0], gs(vid), gf(vid), gd(vid), tuple(gtls(vid)), lead, vlim, par[0], vt))
        return out

    def vtype_params(self, vtype: str) -> tuple[float, float, float, float, float]:
        """(length [m], minGap [m], accel, decel, emergencyDecel [m/s^2]) of a vType, read once."""
        c = self._vtype_cache.get(vtype)
        if c is None:
            vt = ls.vehicletype
            c = self._vtype_cache[vtype] = (vt.getLength(vtype), vt.getMinGap(vtype), vt.getAccel(vtype),
                                            vt.getDecel(vtype), vt.getEmergencyDecel(vtype))
        return c

    def follow_model(self, vid: str, vtype: str, v0_mps: float) -> str:
        """The carFollowModel of ``vid``'s vType ('Krauss', 'IDM' or '' for another), read once per vType
        from one call of SUMO's own model at v0 / 2 on a free road (:func:`cosim.sim.sumo_cf.follow_model`);
        '' while ``v0_mps`` (its allowed speed) is unknown."""
        got = self._cf_models.get(vtype)
        if got is None and math.isfinite(v0_mps) and v0_mps > 0:
            _len, min_gap, accel, decel, _em = self.vtype_params(vtype)
            v = 0.5 * v0_mps
            probe = ls.vehicle.getFollowSpeed(vid, v, sumo_cf.PROBE_GAP_M, v, decel)
            got = self._cf_models[vtype] = sumo_cf.follow_model(probe, v, v0_mps, accel, decel,
                                                                ls.vehicletype.getTau(vtype), min_gap, self.step_s)
        return got or ""

    def vtype_brakes(self, vtype: str) -> tuple[float, float]:
        """(decel, emergencyDecel) of a vType [m/s^2]."""
        c = self.vtype_params(vtype)
        return c[3], c[4]

    def vehicle_type(self, vid: str) -> str:
        return ls.vehicle.getTypeID(vid)

    def arrived_ids(self) -> tuple[str, ...]:
        """Vehicles that left the network in the last step (arrived or removed); what the reading
        functions kept of them is dropped."""
        out = tuple(ls.simulation.getArrivedIDList())
        for vid in out:
            self._veh_type.pop(vid, None)
            self._veh_factor.pop(vid, None)
            self._veh_link.pop(vid, None)
        return out

    def teleported_ids(self) -> tuple[str, ...]:
        """Vehicles that started a teleport in the last step (SUMO's jam resolution)."""
        return tuple(ls.simulation.getStartingTeleportIDList())

    def take_control(self, vid: str, speed_mode: int = SPEED_MODE_SAFETY_NET) -> None:
        ls.vehicle.setSpeedMode(vid, speed_mode)

    def set_speed(self, vid: str, speed_mps: float) -> None:
        _setSpeed(vid, speed_mps)

    def release(self, vid: str) -> None:
        """Hand the vehicle back to SUMO's car-following."""
        ls.vehicle.setSpeed(vid, -1.0)

    def next_link(self, vid: str) -> tuple[str, float, str, float, bool, float, float]:
        """The vehicle's lane, the distance from its front to that lane's end [m], and its next link
        along the route (SUMO's ``getNextLinks``, first entry; inside a junction, where it lists none,
        the internal lane's link onto the route): the link's state character ('' without one) and the
        speed the vehicle may drive on the first lane the link leads onto (the junction's internal
        lane, else the next lane) [m/s], as SUMO's getVehicleMaxSpeed gives it: the lane's limit times
        the vehicle's speedFactor, at most its vType's maxSpeed (inf without a link), and whether SUMO
        lets it onto the link now (``isOpen``: its junction model, foes and the room behind the junction
        included), the length of the lane that speed holds on [m] (the junction's internal lane; inf
        where the link leads straight onto the next lane) and the speed the vehicle may drive on the
        lane after it (the next edge's lane, the same rule) [m/s]. ('', nan, '', inf, True, inf, inf)
        while the vehicle is on no lane."""
        lane = self._lane_now.get(vid)
        if lane is None:
            lane = self._lane_now[vid] = _getLaneID(vid)
        if not lane:
            return "", math.nan, "", math.inf, True, math.inf, math.inf
        lane_m = self._lane_len.get(lane)
        if lane_m is None:
            lane_m = self._lane_len[lane] = ls.lane.getLength(lane)
        left_m = lane_m - _getLanePosition(vid)
        links = _getNextLinks(vid)
        if not links and lane[:1] == ":":
            # inside a junction SUMO lists none: the internal lane's own links (a left turn's wait at the
            # internal junction is a minor link 'm'), the one onto the route when there are several
            links = ls.lane.getLinks(lane)
            if len(links) > 1:
                route = set(ls.vehicle.getRoute(vid))
                links = [k for k in links if ls.lane.getEdgeID(k[0]) in route] or links
        if not links:
            return lane, left_m, "", math.inf, True, math.inf, math.inf
        to_lane, _prio, is_open, _foe, via, state = links[0][:6]
        # the link's static part (its lanes' lengths and limits, the vehicle's speedFactor and vType):
        # read again only when the vehicle's next link leads elsewhere
        got = self._veh_link.get(vid)
        if got is None or got[0] != to_lane or got[1] != via:
            got = self._veh_link[vid] = (to_lane, via, *self._link_speeds(vid, to_lane, via))
        return lane, left_m, state, got[3], bool(is_open), got[2], got[4]

    def _link_speeds(self, vid: str, to_lane: str, via: str) -> tuple[float, float, float]:
        """(length of the link's internal lane [m] or inf, the speed ``vid`` may drive on it (on
        ``to_lane`` without one), the speed it may drive on ``to_lane`` [m/s]): each lane's limit times the
        vehicle's speedFactor, at most its vType's maxSpeed (:meth:`next_link`)."""
        vt = self._veh_type[vid][0] if vid in self._veh_type else _getTypeID(vid)
        vmax = self._vtype_vmax.get(vt)
        if vmax is None:
            vmax = self._vtype_vmax[vt] = ls.vehicletype.getMaxSpeed(vt)
        via_m = self._lane_len.get(via) if via else math.inf
        if via_m is None:
            via_m = self._lane_len[via] = ls.lane.getLength(via)
        factor = self._veh_factor.get(vid)
        if factor is None:
            factor = self._veh_factor[vid] = _getSpeedFactor(vid)
        to_mps = min(self._lane_limit(to_lane) * factor, vmax)
        return via_m, min(self._lane_limit(via) * factor, vmax) if via else to_mps, to_mps

    def _lane_limit(self, lane: str) -> float:
        """A lane's speed limit [m/s], read once (fixed by the net)."""
        got = self._lane_vmax.get(lane)
        if got is None:
            got = self._lane_vmax[lane] = ls.lane.getMaxSpeed(lane)
        return got

    def junction_foes(self, vid: str, dist_m: float) -> tuple[tuple[str, str, float, bool, bool], ...]:
        """The vehicles on a conflicting way through the junctions within ``dist_m`` [m] ahead (SUMO's
        ``getJunctionFoes``): ``(foe lane, the lane the foe is on, its speed [m/s], whether the vehicle
        must yield to it, whether it must yield to the vehicle)`` (cosim.sim.handover, rule 3)."""
        v = ls.vehicle
        # entries: (foeId, egoDist, foeDist, egoExitDist, foeExitDist, egoLane, foeLane, egoResponse, foeResponse)
        return tuple((f[6], v.getLaneID(f[0]), v.getSpeed(f[0]), bool(f[7]), bool(f[8]))
                     for f in v.getJunctionFoes(vid, dist_m))

    def past_link(self, vid: str) -> tuple[tuple[tuple[float, float, float], ...], tuple[tuple[float, float, float], ...]]:
        """What stands on the vehicle's way through its next junction (cosim.sim.handover, rule 3): the
        vehicles on the junction's internal lanes along the first link of ``getNextLinks`` and on the lane
        that link leads onto, each ``(back position on its lane [m], speed [m/s], length + minGap [m])``,
        the exit lane's from its start on; ``((), ())`` without a link."""
        v, lane = ls.vehicle, ls.lane
        links = v.getNextLinks(vid)
        if not links:
            return (), ()

        def cars(lane_id: str) -> tuple[tuple[float, float, float], ...]:
            out = []
            for o in lane.getLastStepVehicleIDs(lane_id):
                par = self.vtype_params(v.getTypeID(o))
                out.append((v.getLanePosition(o) - par[0], v.getSpeed(o), par[0] + par[1]))
            out.sort()
            return tuple(out)

        inside, via, guard = [], links[0][4], 0
        while via and via[:1] == ":" and guard < 4:
            inside.extend(cars(via))
            nxt = lane.getLinks(via)
            via, guard = (nxt[0][0] if nxt else ""), guard + 1
        return tuple(inside), cars(links[0][0])

    def best_lanes(self, vid: str) -> tuple[str, tuple]:
        """The vehicle's lane and SUMO's route guidance for its edge (``getBestLanes``: per lane, (lane,
        length, occupation, offset to the best lane, allows continuation, next lanes)), read once per
        vehicle and label (the rule-2 check and the cooperation rule both ask for a vehicle that signals;
        nothing between two calls of one label moves a vehicle)."""
        got = self._best_now.get(vid)
        if got is not None:
            return got
        lane = self._lane_now.get(vid)
        if lane is None:
            lane = self._lane_now[vid] = _getLaneID(vid)
        got = (lane, _getBestLanes(vid))
        if self.best_lanes_once:
            self._best_now[vid] = got
        return got

    def signals(self, vid: str) -> int:
        """The vehicle's signal bits (SUMO's ``getSignals``: bit 0 right blinker, bit 1 left blinker)."""
        return _getSignals(vid)

    def blinking(self, ids) -> list[tuple[str, int]]:
        """``(vehicle, signal bits)`` of each vehicle of ``ids`` (in order) whose :meth:`signals` show a
        blinker (bit 0 or 1), in one pass."""
        gs = _getSignals
        return [(vid, bits) for vid in ids if (bits := gs(vid)) & 3]

    def side_followers(self, vid: str, left: bool) -> tuple[tuple[str, float], ...]:
        """The vehicle's followers on the lane to its left (else right), ``((follower, gap_m), ...)`` (SUMO's
        ``getNeighbors``, all followers, not its blocking filter; at most one outside the sublane model):
        the gap from the follower's front minus its minGap to ``vid``'s back [m], negative alongside."""
        return tuple(ls.vehicle.getNeighbors(vid, 0 if left else 1))

    def secure_gap_m(self, follower: str, leader: str, follower_mps: float, leader_mps: float) -> float:
        """The gap ``follower`` needs behind ``leader`` at these speeds, its minGap excluded [m]: its own
        car-following model's ``getSecureGap`` against the leader's decel (what SUMO's lane changer asks
        of the follower in the target lane)."""
        return ls.vehicle.getSecureGap(follower, follower_mps, leader_mps, ls.vehicle.getDecel(leader), leader)

    def vtype_follow(self, vtype: str) -> tuple[float, float]:
        """(tau [s], Krauss sigma [-]) of a vType (SUMO's car-following parameters), read once per vType
        as :meth:`vtype_params` (nothing in cosim sets a vType's parameters)."""
        c = self._vtype_tau.get(vtype)
        if c is None:
            vt = ls.vehicletype
            c = self._vtype_tau[vtype] = (vt.getTau(vtype), vt.getImperfection(vtype))
        return c
