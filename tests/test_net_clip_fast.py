"""net_clip's stage loop in C (mpc_clip.c) gives the same doubles as the Python reference (issue 29, S1).

Specifications (all bit-identical: ``np.array_equal`` of positions and speeds, the same label):

- on every net_clip call of real closed-loop runs, the shipped path (the exact early exit, then C)
  equals the Python stage loop (:func:`cosim.planner.mpc_traffic.clip_stages`, no early exit) on the
  same inputs: the arterial at 50 % connected for 75 s (Krauss, the turn clip binds) and a synthetic
  IntersectionZoo approach at 1/3 for 85 s (IDM, the IDM clip binds behind a leader); the C path,
  not its Python fallback, ran those calls;
- on hand cases that reach every branch (IDM with and without a leader, above and below v0, the
  turn's internal lane ahead, under the front and behind it, no lane after it, Krauss and IDM turn
  caps, a negative start speed) C equals Python, and a plan the early exit lets stand is one the
  Python loop leaves uncut;
- without the compiled kernels (``MPCController.fast_glue`` off: ``ctl.lib`` None) the Python runs.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from cosim.planner import mpc, mpc_reference_fast, mpc_traffic
from cosim.planner.mpc_traffic import SAFETY_NET_MODE, clip_stages, net_clip, net_clip_reference
from cosim.settings.config import load_scenario
from cosim.sim.observation import LeaderView, Observation

ROOT = Path(__file__).resolve().parents[1]
ARTERIAL = ROOT / "scenarios" / "arterial.toml"
LIB = mpc_reference_fast.library()

pytestmark = pytest.mark.skipif(LIB is None, reason="no C compiler")


def same(a, b) -> bool:
    return a[2] == b[2] and np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])


def lockstep(sc, out: Path) -> dict:
    """Run ``mpc`` on ``sc`` with every net_clip call checked against :func:`net_clip_reference`."""
    from cosim.runner import run_once

    rec = {"calls": 0, "same": 0, "c": 0, "labels": {}, "worst": None}
    real_stages = mpc_traffic.clip_stages
    fell_back = []

    def spy(*args):
        fell_back.append(1)
        return real_stages(*args)

    def checked(ctl, obs, s, v):
        del fell_back[:]
        mpc_traffic.clip_stages = spy
        try:
            got = net_clip(ctl, obs, s, v)
        finally:
            mpc_traffic.clip_stages = real_stages
        want = net_clip_reference(ctl, obs, s, v)
        rec["calls"] += 1
        rec["c"] += ctl.mode == SAFETY_NET_MODE and not fell_back
        if same(got, want):
            rec["same"] += 1
        elif rec["worst"] is None:
            rec["worst"] = (obs.vehicle_id, obs.time_s, got, want)
        rec["labels"][got[2]] = rec["labels"].get(got[2], 0) + 1
        return got

    saved = mpc.net_clip
    mpc.net_clip = checked
    try:
        run_once(sc, "mpc", out, reuse=False, keep_sumo_outputs=False)
    finally:
        mpc.net_clip = saved
    return rec


def test_arterial_every_call_equals_python(tmp_path):
    sc = load_scenario(ARTERIAL, {"traffic.connected_share": 0.5, "sim.end_s": 75.0})
    rec = lockstep(sc, tmp_path / "run")
    assert rec["calls"] >= 1500, rec
    assert rec["same"] == rec["calls"], rec["worst"]
    assert rec["labels"].get("turn clip", 0) >= 5, rec["labels"]       # the turn cap did bind
    assert rec["c"] >= 0.9 * (rec["calls"] - rec["labels"].get("", 0)), rec    # and C, not Python, clipped


def test_zoo_idm_every_call_equals_python(tmp_path):
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from zoo_nets import build_city
    from cosim.zoo.importer import import_scenario

    city = build_city(tmp_path / "zoo")
    toml = import_scenario(city, "3", 0, seed=1, penetration=1 / 3, out_dir=tmp_path / "a0")
    rec = lockstep(load_scenario(toml, {"sim.end_s": 85.0}), tmp_path / "run")
    assert rec["calls"] >= 100, rec
    assert rec["same"] == rec["calls"], rec["worst"]
    assert sum(n for lab, n in rec["labels"].items() if "idm" in lab) >= 5, rec["labels"]
    assert rec["c"] >= 100, rec                                       # IDM: every call runs the stage loop


# ---- hand cases ------------------------------------------------------------------------------------
N, DT_S = 20, 0.5


def _obs(**kw) -> Observation:
    base = Observation(100.0, DT_S, "c0", 0, 200.0, 12.0, 0.0, 5.0, 13.89, 0.0, 2.6, 4.5, 2000.0, None, None, (),
                       2.0, 9.0)
    return dataclasses.replace(base, **kw)


def _ctl(lead_m=None, lib=LIB):
    p = np.zeros(N + 1) if lead_m is None else np.asarray(lead_m, float)
    return SimpleNamespace(mode=SAFETY_NET_MODE, lib=lib, p=p, ix={"leader_s": slice(0, N + 1)},
                           veh=SimpleNamespace(min_gap_m=2.5))


def _plan(v0_mps: float, accel_mps2: float, rng) -> tuple[np.ndarray, np.ndarray]:
    """A plan as the solver returns it: speeds (a strided view, as Layout.split gives) and positions."""
    v = np.clip(v0_mps + accel_mps2 * DT_S * np.arange(1, N + 1) + rng.normal(0.0, 0.3, N), 0.0, 20.0)
    blk = np.zeros((N, 6))
    blk[:, 5] = v
    blk[:, 4] = np.cumsum(v * DT_S)
    return blk[:, 4], blk[:, 5]


def hand_cases():
    rng = np.random.default_rng(29)
    for i in range(600):
        model = ("IDM", "Krauss", "")[i % 3]
        v_start = float(rng.uniform(-0.5, 16.0))
        kw = dict(speed_mps=v_start, follow_model=model, tau_s=float(rng.choice([1.0, 0.35, math.nan])),
                  speed_limit_mps=float(rng.choice([13.89, 8.0, 16.7])), min_gap_m=float(rng.choice([2.0, math.nan])))
        if rng.random() < 0.8:
            kw.update(next_link_m=float(rng.uniform(-15.0, 150.0)), next_lane_speed_mps=float(rng.uniform(4.0, 14.0)),
                      next_lane_length_m=float(rng.choice([12.0, 25.0, math.inf])),
                      after_lane_speed_mps=float(rng.choice([13.89, 9.0, math.inf])))
        lead = None
        if model == "IDM" and rng.random() < 0.7:
            x0, v_l = float(rng.uniform(6.0, 60.0)), float(rng.uniform(0.0, 14.0))
            lead = x0 + np.cumsum(np.r_[0.0, np.full(N, v_l * DT_S) + rng.normal(0.0, 0.2, N)])
            kw["leader"] = LeaderView("h1", x0 - 5.0, v_l, 0.0, False)
        s, v = _plan(v_start, float(rng.uniform(-2.0, 2.6)), rng)
        yield _ctl(lead), _obs(**kw), s, v


def test_hand_cases_c_equals_python():
    labels = {}
    for ctl, obs, s, v in hand_cases():
        got, want = net_clip(ctl, obs, s, v), net_clip_reference(ctl, obs, s, v)
        assert same(got, want), (obs, got, want)
        labels[got[2]] = labels.get(got[2], 0) + 1
    # every branch's label was reached
    assert {"", "idm clip", "turn clip", "idm+turn clip"} <= set(labels), labels


def test_c_stage_loop_equals_python_without_the_early_exit():
    """The C call itself (its early exit included) on every hand case, cut or not."""
    for ctl, obs, s, v in hand_cases():
        idm = obs.follow_model == "IDM" and math.isfinite(obs.tau_s)
        turn = math.isfinite(obs.next_lane_speed_mps) and math.isfinite(obs.next_link_m)
        if not (idm or turn):
            continue
        want = clip_stages(ctl, obs, s, v, idm, turn)
        lead = ctl.p[ctl.ix["leader_s"]] if (idm and obs.leader is not None) else None
        out = np.empty(2 * N)
        mg = obs.min_gap_m if math.isfinite(obs.min_gap_m) else ctl.veh.min_gap_m
        flags = LIB.net_clip(v, lead, idm, turn, obs.step_s, obs.max_accel_mps2, obs.max_decel_mps2,
                             obs.speed_limit_mps, obs.tau_s, mg, obs.length_m, max(obs.speed_mps, 0.0),
                             obs.leader.speed_mps if lead is not None else 0.0, obs.next_link_m,
                             obs.next_lane_length_m, obs.next_lane_speed_mps, obs.after_lane_speed_mps, out)
        assert flags == (("idm" in want[2]) | (("turn" in want[2]) << 1))
        if flags:
            assert np.array_equal(out[:N], want[0]) and np.array_equal(out[N:], want[1])


def test_early_exit_only_where_python_cuts_nothing():
    """Krauss, every planned speed at most the slower lane's: the plan stands, as the Python loop says."""
    rng = np.random.default_rng(7)
    stood = 0
    for _ in range(300):
        lane, after = float(rng.uniform(6.0, 14.0)), float(rng.uniform(6.0, 14.0))
        obs = _obs(follow_model="Krauss", next_link_m=float(rng.uniform(-10.0, 60.0)), next_lane_speed_mps=lane,
                   next_lane_length_m=15.0, after_lane_speed_mps=after)
        s, v = _plan(min(lane, after) - 2.0, 0.0, rng)
        v = np.minimum(v, min(lane, after))
        for lib in (LIB, None):                   # the exit in C and in Python
            ctl = _ctl(lib=lib)
            got = net_clip(ctl, obs, s, v)
            assert got[2] == "" and got[0] is s and got[1] is v
            assert net_clip_reference(ctl, obs, s, v)[2] == ""
        stood += 1
    assert stood == 300


def test_without_the_kernels_python_clips():
    """ctl.lib None (fast_glue off): the Python loop runs and cuts a turn approach at 13 m/s."""
    obs = _obs(follow_model="Krauss", speed_mps=13.0, next_link_m=20.0, next_lane_speed_mps=6.0,
               next_lane_length_m=15.0, after_lane_speed_mps=13.89)
    v = np.full(N, 13.0)
    s = np.cumsum(v * DT_S)
    calls = []
    real = mpc_traffic.clip_stages

    def spy(*args):
        calls.append(1)
        return real(*args)

    mpc_traffic.clip_stages = spy
    try:
        got = net_clip(_ctl(lib=None), obs, s, v)
    finally:
        mpc_traffic.clip_stages = real
    assert calls and got[2] == "turn clip" and float(got[1].min()) < 13.0
    assert same(got, net_clip(_ctl(), obs, s, v))
