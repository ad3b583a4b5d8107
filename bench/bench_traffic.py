"""Mixed traffic and users' networks at scale (issues 11 and 13): the loop's cost per vehicle-step.

Two workloads, each beside the same demand with no vehicle commanded (the all-human ``sumo`` run of
the same route files), measured in the same process one after the other:

- ``corridor_demand``: corridor8's road, 600 veh/h Poisson for one hour (``demand.duration_s`` 3600),
  50 % connected under ``mpc``;
- ``arterial``: the shipped sample arterial (5 actuated junctions, multi-lane), 10 minutes, 10 %
  connected under ``mpc`` (its scenario default).

Figures: wall time of each run [s], vehicle-steps and connected vehicle-steps, the cost per
vehicle-step of the ``sumo`` reference [us], the cost per connected vehicle-step of the commanded run
above that reference [us] ((mpc wall - sumo wall) / connected vehicle-steps), and the ratio of the
two wall times. ``COSIM_BENCH_QUICK=1`` shortens both workloads (for a smoke test of the bench).
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import pandas as pd

from cosim.settings.config import load_scenario
from cosim.runner import run_once

ROOT = Path(__file__).resolve().parents[1]


def _run(sc, controller: str, out: Path) -> dict:
    t0 = time.perf_counter()
    res = run_once(sc, controller, out, reuse=False, keep_sumo_outputs=False)
    wall = time.perf_counter() - t0
    steps = pd.read_parquet(out / "steps.parquet", columns=["connected"])
    summ = res.summary
    return {"wall_s": wall, "vehicle_steps": int(len(steps)), "connected_vehicle_steps": int(steps["connected"].sum()),
            "vehicles": int(summ["vehicles"]), "red_light_violations": int(summ["total_red_light_violations"]),
            "collisions": int(summ["total_collisions"])}


def _pair(sc, tmp: Path, name: str) -> dict:
    ref = _run(sc, "sumo", tmp / f"{name}-sumo")
    mpc = _run(sc, "mpc", tmp / f"{name}-mpc")
    extra = mpc["wall_s"] - ref["wall_s"]
    return {"sumo": ref, "mpc": mpc,
            "sumo_us_per_vehicle_step": ref["wall_s"] / max(ref["vehicle_steps"], 1) * 1e6,
            "mpc_extra_us_per_connected_vehicle_step": extra / max(mpc["connected_vehicle_steps"], 1) * 1e6,
            "mpc_wall_over_sumo_wall": mpc["wall_s"] / ref["wall_s"]}


def run() -> dict:
    quick = os.environ.get("COSIM_BENCH_QUICK") == "1"
    demand = load_scenario(ROOT / "scenarios" / "corridor_demand.toml", {
        "demand.duration_s": 300.0 if quick else 3600.0, "sim.duration_s": 900.0 if quick else 5400.0,
        "traffic.connected_share": 0.5})
    arterial = load_scenario(ROOT / "scenarios" / "arterial.toml", {"sim.end_s": 120.0} if quick else None)
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        return {"corridor_demand_600vph_1h_50pct_mpc": _pair(demand, tmp, "demand"),
                "arterial_10min_10pct_mpc": _pair(arterial, tmp, "arterial"),
                "quick": quick,
                "meaning": "cost of the whole loop (observation, planning, SUMO); the sumo run of the same "
                           "route files is the reference measured in the same run"}
