"""The exit sprint into the last light (cosim/planner/mpc_exit.py): by hand on its open-green case, and
in the closed loop with real SUMO on a 3-light corridor, crossing at exit_speed_share x v_max."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from cosim.planner.mpc_exit import exit_speed_mps, exit_speeds
from cosim.planner.mpc_schedule import Gate
from tests.conftest import small


def _planner(share: float = 0.94) -> SimpleNamespace:
    cfg = SimpleNamespace(exit_speed_share=share, exit_launch_mps=13.0, stop_margin_m=1.1)
    return SimpleNamespace(cfg=cfg, vmax=20.0, decel=4.5, sprint_accel=2.6, go_accel=2.6,
                           slot=SimpleNamespace(rank=1))


def test_open_green_ramps_to_the_exit_speed_unless_only_v_max_makes_the_gate():
    pl, dt = _planner(), 0.5
    assert exit_speed_mps(pl) == pytest.approx(18.8)
    taus = 100.0 + dt * np.arange(1, 21)
    v_ref = np.full(20, 11.0)

    def targets(line_m):
        # the last light is green since t = 95 s; the gate closes 25 s from now, the vehicle is at
        # 0 m with 17 m/s: at 18.8 m/s (ramp 2.6 m/s^2) it covers 18.8 * 25 - 1.8^2 / 5.2 = 469.38 m
        gate = Gate(line_m, 100.0, 125.0, 95.0, 130.0, 3)
        return exit_speeds(pl, 100.0, 0.0, 17.0, dt, [(90.0, -200.0), (125.0, line_m)], [gate], taus, v_ref)

    sp, sprinting = targets(469.0)
    assert sprinting and sp.max() == pytest.approx(18.8)
    assert sp[0] == pytest.approx(17.0 + 2.6 * 0.5)                 # the ramp from the current speed
    sp, _ = targets(469.5)                                          # only v_max still gets there
    assert sp.max() == pytest.approx(20.0)
    # before the leg (tau <= its first string point) the taut string's speeds are kept
    sp, _ = exit_speeds(pl, 100.0, 0.0, 18.0, dt, [(104.0, 60.0), (125.0, 469.0)],
                        [Gate(469.0, 100.0, 125.0, 95.0, 130.0, 3)], taus, v_ref)
    assert np.all(sp[taus <= 104.0] == 11.0) and sp[taus > 104.0].max() == pytest.approx(18.8)


def _last_crossing_speeds(res) -> pd.Series:
    c = pd.read_csv(res.out_dir / "crossings.csv")
    last = c[c["tls_id"] == c["tls_id"].iloc[-1]]
    st = pd.read_parquet(res.out_dir / "steps.parquet")
    return last.merge(st[["time_s", "vehicle_id", "speed_mps"]], on=["time_s", "vehicle_id"])["speed_mps"]


def test_exit_at_a_share_of_v_max_saves_fuel_without_losing_time(corridor8, shared_run):
    # 3 lights, 4 vehicles, seed 1. Measured 22 Dec 2026: crossing speeds at the last light (first row
    # past it) 15.8-17.5 m/s at 0.94 against 16.1-18.1 at 1.0; mean travel 120.513 against 120.534 s,
    # HBEFA4 fuel 75.73 against 76.52 g
    out = {}
    for share in (0.94, 1.0):
        sc = small(corridor8, **{"mpc.exit_speed_share": share})
        out[share] = res = shared_run(sc, "mpc")
        v = res.vehicles
        assert (v[["stops", "red_light_violations", "collisions"]] == 0).all().all(), share
        assert res.summary["total_platoon_bound_violations"] == 0
        assert (_last_crossing_speeds(res) <= share * sc.corridor.speed_limit_mps + 0.2).all(), share
    slow, fast = (out[s].vehicles for s in (0.94, 1.0))
    assert (_last_crossing_speeds(out[0.94]).iloc[1:].to_numpy()
            < _last_crossing_speeds(out[1.0]).iloc[1:].to_numpy() - 0.2).all()
    assert slow["fuel_sumo_g"].mean() <= fast["fuel_sumo_g"].mean() - 0.4
    assert slow["travel_time_s"].mean() <= fast["travel_time_s"].mean() + 0.01
