"""The MPC's reference planner with its hot loops in C (issue 29 item 1): same decisions, less CPU.

:class:`FastPlanner` is :class:`cosim.planner.mpc_reference.Planner` (the reference implementation,
kept unchanged and selectable: ``MPCController.planner_class = Planner``) with the per-vehicle
arithmetic of :meth:`~cosim.planner.mpc_reference.Planner.reference` moved into ``mpc_reference.c``:

- the gate chain of the vehicle and of its leader (:func:`cosim.planner.mpc_schedule.chain_gates`),
- the taut string and its leg speeds (:func:`~cosim.planner.mpc_schedule.taut_string`,
  :func:`~cosim.planner.mpc_schedule.leg_speeds`),
- the per-stage tail: rate limit, reference positions, eq. 4 bands (``Planner._bands``) and the
  stop-line bounds.
- the overflowing platoon's leg profile (:func:`cosim.planner.mpc_overflow.valley_speeds`, in
  ``mpc_overflow.c``, compiled into the same module): ``overflow_reference`` takes it as ``valley``.

Where the planner does not overflow, everything from the gates on (the taut string, the exit sprint,
the firm slow-down of a heading vehicle and the tail) is one C call, ``plan`` (``mpc_exit.c``), with the
exit's decisions made before it (:func:`cosim.planner.mpc_exit.exit_args`); ``FastPlanner.merged =
False`` keeps one call each with the Python between them (tests/test_reference_merged.py: the same
Reference bit for bit on real steps). The own chain writes its gates only into the buffer they are
read from (no list of floats), and so does the leader's where ``align`` reads them. Measured
(bench.cpu_split, arterial 50 %, first 200 s, 6 interleaved rounds): 0.0470 -> 0.0433 ms CPU per
connected vehicle-step best (0.0504 -> 0.0489 median); what is left is Python spread thin (attribute
reads, small allocations, the gate objects, the per-vehicle program list of spat_shared).

The C functions repeat the Python arithmetic operation by operation (see the C file's header), so
every :class:`~cosim.planner.mpc_reference.Reference` field is the same double as the Python path's
(tests/test_reference_fast.py checks 1e-9 on recorded steps and byte-identical closed-loop outputs).
The rest (leader alignment, exit sprint, overflow, the firm slow-down) stays Python and is shared
with the reference class. Why C and not numpy: the work per vehicle is a chain over ~10 lights with
data-dependent loops (window search, funnel), and a vehicle-step costs ~40 small numpy calls at
~1-3 us each; one ctypes call per part, on buffers allocated once per planner, replaces them.

The library is compiled once per machine into the MPC cache folder like the batched solver
(:mod:`cosim.planner.mpc_batch_c`); without a C compiler the reference Python path is used.
Units: times absolute [s], positions front-bumper x [m], speeds [m/s].
"""

from __future__ import annotations

import ctypes
import math
import struct
from bisect import bisect_left
from pathlib import Path

import numpy as np

from cosim.sim.observation import frozen_maker, frozen_new
from cosim.planner import mpc_cache, mpc_glue, spat_shared
from cosim.planner.mpc_exit import exit_args, exit_speeds, exit_speeds_into
from cosim.planner.mpc_overflow import (leader_offset_bisect_s, leader_offset_s, overflow_args, overflow_reference,
                                        overflow_reference_c, store_hold)
from cosim.planner.mpc_predict import leader_front_m
from cosim.planner.mpc_reference import Planner, Reference, plan_crossing
from cosim.planner.mpc_schedule import Gate, settle_speed

# compiled as one translation unit, in this order (mpc_overflow.c uses mpc_reference.c's helpers)
_C_SOURCES = tuple(Path(__file__).with_name(f) for f in ("mpc_reference.c", "mpc_overflow.c", "mpc_leader.c",
                                                         "mpc_clip.c", "mpc_exit.c", "mpc_plan_over.c"))
CFLAGS = ("-O2", "-fPIC", "-shared", "-fno-builtin", "-ffp-contract=off")
MAX_LIGHTS = 64          # lights ahead the C buffers hold; a longer chain takes the Python path
_EPS = 1e-6
_NO_EXIT = (-1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, False)    # mpc_exit.exit_args's shape: no exit sprint
_LIB: dict[str, object] = {}
_ROUND3: dict[float, float] = {}


def library(cache_dir: str = ""):
    """The compiled kernels (the ``_mpc_reference`` extension module, process-wide), or None if no C
    compiler or no Python headers are found or compiling fails (then the Python path plans)."""
    if cache_dir in _LIB:
        return _LIB[cache_dir]
    mod = mpc_cache.extension("_mpc_reference", "\n".join(p.read_text() for p in _C_SOURCES), CFLAGS,
                              cache_dir=cache_dir, what="reference kernels")
    _LIB[cache_dir] = mod
    return mod


def _round3(x: float) -> float:
    """round(x, 3), memoised (stop lines and announced gate lines repeat every step)."""
    r = _ROUND3.get(x)
    if r is None:
        if len(_ROUND3) > 4096:
            _ROUND3.clear()
        r = _ROUND3[x] = round(x, 3)
    return r


_ROW = struct.Struct("6d").unpack           # a gate row's bytes -> its six doubles
_MAKE_GATE = frozen_maker(Gate)             # Gate(stop_line_m, lo_s, hi_s, onset_s, end_s, number) without __init__


class FastPlanner(Planner):
    """:class:`~cosim.planner.mpc_reference.Planner` with :meth:`reference` on the C kernels."""

    fast_exit: bool = True     # the exit sprint in C (mpc_exit.c); False: mpc_exit.exit_speeds's numpy path
    shared_lights: bool = True  # the lights ahead from spat_shared.ahead; False: filtered per vehicle
    merged: bool = True        # string, exit sprint, firm slow-down and tail in one C call (``plan``, no
    #                            overflow); False: one call each with the decisions in Python between
    c_band: bool = True        # an overflowing vehicle's band in C (mpc_glue.c's over_band); False: numpy
    fast_free: bool = True     # no light ahead: :meth:`_free` (Planner.reference's branch for it, the same
    #                            operations); False: Planner.reference itself (it filters the programs again)
    c_gates: bool = True       # _gates_of's loop over new rows in C (mpc_glue_arrays.c's gate_rows); False: Python
    bisect_offset: bool = True  # the leader's offset by bisection on the stop lines (mpc_overflow.
    #                            leader_offset_bisect_s); False: mpc_overflow.leader_offset_s
    c_overflow: bool = True    # the overflow profile in C (mpc_overflow.c's overflow_ref; with ``merged``, the
    #                            string to the band in one call, plan_over); False: mpc_overflow.overflow_reference

    def __init__(self, ctx, index: int):
        super().__init__(ctx, index)
        self.lib = library(ctx.mpc.cache_dir)
        self._glue = mpc_glue.library(ctx.mpc.cache_dir) if self.lib is not None else None
        m = MAX_LIGHTS
        # work buffers: the lights ahead (5 doubles each), the gates (own, leader's; 6 each), kinematics
        self._own_lights = (ctypes.c_double * (5 * m))()
        self._lights = self._own_lights   # the rows the kernels read: ours, or spat_shared.ahead's shared ones
        self._lights_key: tuple = ()
        self._lights_src: list | None = None
        self._lines: tuple | None = None  # the stop lines of _lights_src where they ascend (shared)
        self._g = (ctypes.c_double * (6 * m))()
        self._g_bytes = memoryview(self._g).cast("B")
        self._gl = (ctypes.c_double * (6 * m))()
        self._al = (ctypes.c_double * (4 * m))()      # the aligned rows (mpc_leader.c)
        self._kin = (ctypes.c_double * 12)()
        self._kin_src = None
        self._gates_raw, self._gates, self._gate_rows, self._plan_gates = b"", (), {}, ()

    def _gates_of(self, nl: int) -> tuple:
        """The chain's ``nl`` gates (rows of 6 in the buffer ``_g``) as :class:`Gate`
        objects: the previous step's objects wherever a row is the same bytes (frozen, so shared; ~70 %
        of the steps repeat every gate, ~90 % of the gates repeat), and their ``plan_gates`` tuple
        (:meth:`plan_gates`). A new row's six doubles are read from its bytes (the same doubles as the
        buffer's) and its Gate and (stop line, number, earliest crossing) are kept with it."""
        raw = self._g_bytes[:48 * nl].tobytes()
        if raw == self._gates_raw:
            return self._gates
        if self.c_gates and self._glue is not None:
            # the loop below in C (mpc_glue_arrays.c's gate_rows): the same entries, Gates made by _MAKE_GATE
            out, pgs, fresh = self._glue.gate_rows(raw, nl, self._gate_rows, _MAKE_GATE)
            self._gate_rows, self._gates_raw, self._gates, self._plan_gates = fresh, raw, out, pgs
            return out
        cache, fresh = self._gate_rows, {}
        out, pgs = [], []
        for k in range(nl):
            key = raw[48 * k:48 * k + 48]
            e = cache.get(key)
            if e is None:
                line, lo, hi, onset, end, number = _ROW(key)
                g = _MAKE_GATE(line, lo, hi, onset, end, int(number))
                e = (g, (line, g.number, lo))
            fresh[key] = e
            out.append(e[0])
            pgs.append(e[1])
        self._gate_rows, self._gates_raw, self._gates = fresh, raw, tuple(out)
        self._plan_gates = tuple(pgs)
        return self._gates

    def plan_gates(self, gates: tuple) -> tuple | None:
        """The command's ``plan_gates`` ((stop line, window number, earliest crossing) per gate) if
        ``gates`` is this planner's last gate tuple, else None (the caller builds them)."""
        return self._plan_gates if gates is self._gates else None

    def _valley(self, t0_s, x0_m, v0_mps, t1_s, x1_m, v1_mps, decel_mps2, accel_mps2, times_s,
                vmax_mps=math.inf):
        """:func:`cosim.planner.mpc_overflow.valley_speeds` in C (mpc_overflow.c): the same list or None."""
        return self.lib.valley(t0_s, x0_m, v0_mps, t1_s, x1_m, v1_mps, decel_mps2, accel_mps2,
                               times_s if len(times_s) else None, vmax_mps)

    def _overflow_speeds(self, t_s, x_m, v_mps, hold, target, times_s, v_top_mps, accel_mps2, decel_mps2,
                         vmax_mps, step_floor_s=0.5, valley=None):
        """:func:`cosim.planner.mpc_overflow.overflow_speeds` in C (mpc_overflow.c): the same list."""
        return self.lib.overflow_speeds(t_s, x_m, v_mps, None if hold is None else hold[0],
                                        0.0 if hold is None else hold[1], *target, times_s, v_top_mps, accel_mps2,
                                        decel_mps2, vmax_mps, step_floor_s)

    def _kin_buf(self):
        k = self.kin
        if k is not self._kin_src:
            self._kin[:] = [k.vmax_mps, k.amax_mps2, k.decel_mps2, k.step_s, k.stop_margin_m, k.onset_floor_s,
                            k.end_margin_s, k.flex_s, k.time_headway_s, k.spacing_m, k.nominal_headway_s,
                            k.follow_lag_s]
            self._kin_src = k
        return self._kin

    def _load_lights(self, lights: list, shared=None, lines: tuple | None = None) -> None:
        """The lights ahead for the C kernels and into :attr:`programs`: ``shared`` (their rows, from
        :func:`cosim.planner.spat_shared.ahead`) as they are, else into our own buffer (rewritten only
        when the program objects change). Nothing to do for the list of the last call (the same
        programs, already recorded)."""
        if lights is self._lights_src:
            return
        for lp in lights:
            self.programs[lp.stop_line_m] = lp
        if shared is not None:
            self._lights, self._lines = shared, lines
        else:
            key = tuple(map(id, lights))
            if key != self._lights_key or self._lights is not self._own_lights:
                self._own_lights[:5 * len(lights)] = [v for lp in lights for v in (lp.stop_line_m, lp.offset_s,
                                                                                    lp.red_s, lp.green_s, lp.cycle_s)]
                self._lights_key = key
            self._lights, self._lines = self._own_lights, None
        # the list is kept, so its programs stay alive and no other object can take their ids
        self._lights_src = lights

    def _aligned_fast(self, obs, lights: list) -> list | None:
        """:meth:`Planner._aligned` with the leader's chain in C (same logic, same order); ``lights``
        are in the C buffer already. The (window number, earliest crossing) rows as the chain's
        ``aligned`` argument: the C buffer ``_al`` (its loop in C, mpc_leader.c), or, for a group
        front (its sticky window), the Python list; None without a leader."""
        ld = obs.leader
        if ld is None:
            return None
        x_l, v_l, t = leader_front_m(obs), ld.speed_mps, obs.time_s
        cut = x_l - 1e-9
        if self._lines is not None and cut == cut:
            # ascending lines: the lights ahead of the leader are a suffix (the same as the filter)
            sel = range(bisect_left(self._lines, cut), len(lights))
        else:
            sel = [i for i, lp in enumerate(lights) if lp.stop_line_m >= cut]
        lead_slot = self.slots[self.index - 1] if self.index > 0 else self.slot
        before = lead_slot.before_s
        if self.overflow:
            offset = leader_offset_bisect_s if self.bisect_offset else leader_offset_s
            before = min(before, offset(self, t, x_l, v_l))
        heads_group = self.slot.rank == 0 and self.slot.group > 0
        plan_x = ld.plan_position_m if (self.cfg.use_leader_plan and ld.connected) else ()
        # the leader's rows go to align (mpc_leader.c) through the buffer _gl; the Python loop below
        # (a group front, a plan longer than the C buffers) reads them as a list
        in_c = not heads_group and len(plan_x) <= 512 and len(ld.plan_speed_mps) <= 512
        own = {}
        if sel:
            # the lights ahead of the leader are a suffix of ours when the lines ascend (the chain's
            # premise); otherwise they get a buffer of their own
            if sel[-1] - sel[0] == len(sel) - 1 and sel[-1] == len(lights) - 1:
                buf, first = self._lights, sel[0]
            else:
                flat = [v for i in sel for v in (lights[i].stop_line_m, lights[i].offset_s, lights[i].red_s,
                                                 lights[i].green_s, lights[i].cycle_s)]
                buf, first = (ctypes.c_double * len(flat))(*flat), 0
            rows = self.lib.chain(buf, first, len(sel), self._kin_buf(), None, t, x_l, v_l, lead_slot.behind, False,
                                  before, None, 0.0, self.front_delay_s if self.overflow else None, self._gl,
                                  not in_c)
            own = rows if rows is not None else {}
        announcing = self.cfg.use_leader_plan and ld.connected and not self.traffic and not self.overflow
        veh, cfg = self.veh, self.cfg
        # crossing_headway_s inlined: t_hw + (L + S0 + buffer) / max(v, 1), the same sums in the same order
        thw, spacing = cfg.time_headway_s, veh.length_m + veh.min_gap_m + cfg.spacing_buffer_m
        if in_c:
            # the loop below in C (mpc_leader.c), its rows straight into the chain's aligned buffer; the
            # lines the leader announced a gate at are looked up here
            al = self._al
            left = self.lib.align(self._lights, len(lights), self._gl, len(sel), plan_x, ld.plan_speed_mps,
                                  ld.plan_t0_s, obs.step_s, t, x_l, v_l, thw, spacing, self.headway_s,
                                  self.v_cross, announcing and bool(ld.plan_gates), al)
            if left:
                announced = {_round3(line): (n, tc) for line, n, tc in ld.plan_gates}
                h = thw + spacing / max(self.v_cross, 1.0)
                for j in left:
                    n_l, lo_l = announced.get(_round3(lights[j].stop_line_m), (int(al[4 * j + 1]), al[4 * j + 3]))
                    al[4 * j + 1], al[4 * j + 3] = n_l, lo_l + min(h, self.headway_s)
            return al
        announced = {_round3(line): (n, tc) for line, n, tc in ld.plan_gates} if announcing else {}
        own = {own[6 * k]: (int(own[6 * k + 5]), own[6 * k + 1]) for k in range(len(sel))} if own else {}
        out = []
        for lp in lights:
            p = lp.stop_line_m
            v_c = v_l
            if p in own:
                n_l, lo_l = own[p]
                tc = plan_crossing(ld.plan_t0_s, plan_x, ld.plan_speed_mps, obs.step_s, p)
                if tc is not None:
                    lo_l, v_c = tc
                    n_l = math.floor((lo_l - lp.offset_s - lp.red_s) / lp.cycle_s + 1e-9)
                else:
                    n_l, lo_l = announced.get(_round3(p), (n_l, lo_l))
                    v_c = self.v_cross
            else:
                lo_l = t - (x_l - p) / max(v_l, 1.0)
                n_l = math.floor((lo_l - lp.offset_s - lp.red_s) / lp.cycle_s + 1e-9)
            h = thw + spacing / max(v_c, 1.0)
            follow = (n_l, lo_l + min(h, self.headway_s))
            if heads_group:
                first_w = self._head_window.setdefault(p, n_l + 1)
                out.append(follow if n_l >= first_w else (n_l + 1, None))
            else:
                out.append(follow)
        return out

    def _exit(self, obs, gates: tuple):
        """:func:`exit_args`'s parameters of this step's exit sprint, :data:`_NO_EXIT` where the sprint
        does not apply (off, or the last gate short of the segment's end), or None where its Python
        raises (the separate calls then run)."""
        if self.cfg.exit_sprint and gates[-1].stop_line_m >= obs.segment_end_m - 0.5:
            return exit_args(self, obs.time_s, obs.position_m, obs.speed_mps, obs.step_s, gates)
        return _NO_EXIT

    def _planned(self, obs, n: int, nl: int, gates: tuple, first) -> Reference | None:
        """The rest of :meth:`reference` from the gates (in ``_g``) on, for a planner that does not
        overflow, in one C call (``plan``: the taut string, the exit sprint with :func:`exit_args`'s
        parameters, the firm slow-down and the tail, operation by operation as the separate calls and
        the Python between them): the same Reference, or None where the exit's Python raises (the
        separate calls then run)."""
        cfg = self.cfg
        t, x, v, dt = obs.time_s, obs.position_m, obs.speed_mps, obs.step_s
        ex = self._exit(obs, gates)
        if ex is None:
            return None
        block = np.empty((6, n))
        down = cfg.reference_decel_mps2
        lo0, hi0, legs = self.lib.plan(
            self._g, nl, t, x, v, self.vmax, dt, block, ex[0], ex[1], ex[2], ex[3], ex[4], cfg.stop_margin_m,
            ex[5], ex[6], ex[7], first is None or first[1] is None or gates[0].number > first[0], down,
            max(down, cfg.reference_firm_decel_mps2),
            max(cfg.reference_accel_mps2, self.sprint_accel if cfg.exit_sprint else 0.0), self.vmin, self.traffic,
            self.traffic_window_s)
        _, v_ref, v_lo, v_hi, stop_ub, stop_env = block
        return frozen_new(Reference, v_ref, v_lo, v_hi, stop_ub, stop_env, float(v_ref[0]), (lo0, hi0), gates,
                          ex[8] and legs > 0)

    def _planned_over(self, obs, n: int, nl: int, gates: tuple, first) -> Reference | None:
        """The rest of :meth:`reference` from the gates (in ``_g``) on, for an overflowing planner, in one
        C call (``plan_over``, mpc_plan_over.c: the taut string, the exit sprint with :func:`exit_args`'s
        parameters, the overflow profile with :func:`~cosim.planner.mpc_overflow.overflow_args`'s, the
        tail and the overflow band, as the separate calls in turn): the same Reference, or None where
        the exit's Python raises or the overflow's C declines (the separate calls then run)."""
        cfg = self.cfg
        t, x, v, dt = obs.time_s, obs.position_m, obs.speed_mps, obs.step_s
        ex = self._exit(obs, gates)
        if ex is None:
            return None
        over = overflow_args(self, obs, gates, first is None or first[1] is None or gates[0].number > first[0])
        block = np.empty((6, n))
        got = self.lib.plan_over(
            self._g, nl, t, x, v, self.vmax, dt, block, ex[0], ex[1], ex[2], ex[3], ex[4], cfg.stop_margin_m,
            ex[5], ex[6], ex[7], max(cfg.reference_decel_mps2, cfg.reference_firm_decel_mps2),
            max(cfg.reference_accel_mps2, self.sprint_accel if cfg.exit_sprint else 0.0), self.vmin, self.traffic,
            self.traffic_window_s, self.overflow_band_mps, None if over is None else over[1])
        if got is None:
            return None
        lo0, hi0, legs, until, v_top = got
        if until is not None:
            store_hold(self, over[0], gates[0].stop_line_m, (until, v_top))
        _, v_ref, v_lo, v_hi, stop_ub, stop_env = block
        return frozen_new(Reference, v_ref, v_lo, v_hi, stop_ub, stop_env, float(v_ref[0]), (lo0, hi0), gates,
                          ex[8] and legs > 0)

    def _free(self, t: float, v: float, dt: float, n: int) -> Reference:
        """:meth:`Planner.reference` of a vehicle with no light ahead (past the last one, ~14 % of the
        arterial's vehicle-steps at 50 %): hold its speed, or, with the exit sprint, leave at a_max up to
        v_max; no band, no stop line. The same operations on the same doubles, without the generated
        ``__init__``."""
        v_hold = min(max(v, 0.0), self.vmax)
        v_out = np.full(n, v_hold)
        if self.cfg.exit_sprint:         # past the segment end: leave at v_max, out of the way
            taus = t + dt * np.arange(1, n + 1)
            v_out = np.minimum(self.vmax, v_hold + self.go_accel * (taus - t))
        ones = np.ones(n)
        return frozen_new(Reference, v_out, self.vmin * ones, self.vmax * ones, np.full(n, math.inf), np.zeros(n),
                          float(v_out[0]), (self.vmin, self.vmax), (), self.cfg.exit_sprint)

    def reference(self, obs, n: int) -> Reference:
        if self.lib is None or not self.cfg.lookahead:
            return super().reference(obs, n)
        self.observe_road(obs)
        t, x, v, dt = obs.time_s, obs.position_m, obs.speed_mps, obs.step_s
        lights, shared, lines = spat_shared.ahead(obs, x) if self.shared_lights else (
            [lp for lp in spat_shared.programs(obs) if lp.stop_line_m >= x - 1e-9], None, None)
        if not lights or len(lights) > MAX_LIGHTS:
            # no light ahead or a very long chain: the reference path as it is (no light ahead: its
            # branch here, the same operations, without filtering the programs a second time)
            self._lights_src = None
            if not lights and self.fast_free:
                return self._free(t, v, dt, n)
            return super().reference(obs, n)
        self._load_lights(lights, shared, lines)
        if self.kin is None:
            self.configure(lights, x)
        lib, cfg, nl = self.lib, self.cfg, len(lights)
        kept = self.kept.get(lights[0].stop_line_m)
        aligned = self._aligned_fast(obs, lights)
        if aligned is None or isinstance(aligned, list):
            first = aligned[0] if aligned else None
        else:
            first = (int(aligned[1]), aligned[3])
        lib.chain(self._lights, 0, nl, self._kin_buf(), aligned, t, x, v, self.slot.behind,
                  self._committed(obs, lights), 0.0, kept, dt + 0.1, None, self._g, False)
        gates = self._gates_of(nl)
        self.kept = {lights[0].stop_line_m: gates[0].number}
        if self.merged and self.fast_exit and not self.overflow:
            ref = self._planned(obs, n, nl, gates, first)
            if ref is not None:
                return ref
        elif self.merged and self.fast_exit and self.overflow and self.c_overflow and self.c_band:
            ref = self._planned_over(obs, n, nl, gates, first)
            if ref is not None:
                return ref
        # this step's arrays: stage labels, v_ref, v_lo, v_hi, stop_ub, stop_env (rows of one block)
        block = np.empty((6, n))
        flat = lib.string(self._g, nl, t, x, v, self.vmax, dt, block)
        # the string's points are flat (t0, x0, t1, x1, ...): pairs built only for the numpy exit path
        legs = len(flat) > 2
        taus, v_ref = block[0], block[1]
        string_ref = v_ref
        sprint = over = False
        if cfg.exit_sprint and legs and gates[-1].stop_line_m >= obs.segment_end_m - 0.5:
            # in C (mpc_exit.c) into block[1] in place, or the numpy path (reference, or where it raises)
            got = exit_speeds_into(lib, self, t, x, v, dt, flat, gates, taus, v_ref) if self.fast_exit else None
            if got is None:
                pts = [(flat[2 * k], flat[2 * k + 1]) for k in range(len(flat) // 2)]
                v_ref, sprint = exit_speeds(self, t, x, v, dt, pts, gates, taus, v_ref, arrays=True)
            else:
                sprint = got
        if self.overflow:
            heads = first is None or first[1] is None or gates[0].number > first[0]
            got = None
            if self.c_overflow:
                # in C on the block's row 1 (the v_ref so far copied there first), or the Python below
                if v_ref is not string_ref:
                    block[1] = v_ref
                v_ref = string_ref
                got = overflow_reference_c(lib, self, obs, gates, block, heads)
                over = bool(got)
            if got is None:
                v_ov = overflow_reference(self, obs, gates, taus, v_ref, heads, self._valley, self._overflow_speeds)
                if v_ov is not None:
                    v_ref, over = v_ov, True
        up = max(cfg.reference_accel_mps2, self.sprint_accel if cfg.exit_sprint else 0.0)
        down = cfg.reference_decel_mps2
        if self.overflow:
            down = max(down, cfg.reference_firm_decel_mps2)
        heads = first is None or first[1] is None or gates[0].number > first[0]
        leg_t, leg_x = (flat[2] - t, flat[3] - x) if heads and legs else (0.0, 0.0)
        if (not self.overflow and leg_t > _EPS and v * leg_t > leg_x + _EPS
                and settle_speed(v, leg_t, leg_x, down) is None):
            firm = max(down, cfg.reference_firm_decel_mps2)
            c = settle_speed(v, leg_t, leg_x, firm)
            if c is not None:
                down = firm
                v_ref = np.where(taus <= flat[2] + _EPS, np.minimum(v_ref, c), v_ref)
        if v_ref is not string_ref:
            block[1] = v_ref
        # the band now (Planner._band_now) widened to contain v_ref[0], computed by the tail too
        lo0, hi0 = lib.tail(self._g, nl, t, x, v, dt, down, up, self.vmin, self.vmax, self.traffic,
                            self.traffic_window_s, cfg.stop_margin_m, block)
        # the overflow band: in C on the block's rows (mpc_glue.c's over_band, the same doubles), else numpy
        banded = self._glue.over_band(block, self.overflow_band_mps, lo0, hi0) if (
            over and self._glue is not None and self.c_band) else None
        _, v_ref, v_lo, v_hi, stop_ub, stop_env = block
        v0 = float(v_ref[0])
        if banded is not None:
            lo0, hi0 = banded
        elif over:
            band = self.overflow_band_mps
            v_lo, v_hi = np.maximum(v_lo, v_ref - band), np.minimum(v_hi, v_ref + band)
            lo0, hi0 = max(lo0, v0 - band), min(hi0, v0 + band)
        # Reference(...) without the generated __init__'s setattr per field (the same frozen object)
        return frozen_new(Reference, v_ref, v_lo, v_hi, stop_ub, stop_env, v0, (lo0, hi0), gates, sprint)
