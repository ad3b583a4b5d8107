"""Controllers receive a ControllerContext, never the Scenario; the road comes through the observation.

Specifications: no planner module imports ``Scenario`` or reads a scenario's road sections (the
context builder aside); a context made by hand, without any scenario, drives the MPC and ccc; the MPC's
speed bound is the observation's speed limit (also when it changes along the route, and per vehicle
in one batched step); a lone light sizes the platoon groups on the vehicle's own approach; the traffic
mode is resolved once, from ``mpc.traffic``, demand and network.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from cosim.settings.config import CCCConfig, GlosaConfig, VehicleConfig, load_scenario
from cosim.sim.observation import GreenWindow, LightSpat, Observation, SignalView
from cosim.planner.ccc import CCCController
from cosim.planner.context import ControllerContext
from cosim.planner.mpc import MPCController
from cosim.planner.mpc_fleet import BatchFleet
from cosim.planner.settings import MPCConfig

ROOT = Path(__file__).resolve().parents[1]
PLANNER = ROOT / "cosim" / "planner"
ROAD_SECTIONS = {"corridor", "signals", "platoon", "demand", "network", "sim"}


def _ctx(**kw) -> ControllerContext:
    """A context from the settings' own defaults: no scenario file, no Scenario object."""
    return ControllerContext(step_s=0.5, vehicle=VehicleConfig(), mpc=MPCConfig(), ccc=CCCConfig(),
                             glosa=GlosaConfig(), **kw)


def _obs(t, x, v, lights, vmax=20.0, index=0, vid="v0") -> Observation:
    """A hand-made observation: the lights ahead of x (stop line, green windows), the next one's view."""
    ahead = tuple(ls for ls in lights if ls.stop_line_m >= x)
    sig = None
    if ahead:
        w0 = ahead[0].green_windows[0]
        state = "g" if w0.start_s <= t else "r"
        sig = SignalView(ahead[0].tls_id, ahead[0].stop_line_m, ahead[0].stop_line_m - x, state,
                         (w0.end_s if state == "g" else w0.start_s) - t, ahead[0].green_windows)
    veh = VehicleConfig()
    return Observation(t, 0.5, vid, index, x, v, 0.0, veh.length_m, vmax, 0.0, veh.max_accel_mps2,
                       veh.max_decel_mps2, ahead[-1].stop_line_m if ahead else x + 1e9, sig, None, ahead,
                       veh.min_gap_m)


def _light(line_m, onset_s, green_s=15.0, cycle_s=45.0, name="A") -> LightSpat:
    return LightSpat(name, line_m, tuple(GreenWindow(onset_s + k * cycle_s, onset_s + k * cycle_s + green_s)
                                         for k in range(8)))


def test_no_planner_module_imports_scenario_or_reads_road_sections():
    """Source scan of cosim/planner/*.py: ``Scenario`` is never imported or referenced, and only the
    context builder touches a scenario's road and run sections (corridor, signals, platoon, ...)."""
    files = sorted(PLANNER.glob("*.py"))
    assert len(files) >= 10
    for path in files:
        tree = ast.parse(path.read_text(), str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom):
                assert "Scenario" not in {a.name for a in node.names}, f"{path.name} imports Scenario"
            if isinstance(node, ast.Name):
                assert node.id != "Scenario", f"{path.name}:{node.lineno} names Scenario"
            if isinstance(node, ast.Attribute) and path.name != "context.py":
                assert node.attr != "Scenario", f"{path.name}:{node.lineno}"
                assert node.attr not in ROAD_SECTIONS, f"{path.name}:{node.lineno} reads .{node.attr}"


def test_a_controller_from_a_hand_made_context_runs_without_a_scenario():
    """MPC and ccc built from a context alone stop before a red line and go at green."""
    ctx = _ctx()
    light = (_light(100.0, 30.0),)                        # red until 30 s, green [30, 45)
    for ctl in (MPCController(ctx, 0), CCCController(ctx, 0)):
        t, x, v, crossed = 5.0, 40.0, 8.0, None
        while t < 50.0:
            cmd = ctl.make_step(_obs(t, x, v, light))
            assert cmd.solve is None or cmd.solve.success, cmd.solve
            x_new = x + cmd.speed_mps * 0.5
            if x < 100.0 <= x_new:
                crossed = t + 0.5
            t, x, v = t + 0.5, x_new, cmd.speed_mps
        assert crossed is not None and 30.0 <= crossed < 45.0, (type(ctl).__name__, crossed)


def test_speed_bound_is_the_observations_limit_also_when_it_changes():
    """Far from a green light the MPC drives at the limit: 14 m/s on a 14 m/s lane, then 12 and 10 m/s
    where the lane's limit drops (a new NLP bound each); its plan never exceeds the current limit. A
    drop by more than one step of braking (10 -> 6 m/s) cannot be planned: the fallback brakes at the
    vehicle's decel (SUMO keeps the decel limit) and the NLP plans again at the new limit."""
    ctl = MPCController(_ctx(), 0)
    decel, dt = VehicleConfig().max_decel_mps2, 0.5
    light = (_light(2000.0, 0.0, green_s=200.0, cycle_s=250.0),)
    t, x, v = 0.0, 0.0, 14.0
    for vmax in (14.0, 12.0, 10.0, 6.0):
        fallbacks = []
        for _ in range(30):
            cmd = ctl.make_step(_obs(t, x, v, light, vmax=vmax))
            fallbacks.append(cmd.solve.fallback)
            if cmd.solve.success:
                assert max(cmd.plan_speed_mps) <= vmax + 1e-6
            v_new = max(cmd.speed_mps, v - decel * dt)          # SUMO's decel limit
            t, x, v = t + dt, x + v_new * dt, v_new
        assert v == pytest.approx(vmax, abs=0.05) and ctl.vmax == vmax
        assert set(fallbacks[2:]) == {""}                       # solves again from the second step on
        assert (set(fallbacks) == {""}) == (vmax > 6.0), fallbacks[:3]


def test_batch_fleet_solves_each_vehicle_under_its_own_limit():
    """Two vehicles of one step on lanes of 12 and 18 m/s: one batch, each plan within its own limit."""
    fleet = BatchFleet(_ctx(traffic_mode=True))
    light = (_light(3000.0, 0.0, green_s=300.0, cycle_s=350.0),)
    obs = {"a": _obs(1.0, 0.0, 12.0, light, vmax=12.0, vid="a"),
           "b": _obs(1.0, 200.0, 12.0, light, vmax=18.0, vid="b")}
    cmds = fleet.make_steps(obs)
    assert fleet.batch_sizes == [2] and all(c.solve.success for c in cmds.values())
    assert max(cmds["a"].plan_speed_mps) <= 12.0 + 1e-6
    assert max(cmds["b"].plan_speed_mps) <= 18.0 + 1e-6 and max(cmds["b"].plan_speed_mps) > 15.0


def test_a_lone_light_sizes_groups_on_the_vehicles_approach():
    """v_cross = spacing / cycle clipped to [5, v_max]: two lights 450 m apart with a 45 s cycle give
    10 m/s; one light 360 m ahead gives 360 / 45 = 8 m/s (no corridor spacing is known any more)."""
    two = MPCController(_ctx(), 0)
    two.make_step(_obs(0.0, 0.0, 10.0, (_light(300.0, 30.0), _light(750.0, 30.0, name="B"))))
    assert two.planner.v_cross == pytest.approx(10.0)
    one = MPCController(_ctx(), 0)
    one.make_step(_obs(0.0, 40.0, 10.0, (_light(400.0, 30.0),)))
    assert one.planner.v_cross == pytest.approx(8.0)


def test_traffic_mode_and_platoon_size_are_resolved_once_from_the_scenario():
    c8 = load_scenario(ROOT / "scenarios" / "corridor8.toml")
    demand = load_scenario(ROOT / "scenarios" / "corridor_demand.toml")
    ctx = ControllerContext.from_scenario(c8)
    assert not ctx.traffic_mode and ctx.platoon_vehicles == c8.platoon.vehicles == 8
    assert ctx.step_s == c8.sim.step_s and ctx.vehicle is c8.vehicle and ctx.mpc is c8.mpc
    assert ControllerContext.from_scenario(demand).traffic_mode
    assert not ControllerContext.from_scenario(demand.with_overrides({"mpc.traffic": "off"})).traffic_mode
    assert ControllerContext.from_scenario(c8.with_overrides({"mpc.traffic": "on"})).traffic_mode
    mpc = MPCController(ctx, 3)
    assert mpc.planner.traffic is False and mpc.planner.index == 3
    assert MPCController(ControllerContext.from_scenario(demand), 3).planner.index == 0   # no groups in traffic
