"""The reference planner's C kernels make the same decisions as the Python reference (issue 29 item 1).

Specifications:

- on real closed-loop steps (the arterial at 50 % connected for 75 s, corridor8's first 60 s, and a
  platoon that overflows one green: 12 vehicles, lights 400 m apart, 3 lights) every field of the
  :class:`~cosim.planner.mpc_reference.Reference` that :class:`~cosim.planner.mpc_reference_fast.FastPlanner`
  returns (v_ref, v_lo, v_hi, stop_ub, stop_env, gates, target, window, sprint) equals the one the
  Python :class:`~cosim.planner.mpc_reference.Planner` returns for the same observation within 1e-9
  (each vehicle's twin planner is fed the same observations in lockstep), and the C path, not its
  Python fallback, planned those steps; and the warm start of every step equals, bit for bit, the
  shifted decision vector packed as before (:func:`packed_warm_start`);
- in closed loop, ``vehicles.csv`` and ``crossings.csv`` are byte-identical between the two paths
  (corridor8 seed 1 whole run; the arterial at 10 % whole run);
- the exit sprint's array profiles equal the lists, the overflow leg in C equals ``valley_speeds``; without the compiled kernels the Python path
  plans; a degenerate SPaT raises the same error on both paths.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from cosim.settings.config import load_scenario
from cosim.planner import mpc, mpc_reference_fast
from cosim.planner.mpc_problem import NU
from cosim.planner.mpc_reference import Planner
from cosim.planner.mpc_reference_fast import FastPlanner
from cosim.runner import run_once
from bench.bench_scaling import python_reference

ROOT = Path(__file__).resolve().parents[1]
ARTERIAL = ROOT / "scenarios" / "arterial.toml"
CORRIDOR8 = ROOT / "scenarios" / "corridor8.toml"
ARRAYS = ("v_ref", "v_lo", "v_hi", "stop_ub", "stop_env")
GATE_FLOATS = ("stop_line_m", "lo_s", "hi_s", "onset_s", "end_s")

pytestmark = pytest.mark.skipif(mpc_reference_fast.library() is None, reason="no C compiler")


def reference_gap(a, b) -> float:
    """Largest difference between two References over every field (inf where a discrete one differs:
    gate count, window numbers, sprint, an infinite bound on one side only)."""
    if a.sprint != b.sprint or len(a.gates) != len(b.gates) or any(
            type(g.number) is not type(h.number) or g.number != h.number for g, h in zip(a.gates, b.gates)):
        return math.inf
    worst = 0.0
    for f in ARRAYS:
        x, y = np.asarray(getattr(a, f), float), np.asarray(getattr(b, f), float)
        if x.shape != y.shape or not np.array_equal(np.isinf(x), np.isinf(y)) or not np.array_equal(x[np.isinf(x)],
                                                                                                    y[np.isinf(y)]):
            return math.inf
        fin = np.isfinite(x)
        if len(x[fin]):
            worst = max(worst, float(np.max(np.abs(x[fin] - y[fin]))))
    worst = max(worst, abs(a.target_mps - b.target_mps), *(abs(p - q) for p, q in zip(a.window_mps, b.window_mps)))
    for g, h in zip(a.gates, b.gates):
        worst = max(worst, *(abs(getattr(g, f) - getattr(h, f)) for f in GATE_FLOATS))
    return worst


def packed_warm_start(ctl, obs) -> np.ndarray:
    """MPCController._warm_start as it was written before it filled the vector in place (reference)."""
    n, lay = ctl.n, ctl.layout
    if ctl.w_prev is not None and ctl.plan_t0 is not None and \
            abs(obs.time_s - ctl.plan_t0 - ctl.dt) < 1e-6 and ctl.plan_x is not None:
        s, v, u = lay.split(ctl.w_prev)
        s_new, v_new, u_new = np.empty(n), np.empty(n), np.empty((n, NU))
        s_new[:-1] = ctl.plan_x[1:] - obs.position_m
        v_new[:-1] = v[1:]
        v_new[-1] = v[-1]
        s_new[-1] = s_new[-2] + v_new[-1] * ctl.dt
        u_new[:-1] = u[1:]
        u_new[-1] = u[-1]
        u_new[-1, 0] = 0.0
        return lay.pack(s_new, v_new, u_new)
    v0 = min(max(obs.speed_mps, ctl.vmin), ctl.vmax)
    return lay.pack(v0 * ctl.dt * np.arange(1, n + 1), np.full(n, v0), np.zeros((n, NU)))


def lockstep(sc, out: Path) -> dict:
    """Run ``mpc`` on ``sc`` with every vehicle's FastPlanner shadowed by a Python Planner fed the same
    observations: steps compared, the largest gap, steps the C path planned, overflowing planners."""
    rec = {"steps": 0, "gap": 0.0, "c_steps": 0, "overflow": 0, "worst": None, "warm": 0, "warm_same": 0}
    orig_super = Planner.reference

    class Twin(FastPlanner):
        def __init__(self, ctx, index):
            super().__init__(ctx, index)
            self.twin = Planner(ctx, index)

        def reference(self, obs, n):
            fell_back = []

            def spy(pl, o, k):
                fell_back.append(1)
                return orig_super(pl, o, k)
            Planner.reference = spy           # counts the fast path's fallbacks to the Python one
            try:
                a = super().reference(obs, n)
            finally:
                Planner.reference = orig_super
            b = self.twin.reference(obs, n)
            gap = reference_gap(a, b)
            rec["steps"] += 1
            rec["c_steps"] += not fell_back
            rec["overflow"] += self.overflow and self.twin.overflow
            if not gap <= rec["gap"]:
                rec["gap"], rec["worst"] = gap, (obs.time_s, a, b)
            return a

    warm = mpc.MPCController._warm_start

    def checked_warm_start(ctl, obs):
        w0 = warm(ctl, obs)
        rec["warm"] += 1
        rec["warm_same"] += bool(np.array_equal(w0, packed_warm_start(ctl, obs)))
        return w0

    saved = mpc.MPCController.planner_class
    mpc.MPCController.planner_class = Twin
    mpc.MPCController._warm_start = checked_warm_start
    try:
        run_once(sc, "mpc", out, reuse=False, keep_sumo_outputs=False)
    finally:
        mpc.MPCController.planner_class = saved
        mpc.MPCController._warm_start = warm
    return rec


@pytest.mark.parametrize("name,path,over,min_steps", [
    ("arterial 50 % 75 s", ARTERIAL, {"traffic.connected_share": 0.5, "sim.end_s": 75.0}, 2000),
    ("corridor8 60 s", CORRIDOR8, {"sim.duration_s": 60.0}, 900),
    ("overflowing platoon", CORRIDOR8, {"platoon.vehicles": 12, "corridor.signal_spacing_m": 400.0,
                                        "corridor.signal_count": 3}, 2000),
])
def test_every_reference_field_equals_the_python_planner(tmp_path, name, path, over, min_steps):
    rec = lockstep(load_scenario(path, over), tmp_path / "run")
    assert rec["steps"] >= min_steps, rec["steps"]
    # the kernels ran, not the fallback (which plans the steps past the last light)
    assert rec["c_steps"] >= 0.8 * rec["steps"], rec
    assert rec["gap"] <= 1e-9, rec["worst"]
    assert rec["warm"] >= rec["steps"] and rec["warm_same"] == rec["warm"]
    if name == "overflowing platoon":
        assert rec["overflow"] > 0                           # the overflow profile was compared too


def _run(sc, out: Path, planner: type) -> Path:
    """A closed-loop ``mpc`` run with the C path (FastPlanner) or the Python reference path (Planner:
    bench.bench_scaling.python_reference, the controller as issue 28 left it)."""
    with python_reference() if planner is Planner else contextlib.nullcontext():
        run_once(sc, "mpc", out, reuse=False, keep_sumo_outputs=False)
    return out


def _plain(x):
    """``x`` with numpy scalars as Python ones (the C planner's gate times are floats, the Python
    planner's numpy floats: the same doubles), tuples kept."""
    if isinstance(x, tuple):
        return tuple(_plain(y) for y in x)
    return x.item() if isinstance(x, np.generic) else x


def command_text(cmd) -> str:
    """A command's fields as text, its solve time zeroed (the one field that is a clock, not a
    decision): every float's shortest round-trip digits, so equal text is the same doubles."""
    solve = dataclasses.replace(cmd.solve, solve_ms=0.0) if cmd.solve is not None else None
    return repr(tuple(_plain(getattr(dataclasses.replace(cmd, solve=solve), f.name))
                      for f in dataclasses.fields(cmd)))


def shadowed(sc, out: Path) -> dict:
    """Run ``mpc`` on ``sc`` with a second fleet on the Python reference path fed the same observations
    at every step: vehicle-steps compared, those whose parameter vectors are equal, the largest
    difference of the commanded speeds, and the steps whose leader was predicted from its V2V plan (the C branch)."""
    import cosim.runner as runner
    from cosim.planner.context import ControllerContext
    rec = {"steps": 0, "p_same": 0, "cmd_gap": 0.0, "plan_leader": 0, "same_status": 0, "cmd_same": 0}
    make = runner.make_fleet

    def fleet_pair(name, scenario):
        fleet = make(name, scenario)
        with python_reference():
            shadow = make(name, scenario)
        inner = fleet.make_steps

        def make_steps(observations):
            with python_reference():
                ref = shadow.make_steps(observations)
            out_ = inner(observations)
            for vid, cmd in out_.items():
                a, b = fleet.controllers[vid], shadow.controllers[vid]
                rec["steps"] += 1
                rec["p_same"] += bool(np.array_equal(a.p, b.p, equal_nan=True))
                gap = abs(cmd.speed_mps - ref[vid].speed_mps)
                rec["cmd_gap"] = gap if not gap <= rec["cmd_gap"] else rec["cmd_gap"]      # NaN wins
                rec["plan_leader"] += a.leader_source == "plan"
                rec["same_status"] += cmd.solve.status == ref[vid].solve.status
                rec["cmd_same"] += command_text(cmd) == command_text(ref[vid])
            return out_

        fleet.make_steps = make_steps
        return fleet

    runner.make_fleet = fleet_pair
    try:
        run_once(sc, "mpc", out, reuse=False, keep_sumo_outputs=False)
    finally:
        runner.make_fleet = make
    return rec


@pytest.mark.parametrize("name,path,over", [
    ("arterial 50 % 60 s", ARTERIAL, {"traffic.connected_share": 0.5, "sim.end_s": 60.0}),
    ("overflowing platoon 60 s", CORRIDOR8, {"platoon.vehicles": 12, "corridor.signal_spacing_m": 400.0,
                                             "corridor.signal_count": 3, "sim.duration_s": 60.0}),
])
def test_parameters_and_commands_equal_the_python_path(tmp_path, name, path, over):
    """Every vehicle-step's NLP parameter vector (the reference, the leader's prediction and braking
    envelope, the weights) is the Python reference path's, bit for bit, and so is the commanded speed
    (issue 29: within 1e-6 m/s), with the leader's V2V plan predicted in C on most steps."""
    rec = shadowed(load_scenario(path, over), tmp_path / "run")
    assert rec["steps"] >= 500, rec
    assert rec["plan_leader"] >= 0.2 * rec["steps"], rec
    assert rec["p_same"] == rec["steps"] and rec["cmd_gap"] <= 1e-6, rec
    assert rec["same_status"] == rec["steps"], rec
    # the whole command is the reference path's (mpc_glue: the plan, its gates, target, window, speed
    # mode and solve record, bit for bit)
    assert rec["cmd_same"] == rec["steps"], rec


@pytest.mark.parametrize("case", ["corridor8 seed 1", "arterial 10 %"])
def test_closed_loop_outputs_byte_identical(tmp_path, corridor8, shared_run, case):
    assert mpc.MPCController.planner_class is FastPlanner        # the default plans with the kernels
    if case == "corridor8 seed 1":        # the session's run (test_mpc_closed_loop reads the same)
        sc = corridor8.with_overrides({"seed": 1})
        fast = shared_run(sc, "mpc").out_dir
    else:
        sc = load_scenario(ARTERIAL, {"traffic.connected_share": 0.1})
        fast = _run(sc, tmp_path / "fast", FastPlanner)
    slow = _run(sc, tmp_path / "python", Planner)
    for name in ("vehicles.csv", "crossings.csv"):
        a, b = (fast / name).read_bytes(), (slow / name).read_bytes()
        assert len(a.splitlines()) > 2
        assert a == b, name


def test_exit_profiles_as_arrays_equal_the_lists():
    """sprint_speeds_array / launch_speeds_array (the C path's exit sprint) give the per-stage lists'
    values exactly, and None where the lists are None, on 2,000 random legs."""
    from cosim.planner.mpc_exit import launch_speeds_array, sprint_speeds_array
    from cosim.planner.mpc_schedule import launch_speeds, sprint_speeds
    rng = np.random.default_rng(1)
    taus = 100.0 + 0.5 * np.arange(1, 21)
    some = nones = 0
    for _ in range(2000):
        t0, x0 = 100.0 + rng.uniform(-2, 5), rng.uniform(0, 50)
        t1, x1 = t0 + rng.uniform(0.1, 30), x0 + rng.uniform(-5, 400)
        v_exit, a = rng.uniform(5, 20), rng.uniform(0.5, 3)
        ref, arr = sprint_speeds(t0, x0, t1, x1, taus, v_exit, a), sprint_speeds_array(t0, x0, t1, x1, taus, v_exit, a)
        assert (ref is None) == (arr is None)
        if ref is not None:
            assert np.array_equal(np.asarray(ref), arr)
        args = (t0, x0, t1, x1 + 20.0, taus, rng.uniform(5, 14), a, 4.5, 0.5, 1.0, 20.0)
        ref, arr = launch_speeds(*args), launch_speeds_array(*args)
        assert (ref is None) == (arr is None)
        if ref is not None:
            some += 1
            assert np.array_equal(np.asarray(ref), arr)
        else:
            nones += 1
    assert some > 100 and nones > 100


def test_overflow_leg_in_c_equals_valley_speeds():
    """mpc_overflow.c's valley (the overflowing platoon's leg, three 48-step bisections) gives
    valley_speeds' values exactly, and None where it is None, on 4,000 random legs with and without
    stage times."""
    from cosim.planner.mpc_overflow import valley_speeds
    lib = mpc_reference_fast.library()
    rng = np.random.default_rng(3)
    taus = 100.0 + 0.5 * np.arange(1, 21)
    some = nones = 0
    for _ in range(2000):
        t0, x0, v0 = 100.0 + rng.uniform(-2, 5), rng.uniform(0, 50), rng.uniform(0, 20)
        t1, x1, v1 = t0 + rng.uniform(-1, 40), x0 + rng.uniform(-10, 600), rng.uniform(0, 20)
        d, a, vmax = rng.uniform(0.5, 3), rng.uniform(0.5, 3), float(rng.choice([math.inf, rng.uniform(10, 20)]))
        for times in (taus, ()):
            ref = valley_speeds(t0, x0, v0, t1, x1, v1, d, a, times, vmax)
            out = lib.valley(t0, x0, v0, t1, x1, v1, d, a, times if len(times) else None, vmax)
            assert (ref is None) == (out is None)
            if ref is None:
                nones += 1
            else:
                some += 1
                assert [float(v) for v in ref] == out
    assert some > 1000 and nones > 500


def test_overflow_speeds_in_c_equal_the_python():
    """mpc_overflow.c's overflow_speeds (hold, valley leg or its average-pace fallback, ramp beyond the
    leg's end) gives overflow_speeds' values exactly on 4,000 random legs, with and without a hold."""
    from cosim.planner.mpc_overflow import overflow_speeds
    lib = mpc_reference_fast.library()
    rng = np.random.default_rng(5)
    taus = 100.0 + 0.5 * np.arange(1, 21)
    for _ in range(2000):
        t, x, v = 100.0 + rng.uniform(-1, 1), rng.uniform(0, 50), rng.uniform(0, 20)
        target = (t + rng.uniform(-1, 30), x + rng.uniform(-10, 500), rng.uniform(0, 20))
        v_top, acc, dec, vmax = rng.uniform(10, 20), rng.uniform(0.5, 3), rng.uniform(0.5, 3), rng.uniform(10, 25)
        for hold in (None, (t + rng.uniform(-2, 6), rng.uniform(5, 20))):
            ref = overflow_speeds(t, x, v, hold, target, taus, v_top, acc, dec, vmax, 0.5)
            out = lib.overflow_speeds(t, x, v, None if hold is None else hold[0], 0.0 if hold is None else hold[1],
                                      *target, taus, v_top, acc, dec, vmax, 0.5)
            assert [float(s) for s in ref] == out


def _synthetic_steps(sc):
    """A front vehicle approaching corridor8's lights: 40 observations, 4 s apart, at 10-19 m/s."""
    from tests.test_mpc import observe
    return [observe(sc, 4.0 * k, 45.0 * k, 10.0 + (k % 10)) for k in range(40)]


def test_without_the_kernels_the_python_path_plans():
    """A FastPlanner whose library could not be built (no compiler, no headers) plans with the Python
    planner's code: the same References as Planner, step by step."""
    from cosim.planner.context import ControllerContext
    sc = load_scenario(CORRIDOR8)
    ctx = ControllerContext.from_scenario(sc)
    fast, ref = FastPlanner(ctx, 0), Planner(ctx, 0)
    fast.lib = None
    for obs in _synthetic_steps(sc):
        a, b = fast.reference(obs, ctx.mpc.horizon_steps), ref.reference(obs, ctx.mpc.horizon_steps)
        assert reference_gap(a, b) == 0.0


def test_a_degenerate_spat_fails_alike():
    """An unordered SPaT whose second light sits exactly at the vehicle makes the Python taut string
    divide by zero; the C path raises the same error (so prepare records the same status and the
    vehicle takes the same fallback)."""
    from dataclasses import replace
    from cosim.planner.context import ControllerContext
    from tests.test_mpc import observe
    sc = load_scenario(CORRIDOR8)
    ctx = ControllerContext.from_scenario(sc)
    n = ctx.mpc.horizon_steps
    spat = observe(sc, 10.0, 0.0, 12.0).lights_ahead
    base = observe(sc, 10.0, spat[0].stop_line_m, 12.0)
    obs = replace(base, lights_ahead=(spat[1], spat[0]))
    errors = []
    for cls in (Planner, FastPlanner):
        try:
            cls(ctx, 0).reference(obs, n)
            errors.append(None)
        except ZeroDivisionError as exc:
            errors.append(str(exc))
    assert errors[0] is not None and errors == [errors[0]] * 2, errors


def test_repeated_gates_are_the_previous_objects_and_equal_a_fresh_chain():
    """FastPlanner keeps the previous step's Gate objects where the C chain's rows repeat byte for
    byte: the same observation planned twice gives the same gate tuple (and the command's plan_gates
    from it), and every gate, reused or new, equals the Python planner's to 1e-9 (reference_gap) on
    40 steps that change the chain."""
    from cosim.planner.context import ControllerContext
    from tests.test_mpc import observe
    sc = load_scenario(CORRIDOR8)
    ctx = ControllerContext.from_scenario(sc)
    n = ctx.mpc.horizon_steps
    fast, ref = FastPlanner(ctx, 0), Planner(ctx, 0)
    obs = observe(sc, 10.0, 50.0, 12.0)
    a = fast.reference(obs, n)
    b = fast.reference(obs, n)
    assert b.gates is a.gates and len(a.gates) == 10
    assert fast.plan_gates(b.gates) == tuple((g.stop_line_m, g.number, g.lo_s) for g in b.gates)
    assert fast.plan_gates(tuple(a.gates)[:1]) is None         # another tuple: the caller builds them
    changed = 0
    for o in _synthetic_steps(sc):
        prev = fast._gates
        got, want = fast.reference(o, n), ref.reference(o, n)
        changed += got.gates is not prev
        assert reference_gap(got, want) <= 1e-9
    assert changed >= 30
