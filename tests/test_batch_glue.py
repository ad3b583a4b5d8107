"""The batch fleet's glue over the batch (issue 29 item 3, cosim.planner.batch_glue) decides as the reference.

Specifications:

- on real closed-loop steps (the shipped arterial at 50 % connected, 60 s), a fleet on the fast path
  (``BatchFleet.fast_glue``) and a shadow fleet on :meth:`BatchFleet.make_steps_reference` fed the
  same observations give the same command for every vehicle-step (every field, the solve time
  aside) and leave every controller in the same state (parameter vector, previous solution, stored
  plan, solve and failure counts), bit for bit; once with the solver as it is, and once with its
  output spoilt for some vehicles (a first move too fast for the safety check, a NaN row reported
  converged, a reported failure) so that the fallback, the non-finite and the rescue paths run too;
- on every step of that run the rolling green (:func:`cosim.planner.mpc_traffic.rolling_green`, its
  objects built by :func:`cosim.sim.observation.replaced`) returns the observation it returns with
  ``dataclasses.replace``: equal, the same class and fields at every level, the input itself where
  that one returns it, on steps where it changes the windows and on steps where it does not;
- the stored plan's speeds shifted to the step's labels (``MPCController._shifted_speeds``) are the
  reference's two slice copies on every vehicle-step of that run;
- :func:`cosim.sim.observation.replaced` equals ``dataclasses.replace`` and hands any other class to it.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from cosim.planner import batch_glue, mpc, mpc_fleet, mpc_reference_fast, mpc_traffic
from cosim.planner.mpc_problem import NU
from cosim.settings.config import load_scenario
from cosim.sim import observation
from cosim.sim.observation import GreenWindow, LightSpat, Observation, SignalView, SolveInfo
from tests.conftest import ROOT

ARTERIAL = ROOT / "scenarios" / "arterial.toml"
STATE = ("p", "w_prev", "plan_x", "plan_v", "lam_x", "lam_g")

pytestmark = pytest.mark.skipif(mpc_reference_fast.library() is None, reason="no C compiler")


def _text(cmd) -> str:
    """A command's fields as text, its solve time zeroed (a clock, not a decision): every float's
    shortest round-trip digits, so equal text is the same doubles."""
    solve = dataclasses.replace(cmd.solve, solve_ms=0.0) if cmd.solve is not None else None
    return repr(dataclasses.replace(cmd, solve=solve))


def _same_fields(a, b) -> bool:
    """The same class and, field by field, the same values (recursively through dataclasses and tuples)."""
    if type(a) is not type(b):
        return False
    if dataclasses.is_dataclass(a):
        return a.__dict__.keys() == b.__dict__.keys() and all(
            _same_fields(getattr(a, f.name), getattr(b, f.name)) for f in dataclasses.fields(a))
    if isinstance(a, tuple):
        return len(a) == len(b) and all(_same_fields(x, y) for x, y in zip(a, b))
    return a == b or (isinstance(a, float) and math.isnan(a) and math.isnan(b))


def _spoilt(solve):
    """The batch solver with some rows spoilt, chosen from the parameters (the same rows for both
    fleets): a first move 3 m/s above the plan, a NaN row reported converged, a reported failure."""
    def spoil(self, P, W0, limits=None, threads=None):
        W, ok, iters, status = solve(self, P, W0, limits, threads)
        W, ok, status = W.copy(), ok.copy(), list(status)
        for i in range(len(W)):
            pick = int(round(P[i, self.lay.index["v0"]] * 1e3)) % 29
            if pick == 0:
                W[i, NU + 1] += 3.0                      # v at the first label
            elif pick == 1:
                W[i, -1] = math.nan
            elif pick == 2:
                ok[i], status[i] = False, "Maximum_Iterations_Exceeded"
        return W, ok, iters, status
    return spoil


def _shadowed(sc, out: Path, spoil: bool) -> dict:
    import cosim.runner as runner
    import cosim.planner.mpc_batch_c as mbc
    rec = {"steps": 0, "cmd_same": 0, "state_same": 0, "fallbacks": 0, "rescued": 0, "green": 0, "green_new": 0,
           "green_same": 0, "finished_fast": 0, "compared": 0, "shifted": 0, "shifted_same": 0}
    make, solve, fast_green = runner.make_fleet, mbc.CBatch.solve, mpc.rolling_green
    finish_solved = batch_glue.finish_solved

    def counted(ctl, *a):
        rec["finished_fast"] += ctl.lib is not None
        return finish_solved(ctl, *a)

    def green(obs):
        got, ref = fast_green(obs), mpc_traffic.rolling_green(obs, replace=dataclasses.replace)
        rec["green"] += 1
        rec["green_new"] += ref is not obs
        rec["green_same"] += (got is obs) if ref is obs else (got == ref and _same_fields(got, ref))
        return got

    def fleet_pair(name, scenario):
        fleet = make(name, scenario)
        shadow = make(name, scenario)
        assert isinstance(fleet, mpc_fleet.BatchFleet) and fleet.fast_glue
        shadow.fast_glue = False
        inner = fleet.make_steps

        def make_steps(observations):
            for vid, obs in observations.items():      # the stored plan shifted: one gather, else two copies
                a = fleet.controllers.get(vid)
                if a is not None:
                    got = a._shifted_speeds(obs)
                    lib, a.lib = a.lib, None
                    try:
                        want = a._shifted_speeds(obs)
                    finally:
                        a.lib = lib
                    rec["compared"] += 1
                    rec["shifted"] += got is not None
                    rec["shifted_same"] += (got is None and want is None) or (
                        got is not None and want is not None and got.dtype == want.dtype
                        and np.array_equal(got, want))
            ref = shadow.make_steps(observations)
            got = inner(observations)
            assert list(got) == list(ref) == list(observations)
            for vid, cmd in got.items():
                a, b = fleet.controllers[vid], shadow.controllers[vid]
                rec["steps"] += 1
                rec["cmd_same"] += _text(cmd) == _text(ref[vid])
                rec["state_same"] += all(
                    (getattr(a, k) is None and getattr(b, k) is None)
                    or np.array_equal(getattr(a, k), getattr(b, k), equal_nan=True) for k in STATE) and \
                    (a.plan_t0, a.solves, a.failures, a.mode) == (b.plan_t0, b.solves, b.failures, b.mode)
                rec["fallbacks"] += cmd.solve.fallback != ""
                rec["rescued"] += cmd.solve.status.startswith("batch ")
            return got

        fleet.make_steps = make_steps
        return fleet

    runner.make_fleet = fleet_pair
    mpc.rolling_green, batch_glue.finish_solved = green, counted
    if spoil:
        mbc.CBatch.solve = _spoilt(solve)
    try:
        runner.run_once(sc, "mpc", out, reuse=False, keep_sumo_outputs=False)
    finally:
        runner.make_fleet, mbc.CBatch.solve, mpc.rolling_green = make, solve, fast_green
        batch_glue.finish_solved = finish_solved
    return rec


@pytest.mark.parametrize("spoil", [False, True], ids=["as solved", "spoilt rows"])
def test_fast_glue_commands_and_state_equal_the_reference(tmp_path, spoil):
    sc = load_scenario(ARTERIAL, {"traffic.connected_share": 0.5, "sim.end_s": 60.0})
    rec = _shadowed(sc, tmp_path / "run", spoil)
    assert rec["steps"] >= 1000, rec
    assert rec["cmd_same"] == rec["steps"] and rec["state_same"] == rec["steps"], rec
    assert rec["shifted"] >= 0.9 * rec["steps"] and rec["shifted_same"] == rec["compared"], rec
    # the fast fleet finished its converged vehicles through batch_glue.finish_solved
    assert rec["finished_fast"] >= (0.8 if spoil else 0.99) * rec["steps"], rec
    if spoil:                    # the fallback and the rescue paths ran
        assert rec["fallbacks"] >= 20 and rec["rescued"] >= 20, rec
    # the rolling green ran on both fleets' steps, changed the windows on some and kept the rest
    assert rec["green"] == 2 * rec["steps"], rec
    assert rec["green_same"] == rec["green"] and 50 <= rec["green_new"] < rec["green"], rec


def test_replaced_equals_dataclasses_replace():
    w = (GreenWindow(10.0, 25.0), GreenWindow(70.0, 85.0))
    light = LightSpat("J1", 120.0, w, "g", 20.0, 40.0, 30.0, 0.5, 0.0, True, 2, 14.0)
    sig = SignalView("J1", 120.0, 35.0, "g", 4.0, w)
    obs = Observation(3.0, 0.5, "v", 0, 85.0, 9.0, 0.1, 5.0, 13.9, 0.0, 2.6, 4.5, 900.0, sig, None, (light,),
                      2.5, 9.0, "Krauss", 1.0, 35.0, 8.0, "G", 12.0, 13.9)
    new = (GreenWindow(10.0, 28.0),)
    for a, b in [(observation.replaced(light, green_windows=new), dataclasses.replace(light, green_windows=new)),
                 (observation.replaced(sig, green_windows=new), dataclasses.replace(sig, green_windows=new)),
                 (observation.replaced(obs, lights_ahead=(), signal=None),
                  dataclasses.replace(obs, lights_ahead=(), signal=None))]:
        assert a == b and _same_fields(a, b) and hash(a) == hash(b) and repr(a) == repr(b)
        with pytest.raises(dataclasses.FrozenInstanceError):
            setattr(a, dataclasses.fields(a)[0].name, None)
    assert light.green_windows == w                        # the original is untouched
    info = SolveInfo("ok", True, 3, 0.2)
    assert SolveInfo not in observation._COPYABLE           # any other class: dataclasses.replace itself
    assert observation.replaced(info, iterations=4) == dataclasses.replace(info, iterations=4)
