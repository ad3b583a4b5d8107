"""What each vehicle knows of the lights and of its leader's plan: SPaT forecasts through the V2X channel.

The loop (:mod:`cosim.sim.loop`) asks this layer for the lights ahead of a vehicle and for its leader's V2V
plan. With the ideal channel (``v2x`` defaults) and the ``program`` forecast, the windows are the
loop's own :class:`~cosim.sim.spat_board.SpatBoard` windows and the plan is the leader's previous-step plan, so
every ideal run keeps its numbers; the J2735 fields (state, min/max/likely end, confidence) are added.

Otherwise each vehicle holds the newest SPaT message of each light that reached it (:mod:`cosim.sim.channel`)
and plans on that message's forecast at risk ``mpc.spat_risk`` (:mod:`cosim.sim.spat`); the V2V plan is the
one of the newest message from the leader. Rules:

- a light whose newest message is older than ``v2x.spat_max_age_s`` (or that never reached it) is
  **unknown**: it gets one green window :data:`UNKNOWN_ONSET_S` from now, so the MPC's hard stop-line
  bound and the CCC's stop cap keep the vehicle able to stop before it (re-issued every step);
- the **camera**: the vehicle sees its own signal head, so when its next light is not green but the
  (stale) message says it is, the window that holds now is dropped (the light is treated as unknown
  if no later window is left);
- a V2V plan older than ``v2x.plan_max_age_s`` is dropped: the leader is treated as unconnected (the
  radar still gives gap, speed and acceleration);
- the **queue** (``spat.queue``, :mod:`cosim.sim.queue_discharge`): the roadside unit measures, per approach
  lane, the standing queue and sends it in the same message as the SPaT (same loss, latency and age);
  with ``window``, the next light's first open green starts, for each vehicle, when the queued vehicles
  ahead of it will have discharged. Connected vehicles ahead add nothing here: a standing one is already
  in the measured queue, and a moving one's crossing reaches its follower as its V2V plan's gates;
- a **right turn on red** (a link whose static program shows ``s``, :mod:`cosim.sim.stop_window`): the
  vehicle's next light's windows open on the ``s`` run before each green, once the vehicles ahead will
  have turned on it, when the coming green will not clear its column (:meth:`InfoLayer._stop_first`).
"""

from __future__ import annotations

import math
from cosim.sim.channel import Channel, History
from cosim.sim.observation import GreenWindow, LightSpat, frozen_new, replaced
from cosim.sim.queue_discharge import LaneQueue, discharged_windows, link_lanes, read_queues, vehicles_ahead
from cosim.sim.spat import SpatProvider, TlsForecast
from cosim.sim.spat_files import load_model
from cosim.sim.spat_coming import coming_duration_s, green_windows
from cosim.sim.stop_window import StopLinks, Traffic
from cosim.sim.v2x import WINDOW_HORIZON_S

UNKNOWN_ONSET_S = 20.0     # an unknown light shows a green this far ahead, re-issued every step [s]
UNKNOWN_GREEN_S = 30.0


def spat_risk(sc) -> float:
    """``mpc.spat_risk`` (alpha)."""
    return float(sc.mpc.spat_risk)


class InfoLayer:
    """SPaT provider + channel of one run (built after the first SUMO step)."""

    def __init__(self, plant, sc):
        self.plant, self.sc = plant, sc
        model = load_model(sc.spat.model_file) if sc.spat.model_file else None
        cfg = sc.v2x
        self.provider = SpatProvider(plant, sc.spat.forecast, spat_risk(sc), sc.spat.radar_range_m, sc.sim.step_s,
                                     WINDOW_HORIZON_S, model, sc.spat.log)
        # the queues (spat.queue): measured with the SPaT and sent in the same message (its content is the
        # pair; the queue part is kept in its own history under the same send times)
        self.queue_on, self.queue_window = sc.spat.queue != "off", sc.spat.queue == "window"
        self._lanes = {tid: link_lanes(plant.tls_lane_links(tid)) for tid in plant.tls_ids} if self.queue_on else {}
        self.queues: dict[str, tuple] = {}
        self.queue_shifts = 0     # light-observations whose window a queue moved (spat.queue = window)
        self.channel = None if cfg.ideal else Channel(cfg, sc.seed, sc.sim.step_s)
        self.direct = self.channel is None and sc.spat.forecast == "program"
        keep = max(cfg.spat_max_age_s, cfg.plan_max_age_s) + 4.0 * max(cfg.latency_s, sc.sim.step_s) + 5.0
        self.spat_hist, self.plan_hist, self.queue_hist = History(keep), History(keep), History(keep)
        self.now: dict[str, TlsForecast] = {}
        self._shared: dict[tuple, LightSpat] = {}
        # per-step caches (issue 29 item 3): one light's SPaT for one link is the same for every vehicle of a
        # step ((tls, link) -> (windows, state, min, max, likely end, confidence), the previous step's tuple
        # when nothing changed); a vehicle's LightSpat by (tls, link, stop line), kept across steps while
        # its link's content is the same object (two generations: this step's and the previous one's)
        self._links: dict[tuple, tuple] = {}
        self._links_prev: dict[tuple, tuple] = {}
        self._spat_now: dict[tuple, tuple] = {}
        self._spat_prev: dict[tuple, tuple] = {}
        self._cycles: dict[int, tuple] = {}      # id of a program -> (program, cycle [s])
        self._consts: dict[tuple, tuple] = {}    # (id of a program, phase) -> (program, _plan_consts)
        self.fast_links = True    # False: every link's windows through TlsForecast.windows (the reference)
        self.t_s = math.nan
        self.unknown = 0          # light-observations without a valid SPaT (for the run summary)
        self.stop_windows = 0     # light-observations whose windows opened on 's' (cosim.sim.stop_window)
        self.dropped_plans = 0
        # the right turn on red (cosim.sim.stop_window): on when a static program shows 's'; the loop
        # sets ``traffic`` each step (its vehicles' reads: the column behind a vehicle, the connected ones ahead)
        self.stops = StopLinks(plant, sc.sim.step_s)
        self.stop_on = self.stops.any
        self.traffic: Traffic | None = None

    def new_step(self, t_s: float) -> None:
        self.t_s = t_s
        self.now = self.provider.snapshot(t_s)
        self._shared: dict[tuple, LightSpat] = {}
        self._links_prev, self._links = self._links, {}
        self._spat_prev, self._spat_now = self._spat_now, {}
        if self.stop_on:
            self.stops.new_step(t_s)
        if self.queue_on:
            self.queues = {tid: self._queue_message(tid, lanes) for tid, lanes in self._lanes.items()}
        if self.channel is not None:
            for tid, f in self.now.items():
                self.spat_hist.put(tid, t_s, f)
                if self.queue_on:
                    self.queue_hist.put(tid, t_s, self.queues[tid])

    def _queue_message(self, tid: str, lanes) -> tuple:
        """Per link: the standing queue measured now; while the link is green and nothing stands at its
        line, the queue it had when it last was not green (the one discharging in this green: the window
        of a vehicle behind it starts at its discharge from the onset)."""
        now, f, prev = read_queues(self.plant, lanes, self.sc.sim.step_s), self.now[tid], self.queues.get(tid)
        if prev is None:
            return now
        return tuple(prev[k] if got[0].vehicles == 0 and f.link_state(k) == "g" else got for k, got in enumerate(now))

    # ---- lights --------------------------------------------------------------------------------
    def lights(self, vid: str, frame, position_m: float, next_tls: tuple, board_windows) -> tuple[LightSpat, ...]:
        """SPaT of every light ahead on the route, nearest first, in the vehicle's frame (stop lines
        fixed per vehicle by :class:`cosim.sim.v2x.RouteFrame`), with the J2735 fields and the channel."""
        if self.channel is None and not self.queue_on:
            out = self._lights_ideal(frame, position_m, next_tls, board_windows)
            return self._stop_first(vid, out, next_tls) if self.stop_on else out
        t, out = self.t_s, []
        for i, (tls_id, link, dist, state) in enumerate(next_tls):
            line = frame.stop_line(tls_id, link, position_m, dist)
            age = 0.0
            if self.channel is None:
                # every vehicle heading to the same line gets the same object this step, so the MPC's
                # per-step program lists are shared (cosim.planner.spat_shared)
                qs = self.queues.get(tls_id, ())
                key = (tls_id, link, line, _ahead(qs, link, dist) if self.queue_window and i == 0 else 0)
                hit = self._shared.get(key)
                if hit is not None:
                    out.append(hit)
                    continue
                f = self.now[tls_id]
            else:
                sent = self.channel.receive(tls_id, vid, t, max(dist, 0.0))
                f = self.spat_hist.at(tls_id, sent, before_first=True) if sent is not None else None
                qs = self.queue_hist.at(tls_id, sent, before_first=True) if sent is not None and self.queue_on else ()
                age = t - sent if sent is not None else math.inf
                if age > self.sc.v2x.spat_max_age_s:
                    f = None
            if f is None:
                out.append(self._unknown(tls_id, line, age))
                continue
            if self.channel is None:
                wins, st, lo, hi, likely, _conf = self._link(tls_id, link, board_windows)
            else:
                wins = _forecast_windows(f, link, t)
                st, lo, hi, likely = f.link_ends(link)
            if self.channel is not None and i == 0 and state[:1] not in ("G", "g") and wins \
                    and wins[0].start_s <= t:
                wins = wins[1:]           # the camera sees red or yellow: that green is over
                if not wins:
                    out.append(self._unknown(tls_id, line, age))
                    continue
            q, model = _queue(qs, link) if self.queue_on else (None, None)
            if q is None:
                spat = LightSpat(tls_id, line, wins, st, lo, hi, likely, f.confidence, age, True)
            else:
                if self.queue_window and model is not None and i == 0:   # the next light: its coming green
                    moved = discharged_windows(wins, vehicles_ahead(q, max(dist, 0.0), model.jam_spacing_m), model, t)
                    self.queue_shifts += moved != wins
                    wins = moved
                spat = LightSpat(tls_id, line, wins, st, lo, hi, likely, f.confidence, age, True, q.vehicles, q.back_m)
            if self.channel is None:
                self._shared[key] = spat
            out.append(spat)
        if out:
            frame.last_light_m = out[-1].stop_line_m
        return self._stop_first(vid, tuple(out), next_tls) if self.stop_on else tuple(out)

    def _stop_first(self, vid: str, out: tuple, next_tls: tuple) -> tuple:
        """``out`` with the windows of the first light ahead whose link shows ``s`` (the zoo's scored light
        stands behind a ghost light) opening on ``s`` for this vehicle where
        :meth:`cosim.sim.stop_window.StopLinks.windows` says so (counted in ``stop_windows``)."""
        if not out or self.traffic is None or len(out) != len(next_tls):
            return out
        i = self.stops.first(next_tls)
        if i is None or out[i].tls_id != next_tls[i][0]:
            return out
        new = self.stops.windows(vid, next_tls[i], out[i].green_windows, self.traffic)
        if new is None:
            return out
        self.stop_windows += 1
        return tuple(out[:i]) + (replaced(out[i], green_windows=new),) + tuple(out[i + 1:])

    def _link(self, tls_id: str, link: int, board_windows) -> tuple:
        """(windows, state, min end, max end, likely end, confidence) of one link of a light now, as the
        ideal channel delivers it: once per step, and the previous step's very tuple when it is equal."""
        key = (tls_id, link)
        got = self._links.get(key)
        if got is None:
            f = self.now[tls_id]
            # a light the forecast plans on its program (spat.forecast 'program'; 'learned' at a fixed-time
            # light) gets the loop's own windows
            if self.direct or f.program is not None:
                wins = board_windows(tls_id, link)
            elif f.chain and self.fast_links:
                # TlsForecast.windows' 'learned' branch, called straight (this cache is its only caller
                # on this channel: once per link and step) with the horizon and the running phase's
                # duration kept per program and phase
                horizon, own = self._plan_consts(f.logic, f.phase)
                wins = green_windows(f.states, link, f.phase, f.phase_start_s, f.min_end_s, f.likely_end_s,
                                     f.chain, f.later, self.t_s, horizon, own)
            else:
                wins = _forecast_windows(f, link, self.t_s, self._cycle_s(f.logic))
            got = (wins, *f.link_ends(link), f.confidence)
            old = self._links_prev.get(key)
            if old is not None and old == got:
                got = old
            self._links[key] = got
        return got

    def _plan_consts(self, logic, phase: int) -> tuple[float, float]:
        """(SPaT look-ahead [s]: :func:`_forecast_windows`' horizon, the running phase's planned duration
        [s]: :meth:`cosim.sim.spat.TlsForecast.windows`' ``own_s``) of a program and phase, once each."""
        key = (id(logic), phase)
        got = self._consts.get(key)
        if got is None or got[0] is not logic:
            got = self._consts[key] = (logic, (WINDOW_HORIZON_S + 2.0 * self._cycle_s(logic),
                                               coming_duration_s(None, *logic[phase][1:])))
        return got[1]

    def _cycle_s(self, logic) -> float:
        """The sum of a program's phase durations [s], once per program (``plant.tls_logic`` keeps its
        object, so the provider's forecasts of one program share it)."""
        got = self._cycles.get(id(logic))
        if got is None or got[0] is not logic:
            got = self._cycles[id(logic)] = (logic, sum(p[1] for p in logic) if logic else 0.0)
        return got[1]

    def _lights_ideal(self, frame, position_m: float, next_tls: tuple, board_windows) -> tuple[LightSpat, ...]:
        """:meth:`lights` on the ideal channel without queues: every vehicle heading to the same line gets
        the same object (so the MPC's per-step program lists are shared, cosim.planner.spat_shared), and
        the same object as at the previous step while its link's SPaT has not changed."""
        out = []
        lines, now, prev, links = frame.stop_lines_m, self._spat_now, self._spat_prev, self._links
        for tls_id, link, dist, _state in next_tls:
            tl = (tls_id, link)
            line = lines.get(tl)          # RouteFrame.stop_line, inlined
            if line is None:
                line = frame.stop_line(tls_id, link, position_m, dist)
            key = (tls_id, link, line)
            hit = now.get(key)
            if hit is None:
                content = links.get(tl) or self._link(tls_id, link, board_windows)   # _link's step cache, inlined
                hit = prev.get(key)
                if hit is None or hit[0] is not content:
                    wins, st, lo, hi, likely, conf = content
                    spat = frozen_new(LightSpat, tls_id, line, wins, st, lo, hi, likely, conf, 0.0, True, 0, 0.0)
                    hit = (content, spat)
                now[key] = hit
            out.append(hit[1])
        if out:
            frame.last_light_m = out[-1].stop_line_m
        return tuple(out)

    def _unknown(self, tls_id: str, line: float, age: float) -> LightSpat:
        self.unknown += 1
        a = self.t_s + UNKNOWN_ONSET_S
        return LightSpat(tls_id, line, (GreenWindow(a, a + UNKNOWN_GREEN_S),), "", math.nan, math.nan, math.nan,
                         0.0, age, False)

    # ---- V2V -----------------------------------------------------------------------------------
    def put_plan(self, vid: str, t_s: float, plan) -> None:
        if self.channel is not None:
            self.plan_hist.put(vid, t_s, plan)

    def leader_plan(self, lid: str, vid: str, gap_m: float, plan_now):
        """(plan or None, age of the newest message [s]) of a connected leader as the follower holds it."""
        if self.channel is None:
            return plan_now, (self.t_s - plan_now[0] if plan_now else 0.0)
        t = self.t_s
        if not self.plan_hist.has(lid):
            return None, 0.0          # a leader that shares no plan (ccc): nothing to lose
        sent = self.channel.receive(lid, vid, t, max(gap_m, 0.0))
        if sent is None:
            self.dropped_plans += 1
            return None, math.inf
        age = t - sent
        plan = self.plan_hist.at(lid, sent, strict=True)
        if plan is None or age > self.sc.v2x.plan_max_age_s:
            self.dropped_plans += 1
            return None, age
        return plan, age

    def plan_lost(self, lid: str) -> bool:
        """True when the leader shares plans but none usable reached us (the loop then treats it as
        unconnected); False on the ideal channel and for leaders that share no plan."""
        return self.channel is not None and self.plan_hist.has(lid)

    def forget(self, vid: str) -> None:
        if self.channel is not None:
            self.channel.forget(vid)
            self.plan_hist.forget(vid)

    def stats(self) -> dict:
        ch = self.channel
        out = {"messages_sent": ch.sent if ch else 0, "messages_delivered": ch.delivered if ch else 0,
               "unknown_light_observations": self.unknown, "dropped_plans": self.dropped_plans}
        if self.queue_window:
            out["queue_shifted_windows"] = self.queue_shifts
        if self.stop_on:
            out["stop_windows"] = self.stop_windows
        return out


def _forecast_windows(f: TlsForecast, link: int, t_s: float, prog_cycle: float | None = None
                      ) -> tuple[GreenWindow, ...]:
    """A forecast's green windows of one link still open at ``t_s`` (over the SPaT look-ahead: two of
    its program's cycles ``prog_cycle`` [s], summed here unless given)."""
    if prog_cycle is None:
        prog_cycle = sum(p[1] for p in f.logic) if f.logic else 0.0
    return f.windows(link, t_s, WINDOW_HORIZON_S + 2.0 * prog_cycle)


def _queue(queues, link: int) -> tuple:
    """(LaneQueue, DischargeModel or None) of one link in a light's queue message."""
    return queues[link] if queues and link < len(queues) else (LaneQueue(), None)


def _ahead(queues, link: int, dist: float) -> int:
    q, model = _queue(queues, link)
    return vehicles_ahead(q, max(dist, 0.0), model.jam_spacing_m) if model is not None else 0
