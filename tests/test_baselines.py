"""Baselines on corridor8 with 5 seeds, in real SUMO: metrics agree with SUMO's own outputs, and
no baseline collides or crosses a red light."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pandas as pd
import pytest

from cosim.results.metrics import crossing_time

SEEDS = (1, 2, 3, 4, 5)
CONFIGS = (("sumo", None), ("glosa", 100.0), ("glosa", 300.0), ("glosa", 500.0), ("ccc", None))


@pytest.fixture(scope="module")
def runs(corridor8, shared_run):
    out = {}
    for seed in SEEDS:
        sc = corridor8.with_overrides({"seed": seed})
        for name, rng in CONFIGS:
            label = f"{name}{'' if rng is None else int(rng)}"
            out[(label, seed)] = shared_run(sc, name, rng)
    return out


def tripinfo(path):
    rows = {}
    for ti in ET.parse(path).getroot().iter("tripinfo"):
        em = ti.find("emissions")
        rows[ti.get("id")] = {"waitingCount": int(ti.get("waitingCount")), "fuel_mg": float(em.get("fuel_abs"))}
    return rows


def fcd_crossings(path, x_star):
    traj: dict[str, list[tuple[float, float]]] = {}
    for ts in ET.parse(path).getroot().iter("timestep"):
        t = float(ts.get("time"))
        for v in ts.iter("vehicle"):
            traj.setdefault(v.get("id"), []).append((t, float(v.get("x"))))
    out = {}
    for vid, pts in traj.items():
        arr = np.array(pts)
        out[vid] = crossing_time(arr[:, 0], arr[:, 1], x_star)
    return out


def test_metrics_agree_with_sumo_outputs(runs, corridor8):
    dt = corridor8.sim.step_s
    for (label, seed), res in runs.items():
        ti = tripinfo(res.out_dir / "tripinfo.xml")
        t0 = fcd_crossings(res.out_dir / "fcd.xml", 0.0)
        t1 = fcd_crossings(res.out_dir / "fcd.xml", corridor8.segment_end_m)
        assert len(ti) == corridor8.platoon.vehicles, (label, seed)
        for r in res.vehicles.itertuples():
            assert r.stops == ti[r.vehicle_id]["waitingCount"], (label, seed, r.vehicle_id)
            assert r.fuel_trip_g * 1000.0 == pytest.approx(ti[r.vehicle_id]["fuel_mg"], rel=0.01)
            assert abs(r.travel_time_s - (t1[r.vehicle_id] - t0[r.vehicle_id])) <= dt
            assert r.fuel_sumo_g < r.fuel_trip_g          # the measured segment is part of the trip


def test_no_collision_no_red_light_crossing(runs):
    for key, res in runs.items():
        v = res.vehicles
        assert (v["collisions"] == 0).all(), key
        assert (v["red_light_violations"] == 0).all(), key
        assert (v["min_gap_m"].dropna() > 0.0).all(), key
        assert np.isfinite(v["exit_time_s"]).all(), key


def test_every_vehicle_respects_the_lower_bound(runs):
    for key, res in runs.items():
        v = res.vehicles
        # Nobody can leave before its own bound (small slack: SUMO positions are sampled each step).
        assert (v["exit_time_s"] >= v["exit_time_lb_s"] - 1e-6).all(), key
        assert res.summary["lower_bound"]["front_travel_time_lb_s"] == pytest.approx(435.0)


def test_sumo_baseline_stops_and_glosa_reduces_them(runs):
    def mean(label, col):
        return float(np.mean([runs[(label, s)].vehicles[col].mean() for s in SEEDS]))

    assert mean("sumo", "stops") >= 5.0                  # SUMO's car-following stops at most lights
    assert mean("glosa500", "stops") < mean("sumo", "stops")
    assert mean("glosa500", "fuel_sumo_g") < mean("sumo", "fuel_sumo_g")


def test_speed_commands_are_applied_without_override_for_ccc(runs):
    for seed in SEEDS:
        res = runs[("ccc", seed)]
        steps = pd.read_parquet(res.out_dir / "steps.parquet")
        assert steps["command_mps"].notna().mean() > 0.99
        assert res.vehicles["overrides"].sum() == 0
