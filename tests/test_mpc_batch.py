"""The batched MPC backend (mpc.backend = batch) against the per-vehicle fatrop reference.

Real solves on both sides: the batch's C solver and its numpy twin, fatrop through CasADi, and a short
closed loop in real SUMO with each backend.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cosim.settings.config import load_scenario
from cosim.sim.observation import LeaderView
from cosim.planner.context import ControllerContext
from cosim.planner.mpc import MPCController
from cosim.planner.mpc_batch import BatchIPM
from cosim.planner.mpc_batch_c import CBatch
from cosim.planner.mpc_fleet import BatchFleet
from cosim.planner.mpc_problem import Layout
from cosim.planner.per_vehicle import PerVehicleFleet
from cosim.planner.registry import make_fleet
from cosim.runner import run_once
from tests.test_mpc import observe

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def sc():
    # one light at x = 100 m: red [0, 30), green [30, 45), ...
    return load_scenario(ROOT / "scenarios" / "corridor8.toml",
                         {"corridor.signal_count": 1, "corridor.signal_spacing_m": 100.0})


def _instances(sc):
    """Prepared problems (controller, observation, prepared tuple): free approach to a red light,
    a follower behind a slower leader, one behind a braking leader, one near the line at green."""
    L = sc.vehicle.length_m
    cases = [(0, dict(t=2.0, x=20.0, v=12.0)),
             (1, dict(t=5.0, x=10.0, v=14.0, leader=LeaderView("v0", 22.0, 9.0, 0.0, False))),
             (1, dict(t=8.0, x=30.0, v=10.0, leader=LeaderView("v0", 16.0, 9.0, -1.5, False))),
             (0, dict(t=31.0, x=85.0, v=10.0))]
    out = []
    for index, kw in cases:
        ctl = MPCController(ControllerContext.from_scenario(sc), index)
        obs = observe(sc, kw["t"], kw["x"], kw["v"], kw.get("a", 0.0), kw.get("leader"), index)
        prep = ctl.prepare(obs)
        assert not isinstance(prep, str), prep
        out.append((ctl, obs, prep))
    assert L > 0
    return out


def test_batch_solves_the_same_nlp_as_fatrop(sc):
    """Same parameter vectors, same warm starts: the batch's plan equals fatrop's within fatrop's own
    tolerance (1e-4 scaled, ~1e-2 m/s), first moves within 1e-2 m/s; the C solver and its numpy twin
    take the same iterates (1e-9)."""
    inst = _instances(sc)
    ctl0 = inst[0][0]
    P = np.stack([c.p.copy() for c, _, _ in inst])
    W0 = np.stack([prep[2] for _, _, prep in inst])
    args = (ctl0.layout, ctl0.vmin, ctl0.vmax, ctl0.decel, ctl0.accel)
    W, ok, iters, status = CBatch(*args).solve(P, W0)
    Wn, okn, itn, _ = BatchIPM(*args).solve(P, W0)
    assert ok.all() and okn.all(), status
    assert np.abs(W - Wn).max() < 1e-9 and (iters == itn).all()
    assert (iters >= 3).all() and (iters < 40).all()
    for i, (ctl, obs, prep) in enumerate(inst):
        wf = np.asarray(ctl.engine.step(prep[2], ctl.p)).ravel()
        assert ctl.engine.step.stats()["success"]
        v_b, v_f = ctl.layout.split(W[i])[1], ctl.layout.split(wf)[1]
        assert abs(v_b[0] - v_f[0]) < 1e-2, (i, v_b[0], v_f[0])
        assert np.abs(v_b - v_f).max() < 3e-2, i
        # the batch's plan keeps the hard constraints the NLP states: speed and accel limits, red line
        s, v, u = ctl.layout.split(W[i])
        assert v.min() >= ctl.vmin - 1e-6 and v.max() <= ctl.vmax + 1e-6
        assert u[:, 0].min() >= -ctl.decel - 1e-6 and u[:, 0].max() <= ctl.accel + 1e-6
        if obs.time_s < 30.0:                      # red until t = 30 s: the front stays behind the line
            assert obs.position_m + s[: int((30.0 - obs.time_s) / obs.step_s) - 1].max() < 100.0


def test_infeasible_start_is_reported_and_rescued(sc):
    """20 m/s at 5 m before a red line cannot stop: the start relief (mpc_problem.relieve_start) makes
    its NLP feasible (the full brake), the first-move check refuses that plan, and the fleet falls back
    to the safe brake. A batch that does not converge (here: allowed 2 iterations) is re-solved with
    fatrop first; the record says all of it."""
    ctx = ControllerContext.from_scenario(sc)
    obs = observe(sc, 2.0, 95.0, 20.0)
    for max_iter in (60, 2):
        fleet = BatchFleet(ctx)
        fleet.solvers[ctx.mpc.horizon_steps] = CBatch(Layout(ctx.mpc.horizon_steps), max_iter=max_iter)
        cmd = fleet.make_steps({"v0": obs})["v0"]
        assert not cmd.solve.success
        assert cmd.solve.status.endswith("unsafe first move"), cmd.solve.status
        assert cmd.solve.status.startswith("batch ") == (max_iter == 2) and ("->" in cmd.solve.status) == (max_iter == 2)
        assert cmd.solve.fallback in ("shifted", "brake")
        assert cmd.speed_mps >= 20.0 - sc.vehicle.max_decel_mps2 * sc.sim.step_s - 1e-9


def test_make_fleet_backends_and_vehicles_that_come_and_go(sc):
    """The default mpc fleet is the batch, fatrop gives the per-vehicle reference; vehicles appear on
    their first observation and are forgotten on remove; the commands keep the observations' keys."""
    batch = make_fleet("mpc", ControllerContext.from_scenario(sc))
    assert isinstance(batch, BatchFleet)
    fatrop = ControllerContext.from_scenario(sc.with_overrides({"mpc.backend": "fatrop"}))
    assert isinstance(make_fleet("mpc", fatrop), PerVehicleFleet)
    L = sc.vehicle.length_m
    obs = {"a": observe(sc, 1.0, 30.0, 10.0),
           "b": observe(sc, 1.0, 30.0 - 12.0 - L, 10.0, leader=LeaderView("a", 12.0, 10.0, 0.0, False), index=1)}
    cmds = batch.make_steps(obs)
    assert list(cmds) == ["a", "b"] and all(c.solve.success for c in cmds.values())
    assert all(c.solve.solve_ms > 0 and c.solve.iterations > 0 for c in cmds.values())
    batch.remove("a")
    assert set(batch.controllers) == {"b"}
    assert batch.batch_sizes == [2]


def test_short_corridor_closed_loop_agrees_with_fatrop(tmp_path):
    """Three lights, six vehicles, real SUMO: both backends give 0 stops, 0 red-light violations and
    0 collisions, and travel time and fuel within 0.1 % of each other."""
    sc = load_scenario(ROOT / "scenarios" / "corridor8.toml",
                       {"corridor.signal_count": 3, "platoon.vehicles": 6, "sim.duration_s": 260.0})
    res = {b: run_once(sc.with_overrides({"mpc.backend": b}), "mpc", tmp_path / b, reuse=False,
                       keep_sumo_outputs=False).vehicles for b in ("fatrop", "batch")}
    for v in res.values():
        assert v["stops"].sum() == 0 and v["red_light_violations"].sum() == 0 and v["collisions"].sum() == 0
        assert v["travel_time_s"].notna().all()
    f, b = res["fatrop"], res["batch"]
    for col in ("travel_time_s", "fuel_sumo_g"):
        rel = abs(b[col].mean() - f[col].mean()) / f[col].mean()
        assert rel < 1e-3, (col, b[col].mean(), f[col].mean())
