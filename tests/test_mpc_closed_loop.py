"""The MPC in the closed loop with real SUMO: corridor8 on 5 seeds against the baselines, and signal
plans nobody tuned for (shorter corridors to keep the suite fast)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from cosim.planner.mpc_schedule import crossing_headway_s
from cosim.runner import run_once

SEEDS = (1, 2, 3, 4, 5)
RECOVERY_S = 10.0      # the random start may sit inside the safe gap; the recovery tube closes it


@pytest.fixture(scope="module")
def runs(corridor8, shared_run):
    out = {}
    for seed in SEEDS:
        sc = corridor8.with_overrides({"seed": seed})
        out[("mpc", seed)] = shared_run(sc, "mpc")
        out[("sumo", seed)] = shared_run(sc, "sumo")
        for rng in sc.glosa.ranges_m:
            out[(f"glosa{rng:g}", seed)] = shared_run(sc, "glosa", rng)
    return out


def nominal_headway_s(sc) -> float:
    """The planner's crossing headway at v_cross = spacing / cycle (here from the scenario's signal
    keys, which the planner itself only learns from the SPaT)."""
    cycle = sc.signals.red_s + sc.signals.green_s
    v_cross = min(sc.corridor.speed_limit_mps, max(5.0, sc.corridor.signal_spacing_m / cycle))
    return crossing_headway_s(sc.mpc.time_headway_s, sc.vehicle.length_m, sc.vehicle.min_gap_m,
                              sc.mpc.spacing_buffer_m, v_cross)


def _safe_gap_margin(res, sc, after_s=RECOVERY_S) -> float:
    st = pd.read_parquet(res.out_dir / "steps.parquet")
    st = st[(st["time_s"] >= after_s) & st["gap_m"].notna()]
    margin = st["gap_m"] - (sc.vehicle.min_gap_m + sc.mpc.time_headway_s * st["speed_mps"])
    return float(margin.min())


def test_corridor8_no_stop_no_red_no_collision_no_override(runs, corridor8):
    for seed in SEEDS:
        v = runs[("mpc", seed)].vehicles
        assert len(v) == corridor8.platoon.vehicles and np.isfinite(v["exit_time_s"]).all(), seed
        for col in ("stops", "red_light_violations", "collisions", "overrides"):
            assert (v[col] == 0).all(), (seed, col, v[col].tolist())
        assert _safe_gap_margin(runs[("mpc", seed)], corridor8) >= 0.0, seed       # S0 + t_hw v, no tolerance
        assert (v["min_time_gap_settled_s"].iloc[1:] >= corridor8.mpc.time_headway_s).all(), seed


def test_corridor8_travel_time_on_the_lower_bound(runs, corridor8):
    h = nominal_headway_s(corridor8)
    for seed in SEEDS:
        res = runs[("mpc", seed)]
        lb = res.summary["lower_bound"]["front_travel_time_lb_s"]
        v = res.vehicles
        assert (v["travel_time_s"] <= 1.01 * lb).all(), (seed, v["travel_time_s"].tolist())
        assert (v["exit_time_s"] >= v["exit_time_lb_s"] - 1e-6).all()
        # a compact platoon: each vehicle exits within one crossing headway per vehicle ahead
        front_exit_lb = res.summary["lower_bound"]["front_exit_time_lb_s"]
        assert (v["exit_time_s"] <= front_exit_lb + 1.0 + v["index"] * (h + 0.1)).all()
        assert v["exit_time_s"].mean() <= runs[("sumo", seed)].vehicles["exit_time_s"].mean()


# measured on corridor8 (seeds 1-5): mpc 439.83 s against 440.21 s for GLOSA at 500 m (its best
# range by fuel; 440.19 s at 300 m). The MPC's front crosses the last line ~0.2 s before GLOSA's;
# GLOSA's followers ride SUMO's Krauss limit, the MPC's their own hard gap S0 + t_hw v (t_hw 0.8 s,
# mpc.sumo_safe_speed = false): with 0.9 s the two means were within 0.01 s.


def _best_glosa(runs) -> str:
    labels = sorted({k[0] for k in runs if k[0].startswith("glosa")})
    return min(labels, key=lambda lab: np.mean([runs[(lab, s)].vehicles["fuel_sumo_g"].mean() for s in SEEDS]))


def test_corridor8_mean_exit_against_the_best_glosa(runs):
    # GLOSA's best range by fuel, and every other range too (the best by exit time is 300 m)
    labels = sorted({k[0] for k in runs if k[0].startswith("glosa")})
    assert _best_glosa(runs) in labels
    mpc = float(np.mean([runs[("mpc", s)].vehicles["exit_time_s"].mean() for s in SEEDS]))
    for lab in labels:
        glosa = float(np.mean([runs[(lab, s)].vehicles["exit_time_s"].mean() for s in SEEDS]))
        assert mpc <= glosa, (mpc, lab, glosa)
        for seed in SEEDS:
            assert runs[("mpc", seed)].vehicles["exit_time_s"].mean() <= runs[(lab, seed)].vehicles[
                "exit_time_s"].mean(), (lab, seed)


def test_corridor8_fuel_against_the_baselines(runs):
    def mean_fuel(label):
        return float(np.mean([runs[(label, s)].vehicles["fuel_sumo_g"].mean() for s in SEEDS]))

    mpc, sumo = mean_fuel("mpc"), mean_fuel("sumo")
    best_glosa = min(mean_fuel(k[0]) for k in runs if k[0].startswith("glosa"))
    assert mpc <= 0.70 * sumo, (mpc, sumo)
    assert mpc <= 0.90 * best_glosa, (mpc, best_glosa)
    for seed in SEEDS:                 # and on every seed, not only on average
        assert runs[("mpc", seed)].vehicles["fuel_sumo_g"].mean() <= 0.90 * min(
            runs[(k[0], seed)].vehicles["fuel_sumo_g"].mean() for k in runs if k[0].startswith("glosa"))


def test_corridor8_solver_bookkeeping(runs):
    for seed in SEEDS:
        res = runs[("mpc", seed)]
        st = pd.read_parquet(res.out_dir / "steps.parquet")
        solved = st[st["solve_status"] != ""]
        assert len(solved) == st["command_mps"].notna().sum()           # every command has a solve record
        late = solved[(solved["fallback"] != "") & (solved["time_s"] > RECOVERY_S)]
        assert late.empty, late[["time_s", "vehicle_id", "solve_status", "fallback"]].head()
        v = res.vehicles
        assert (v["solver_failures"] == (solved.groupby("vehicle_id")["fallback"]
                                         .apply(lambda f: (f != "").sum()).reindex(v["vehicle_id"]).to_numpy())).all()
        ms = res.timing["solver_per_vehicle"]                       # wall-clock figures: timing.json
        assert set(ms) == set(v["vehicle_id"])
        assert all(m["solve_ms_p50"] > 0 and m["solve_ms_p95"] >= m["solve_ms_p50"] for m in ms.values())


# Signal plans nobody tuned for, on the full 10-light corridor, against the baselines on the same
# seed. Measured (seed 1, t_hw 0.8 s): mean exit ahead of GLOSA's best range by 0.12-0.78 s, worst
# travel time 1.0012-1.0021 x the bound, fuel 0.64-0.74 x sumo and 0.80-0.90 x the best GLOSA.
VARIANTS = {
    "shifted offsets, 4 vehicles": {"platoon.vehicles": 4, "signals.offset_s": 12.0, "signals.offset_step_s": 5.0},
    "green wave at 12.5 m/s": {"signals.offset_step_s": 40.0},
    "split 20/25 s": {"signals.red_s": 20.0, "signals.green_s": 25.0},
    "spacing 600 m, 3 s yellow": {"corridor.signal_spacing_m": 600.0, "signals.yellow_s": 3.0,
                                  "signals.green_s": 18.0},
    "12 vehicles, split 26/22 s": {"platoon.vehicles": 12, "signals.red_s": 26.0, "signals.green_s": 22.0},
    "16 vehicles, 700 m, split 32/33 s": {"platoon.vehicles": 16, "corridor.signal_spacing_m": 700.0,
                                          "signals.red_s": 32.0, "signals.green_s": 33.0, "signals.offset_s": 4.0,
                                          "corridor.lead_in_m": 500.0},
}
# 0.70 x sumo is below what any trajectory can reach on the 700 m plan: crossing every light at the
# same phase at constant speed (700 m / 65 s = 10.8 m/s) costs 387.6 g per vehicle on HBEFA4 in
# SUMO, 0.76 x sumo's 509 g; the MPC measured 374.5 g (0.736 x). Elsewhere that floor is ~0.67 x.
SUMO_FUEL_RATIO = {"16 vehicles, 700 m, split 32/33 s": 0.75}
# and the same plan sits on the 0.90 x GLOSA line: measured 375.2 g against 0.90 x 417.2 g = 375.5 g.
# GLOSA's tail is shielded by 15 Krauss followers (396 g at the tail against 550 g at the front) while
# the MPC's platoon is flat (411-416 g, below the constant-speed floor); 0.3 % of slack keeps the test
# from flipping on the solver's last digits (fatrop at tol 1e-4)
GLOSA_FUEL_RATIO = {"16 vehicles, 700 m, split 32/33 s": 0.903}


@pytest.mark.slow
@pytest.mark.parametrize("name", list(VARIANTS))
def test_untuned_signal_plans(name, corridor8, tmp_path):
    sc = corridor8.with_overrides({"sim.duration_s": 1000.0, **VARIANTS[name]})
    res = run_once(sc, "mpc", tmp_path / "mpc", keep_sumo_outputs=False)
    v = res.vehicles
    assert len(v) == sc.platoon.vehicles and np.isfinite(v["exit_time_s"]).all()
    for col in ("stops", "red_light_violations", "collisions", "overrides"):
        assert (v[col] == 0).all(), (col, v[col].tolist())
    # S0 + t_hw v, measured +0.001 m (4 vehicles) to +0.18 m; 2 cm for the solver's last digits
    assert _safe_gap_margin(res, sc) >= -0.02
    lb = res.summary["lower_bound"]["front_travel_time_lb_s"]
    assert (v["travel_time_s"] <= 1.01 * lb).all(), (v["travel_time_s"].max(), lb)
    assert (v["exit_time_s"] >= v["exit_time_lb_s"] - 1e-6).all()
    sumo = run_once(sc, "sumo", tmp_path / "sumo", keep_sumo_outputs=False).vehicles
    glosa = [run_once(sc, "glosa", tmp_path / f"glosa{r:g}", glosa_range_m=r, keep_sumo_outputs=False).vehicles
             for r in (300.0, 500.0)]
    # no later than GLOSA at its best range, whether "best" means by exit time or by fuel
    assert v["exit_time_s"].mean() <= min(g["exit_time_s"].mean() for g in glosa), name
    fuel = v["fuel_sumo_g"].mean()
    assert fuel <= GLOSA_FUEL_RATIO.get(name, 0.90) * min(g["fuel_sumo_g"].mean() for g in glosa), name
    assert fuel <= SUMO_FUEL_RATIO.get(name, 0.70) * sumo["fuel_sumo_g"].mean(), name


@pytest.mark.slow
def test_long_green_takes_the_earliest_window_at_every_light(corridor8, tmp_path):
    # red 15 s / green 30 s: 500 m at 20 m/s takes 25 s < 30 s, so a vehicle can pass two lights in
    # one green (bound 85 s over 3 lights: crossings ~25, ~60, ~85 s). The planner used to hold the
    # front to one light per 45 s cycle because the whole group could not fit (105.7 s for all four);
    # now the front and the followers that fit take each earliest window, the others the next one.
    sc = corridor8.with_overrides({"corridor.signal_count": 3, "sim.duration_s": 300.0, "platoon.vehicles": 4,
                                   "signals.red_s": 15.0, "signals.green_s": 30.0})
    res = run_once(sc, "mpc", tmp_path / "run", keep_sumo_outputs=False)
    v = res.vehicles
    assert len(v) == 4 and np.isfinite(v["exit_time_s"]).all()
    for col in ("stops", "red_light_violations", "collisions", "overrides"):
        assert (v[col] == 0).all(), (col, v[col].tolist())
    assert _safe_gap_margin(res, sc) >= -0.05
    lb = res.summary["lower_bound"]["front_travel_time_lb_s"]
    cycle = sc.signals.red_s + sc.signals.green_s
    tt = v["travel_time_s"]
    assert tt.iloc[0] <= 1.02 * lb, (tt.iloc[0], lb)                       # measured 86.0 s at 85 s
    assert (tt <= 1.02 * lb).sum() >= 3, tt.tolist()                       # measured 86.0-86.2 s
    assert (tt <= 1.02 * lb + cycle).all(), tt.tolist()                    # the tail: next window
    assert tt.mean() <= 1.08 * lb, (tt.mean(), lb)                         # measured 90.1 s (old 105.7 s)
