"""SPaT provider: what a roadside unit broadcasts about its light (SAE J2735 SPaT / ETSI SPATEM).

Every step the provider takes a snapshot of each light (:class:`TlsForecast`) from what the roadside
unit knows *now*: its program (phase states, duration, minDur, maxDur), the running phase and the time
spent in it, ``getNextSwitch`` (SUMO's earliest end of an actuated phase, J2735 ``minEndTime``), its
induction loops and, for the statistical forecast, an approach radar on its incoming lanes. Nothing
is simulated ahead. For the running phase it gives ``min_end_s``, ``max_end_s``, ``likely_end_s`` and a
``confidence`` (statistical: share of past corrected forecasts in that situation within 2 s, NaN
while none is learned: J2735's confidence absent; 1 on fixed time, 0 for the other forecasts of an
actuated phase); later phases last their fixed
duration, or for an actuated phase [minDur, maxDur] with a likely value.

Forecasts (``spat.forecast``):

- ``program``: the running phase ends at getNextSwitch, later phases last their program duration
  (exact for fixed time; the windows are the loop's :class:`~cosim.sim.spat_board.SpatBoard` ones);
- ``min_end``: every phase ends at its earliest end (getNextSwitch, then minDur);
- ``statistical``: SUMO's actuated rule run on measured data (the phase ends at the first check at
  least minDur in where no loop of its green lanes saw a vehicle for ``max-gap`` s, at maxDur at the
  latest): detections predicted from the radar (free-flow arrival at the loop, never closer than a
  headway behind the previous vehicle), arrivals beyond the radar as a Poisson stream whose rate is
  learned online from the loops (expected wait for a gap g at rate q: (e^{q g} - 1) / q), then
  corrected by the conditional median of the errors of this light's earlier forecasts made in the same
  situation (predicted time left, time spent, vehicles on the radar and how far out the farthest is:
  :mod:`cosim.sim.spat_learn`), learned online and optionally saved to / loaded from ``spat_model.json``
  (each row of ``spat.parquet`` keeps the raw forecast and the radar features beside the real end). Coming actuated greens are planned on their program duration (see ``_later``);
- ``learned``: an actuated light's coming phases in the program's ``next`` order, the other approaches'
  actuated phases at the median of their own completed durations, the link's own green at its program
  duration within [minDur, maxDur] (:mod:`cosim.sim.spat_coming`); a fixed-time light as ``program``.

Risk windows (``mpc.spat_risk`` = alpha): every boundary is carried as quantiles at (0, alpha, 0.5,
1 - alpha, 1) (sums of phases add quantiles: the comonotonic sum, wider than the independent one, so
conservative); a window is offered from the (1 - alpha) quantile of its green onset to the alpha
quantile of its green end, i.e. only where the forecast gives P(green) >= 1 - alpha. ``program`` and
``min_end`` are point forecasts (all quantiles equal). Times absolute, label clock [s].
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cosim.results.bound import free_flow
from cosim.sim.observation import GreenWindow, frozen_maker
from cosim.sim.signal_program import SignalProgram
from cosim.sim import spat_coming as coming
from cosim.sim.spat_learn import MODEL_VERSION, Learner

SPAT_COLUMNS = ("time_s", "tls_id", "phase", "actuated", "spent_s", "min_end_s", "max_end_s", "likely_end_s",
                "next_switch_s", "confidence", "forecast", "actual_end_s", "raw_end_s", "radar_vehicles",
                "radar_far_share")
RADAR_ACCEL_MPS2 = 2.6     # acceleration assumed for a radar target up to the lane's speed limit [m/s^2]
QUEUED_MPS = 1.0           # a radar target slower than this is queued [m/s]
SAT_HEADWAY_S = 2.0        # two vehicles pass a loop at least this far apart (saturation flow) [s]
MOVING_HEADWAY_S = 1.8       # ... and moving vehicles this far (measured best of 1.0-2.0 s, 600 veh/h) [s]
_G = "g"


def _simple(ch: str) -> str:
    return "g" if ch in "Gg" else ("y" if ch in "yY" else "r")


@dataclass(frozen=True)
class TlsForecast:
    """One light's SPaT at one instant (the content of one message). ``ends`` are the running phase's
    end quantiles at (0, alpha, 0.5, 1 - alpha, 1); ``later`` the duration quantiles of the phases that
    follow, in order, enough of them to cover the horizon."""

    tls_id: str
    time_s: float
    phase: int
    states: tuple[str, ...]                      # full state string per phase of the program
    phase_start_s: float
    ends: tuple[float, ...]
    later: tuple[tuple[float, ...], ...]
    min_end_s: float
    max_end_s: float
    likely_end_s: float
    confidence: float
    program: SignalProgram | None = None          # the 'program' forecast: the loop's SpatBoard windows
    logic: tuple = ()                             # (state, duration, minDur, maxDur) per phase
    chain: tuple[int, ...] = ()                   # 'learned': the phase index of each entry of ``later``
    _cache: dict = field(default_factory=dict, compare=False, repr=False)
    # link -> link_ends, shared with the light's previous forecast while what link_ends reads is the same
    _ends: dict = field(default_factory=dict, compare=False, repr=False)

    def link_state(self, link: int) -> str:
        return _simple(self.states[self.phase][link])

    def link_ends(self, link: int) -> tuple[str, float, float, float]:
        """J2735 MovementEvent of one signal group: its state now and when that state ends (earliest,
        latest, likely) [s]: the running phase's end plus the following phases of the same state.
        Computed once per message and link (every receiver of the message asks the same), and kept
        across a light's messages while its phase, program, min/max/likely end and coming phases are
        the same (:meth:`SpatProvider._ends_of`)."""
        got = self._ends.get(link)
        if got is None:
            got = self._ends[link] = self._link_ends(link)
        return got

    def _link_ends(self, link: int) -> tuple[str, float, float, float]:
        st = self.link_state(link)
        lo, hi, likely = self.min_end_s, self.max_end_s, self.likely_end_s
        n = len(self.logic)
        for k in range(1, n):
            _s, dur, dmin, dmax = self.logic[self.chain[k - 1] if self.chain else (self.phase + k) % n]
            if _simple(_s[link]) != st:
                break
            q = self.later[k - 1] if k - 1 < len(self.later) else (dur,) * 5
            if dmax > dmin:
                lo, hi = lo + dmin, hi + dmax
            else:
                lo, hi = lo + dur, hi + dur
            likely += q[2]
        return st, lo, hi, likely

    def windows(self, link: int, t_s: float, horizon_s: float) -> tuple[GreenWindow, ...]:
        """Green windows of one link still open at ``t_s`` (risk quantiles as in the module docstring)."""
        key = (link, t_s)
        got = self._cache.get(key)
        if got is not None:
            return got
        if self.program is not None:
            prog = SignalProgram(self.tls_id, math.nan, self.program.durations_s,
                                 tuple(_simple(s[link]) for s in self.states), self.program.phase0_start_s)
            wins = tuple(GreenWindow(a, b) for a, b in prog.green_windows(t_s, horizon_s) if b > t_s)
        elif self.chain:
            wins = coming.green_windows(self.states, link, self.phase, self.phase_start_s, self.min_end_s,
                                        self.likely_end_s, self.chain, self.later, t_s, horizon_s,
                                        coming.coming_duration_s(None, *self.logic[self.phase][1:]))
        else:
            wins = self._risk_windows(link, t_s, horizon_s)
        self._cache[key] = wins
        return wins

    def _risk_windows(self, link: int, t_s: float, horizon_s: float) -> tuple[GreenWindow, ...]:
        n = len(self.states)
        out: list[GreenWindow] = []
        start = np.full(5, self.phase_start_s)
        end = np.asarray(self.ends)
        j, k = self.phase, 0
        open_at: np.ndarray | None = start if self.link_state(link) == _G else None
        while True:
            nj = (j + 1) % n
            green_next = _simple(self.states[nj][link]) == _G
            if open_at is not None and not green_next:
                a, b = float(open_at[3]), float(end[1])       # onset at 1 - alpha, end at alpha
                if open_at is start:
                    a = float(open_at[0])                     # the running green began: known
                if b > max(a, t_s):
                    out.append(GreenWindow(a, b))
                open_at = None
            elif open_at is None and green_next:
                open_at = end
            if float(end[0]) > t_s + horizon_s or k >= len(self.later):
                break
            end = end + np.asarray(self.later[k])
            j, k = nj, k + 1
        if open_at is not None and float(open_at[3]) <= t_s + horizon_s:   # green through the horizon
            a = float(open_at[0] if open_at is start else open_at[3])
            out.append(GreenWindow(a, max(float(end[1]), a + 1.0)))
        return tuple(out)


_new_forecast = frozen_maker(TlsForecast)     # observation.frozen_new, kept


class SpatProvider:
    """The roadside units of every light of a run: a :class:`TlsForecast` per light and step, every
    forecast of an actuated phase logged with the switch that really happened (``rows``)."""

    def __init__(self, plant, forecast: str, alpha: float, radar_range_m: float, step_s: float,
                 horizon_s: float, model: dict | None = None, log: bool = True):
        self.plant, self.forecast, self.alpha = plant, forecast, alpha
        self.radar_m, self.dt, self.horizon_s, self.log = radar_range_m, step_s, horizon_s, log
        self.rows: list[list] = []
        self._open: dict[str, list[tuple]] = {}      # (time, spent, raw end, radar n, radar far, row) per
        #                                              forecast of the running phase, per light
        self._last: dict[str, tuple[int, float]] = {}
        self.learners: dict[str, Learner] = {}
        self._loops: dict[str, list[tuple[str, float, int]]] = {}
        self._loop_ids: dict[str, str] = {}
        self._loop_cache: dict[str, tuple[float, int]] = {}
        self._later_cache: dict[tuple, tuple] = {}     # (id of a program's rows, phase) -> (rows, _later)
        self._rows_cache: dict[int, tuple] = {}        # id of a program's rows -> (rows, states, durations, reds)
        self._plans: dict[tuple, tuple] = {}          # learned: (light, phase, durations known) -> (chain, later)
        self._known: dict[str, int] = {}                 # learned: completed durations per light
        self._prev_ends: dict[str, tuple] = {}           # per light: what its last link_ends cache was made of
        self._fixed_cache: dict[int, tuple] = {}         # id of a program's rows -> (rows, is_fixed)
        self._raw: dict[str, tuple[float, int, float, float]] = {}   # statistical: (raw end, radar n,
        #                                                             radar far, confidence) per light
        self._setup(model)

    def _setup(self, model: dict | None) -> None:
        plant = self.plant
        by_lane = plant.loops_by_lane()
        for tid in plant.tls_ids:
            self.learners[tid] = Learner(self.alpha)
            loops = []
            for link, lane in plant.tls_lane_links(tid):
                if lane in by_lane and all(lane != lp[0] for lp in loops):
                    loops.append((lane, by_lane[lane][1], link))
                    self._loop_ids[lane] = by_lane[lane][0]
            self._loops[tid] = loops
            # The statistical forecast learns from the loops; the others only read the program and the
            # light's state, so a user's actuated light without loops (SUMO accepts it) still runs.
            if plant.tls_is_actuated(tid) and not loops and self.forecast == "statistical":
                from cosim.settings.config import ScenarioError
                raise ScenarioError(f"light {tid!r}: actuated but no detector on any of its lanes; allowed with "
                                    f"spat.forecast = 'statistical' only an actuated light with at least one "
                                    f"induction loop (or use spat.forecast = 'program' or 'min_end')")
        if model:
            lights = model.get("lights", {})
            if set(lights) != set(self.learners):
                from cosim.settings.config import ScenarioError
                raise ScenarioError(f"spat.model_file = {model.get('_path', '?')!r}: lights {sorted(lights)} do not "
                                    f"match the scenario's {sorted(self.learners)}")
            for tid, d in lights.items():
                self.learners[tid].load(d)

    def model(self) -> dict:
        """The learned model (spat_model.json)."""
        return {"version": MODEL_VERSION, "forecast": self.forecast,
                "lights": {t: lr.to_json() for t, lr in self.learners.items()}}

    # ---- every step ----------------------------------------------------------------------------
    def snapshot(self, t_s: float) -> dict[str, TlsForecast]:
        out = {}
        for tid in self.plant.tls_ids:
            out[tid] = self._forecast(tid, t_s)
        return out

    def _forecast(self, tid: str, t: float) -> TlsForecast:
        plant = self.plant
        logic = plant.tls_logic(tid)
        phase, nxt, spent = plant.tls_now(tid)
        # getSpentDuration counts on SUMO's clock, one step ahead of the label clock of getNextSwitch
        # and of every time here (cosim.sim.plant): the running phase began at t + dt - spent
        spent -= self.dt
        lr = self.learners[tid]
        self._learn(tid, lr, phase, t, spent)
        states, durs, reds = self._program_rows(logic)
        _st, dur, lo, hi = logic[phase]
        start = t - spent
        actuated = hi > lo
        min_end, max_end = max(nxt, t), (start + hi if actuated else nxt)
        program = None
        raw = (math.nan, 0, 0.0, 1.0 if not actuated else 0.0)
        chain: tuple[int, ...] = ()
        later = None
        if self.forecast == "learned" and not self._fixed(logic):
            likely = min_end
            ends = (min_end, likely, likely, likely, max_end)
            chain, later = self._learned_plan(tid, logic, phase, lr)
        elif self.forecast in ("program", "learned"):
            program = SignalProgram(tid, math.nan, durs, reds, float(nxt - sum(durs[: phase + 1])))
            likely = nxt
            ends = (nxt,) * 5
        elif self.forecast == "min_end" or not actuated:
            likely, ends = nxt, (nxt,) * 5
        else:
            likely, ends = self._statistical(tid, lr, t, spent, logic[phase][0], min_end, max_end)
            ends = tuple(float(e) for e in ends)
            raw = self._raw[tid]
        if later is None:
            later = self._later(logic, phase, lr)
        conf = raw[3]
        likely = float(likely)
        f = _new_forecast(tid, t, phase, states, start, ends, later, min_end, max_end, likely, conf, program, logic,
                          chain, {}, self._ends_of(tid, phase, min_end, max_end, likely, logic, chain, later))
        if actuated:
            raw_end = float(likely) if math.isnan(raw[0]) else raw[0]
            row = len(self.rows) if self.log else -1
            self._open.setdefault(tid, []).append((t, spent, raw_end, raw[1], raw[2], row))
            if self.log:
                self.rows.append([t, tid, phase, actuated, spent, min_end, max_end, float(likely), nxt, conf,
                                  self.forecast, math.nan, raw_end, raw[1], raw[2]])
        return f

    def _ends_of(self, tid: str, phase: int, min_end: float, max_end: float, likely: float, logic, chain,
                 later) -> dict:
        """The ``link_ends`` cache of a light's new forecast: its previous forecast's while everything
        :meth:`TlsForecast._link_ends` reads (phase, min/max/likely end, the program's rows, the chain
        and the later phases, the last three as the same objects) is the same, else a new one; a zero
        or a NaN end never shares (issue 29 item 3: a light's ends are mostly the same from step to
        step)."""
        key = (phase, min_end, max_end, likely)
        prev = self._prev_ends.get(tid)
        if prev is not None and prev[0] == key and prev[1] is logic and prev[2] is chain and prev[3] is later \
                and all(x == x and x != 0.0 for x in key[1:]):       # no zero, no NaN end
            return prev[4]
        ends: dict = {}
        self._prev_ends[tid] = (key, logic, chain, later, ends)
        return ends

    def _fixed(self, logic) -> bool:
        """:func:`cosim.sim.spat_coming.is_fixed` of a program, once per program object."""
        got = self._fixed_cache.get(id(logic))
        if got is None or got[0] is not logic:
            got = self._fixed_cache[id(logic)] = (logic, coming.is_fixed(logic))
        return got[1]

    def _program_rows(self, logic) -> tuple[tuple[str, ...], tuple[float, ...], tuple[str, ...]]:
        """A program's state strings and durations per phase, and an all-'r' state per phase (the
        'program' forecast's placeholder), kept per program (``plant.tls_logic`` keeps its object)."""
        got = self._rows_cache.get(id(logic))
        if got is None or got[0] is not logic:
            got = self._rows_cache[id(logic)] = (logic, tuple(p[0] for p in logic), tuple(p[1] for p in logic),
                                                 tuple("r" for _ in logic))
        return got[1:]

    def _learned_plan(self, tid: str, logic, phase: int, lr: Learner) -> tuple[tuple[int, ...], tuple]:
        """'learned': the chain of coming phases and their planned durations (point quantiles), kept per
        (light, program, phase) until the light completes another phase (:mod:`cosim.sim.spat_coming`)."""
        key = (tid, id(logic), phase, self._known.get(tid, 0))
        got = self._plans.get(key)
        if got is None:
            if len(self._plans) > 4096:
                self._plans.clear()
            chain, durs = coming.plan(lr.durations, logic, self.plant.tls_next(tid), phase,
                                      self.horizon_s + 2.0 * sum(p[1] for p in logic))
            got = self._plans[key] = (chain, durs)
        return got

    def _later(self, logic, phase: int, lr: Learner) -> tuple[tuple[float, ...], ...]:
        """Duration quantiles of the phases after the running one, over two cycles (+ the horizon): a
        function of the program and the phase only, so kept per (program, phase)."""
        key = (id(logic), phase)
        got = self._later_cache.get(key)
        if got is None or got[0] is not logic:
            got = self._later_cache[key] = (logic, self._later_of(logic, phase))
        return got[1]

    def _later_of(self, logic, phase: int) -> tuple[tuple[float, ...], ...]:
        n = len(logic)
        cycle = sum(p[1] for p in logic)
        reps = 2 + int(self.horizon_s // max(cycle, 1.0))
        out = []
        for k in range(1, n * reps + 1):
            _s, dur, lo, hi = logic[(phase + k) % n]
            if hi <= lo or self.forecast == "program":
                out.append((dur,) * 5)
            elif self.forecast == "min_end":
                out.append((lo,) * 5)
            else:
                # A coming actuated green lasts as long as its traffic keeps arriving, and the vehicles
                # that plan on it are that traffic: its unconditioned history (short greens while
                # nobody came) would tell them to hurry into short windows and so keep them short.
                # Planned on the program's duration, with [minDur, maxDur] as the bounds.
                d = min(max(dur, lo), hi)
                out.append((lo, d, d, d, hi))
        return tuple(out)

    def _statistical(self, tid: str, lr: Learner, t: float, spent: float, state: str, min_end: float,
                     max_end: float) -> tuple[float, tuple[float, ...]]:
        """Gap-out prediction on measured data (the raw forecast), corrected and spread by the errors
        of earlier raw forecasts made in the same situation (:class:`cosim.sim.spat_learn.Learner`)."""
        plant = self.plant
        gap = plant.tls_max_gap_s(tid)
        # the loops of the lanes green in this phase are the ones that can extend it
        g_link = {lane for lane, _d, link in self._loops[tid] if _simple(state[link]) == _G}
        last_det = -math.inf
        arrivals = []
        vmax = 1.0
        radar_n, radar_far_m = 0, 0.0        # radar targets beyond the loops, the farthest's distance
        for lane, det_m, _link in self._loops[tid]:
            if lane not in g_link:
                continue
            since, _n = self._loop_cache.get(lane, (math.inf, 0))
            last_det = max(last_det, t - since)
            vmax = max(vmax, plant.lane_speed_mps(lane))
            prev = -math.inf
            for d, v in plant.approach_radar(lane, self.radar_m) if self.radar_m > 0 else ():
                dd = d - det_m
                if dd <= 0:
                    continue
                radar_n, radar_far_m = radar_n + 1, max(radar_far_m, d)
                # free flow to the loop, but never closer behind the previous vehicle than a headway
                headway = SAT_HEADWAY_S if v < QUEUED_MPS else MOVING_HEADWAY_S
                prev = max(t + free_flow(dd, v, vmax, RADAR_ACCEL_MPS2)[0], prev + headway)
                arrivals.append(prev)
        arrivals.sort()
        earliest = max(min_end, t)
        cur = max(earliest, last_det + gap)
        for a in arrivals:
            if a <= cur:
                cur = max(earliest, a + gap)
            else:
                break
        seen_until = t + (self.radar_m / vmax if self.radar_m > 0 else 0.0)
        if cur > seen_until:          # beyond the radar: Poisson arrivals at the learned rate
            q = lr.rate_vps() * max(len(g_link), 1)
            if q > 0:
                last_known = max([a for a in arrivals if a <= cur - gap] + [last_det, t - gap])
                cur = max(cur, last_known + (math.expm1(q * gap) / q))
        likely = min(max(math.ceil((cur - 1e-9) / self.dt) * self.dt, earliest), max_end)
        radar_far = radar_far_m / self.radar_m if self.radar_m > 0 else 0.0
        est = lr.estimate(likely - t, spent, radar_n, radar_far)
        self._raw[tid] = (likely, radar_n, radar_far, est[1] if est is not None else math.nan)
        if est is None:               # nothing learned in this situation yet: a point forecast
            return likely, (earliest, likely, likely, likely, max_end)
        qs = est[0]
        likely_c = min(max(likely + float(qs[2]), earliest), max_end)
        ends = tuple(min(max(likely + float(e), earliest), max_end) for e in qs)
        return likely_c, (earliest, ends[1], likely_c, ends[3], max_end)

    def _learn(self, tid: str, lr: Learner, phase: int, t: float, spent: float) -> None:
        """At a phase change: close the running phase's rows with its real end, learn their errors and
        the phase's duration; every step: the loops' detections (read by the statistical forecast only,
        and saved in its model only)."""
        if self.forecast == "statistical":
            cache = self._loop_cache
            for lane, _d, _link in self._loops[tid]:
                since, n = self.plant.loop_reading(self._loop_ids[lane])
                cache[lane] = (since, n)
                lr.detections += n
                lr.loop_time_s += self.dt
        prev = self._last.get(tid)
        self._last[tid] = (phase, t - spent)
        if prev is None or prev[0] == phase:
            return
        end = t - spent
        lr.durations.setdefault(prev[0], []).append(end - prev[1])
        self._known[tid] = self._known.get(tid, 0) + 1
        samples = []
        for t0, spent0, raw_end, n, far, row in self._open.pop(tid, []):
            if row >= 0:
                self.rows[row][11] = end
            samples.append((raw_end - t0, spent0, n, far, end - raw_end))   # what was known, raw error
        if self.forecast == "statistical":
            lr.add_errors(samples)

    def save(self, path: Path) -> None:
        path.write_text(json.dumps(self.model()))
