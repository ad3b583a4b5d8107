"""SUMO's turn: when the loop hands a connected vehicle to SUMO, and back (rules 1-3 and the
cooperation of :mod:`cosim.sim.handover` and :mod:`cosim.sim.handover_coop`).

:class:`SumosTurn` is the hand-over half of :class:`cosim.sim.loop.CoSimLoop`, which inherits it: it
reads and writes the loop's per-vehicle state (``_sumo_drives``, ``_links``, ``_seen``, ``_mode``,
``_last_cmd``, ``res``) and talks to SUMO only through the loop's :class:`~cosim.sim.plant.SumoPlant`.
:func:`cosim.sim.loop_fast.observe_commanded` fuses :meth:`SumosTurn._sumos_turn` with the observation
and calls the other three methods as they are. Distances [m], speeds [m/s], times [s].
"""

from __future__ import annotations

import math

from cosim.sim.handover import (LANE_CHANGE, PRIORITY_STATES, YIELD, arrives_on_s, clear_to_line,
                                held_at_priority_link, lane_offset, reach_m, stop_link_ahead, yield_link)
from cosim.sim.handover_coop import COOPERATE
from cosim.sim.loop_fast import Seen
from cosim.sim.plant import SPEED_MODE_SAFETY_NET


class SumosTurn:
    """Rules 1-3 and the cooperation hand-over, as methods of the loop (see the module docstring)."""

    def _sumos_turn(self, vid: str, s: Seen, t: float) -> bool:
        """True while SUMO drives ``vid`` (:mod:`cosim.sim.handover`, :mod:`cosim.sim.handover_coop`): its
        next link shows ``s`` and it is within SUMO's reach of the line or on its way to reach it on ``s``
        (:meth:`_arrives_on_s`), its lane does not lead on along its route, it is at or on a minor link
        SUMO's junction model decides, or it blocks a neighbour signalling into its lane. At the
        hand-over the command is released and SUMO's safety checks are all on (speed mode 31); each
        hand-over is logged (``res.stop_link_handovers``, ``res.lane_change_handovers``,
        ``res.yield_handovers``, ``res.cooperation_handovers``)."""
        decel = self.plant.vtype_params(s.vtype)[3]
        reach = reach_m(s.speed_mps, decel, self.dt)
        held = self._sumo_drives.get(vid)
        why = stop_link_ahead(s.next_tls, reach, held is not None and held not in (LANE_CHANGE, YIELD, COOPERATE),
                              self._arrives_on_s(s, t, reach))
        if why is None and lane_offset(*self.plant.best_lanes(vid)) != 0:
            why = LANE_CHANGE
        link = self._links[vid] = self.plant.next_link(vid)
        if why is None and yield_link(link[0], link[1], link[2], s.speed_mps, decel,
                                      self.dt, self._sumo_drives.get(vid) == YIELD, link[4]):
            why = YIELD
        if why is None and self._held_at_link(vid, s, link, reach):   # rule 3, a priority link
            why = YIELD
        if why is None and vid in self._coop:
            why = COOPERATE
        if why is None:
            self._sumo_drives.pop(vid, None)            # the controller has it again
            return False
        if self._sumo_drives.get(vid) != why:
            self._hand_over(vid, why, t)
        return True

    def _hand_over(self, vid: str, why: str, t: float) -> None:
        """SUMO drives ``vid`` from now on for reason ``why``: the command released, speed mode 31, logged."""
        self.plant.release(vid)
        self.plant.take_control(vid, SPEED_MODE_SAFETY_NET)
        self._mode[vid] = SPEED_MODE_SAFETY_NET
        self._last_cmd.pop(vid, None)
        self._sumo_drives[vid] = why
        log = {LANE_CHANGE: self.res.lane_change_handovers, YIELD: self.res.yield_handovers,
               COOPERATE: self.res.cooperation_handovers}.get(why, self.res.stop_link_handovers)
        log.append((t, vid, why))

    def _held_at_link(self, vid: str, s: Seen, link: tuple, reach: float) -> bool:
        """Rule 3 where SUMO holds the vehicle at a priority link it reports open
        (:func:`cosim.sim.handover.held_at_priority_link`)."""
        if link[2][:1] not in PRIORITY_STATES or not link[1] <= reach:
            return False
        if self._sumo_drives.get(vid) != YIELD and s.speed_mps > self.plant.vtype_params(s.vtype)[3] * self.dt:
            return False        # only a vehicle that stands, or stops within this step at its decel
        length_m, min_gap_m = self.plant.vtype_params(s.vtype)[:2]
        lead = self._seen.get(s.leader[0]) if s.leader is not None else None
        foes = self.plant.junction_foes(vid, reach + (link[5] if link[5] < math.inf else 0.0))
        return held_at_priority_link(link[2], link[1], link[5], reach, length_m, min_gap_m, s.leader,
                                     lead.speed_mps if lead is not None else math.inf, foes,
                                     self._sumo_drives.get(vid) == YIELD, self.plant.past_link(vid))

    def _arrives_on_s(self, s: Seen, t: float, reach: float) -> bool:
        """Rule 1 upstream: the vehicle's next link shows ``s``, it reaches the line at free flow before the
        link's next green (:func:`cosim.sim.handover.arrives_on_s`) and nothing but vehicles SUMO lets
        through on ``s`` stands before it (:func:`cosim.sim.handover.clear_to_line`)."""
        if stop_link_ahead(s.next_tls) is None:
            return False
        tls_id, link, dist, _state = s.next_tls[0]
        wins = self.spat.windows(tls_id, link)
        params = self.plant.vtype_params
        if not arrives_on_s(t, dist, s.speed_mps, s.speed_limit_mps, params(s.vtype)[2],
                            wins[0].start_s if wins else math.inf):
            return False
        return clear_to_line(s, reach, self._seen, self._sumo_drives, self.connected,
                             lambda o: reach_m(o.speed_mps, params(o.vtype)[3], self.dt))
