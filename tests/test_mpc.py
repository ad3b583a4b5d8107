"""The MPC on synthetic observations (real CasADi solves, a plain Euler plant in the test).

Specifications: it stops before a red, keeps the safe gap behind a braking leader (with and without
the leader's V2V plan), reports and survives an infeasible start, and solves the same problem as the
plain Opti + IPOPT formulation. Compiled code goes to a cache folder, never to the working directory.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest

from cosim.settings.config import load_scenario
from cosim.sim.observation import GreenWindow, LeaderView, LightSpat, Observation, SignalView
from cosim.planner import mpc_cache
from cosim.planner.context import ControllerContext
from cosim.planner.mpc import MPCController
from cosim.planner.mpc_opti import OptiReference
from cosim.planner.mpc_schedule import LightProgram

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def sc():
    # one light at x = 100 m: red [0, 30), green [30, 45), ...
    return load_scenario(ROOT / "scenarios" / "corridor8.toml",
                         {"corridor.signal_count": 1, "corridor.signal_spacing_m": 100.0})


def spat_of(sc, t):
    """Every light's SPaT as the loop reads it from SUMO: green windows [start, end), ascending."""
    s = sc.signals
    out = []
    for p, off in zip(sc.light_positions_m(), sc.light_offsets_s()):
        lp = LightProgram(p, off, s.red_s, s.green_s - s.yellow_s, s.red_s + s.green_s)
        n0 = lp.first_open_after(t)
        out.append(LightSpat(f"J{p:g}", p, tuple(GreenWindow(*lp.window(n)) for n in range(n0, n0 + 10))))
    return tuple(out)


def observe(sc, t, x, v, a=0.0, leader=None, index=0, spat=None):
    """What cosim.sim.v2x would hand the controller: the SPaT of the lights ahead (``spat``, default the
    scenario's programs), the next light's signal view and the leader view."""
    ahead = tuple(ls for ls in (spat_of(sc, t) if spat is None else spat) if x <= ls.stop_line_m + 1e-9)
    sig = None
    if ahead:
        ls = ahead[0]
        w0 = ls.green_windows[0]
        state = "g" if w0.start_s <= t else "r"
        sig = SignalView(ls.tls_id, ls.stop_line_m, ls.stop_line_m - x, state,
                         (w0.end_s if state == "g" else w0.start_s) - t, ls.green_windows)
    return Observation(t, sc.sim.step_s, f"v{index}", index, x, v, a, sc.vehicle.length_m,
                       sc.corridor.speed_limit_mps, sc.corridor.min_speed_mps, sc.vehicle.max_accel_mps2,
                       sc.vehicle.max_decel_mps2, sc.segment_end_m, sig, leader, ahead)


def _windows(onset_s, green_s, cycle_s, t_s, count=10):
    """Green windows of a red-first program whose first onset is ``onset_s``, from the one open at t."""
    n0 = max(0, math.floor((t_s - onset_s - green_s) / cycle_s) + 1)
    return tuple(GreenWindow(onset_s + k * cycle_s, onset_s + k * cycle_s + green_s) for k in range(n0, n0 + count))


def test_spat_comes_from_the_observation_not_the_scenario(sc):
    """The scenario says one light at 100 m, green [30, 45) every 45 s. The observation says two
    lights: 100 m with green [52, 64) every 62 s, and 220 m with green [80, 90) every 50 s. The plan
    must wait for the observation's greens at both lines."""
    ctl = MPCController(ControllerContext.from_scenario(sc), 0)
    dt = sc.sim.step_s
    t, x, v = 10.0, 40.0, 6.0
    spat = lambda tt: (LightSpat("A", 100.0, _windows(52.0, 12.0, 62.0, tt)),
                       LightSpat("B", 220.0, _windows(80.0, 10.0, 50.0, tt)))
    # the planner's programs are the observation's: green 12 s, cycle 62 s, onset 52 s at light A
    ctl.make_step(observe(sc, t, x, v, spat=spat(t)))
    a, b = ctl.planner.programs[100.0], ctl.planner.programs[220.0]
    assert (a.green_s, a.cycle_s, a.red_s) == pytest.approx((12.0, 62.0, 50.0))
    assert a.window(a.number_of(52.0)) == pytest.approx((52.0, 64.0))
    assert (b.green_s, b.cycle_s) == pytest.approx((10.0, 50.0)) and b.window(b.number_of(80.0))[0] == 80.0
    crossed = {}
    while t < 120.0 and x < 260.0:
        cmd = ctl.make_step(observe(sc, t, x, v, spat=spat(t)))
        assert cmd.solve.success, cmd.solve.status
        x_new = x + cmd.speed_mps * dt
        t, v = t + dt, cmd.speed_mps
        for line in (100.0, 220.0):
            if x < line <= x_new:
                crossed[line] = t
        x = x_new
    # the scenario's green at 30 s is ignored: it waits for 52 s, then crosses B inside [80, 89)
    assert 52.0 <= crossed[100.0] < 63.0, crossed
    assert 80.0 <= crossed[220.0] < 89.0, crossed
    assert ctl.failures == 0


def test_stops_before_a_red_and_goes_at_green(sc):
    ctl = MPCController(ControllerContext.from_scenario(sc), 0)
    dt, line = sc.sim.step_s, 100.0
    t, x, v = 5.0, 94.0, 6.0                 # 6 m before the line, red until 30 s
    xs, vs = [], []
    while t < 40.0:
        cmd = ctl.make_step(observe(sc, t, x, v))
        assert cmd.solve is not None and cmd.solve.solve_ms > 0
        v_new = cmd.speed_mps
        assert v - sc.vehicle.max_decel_mps2 * dt - 1e-6 <= v_new <= v + sc.vehicle.max_accel_mps2 * dt + 1e-6
        x, v, t = x + v_new * dt, v_new, t + dt       # SUMO's Euler update
        xs.append((t, x))
        vs.append((t, v))
    before = [x for (tt, x) in xs if tt < 30.0 - 1e-9]
    assert max(before) <= line - sc.mpc.stop_margin_m + 1e-3          # never past the line at red
    assert min(v for (tt, v) in vs if tt < 30.0) < 0.5                # it (nearly) stopped
    assert max(x for (tt, x) in xs) > line + 5.0                      # and went at green
    assert ctl.failures == 0


def _brake_leader_run(sc, use_plan: bool):
    sc = sc.with_overrides({"mpc.use_leader_plan": use_plan})
    ctl = MPCController(ControllerContext.from_scenario(sc), 1)
    dt, n = sc.sim.step_s, sc.mpc.horizon_steps
    L, s0, thw = sc.vehicle.length_m, sc.vehicle.min_gap_m, sc.mpc.time_headway_s
    # beyond the only light: nothing but the leader matters
    xl, vl, x, v = 260.0, 15.0, 230.0, 15.0
    t, margins, gaps = 0.0, [], []
    leader_v = lambda tt: max(15.0 - 3.0 * max(tt - 2.0, 0.0), 0.0)
    a_l = 0.0
    for _ in range(40):
        gap = xl - L - x
        plan = ()
        if use_plan:           # the leader's own plan from its previous step (labels t + j dt)
            times = t + dt * np.arange(n)
            pv = np.array([leader_v(tt) for tt in times])
            px = xl + np.concatenate(([0.0], np.cumsum(pv[1:] * dt)))
            plan = (t - dt, tuple(px), tuple(pv))
        lv = LeaderView("v0", gap, vl, a_l, True, *(plan if plan else (0.0, (), ())))
        cmd = ctl.make_step(observe(sc, t, x, v, leader=lv, index=1))
        v = cmd.speed_mps
        x += v * dt
        t += dt
        vl_new = leader_v(t)
        a_l = (vl_new - vl) / dt
        vl = vl_new
        xl += vl * dt
        gaps.append(xl - L - x)
        margins.append(xl - L - x - (s0 + thw * v))
    return np.array(gaps), np.array(margins), ctl


@pytest.mark.parametrize("use_plan", [False, True])
def test_keeps_the_safe_gap_behind_a_braking_leader(sc, use_plan):
    gaps, margins, ctl = _brake_leader_run(sc, use_plan)
    assert margins.min() >= -0.05                     # hard gap S0 + t_hw v, within solver tolerance
    assert gaps.min() >= sc.vehicle.min_gap_m - 0.05  # stops behind the stopped leader
    assert ctl.failures == 0
    assert ctl.leader_source == ("plan" if use_plan else "model")


def test_reports_and_survives_an_infeasible_start(sc):
    ctl = MPCController(ControllerContext.from_scenario(sc), 1)
    dt, L = sc.sim.step_s, sc.vehicle.length_m
    # 1.5 m gap at 15 m/s, below S0: even a full brake breaks the stopping condition at once
    x, v, xl, vl = 230.0, 15.0, 236.5, 15.0
    lv = LeaderView("v0", xl - L - x, vl, 0.0, False)
    cmd = ctl.make_step(observe(sc, 0.0, x, v, leader=lv, index=1))
    assert cmd.solve is not None and not cmd.solve.success
    assert cmd.solve.fallback == "brake" and cmd.solve.status
    assert cmd.speed_mps == pytest.approx(v - sc.vehicle.max_decel_mps2 * dt)
    assert len(cmd.plan_position_m) == sc.mpc.horizon_steps
    t, ok_after = 0.0, None
    for k in range(30):                               # keep going: it recovers and opens the gap
        v = cmd.speed_mps
        x += v * dt
        xl += vl * dt
        t += dt
        cmd = ctl.make_step(observe(sc, t, x, v, leader=LeaderView("v0", xl - L - x, vl, 0.0, False), index=1))
        if cmd.solve.success and ok_after is None:
            ok_after = k
    assert ok_after is not None
    assert xl - L - x >= sc.vehicle.min_gap_m + sc.mpc.time_headway_s * cmd.speed_mps - 0.05


def test_plan_is_broadcast_and_weights_follow_the_window(sc):
    ctl = MPCController(ControllerContext.from_scenario(sc), 0)
    cmd = ctl.make_step(observe(sc, 0.0, 10.0, 10.0))
    n = sc.mpc.horizon_steps
    assert len(cmd.plan_position_m) == len(cmd.plan_speed_mps) == n
    assert cmd.plan_speed_mps[0] == pytest.approx(cmd.speed_mps)
    assert np.all(np.diff(cmd.plan_position_m) >= -1e-9)
    lo, hi = cmd.window_mps
    assert lo <= cmd.target_speed_mps <= hi + 1e-9
    first = dict(ctl.weights)
    ctl.make_step(observe(sc, 28.0, 80.0, 9.0))
    second = dict(ctl.weights)
    wide, narrow = sorted((first, second), key=lambda w: -w["window_mps"])
    assert wide["window_mps"] > narrow["window_mps"]
    assert narrow["phi1"] < wide["phi1"] and narrow["phi3"] > wide["phi3"]   # the paper's rule
    assert narrow["phi4"] == wide["phi4"]


def test_same_solution_as_the_plain_opti_formulation(sc):
    ctl = MPCController(ControllerContext.from_scenario(sc), 0)
    obs = observe(sc, 3.0, 20.0, 11.0)
    ctl.make_step(obs)
    ctl.make_step(observe(sc, 3.5, 20.0 + 5.5, 11.0))
    w_fast = ctl.w_prev
    ref = OptiReference(ctl.n, ctl.vmin, ctl.vmax, ctl.decel, ctl.accel)
    w_ref = ref.solve(ctl.p.copy())
    assert w_ref is not None, ref.status
    s1, v1, _ = ctl.layout.split(w_fast)
    s2, v2, _ = ctl.layout.split(w_ref)
    assert np.abs(v1 - v2).max() < 0.05
    assert np.abs(s1 - s2).max() < 0.2


def test_compiled_code_lands_in_the_cache_not_the_cwd(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    cache = tmp_path / "cache"
    from cosim.planner.mpc_problem import build_symbolic, solver_options
    sym = build_symbolic(4)
    opts = solver_options("fatrop", sym, 1e-4, 50)
    key = mpc_cache.problem_key(4, "fatrop")
    lib, first = mpc_cache._compile(sym, "fatrop", opts, cache / "mpc", key)
    again, second = mpc_cache._compile(sym, "fatrop", opts, cache / "mpc", key)
    assert lib.is_file() and lib == again and first > 0.0 and second == 0.0
    assert lib.parent == cache / "mpc"
    assert not [p for p in os.listdir(tmp_path) if p.endswith(".c") or p.startswith("jit_tmp")]
    assert math.isfinite(first)


def test_casadi_vm_and_compiled_code_agree(sc):
    """mpc.jit = false (no C compiler needed) solves the same problem as the compiled library."""
    obs = observe(sc, 2.0, 30.0, 12.0)
    fast = MPCController(ControllerContext.from_scenario(sc), 0).make_step(obs)
    slow = MPCController(ControllerContext.from_scenario(sc.with_overrides({"mpc.jit": False})), 0).make_step(obs)
    assert fast.solve.success and slow.solve.success
    assert fast.solve.status == "SOLVER_RET_SUCCESS"
    assert slow.speed_mps == pytest.approx(fast.speed_mps, abs=1e-3)
