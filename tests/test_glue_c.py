"""The MPC's parameter fill, warm start, leader prediction and first-move check in C (mpc_glue.c, issue 29)
give the Python's doubles, bit for bit, on real closed-loop steps.

Specifications:

- at every vehicle-step of the arterial at 50 % connected (first 60 s) and of an overflowing corridor
  platoon (60 s), the C fill writes the parameter vector (every byte), returns the leader's (gap, brake
  gap), sets the weights, speed mode, leader source, keep-up flag and stop gaps, and its warm start is
  the decision vector, exactly as the Python glue (``mpc_glue.fill_py`` / ``warm_start_py``) and as the
  reference controller (``MPCController._fill`` / ``_warm_start`` without the kernels, the
  ``fast_glue = False`` path) on the same state; the C path ran on those steps, and each leader kind
  (none, V2V plan, constant-deceleration model, queue departure) and the shifted warm start occurred;
- every first-move check's speed cap (``safe_speed``) equals both Python twins;
- the C leader model and braking envelope equal ``predict_leader`` / ``brake_gap_lower_m`` on random
  leaders (braking, accelerating, queued at a green to come, pulling away) and numpy's pairwise sum
  equals ``np.add.reduce`` at every length;
- where the Python raises, the C path raises the same error (a closed window with a zero window
  reference, a stop bound one stage too long), on recorded corridor8 steps.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from cosim.planner import mpc_glue
from cosim.planner.mpc_predict import brake_gap_lower_m, predict_leader
from cosim.runner import run_once
from cosim.settings.config import load_scenario
from cosim.sim.observation import GreenWindow, LeaderView, LightSpat, Observation, SignalView

ROOT = Path(__file__).resolve().parents[1]
ARTERIAL = ROOT / "scenarios" / "arterial.toml"
CORRIDOR8 = ROOT / "scenarios" / "corridor8.toml"
ATTRS = ("s0_m", "s0_plan_m", "mode", "leader_source", "discharging", "weights")

pytestmark = pytest.mark.skipif(mpc_glue.library() is None, reason="no C compiler")


def _bits(a) -> bytes:
    return np.ascontiguousarray(np.asarray(a, dtype=float)).tobytes()


def _state(ctl, lead):
    return (_bits(ctl.p), None if lead is None else _bits(lead), tuple(repr(getattr(ctl, k)) for k in ATTRS))


def compared(sc, out: Path) -> dict:
    """Run ``mpc`` on ``sc`` with every C fill, warm start and first-move check checked against the
    Python glue and the reference controller on the same state."""
    rec = {"steps": 0, "c": 0, "same": 0, "warm_c": 0, "warm_same": 0, "shifted": 0, "safe": 0, "safe_same": 0,
           "kinds": {}, "worst": None}
    fill, warm, safe = mpc_glue.fill, mpc_glue.warm_start, mpc_glue.safe_speed

    def reference(ctl, call):
        lib, ctl.lib = ctl.lib, None            # MPCController's own methods: the fast_glue = False path
        try:
            return call()
        finally:
            ctl.lib = lib

    def checked_fill(ctl, obs, ref):
        st = mpc_glue.buffers(ctl)
        st.w0_for = None
        lead = fill(ctl, obs, ref)
        c_ran = st.w0_for is obs
        a = _state(ctl, lead)
        w0 = warm(ctl, obs)
        b = _state(ctl, mpc_glue.fill_py(ctl, obs, ref))
        c = _state(ctl, reference(ctl, lambda: ctl._fill(obs, ref)))
        w_py, w_ref = mpc_glue.warm_start_py(ctl, obs), reference(ctl, lambda: ctl._warm_start(obs))
        rec["steps"] += 1
        rec["c"] += c_ran
        rec["warm_c"] += c_ran
        rec["shifted"] += ctl.w_prev is not None and not np.array_equal(w0, _start(ctl, obs))
        same = a == b == c
        rec["same"] += same
        rec["warm_same"] += _bits(w0) == _bits(w_py) == _bits(w_ref)
        kind = "none" if obs.leader is None else ctl.leader_source
        rec["kinds"][kind] = rec["kinds"].get(kind, 0) + 1
        if not same and rec["worst"] is None:
            rec["worst"] = (obs.time_s, a, b, c)
        if c_ran:                                 # prepare's _warm_start takes the C warm start
            st.w0_for, st.w0 = obs, w0
        return lead

    def checked_safe(ctl, obs, ref, lead, gap_tol_m=mpc_glue.CHECK_TOL_M):
        cap = safe(ctl, obs, ref, lead, gap_tol_m)
        py = mpc_glue.safe_speed_py(ctl, obs, ref, lead, gap_tol_m)
        rf = reference(ctl, lambda: ctl._safe_speed(obs, ref, lead, gap_tol_m))
        rec["safe"] += 1
        rec["safe_same"] += _bits(cap) == _bits(py) == _bits(rf)
        return cap

    mpc_glue.fill, mpc_glue.safe_speed = checked_fill, checked_safe
    try:
        run_once(sc, "mpc", out, reuse=False, keep_sumo_outputs=False)
    finally:
        mpc_glue.fill, mpc_glue.safe_speed = fill, safe
    return rec


def _start(ctl, obs):
    """The constant-speed warm start (the branch without a previous solution)."""
    n = ctl.n
    v0 = min(max(obs.speed_mps, ctl.vmin), ctl.vmax)
    blk = np.zeros((n, 6))
    blk[:, 4] = v0 * ctl.dt * np.arange(1, n + 1)
    blk[:, 5] = v0
    return blk.reshape(-1)


@pytest.mark.parametrize("name,path,over,kinds", [
    ("arterial 50 % 60 s", ARTERIAL, {"traffic.connected_share": 0.5, "sim.end_s": 60.0},
     ("none", "plan", "model", "queue")),
    ("overflowing platoon 60 s", CORRIDOR8, {"platoon.vehicles": 12, "corridor.signal_spacing_m": 400.0,
                                             "corridor.signal_count": 3, "sim.duration_s": 60.0},
     ("none", "plan")),
])
def test_fill_warm_start_and_checks_equal_the_python(tmp_path, name, path, over, kinds):
    rec = compared(load_scenario(path, over), tmp_path / "run")
    assert rec["steps"] >= 500, rec
    assert rec["c"] >= 0.95 * rec["steps"], rec                 # the C path, not its Python fallback
    assert rec["same"] == rec["steps"], rec["worst"]
    assert rec["warm_same"] == rec["steps"] and rec["shifted"] >= 0.5 * rec["steps"], rec
    assert all(rec["kinds"].get(k, 0) > 0 for k in kinds), rec["kinds"]
    assert rec["safe"] >= rec["steps"] and rec["safe_same"] == rec["safe"], rec


def _leader_obs(rng, t):
    """A vehicle before a light whose greens are [120, 135) and [165, 180), behind a plan-less leader
    drawn at random: standing, braking, cruising or pulling away, before the line or past it."""
    d, gap = float(rng.uniform(5.0, 260.0)), float(rng.uniform(0.5, 60.0))
    line = 500.0
    wins = (GreenWindow(120.0, 135.0), GreenWindow(165.0, 180.0))
    state = "g" if any(w.start_s <= t < w.end_s for w in wins) else "r"
    sig = SignalView("J1", line, d, state, 10.0, wins)
    v_l = float(rng.choice([0.0, rng.uniform(0.0, 1.0), rng.uniform(1.0, 15.0)]))
    a_l = float(rng.choice([0.0, rng.uniform(-4.5, -0.5), rng.uniform(0.3, 3.0), rng.uniform(-0.5, 0.3)]))
    ld = LeaderView("h0", gap, v_l, a_l, False, max_brake_mps2=9.0)
    return Observation(t, 0.5, "c0", 1, line - d, float(rng.uniform(0.0, 14.0)), 0.0, 5.0, 13.9, 0.0, 2.6, 4.5,
                       2000.0, sig, ld, (LightSpat("J1", line, wins),), 2.5, 9.0)


def test_the_c_leader_model_equals_predict_leader():
    from cosim.planner.mpc_predict import departure, leader_front_m
    lib, rng = mpc_glue.library(), np.random.default_rng(29)
    sources = {}
    for i in range(3000):
        t = float(rng.choice([rng.uniform(100.0, 190.0), 119.5 + 0.5 * rng.integers(0, 8)]))
        obs, n = _leader_obs(rng, t), int(rng.choice([5, 8, 20, 31]))
        vmax, decel, dt_b = 13.9, float(rng.choice([4.5, 9.0])), float(rng.choice([0.5, 0.25]))
        xs, vs, src = predict_leader(obs, n, True, vmax)
        go, launch = departure(obs)
        cx, cv, cb = np.empty(n + 1), np.empty(n + 1), np.empty(n)
        assert lib.predict(n, leader_front_m(obs), obs.leader.speed_mps, obs.leader.accel_mps2, obs.step_s,
                           obs.time_s, vmax, go, launch, decel, dt_b, cx, cv, cb)
        assert _bits(cx) == _bits(xs) and _bits(cv) == _bits(vs), (i, obs)
        assert _bits(cb) == _bits(brake_gap_lower_m(vs[:n], decel, dt_b)), (i, obs)
        sources[src] = sources.get(src, 0) + 1
    assert sources.get("model", 0) > 300 and sources.get("queue", 0) > 300, sources


def test_pairwise_sum_equals_numpy_at_every_length():
    lib, rng = mpc_glue.library(), np.random.default_rng(7)
    for n in range(1, 300):
        for scale in (1.0, 1e3, 1e-3):
            a = rng.random(2 * n) * scale
            for x in (a[:n], a[::2]):                     # contiguous and strided, as np.add.reduce adds them
                assert lib.pairwise(x) == float(np.add.reduce(x)), n


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """(controller, observation, reference) of corridor8's first 10 s, every 7th fill (the controllers
    as they are at the run's end: any state is a valid one to fill from)."""
    out, fill = [], mpc_glue.fill

    def keep(ctl, obs, ref):
        if len(out) < 400:
            out.append((ctl, obs, ref))
        return fill(ctl, obs, ref)
    mpc_glue.fill = keep
    try:
        run_once(load_scenario(CORRIDOR8, {"sim.duration_s": 10.0}), "mpc", tmp_path_factory.mktemp("rec"),
                 reuse=False, keep_sumo_outputs=False)
    finally:
        mpc_glue.fill = fill
    return out[::7]


def _raised(call):
    try:
        call()
    except Exception as exc:        # the error itself is the result compared
        return type(exc).__name__, str(exc)
    return None


def test_where_the_python_raises_the_c_path_raises_alike(recorded):
    """A zero window reference at a closed window divides by zero, a stop bound one stage too long does
    not broadcast: the C fill hands such a step back to the Python, which raises as the reference."""
    assert len(recorded) >= 20
    cases = 0
    for ctl, obs, ref in recorded:
        cfg = ctl.cfg
        closed = dataclasses.replace(ref, window_mps=(5.0, 5.0))
        longer = dataclasses.replace(ref, stop_ub=np.append(ref.stop_ub, 0.0))
        for bad_cfg, bad_ref in ((dataclasses.replace(cfg, window_ref_mps=0.0), closed), (cfg, longer)):
            ctl.cfg = bad_cfg
            try:
                fast = _raised(lambda: mpc_glue.fill(ctl, obs, bad_ref))
                lib, ctl.lib = ctl.lib, None
                slow = _raised(lambda: ctl._fill(obs, bad_ref))
                ctl.lib = lib
            finally:
                ctl.cfg = cfg
            assert fast is not None and fast == slow, (fast, slow)
            cases += 1
    assert cases >= 40
