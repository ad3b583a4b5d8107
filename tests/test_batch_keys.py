"""One batch for every connected vehicle of a step (issue 29 item 1): the speed and acceleration limits
are per-vehicle data of the batched solver, not keys of separate batches, and no decision changes.

Specifications: a call with mixed limits gives, bit for bit, each vehicle's solve alone under its own
limits (C), and the numpy twin takes the same iterates; a real arterial run at 50 % connected plans
the same speeds in one batch per step as in the old one batch per (v_min, v_max) (same step log,
same vehicles.csv and crossings.csv).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from cosim.settings.config import load_scenario
from cosim.sim.observation import LeaderView
from cosim.planner.context import ControllerContext
from cosim.planner.mpc import MPCController
from cosim.planner.mpc_batch import BatchIPM
from cosim.planner.mpc_batch_c import CBatch
from cosim.planner.mpc_fleet import BatchFleet
from cosim.runner import run_once
from tests.test_mpc import observe

ROOT = Path(__file__).resolve().parents[1]
ARTERIAL = ROOT / "scenarios" / "arterial.toml"
# reference outputs of main before this change (cosim run scenarios/corridor8.toml -c mpc --set seed=1)
COMPARED = ("command_mps", "x_m", "speed_mps")


def _prepared(sc):
    """Four prepared problems on lanes of 10, 12.5, 13.89 and 16 m/s (a free approach to red, two
    followers, one near the line at green): (controller, prepared tuple)."""
    cases = [(0, 10.0, dict(t=2.0, x=20.0, v=9.0)),
             (1, 12.5, dict(t=5.0, x=10.0, v=12.0, leader=LeaderView("v0", 22.0, 9.0, 0.0, False))),
             (1, 13.89, dict(t=8.0, x=30.0, v=10.0, leader=LeaderView("v0", 16.0, 9.0, -1.5, False))),
             (0, 16.0, dict(t=31.0, x=85.0, v=10.0))]
    out = []
    for index, vmax, kw in cases:
        ctl = MPCController(ControllerContext.from_scenario(sc), index)
        obs = dataclasses.replace(observe(sc, kw["t"], kw["x"], kw["v"], 0.0, kw.get("leader"), index),
                                  speed_limit_mps=vmax)
        prep = ctl.prepare(obs)
        assert not isinstance(prep, str), prep
        assert ctl.vmax == vmax
        out.append((ctl, prep))
    return out


def test_mixed_limits_in_one_call_equal_each_vehicle_alone():
    """One C call for four vehicles with four speed limits = four calls of one vehicle each with its
    own limits, bit for bit (iterates, iterations); the numpy twin within 1e-9; every plan within its
    own limit, and the limits act (a vehicle given another's limits plans otherwise)."""
    sc = load_scenario(ROOT / "scenarios" / "corridor8.toml",
                       {"corridor.signal_count": 1, "corridor.signal_spacing_m": 100.0, "corridor.speed_limit_mps": 16.0})
    inst = _prepared(sc)
    lay = inst[0][0].layout
    P = np.stack([c.p.copy() for c, _ in inst])
    W0 = np.stack([prep[2] for _, prep in inst])
    lim = np.array([(c.vmin, c.vmax, c.decel, c.accel) for c, _ in inst])
    assert len(set(lim[:, 1])) == 4
    W, ok, iters, _ = CBatch(lay).solve(P, W0, lim)
    assert ok.all()
    for i in range(len(inst)):
        Wi, oki, iti, _ = CBatch(lay, *lim[i]).solve(P[i:i + 1], W0[i:i + 1])
        assert oki[0] and iti[0] == iters[i]
        assert np.array_equal(Wi[0], W[i]), i
        v = lay.split(W[i])[1]
        assert v.max() <= lim[i, 1] + 1e-6 and v.min() >= lim[i, 0] - 1e-6
    Wn, okn, itn, _ = BatchIPM(lay).solve(P, W0, lim)
    assert okn.all() and (itn == iters).all() and np.abs(Wn - W).max() < 1e-9
    swapped = lim[::-1].copy()                       # the 16 m/s vehicle under 10 m/s and so on
    Ws, _, _, _ = CBatch(lay).solve(P, W0, swapped)
    assert lay.split(Ws[3])[1].max() <= 10.0 + 1e-6 < lay.split(W[3])[1].max()


@pytest.fixture(scope="module")
def arterial_both_ways(tmp_path_factory):
    """The arterial at 50 % connected, first 90 s, once in one batch per step and once split by
    (v_min, v_max) as before: {split: (run result, the run's BatchFleet)}."""
    sc = load_scenario(ARTERIAL, {"traffic.connected_share": 0.5, "sim.end_s": 90.0})
    base = tmp_path_factory.mktemp("batch-keys")
    out = {}
    for split in (False, True):
        fleets = []
        init = BatchFleet.__init__

        def record(self, *a, **kw):
            init(self, *a, **kw)
            fleets.append(self)
        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(BatchFleet, "split_by_bounds", split)
            mp.setattr(BatchFleet, "__init__", record)
            res = run_once(sc, "mpc", base / f"split-{split}", reuse=False, keep_sumo_outputs=False)
        assert len(fleets) == 1
        out[split] = (res, fleets[0])
    return out


def test_arterial_one_batch_per_step_plans_the_same_speeds(arterial_both_ways):
    """Old batches are nearly all of one vehicle (v_max = lane limit x speedFactor); the new one holds
    every connected vehicle of the step; the step log's commanded speed, position and speed are equal
    to 1e-9 (in fact bit for bit: each vehicle's solve is its own), as are statuses and iterations,
    and vehicles.csv and crossings.csv are byte-identical."""
    (new, fleet_new), (old, fleet_old) = arterial_both_ways[False], arterial_both_ways[True]
    sizes_new, sizes_old = np.array(fleet_new.batch_sizes), np.array(fleet_old.batch_sizes)
    assert sizes_new.sum() == sizes_old.sum() > 1000              # the same vehicle-solves
    assert np.mean(sizes_old == 1) > 0.9
    assert sizes_new.mean() > 10.0 and len(sizes_new) < len(sizes_old) / 10
    a = pd.read_parquet(old.out_dir / "steps.parquet")
    b = pd.read_parquet(new.out_dir / "steps.parquet")
    assert len(a) == len(b) > 1000 and a["connected"].sum() > 1000
    assert (a["time_s"].to_numpy() == b["time_s"].to_numpy()).all()
    assert (a["vehicle_id"].to_numpy() == b["vehicle_id"].to_numpy()).all()
    for col in COMPARED:
        x, y = a[col].to_numpy(dtype=float), b[col].to_numpy(dtype=float)
        assert (np.isnan(x) == np.isnan(y)).all(), col
        assert np.nanmax(np.abs(x - y)) <= 1e-9, col
    for col in ("solve_status", "solve_iterations", "fallback"):
        assert a[col].equals(b[col]), col
    for name in ("vehicles.csv", "crossings.csv"):
        assert (old.out_dir / name).read_bytes() == (new.out_dir / name).read_bytes(), name
