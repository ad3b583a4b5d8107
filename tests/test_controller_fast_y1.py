"""Issue 29 items 1 and 3 (helper Y1): the controller's per-vehicle Python moved off the platoon's path
decides as the Python it replaces.

Specifications, on real closed-loop steps replayed through two fleets (every observation handed to
the fleet, recorded once): one with the new paths on (``FastPlanner.c_overflow``: the overflow
profile in C, mpc_overflow.c's ``overflow_ref``, and with ``FastPlanner.merged`` the string, exit
sprint, overflow profile, tail and band in one call, mpc_plan_over.c's ``plan_over``;
``FastPlanner.bisect_offset``), one with them off (the Python of
:func:`cosim.planner.mpc_overflow.overflow_reference` between the separate calls). On an overflowing
corridor platoon (12 vehicles, 3 lights 400 m apart, 60 s) and on the 200-vehicle platoon of the
bench (bench.bench_scaling._platoon, first 30 s):

- every Reference is the same (the bytes of every array, every other field) and every command the
  same (every field, the solve time aside), and the planners' hold bookkeeping (``_holds``) and
  recorded leader crossings too;
- the C path ran on most vehicle-steps (it is not a silent fallback to the Python);
- the leader's measured offset by bisection (``FastPlanner.bisect_offset``,
  :func:`cosim.planner.mpc_overflow.leader_offset_bisect_s`) is, on every call, the value of the loop
  over all lights (:func:`~cosim.planner.mpc_overflow.leader_offset_s`) with the same crossings
  recorded.

And by hand: where the Python may divide by zero (a zero hard-gap headway) the C call declines,
leaving the block and the holds untouched (the Python then runs, and raises where it raises).
"""

from __future__ import annotations

import numpy as np
import pytest

from cosim.planner import mpc_overflow, mpc_reference_fast
from cosim.planner.context import ControllerContext
from cosim.planner.mpc_reference_fast import FastPlanner
from cosim.planner.registry import make_fleet
from cosim.settings.config import load_scenario
from tests.conftest import ROOT
from tests.test_planner_glue_x4 import _same_ref, _text

CORRIDOR8 = ROOT / "scenarios" / "corridor8.toml"
PLATOON12 = {"platoon.vehicles": 12, "corridor.signal_spacing_m": 400.0, "corridor.signal_count": 3,
             "sim.duration_s": 60.0}
pytestmark = pytest.mark.skipif(mpc_reference_fast.library() is None, reason="no C compiler")


def _record(sc, tmp):
    from bench.bench_mpc_scaling import record_steps
    recorded, _ = record_steps(sc, tmp / "run")
    return sc, [s for s in recorded if s]


@pytest.fixture(scope="module")
def platoon12(tmp_path_factory):
    return _record(load_scenario(CORRIDOR8, PLATOON12), tmp_path_factory.mktemp("y1p12"))


@pytest.fixture(scope="module")
def platoon200(tmp_path_factory):
    from bench.bench_scaling import _platoon
    return _record(_platoon(load_scenario(CORRIDOR8), 200, 30.0), tmp_path_factory.mktemp("y1p200"))


def _flags(monkeypatch, on: bool, merged: bool) -> None:
    monkeypatch.setattr(FastPlanner, "c_overflow", on)
    monkeypatch.setattr(FastPlanner, "bisect_offset", on)
    monkeypatch.setattr(FastPlanner, "merged", merged if on else True)


def _replay_both(monkeypatch, sc, recorded, merged: bool):
    """Both fleets on the same steps: (vehicle-steps, equal commands, equal References, References
    made, C overflow calls that gave a profile, the fleets)."""
    ctx = ControllerContext.from_scenario(sc)
    reference, c_over, over_plan = FastPlanner.reference, mpc_overflow.overflow_reference_c, FastPlanner._planned_over
    refs: dict[bool, list] = {True: [], False: []}
    state = {"on": False, "c": 0}

    def recorded_reference(self, obs, n):
        out = reference(self, obs, n)
        refs[state["on"]].append(out)
        return out

    def counted(*a, **k):
        got = c_over(*a, **k)
        state["c"] += got is True
        return got

    def counted_plan(*a, **k):
        got = over_plan(*a, **k)
        state["c"] += got is not None
        return got

    monkeypatch.setattr(FastPlanner, "reference", recorded_reference)
    monkeypatch.setattr(mpc_reference_fast, "overflow_reference_c", counted)
    monkeypatch.setattr(FastPlanner, "_planned_over", counted_plan)
    fleets = {True: make_fleet("mpc", ctx), False: make_fleet("mpc", ctx)}
    same = total = 0
    for obs_of in recorded:
        out = {}
        for on in (False, True):
            _flags(monkeypatch, on, merged)
            state["on"] = on
            out[on] = fleets[on].make_steps(obs_of)
        for vid, cmd in out[True].items():
            total += 1
            same += _text(cmd) == _text(out[False][vid])
    equal_refs = sum(_same_ref(a, b) for a, b in zip(refs[True], refs[False]))
    return total, same, equal_refs, (len(refs[True]), len(refs[False])), state["c"], fleets


def _holds(fleet) -> list:
    return [repr((sorted(c.planner._holds.items()), sorted(c.planner._leader_cross.items())))
            for c in fleet.controllers.values()]


@pytest.mark.parametrize("which,merged", [("platoon12", True), ("platoon12", False), ("platoon200", True)])
def test_overflow_in_c_as_the_python(platoon12, platoon200, monkeypatch, which, merged):
    """``merged``: the string to the band in one call (plan_over), else the separate calls with the
    overflow profile alone in C (overflow_ref)."""
    sc, recorded = platoon12 if which == "platoon12" else platoon200
    total, same, equal_refs, made, c_calls, fleets = _replay_both(monkeypatch, sc, recorded, merged)
    assert same == total and total > 500, (same, total)
    assert made[0] == made[1] == equal_refs, (made, equal_refs)
    assert c_calls > total // 2, (c_calls, total)            # the C profile ran, not the fallback
    assert _holds(fleets[True]) == _holds(fleets[False])


def test_overflow_c_declines_where_the_python_divides(platoon12):
    """A zero hard-gap headway (the Python divides by it where a front is late): the C call returns
    None with nothing written, so the caller's Python decides (and raises where it raises)."""
    sc, recorded = platoon12
    fleet = make_fleet("mpc", ControllerContext.from_scenario(sc))
    for obs_of in recorded[:4]:
        fleet.make_steps(obs_of)
    vid, obs = next(iter(recorded[4].items()))
    ctl = fleet.controllers[vid]
    pl = ctl.planner
    ref = pl.reference(obs, ctl.n)
    assert pl.overflow and ref.gates
    pl.hard_headway_s = 0.0
    block = np.vstack([obs.time_s + obs.step_s * np.arange(1, ctl.n + 1), ref.v_ref, np.zeros((4, ctl.n))])
    before, holds = block.tobytes(), dict(pl._holds)
    got = mpc_overflow.overflow_reference_c(pl.lib, pl, obs, ref.gates, block, True)
    assert got is None and block.tobytes() == before and pl._holds == holds


def test_leader_offset_by_bisection_as_the_loop(platoon12, monkeypatch):
    """Every call of leader_offset_bisect_s on the 12-vehicle platoon (its leaders pass the lights; the
    200-vehicle platoon's first 30 s do not reach one): the value of leader_offset_s on the same state
    (its repr: the same double, inf included) and the same recorded crossings after."""
    sc, recorded = platoon12
    bisect, loop = mpc_overflow.leader_offset_bisect_s, mpc_overflow.leader_offset_s
    rec = {"calls": 0, "same": 0, "finite": 0}

    def checked(pl, t, x_l, v_l):
        saved = dict(pl._leader_cross)
        want = loop(pl, t, x_l, v_l)
        crossed = sorted(pl._leader_cross.items())
        pl._leader_cross.clear()
        pl._leader_cross.update(saved)
        got = bisect(pl, t, x_l, v_l)
        rec["calls"] += 1
        rec["same"] += repr(got) == repr(want) and sorted(pl._leader_cross.items()) == crossed
        rec["finite"] += got < float("inf")
        return got

    monkeypatch.setattr(mpc_reference_fast, "leader_offset_bisect_s", checked)
    fleet = make_fleet("mpc", ControllerContext.from_scenario(sc))
    for obs_of in recorded:
        fleet.make_steps(obs_of)
    assert rec["calls"] > 1_000 and rec["same"] == rec["calls"], rec
    assert rec["finite"] > 300, rec              # leaders past a light: the offset measured


@pytest.fixture(scope="module")
def arterial50(tmp_path_factory):
    sc = load_scenario(ROOT / "scenarios" / "arterial.toml", {"traffic.connected_share": 0.5, "sim.end_s": 100.0})
    return _record(sc, tmp_path_factory.mktemp("y1art"))


@pytest.mark.parametrize("which", ["platoon12", "arterial50"])
def test_gate_rows_in_c_as_the_loop(platoon12, arterial50, monkeypatch, which):
    """Every _gates_of call that meets a new chain (the overflowing platoon; the arterial at 50 %, 100 s):
    with ``c_gates`` (mpc_glue_arrays.c's gate_rows) the gates, plan gates and kept rows of the Python
    loop on the same state (equal fields, int numbers, float times), the cached Gate objects reused as
    the loop reuses them; the fleet's commands as the Python loop's fleet's."""
    sc, recorded = platoon12 if which == "platoon12" else arterial50
    gates_of = FastPlanner._gates_of
    rec = {"calls": 0, "same": 0, "new_rows": 0}

    def checked(self, nl):
        raw = self._g_bytes[:48 * nl].tobytes()
        if raw == self._gates_raw:
            return gates_of(self, nl)
        saved = (self._gate_rows, self._gates_raw, self._gates, self._plan_gates)
        self.c_gates = False
        want = gates_of(self, nl)
        want_rows, want_pgs = self._gate_rows, self._plan_gates
        self._gate_rows, self._gates_raw, self._gates, self._plan_gates = saved
        self.c_gates = True
        got = gates_of(self, nl)
        del self.c_gates
        cached = [raw[48 * k:48 * k + 48] in saved[0] for k in range(nl)]
        rec["calls"] += 1
        rec["new_rows"] += cached.count(False)
        rec["same"] += (repr(got) == repr(want) and type(got) is tuple and self._plan_gates == want_pgs
                        and all(type(g.number) is int and type(g.lo_s) is float for g in got)
                        and list(self._gate_rows) == list(want_rows)
                        and repr(list(self._gate_rows.values())) == repr(list(want_rows.values()))
                        and all((a is b) == c for a, b, c in zip(got, want, cached))
                        and self.plan_gates(got) is self._plan_gates)
        return got

    ctx = ControllerContext.from_scenario(sc)
    fleets = {True: make_fleet("mpc", ctx), False: make_fleet("mpc", ctx)}
    same = total = 0
    for obs_of in recorded:
        monkeypatch.setattr(FastPlanner, "_gates_of", gates_of)
        monkeypatch.setattr(FastPlanner, "c_gates", False)
        ref = fleets[False].make_steps(obs_of)
        monkeypatch.setattr(FastPlanner, "_gates_of", checked)
        monkeypatch.setattr(FastPlanner, "c_gates", True)
        got = fleets[True].make_steps(obs_of)
        for vid, cmd in got.items():
            total += 1
            same += _text(cmd) == _text(ref[vid])
    assert same == total and total > 1_000, (same, total)
    assert rec["calls"] > 200 and rec["new_rows"] > 200 and rec["same"] == rec["calls"], rec
