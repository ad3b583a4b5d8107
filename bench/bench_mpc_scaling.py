"""MPC planning cost per connected vehicle-step against the number of connected vehicles (issue 15).

- **Scaling curve**: a long platoon on the corridor8 road (8, 50, 200 connected vehicles; gaps
  5-8 m, ``corridor.lead_in_m`` long enough to hold it) runs once in closed loop with the default
  backend while every step's observations are recorded; then the recorded steps are replayed, in
  order, through two fresh fleets, ``mpc.backend = "batch"`` (the default) and ``"fatrop"`` (one
  NLP call per vehicle, the reference), interleaved step by step so that both see the same machine
  load. Figure: CPU time of ``make_steps`` (observation to command, the whole controller; this
  process's ``time.process_time``) per connected vehicle-step, and the ratio fatrop / batch (target
  >= 3 at 50 and 200). CPU time, because these 2 cores are shared: the wall time (reported too)
  also counts whatever else runs on the machine; both backends plan in one thread, so on an idle
  machine the two agree.
- **Agreement** on a full corridor8 run: its observations (recorded from the ``fatrop`` run) replayed
  through both fleets: share of solves whose first-move speed differs by at most 1e-2 m/s (target
  >= 99 %).
- **Closed loop**, corridor8, same run: travel, exit and fuel with both backends (target within
  0.1 %), stops, red-light violations and collisions (target 0 and equal), and the wall time of one
  run with each backend beside the ``sumo`` run's (one run each: the bench already takes ~10 min of
  CPU on these machines).
"""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

import cosim.runner as runner
from cosim.settings.config import load_scenario
from cosim.planner.context import ControllerContext
from cosim.planner.registry import make_fleet

ROOT = Path(__file__).resolve().parents[1]
SIZES = (8, 50, 200)
SCALING_DURATION_S = 100.0
REPEATS = 1


def record_steps(sc, out: Path, controller: str = "mpc"):
    """One closed-loop run; the observations handed to the fleet at every step, in order."""
    steps: list[dict] = []
    make = runner.make_fleet

    def recording(name, scenario):
        fleet = make(name, scenario)
        inner = fleet.make_steps

        def make_steps(observations):
            steps.append(dict(observations))
            return inner(observations)

        fleet.make_steps = make_steps
        return fleet

    runner.make_fleet = recording
    try:
        res = runner.run_once(sc, controller, out, reuse=False, keep_sumo_outputs=False)
    finally:
        runner.make_fleet = make
    return steps, res


def replay(sc, steps: list[dict], backends=("batch", "fatrop")) -> dict:
    """Both fleets on the same recorded steps, interleaved; wall time per vehicle-step and decisions."""
    fleets = {b: make_fleet("mpc", ControllerContext.from_scenario(sc.with_overrides({"mpc.backend": b})))
              for b in backends}
    wall = dict.fromkeys(backends, 0.0)
    cpu = dict.fromkeys(backends, 0.0)
    speeds = {b: [] for b in backends}
    iters = {b: [] for b in backends}
    fails = dict.fromkeys(backends, 0)
    clock, cpu_clock = time.perf_counter, time.process_time
    for obs in steps:
        if not obs:
            continue
        for b, fleet in fleets.items():
            t0, c0 = clock(), cpu_clock()
            cmds = fleet.make_steps(obs)
            wall[b] += clock() - t0
            cpu[b] += cpu_clock() - c0
            for vid in obs:
                c = cmds[vid]
                speeds[b].append(c.speed_mps)
                iters[b].append(c.solve.iterations)
                fails[b] += int(not c.solve.success)
    n = sum(len(o) for o in steps)
    out = {"vehicle_steps": n, "steps": sum(1 for o in steps if o),
           "mean_connected_per_step": n / max(1, sum(1 for o in steps if o))}
    for b in backends:
        out[b] = {"ms_per_vehicle_step": cpu[b] / n * 1e3, "wall_ms_per_vehicle_step": wall[b] / n * 1e3,
                  "cpu_s": cpu[b], "wall_s": wall[b], "failed_solves": fails[b],
                  "mean_iterations": float(np.mean(iters[b]))}
    if len(backends) == 2:
        a, r = (np.asarray(speeds[b], dtype=float) for b in backends)
        d = np.abs(a - r)
        out["ratio_fatrop_over_batch"] = out["fatrop"]["ms_per_vehicle_step"] / out["batch"]["ms_per_vehicle_step"]
        out["ratio_wall_fatrop_over_batch"] = wall["fatrop"] / wall["batch"]
        out["first_move"] = {"share_within_1e-2_mps": float(np.mean(d <= 1e-2)), "max_abs_diff_mps": float(d.max()),
                             "median_abs_diff_mps": float(np.median(d))}
    return out


def _platoon(sc, n: int):
    over = {"platoon.vehicles": n, "platoon.gap_m": [5.0, 8.0], "corridor.lead_in_m": max(400.0, 15.0 * n + 50.0),
            "sim.duration_s": SCALING_DURATION_S}
    return sc.with_overrides(over)


def _closed(sc, base: Path) -> dict:
    out, walls = {}, {}
    for name, backend in (("sumo", None), ("fatrop", "fatrop"), ("batch", "batch")):
        s = sc if backend is None else sc.with_overrides({"mpc.backend": backend})
        ws, res = [], None
        for i in range(REPEATS):
            t0 = time.perf_counter()
            res = runner.run_once(s, "sumo" if backend is None else "mpc", base / f"{name}-{i}", reuse=False,
                                  keep_sumo_outputs=False)
            ws.append(time.perf_counter() - t0)
        walls[name] = statistics.median(ws)
        v = res.vehicles
        out[name] = {"wall_s": walls[name], "wall_s_runs": ws, "controller_s": res.summary.get("controller_s"),
                     "mean_travel_time_s": float(v["travel_time_s"].mean()),
                     "mean_exit_time_s": float(v["exit_time_s"].mean()),
                     "mean_fuel_sumo_g": float(v["fuel_sumo_g"].mean()),
                     "stops": int(v["stops"].sum()), "red_light_violations": int(v["red_light_violations"].sum()),
                     "collisions": int(v["collisions"].sum())}
        if "solver_failures" in v:
            out[name]["solver_failures"] = int(v["solver_failures"].sum())
    f, b = out["fatrop"], out["batch"]
    out["batch_vs_fatrop_rel"] = {k: (b[k] - f[k]) / f[k] for k in
                                  ("mean_travel_time_s", "mean_exit_time_s", "mean_fuel_sumo_g")}
    out["ratio_mpc_over_sumo_wall"] = {"batch": walls["batch"] / walls["sumo"],
                                       "fatrop": walls["fatrop"] / walls["sumo"]}
    return out


def run() -> dict:
    sc = load_scenario(ROOT / "scenarios" / "corridor8.toml")
    figures: dict = {"target": {"ratio_at_50_and_200": 3.0, "first_move_share": 0.99, "closed_loop_rel": 1e-3}}
    with tempfile.TemporaryDirectory() as d:
        base = Path(d)
        # each part is kept even if a later one fails (a long bench on a shared machine)
        try:
            figures["corridor8_closed_loop"] = _closed(sc, base)
        except Exception as exc:
            figures["corridor8_closed_loop"] = {"error": f"{type(exc).__name__}: {exc}"}
        try:
            steps, _ = record_steps(sc.with_overrides({"mpc.backend": "fatrop"}), base / "corridor8-record")
            figures["corridor8_agreement"] = replay(sc, steps)
        except Exception as exc:
            figures["corridor8_agreement"] = {"error": f"{type(exc).__name__}: {exc}"}
        curve = {}
        for n in SIZES:
            try:
                s = _platoon(sc, n)
                steps, _ = record_steps(s, base / f"platoon{n}")
                curve[str(n)] = replay(s, steps)
            except Exception as exc:
                curve[str(n)] = {"error": f"{type(exc).__name__}: {exc}"}
        figures["scaling"] = curve
        figures["scaling_table"] = [{"connected": int(k), "batch_ms": v["batch"]["ms_per_vehicle_step"],
                                     "fatrop_ms": v["fatrop"]["ms_per_vehicle_step"],
                                     "ratio": v["ratio_fatrop_over_batch"],
                                     "ratio_wall": v["ratio_wall_fatrop_over_batch"]}
                                    for k, v in curve.items() if "error" not in v]
    return figures
