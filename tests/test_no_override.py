"""SUMO does not lower the MPC's command in traffic (issue 28: at most 1 step per connected vehicle).

In traffic mode every connected step runs under SUMO's Krauss safe speed (speed mode 31), so the
braking condition of the plan must use the vType's reaction time tau, as SUMO's
maximumSafeStopSpeedEuler does (:func:`cosim.planner.mpc_traffic.reaction_s`). With one step (dt)
instead, SUMO cut the command behind every connected leader closer than S0 + tau v: 8.7 overrides per
connected vehicle on the arterial at 50 % in the first 200 s (5,707 over the whole run, 28 per
vehicle), 325 per vehicle on corridor_demand at 50 %.

Pure: a speed the braking condition passes with r = tau is one SUMO's own formula allows (the
Euler stopping check, written below as SUMO's MSCFModel::maximumSafeStopSpeedEuler writes it). Real SUMO:
corridor_demand at 50 % connected for 200 s, overrides per connected vehicle <= 1, no collision, no
red-light violation.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from cosim.planner.mpc_predict import brake_gap_lower_m
from cosim.planner.mpc_schedule import brake_distance
from cosim.planner.mpc_traffic import SAFETY_NET_MODE, reaction_s, red_bound
from cosim.settings.config import load_scenario
from cosim.sim.observation import GreenWindow, LightSpat, Observation, SignalView
from cosim.sim.sumo_cf import PROBE_GAP_M, follow_model, idm_speed_mps

ROOT = Path(__file__).resolve().parents[1]
CORRIDOR_DEMAND = ROOT / "scenarios" / "corridor_demand.toml"
DT_S, TAU_S, DECEL_MPS2, MIN_GAP_M = 0.5, 1.0, 4.5, 2.5


def _krauss_safe_mps(room_m: float, decel_mps2: float, tau_s: float, dt_s: float) -> float:
    """SUMO's maximumSafeStopSpeedEuler(room, decel, headway = tau) [m/s]: the largest speed that stops
    within ``room_m`` after reacting tau, braking decel dt per step (room = gap - minGap + the leader's
    brakeGap, as MSCFModel::maximumSafeFollowSpeed passes it)."""
    g = room_m - 1e-5
    if g <= 0:
        return 0.0
    bs = decel_mps2 * dt_s
    n = math.floor(0.5 - (tau_s - 0.5 * math.sqrt(dt_s * dt_s + 4.0 * (dt_s * (2.0 * g / bs - tau_s)
                                                                      + tau_s * tau_s))) / dt_s)
    h = 0.5 * n * (n - 1) * bs * dt_s + n * bs * tau_s
    return n * bs + (g - h) / (n * dt_s + tau_s)


def test_reaction_time_is_the_vtype_tau_under_sumo_safe_speed():
    ctl = SimpleNamespace(veh=SimpleNamespace(tau_s=TAU_S), react_s=DT_S, mode=SAFETY_NET_MODE)
    assert reaction_s(ctl) == TAU_S
    ctl.mode = None                     # speed mode 30: no Krauss net, the exact Euler check (one step)
    assert reaction_s(ctl) == DT_S


@pytest.mark.parametrize("v_leader_mps", [0.0, 5.0, 11.4, 16.7])
def test_braking_condition_with_tau_never_asks_more_than_krauss(v_leader_mps):
    """For every gap, the largest next speed of the braking condition (r = tau, D(v) the NLP's bound)
    is at most SUMO's safe speed maximumSafeStopSpeedEuler(gap - minGap + brakeGap(v_l)), and within
    0.3 m/s of it (D's upper bound on the Euler braking distance); with r = dt it exceeds it."""
    brake_l = float(brake_gap_lower_m(np.array([v_leader_mps]), DECEL_MPS2, DT_S)[0])
    worse = 0
    for gap_m in np.linspace(MIN_GAP_M + 0.5, 60.0, 80):
        krauss = _krauss_safe_mps(gap_m - MIN_GAP_M + brake_l, DECEL_MPS2, TAU_S, DT_S)

        def largest(r_s: float) -> float:
            vs = np.linspace(0.0, 40.0, 40001)
            ok = r_s * vs + brake_distance(vs, DECEL_MPS2, DT_S) <= gap_m - MIN_GAP_M + brake_l
            return float(vs[ok].max()) if ok.any() else 0.0
        v_tau = largest(TAU_S)
        assert v_tau <= krauss + 1e-3, (gap_m, v_tau, krauss)
        assert v_tau >= krauss - 0.3, (gap_m, v_tau, krauss)
        worse += largest(DT_S) > krauss + 0.05
    assert worse > 0                    # the one-step reaction asks for more than SUMO lets it drive


def test_corridor_demand_50_percent_no_override(tmp_path):
    """corridor_demand at 50 % connected, 90 s of arrivals, 200 s: 577 overrides for 8 connected
    vehicles (72 each, all behind a connected leader, a median 0.23 m/s off the command) with r = dt;
    none with r = tau (measured)."""
    from cosim.runner import run_once

    sc = load_scenario(CORRIDOR_DEMAND, {"traffic.connected_share": 0.5, "demand.duration_s": 90.0,
                                         "sim.duration_s": 200.0})
    res = run_once(sc, "mpc", tmp_path / "mpc", reuse=False, keep_sumo_outputs=False)
    s = res.summary
    connected = s["classes"]["connected"]["vehicles"]
    assert connected >= 5               # the run is not vacuous: connected vehicles behind connected ones
    per_vehicle = s["total_overrides"] / connected
    assert per_vehicle <= 1.0, f"{s['total_overrides']} overrides for {connected} connected vehicles"
    assert s["total_collisions"] == 0
    assert s["total_red_light_violations"] == 0


# SUMO 1.28's own answers (libsumo vehicle.getFollowSpeed on IntersectionZoo 10/a0, vType 'rl': IDM,
# accel 2.6, decel 4.5, tau 1.0, minGap 2.0, on lanes whose allowed speed is v0)
IDM_RL = dict(accel_mps2=2.6, decel_mps2=4.5, tau_s=1.0, min_gap_m=2.0, dt_s=DT_S)


@pytest.mark.parametrize("v0_mps, gap_m, sumo_mps", [(11.670802, 13.0, 8.7616659190738),
                                                     (10.278892, 13.0, 8.547076144779936),
                                                     (9.851816, 13.0, 8.451353177743611),
                                                     (11.670802, 1e5, 9.390584091219866)])
def test_idm_speed_is_sumo_s(v0_mps, gap_m, sumo_mps):
    """getFollowSpeed(v 8.5, gap, v_l 8.5) (the gap without minGap, as SUMO passes it) to 1e-9."""
    got = idm_speed_mps(8.5, gap_m + IDM_RL["min_gap_m"], 8.5, v0_mps, **IDM_RL)
    assert got == pytest.approx(sumo_mps, abs=1e-9)


def test_follow_model_tells_idm_from_krauss():
    v0 = 11.670802
    v = v0 / 2.0
    idm = idm_speed_mps(v, PROBE_GAP_M + 2.0, v, v0, **IDM_RL)
    assert follow_model(idm, v, v0, 2.6, 4.5, 1.0, 2.0, DT_S) == "IDM"
    assert follow_model(v + 2.6 * DT_S, v, v0, 2.6, 4.5, 1.0, 2.0, DT_S) == "Krauss"
    assert follow_model(v + 0.3, v, v0, 2.6, 4.5, 1.0, 2.0, DT_S) == ""
    assert idm < v + 2.6 * DT_S - 0.1        # IDM's free-road term: never the full acceleration short of v0


def test_idm_connected_vehicles_on_a_zoo_approach_no_override(tmp_path):
    """IntersectionZoo's connected vType is IDM: SUMO's safe speed is IDM's speed, and the plan is
    clipped to it (mpc_traffic.net_clip). The synthetic city's intersection 3, approach 0, 1/3
    connected, 85 s: 4 overrides for 2 connected vehicles without the clip (behind a human, IDM's
    (s*/s)^2 term), none with it; no collision, no red-light violation. (Over 300 s: 65 -> 7 for 4
    vehicles; the 7 are IDM's braking for a red light the plan reaches just after its onset, and a
    turn's lower speed ahead, which the plan does not model.)"""
    import sys
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from zoo_nets import build_city
    from cosim.runner import run_once
    from cosim.zoo.importer import import_scenario

    city = build_city(tmp_path / "zoo")
    toml = import_scenario(city, "3", 0, seed=1, penetration=1 / 3, out_dir=tmp_path / "a0")
    sc = load_scenario(toml, {"sim.end_s": 85.0})
    res = run_once(sc, "mpc", tmp_path / "mpc", reuse=False, keep_sumo_outputs=False)
    s = res.summary
    connected = s["classes"]["connected"]["vehicles"]
    assert connected >= 2
    assert s["total_overrides"] / connected <= 1.0, f"{s['total_overrides']} overrides, {connected} connected"
    assert s["total_collisions"] == 0
    assert s["total_red_light_violations"] == 0
    import pandas as pd
    steps = pd.read_parquet(tmp_path / "mpc" / "steps.parquet")
    assert steps["solve_status"].str.contains("idm clip").any()     # the IDM net did bind, and was counted


@dataclasses.dataclass(frozen=True)
class _Ref:
    stop_ub: np.ndarray
    stop_env: np.ndarray
    v_ref: np.ndarray


def _red_obs(v_mps: float, d_m: float, t_s: float = 100.0, onset_s: float = 104.0) -> Observation:
    line = 500.0
    win = (GreenWindow(onset_s, onset_s + 20.0),)
    sig = SignalView("J1", line, d_m, "r", onset_s - t_s, win)
    return Observation(t_s, DT_S, "c0", 0, line - d_m, v_mps, 0.0, 5.0, 20.0, 0.0, 2.6, DECEL_MPS2, 2000.0, sig,
                       None, (LightSpat("J1", line, win),), MIN_GAP_M, 9.0)


def test_red_bound_where_the_reference_has_none():
    """At a red the plan keeps SUMO's red-light check: a vehicle standing 1.0 m before the line (inside
    the 1.1 m margin: SUMO stopped it there at a yellow the plan meant to cross) is held where it
    stands until the next green (8 stages of 0.5 s before 104 s); one 40 m out at 10 m/s gets the
    line's bound; a reference that bounds the line already is left as it is."""
    ctl = SimpleNamespace(cfg=SimpleNamespace(stop_margin_m=1.1), decel=DECEL_MPS2)
    n = 20
    free = _Ref(np.full(n, math.inf), np.zeros(n), np.full(n, 5.0))
    ref = red_bound(ctl, _red_obs(0.0, 1.0), free)
    assert np.all(ref.stop_ub[:7] == 499.0) and np.all(ref.stop_env[:7] == 0.0) and np.all(ref.v_ref[:7] == 0.0)
    assert np.all(np.isinf(ref.stop_ub[8:]))          # from the green's onset on the reference stands
    ref = red_bound(ctl, _red_obs(10.0, 40.0), free)
    assert np.all(ref.stop_ub[:7] == pytest.approx(500.0 - 1.1)) and np.all(ref.stop_env[:7] == 1.0)
    held = _Ref(np.full(n, 500.0 - 1.1), np.ones(n), np.full(n, 5.0))
    assert red_bound(ctl, _red_obs(10.0, 40.0), held) is held
