"""Where the planner's time goes (issue 29 item 4): honest scaling figures, each a ratio against a
reference measured in the same bench run (these 2 cores are shared and noisy).

- **Cost per connected vehicle-step of the whole controller** (``timing.json``'s ``controller_s``:
  observation to command, reference planner, solver and glue, divided by the run's solves, one per
  connected vehicle-step) at 8, 50, 200 and 1,000 connected vehicles. The synthetic case: corridor8's
  road (10 lights every 500 m) with one long platoon of N connected vehicles, gaps drawn in 5-8 m,
  ``corridor.lead_in_m`` = max(400, 15 N + 50) m so the platoon starts on the road, cut at
  :data:`SCALING_DURATION_S` (``quick``: the 1,000 case at :data:`QUICK_1000_S`). Reference: the same
  scenario under ``sumo`` in the same bench run; SUMO's own cost per vehicle-step there (its
  ``loop_s`` over the step log's rows), and the ratio of the two. The 1,000 case is a replay
  (:func:`many_platoons`: 5 copies of the 200-vehicle platoon's recorded steps in one fleet), as
  ``platoon.vehicles`` stops at 500. **Against the Python reference path** (issue 29's acceptance):
  the same recorded steps replayed, interleaved, through the controller and through
  :func:`python_reference` (the controller as issue 28 left it: Python reference planner, Python
  ``prepare`` / ``finish``); CPU per connected vehicle-step of each and the ratio reference / new, at
  8, 50, 200 (:func:`versus_reference`) and 1,000 (in :func:`many_platoons`'s replay):
  ``versus_reference_table`` in the JSON.
- **Real networks**: the wall time of an ``mpc`` run against the same run under ``sumo``: the shipped
  arterial at ``traffic.connected_share = 0.5``, and one IntersectionZoo intersection (Salt Lake City
  :data:`ZOO_INTERSECTION`, all approaches) at 1/3 and at 1.0, imported with ``cosim zoo import``
  from ``COSIM_ZOO_DIR`` (skipped with a note when that data root is absent). Each ``mpc`` run's
  percentiles over all solves and the controller's share of its wall time come with it.
- **Growth with the horizon and with the lights ahead**: corridor8's observations (first
  :data:`GROWTH_DURATION_S`) recorded once in closed loop, then replayed step by step, interleaved,
  through fresh fleets with ``mpc.horizon_steps`` in :data:`HORIZONS` and with each observation's
  ``lights_ahead`` cut to the first k lights, k in :data:`LIGHTS`. CPU time of ``make_steps`` per
  connected vehicle-step; reference: the default fleet (horizon 20, every light) in the same replay.

``python -m bench.run scaling --quick`` keeps it within ~10 min on a loaded 2-core machine: the 1,000
case at :data:`QUICK_1000_S`, the growth replay over :data:`QUICK_GROWTH_S`, the real-network runs cut
at :data:`QUICK_END_S`. ``COSIM_BENCH_KEEP=DIR`` keeps the run folders (``python -m bench.solve_tail``
reads their step logs).
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

import cosim.runner as runner
from bench.bench_mpc_scaling import record_steps
from cosim.settings.config import load_scenario
from cosim.planner.context import ControllerContext
from cosim.planner.registry import make_fleet
from cosim.sim.loop import rare_collections

ROOT = Path(__file__).resolve().parents[1]
SIZES = (8, 50, 200, 1000)
SCALING_DURATION_S = 60.0
QUICK_1000_S = 20.0
GROWTH_DURATION_S = 300.0
QUICK_GROWTH_S = 150.0
HORIZONS = (10, 20, 40)
LIGHTS = (1, 2, 5, 10)
ZOO_CITY = "salt-lake-city"
ZOO_INTERSECTION = "10"
QUICK_END_S = 300.0           # quick: real-network runs cut at this SUMO time [s]
KEEP = "COSIM_BENCH_KEEP"      # a folder: keep the run folders there (solve_tail reads their step logs)


@contextlib.contextmanager
def python_reference():
    """Plan with the controller as issue 28 left it (the bench's reference for issue 29's "4x cheaper"):
    the Python reference planner (``MPCController.planner_class = Planner``) and the Python ``prepare``
    / ``finish`` (``MPCController.fast_glue = False``). Controllers read both when they are made."""
    import cosim.planner.mpc as mpc
    from cosim.planner.mpc_reference import Planner
    saved = mpc.MPCController.planner_class, getattr(mpc.MPCController, "fast_glue", None)
    mpc.MPCController.planner_class = Planner
    if saved[1] is not None:
        mpc.MPCController.fast_glue = False
    try:
        yield
    finally:
        mpc.MPCController.planner_class = saved[0]
        if saved[1] is not None:
            mpc.MPCController.fast_glue = saved[1]


def _platoon(sc, n: int, duration_s: float):
    return sc.with_overrides({"platoon.vehicles": n, "platoon.gap_m": [5.0, 8.0],
                              "corridor.lead_in_m": max(400.0, 15.0 * n + 50.0), "sim.duration_s": duration_s})


def timed_run(sc, controller: str, out: Path):
    """``run_once`` with every ``make_steps`` call timed: (result, [(vehicles, wall_s, cpu_s)] per step,
    the batch backend's batch sizes)."""
    per_step: list[tuple[int, float, float]] = []
    fleets: list = []
    make = runner.make_fleet

    def timing(name, scenario):
        fleet = make(name, scenario)
        fleets.append(fleet)
        inner = fleet.make_steps

        def make_steps(observations):
            t0, c0 = time.perf_counter(), time.process_time()
            out = inner(observations)
            per_step.append((len(observations), time.perf_counter() - t0, time.process_time() - c0))
            return out

        fleet.make_steps = make_steps
        return fleet

    runner.make_fleet = timing
    try:
        res = runner.run_once(sc, controller, out, reuse=False, keep_sumo_outputs=False)
    finally:
        runner.make_fleet = make
    sizes = [n for f in fleets for n in getattr(f, "batch_sizes", ())]
    return res, per_step, sizes


def _run(sc, controller: str, out: Path) -> dict:
    """One run; its wall-clock figures (timing.json), its vehicle-steps (rows of the step log) and the
    controller's cost per connected vehicle-step without its first step (solver set-up: C library
    load or compile, CasADi functions)."""
    t0, c0 = time.perf_counter(), time.process_time()
    res, per_step, sizes = timed_run(sc, controller, out)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    t = json.loads((res.out_dir / "timing.json").read_text())
    steps = pd.read_parquet(res.out_dir / "steps.parquet", columns=["connected"])
    keep = ("wall_s", "loop_s", "controller_s", "controller_share_of_wall", "solves", "solve_ms_all_p50",
            "solve_ms_all_p95", "solve_ms_all_p99", "solve_ms_p95")
    out_d = {k: t[k] for k in keep if k in t}
    out_d.update({"call_wall_s": wall, "call_cpu_s": cpu, "vehicle_steps": int(len(steps)),
                  "connected_vehicle_steps": int(steps["connected"].astype(bool).sum()),
                  "vehicles": int(len(res.vehicles))})
    busy = [r for r in per_step if r[0]]
    if sizes:       # the batch backend: one batch per (v_min, v_max) of the step
        out_d["batches"] = len(sizes)
        out_d["mean_batch_size"] = float(np.mean(sizes))
        out_d["batches_per_step"] = len(sizes) / max(1, len(busy))
    if busy:
        n = sum(r[0] for r in busy[1:])
        out_d["first_step_s"] = busy[0][1]
        if n:
            out_d["steady_cpu_ms_per_connected_vehicle_step"] = sum(r[2] for r in busy[1:]) / n * 1e3
            out_d["steady_wall_ms_per_connected_vehicle_step"] = sum(r[1] for r in busy[1:]) / n * 1e3
    return out_d


def _pair(sc, base: Path, name: str) -> dict:
    """``sumo`` then ``mpc`` on the same scenario; the ratios of the second to the first."""
    s = _run(sc, "sumo", base / f"{name}-sumo")
    m = _run(sc, "mpc", base / f"{name}-mpc")
    sumo_ms = s["loop_s"] / max(1, s["vehicle_steps"]) * 1e3
    sumo_cpu_ms = s["call_cpu_s"] / max(1, s["vehicle_steps"]) * 1e3
    ctl_ms = m["controller_s"] / max(1, m["solves"]) * 1e3
    steady = m.get("steady_cpu_ms_per_connected_vehicle_step")
    return {"sumo": s, "mpc": m,
            "controller_ms_per_connected_vehicle_step": ctl_ms,
            "steady_controller_cpu_ms_per_connected_vehicle_step": steady,
            "reference_sumo_loop_ms_per_vehicle_step": sumo_ms,
            "reference_sumo_run_cpu_ms_per_vehicle_step": sumo_cpu_ms,
            "ratio_controller_per_connected_step_over_sumo_per_step": ctl_ms / sumo_ms if sumo_ms else None,
            "ratio_steady_controller_cpu_over_sumo_run_cpu_per_step": steady / sumo_cpu_ms if steady and sumo_cpu_ms
            else None,
            "ratio_mpc_over_sumo_wall": m["wall_s"] / s["wall_s"],
            "ratio_mpc_over_sumo_cpu": m["call_cpu_s"] / s["call_cpu_s"] if s["call_cpu_s"] else None}


def _guard(fn, *args) -> dict:
    try:
        return fn(*args)
    except Exception as exc:            # each part is kept even if another fails (a long bench)
        return {"error": f"{type(exc).__name__}: {exc}"}


def _copies(steps: list[dict], k: int) -> list[dict]:
    """``k`` independent copies of every recorded vehicle (ids and leader ids suffixed ``#i``)."""
    def rename(obs, i):
        lead = obs.leader
        if lead is not None:
            lead = dataclasses.replace(lead, vehicle_id=f"{lead.vehicle_id}#{i}")
        return dataclasses.replace(obs, vehicle_id=f"{obs.vehicle_id}#{i}", leader=lead)
    return [{f"{vid}#{i}": rename(o, i) for i in range(k) for vid, o in obs.items()} for obs in steps]


def many_platoons(sc, base: Path, quick: bool) -> dict:
    """The 1,000 case: ``platoon.vehicles`` is at most 500 and ``corridor.lead_in_m`` at most 5,000 m, so
    the 200-vehicle platoon's observations are recorded in closed loop and replayed as 5 independent
    copies in one fleet (1,000 connected vehicles per step: five platoons side by side on parallel
    corridors that share a clock), beside 1 copy (200) in the same replay, interleaved step by step."""
    dur = QUICK_1000_S if quick else SCALING_DURATION_S
    s = _platoon(sc, 200, dur)
    steps, _ = record_steps(s, base / "platoon200-record")
    one = replay_variants(steps, {"200": (s, None)})
    five = replay_variants(_copies(steps, 5), {"1000": (s, None), "1000_reference": (s, None, True)})
    out = {"duration_s": dur, "200_replayed": one["200"], "1000_replayed": five["1000"],
           "1000_reference_replayed": five["1000_reference"], "vehicle_steps_1000": five["vehicle_steps"]}
    out["ratio_1000_over_200_cpu_per_vehicle_step"] = (five["1000"]["cpu_ms_per_vehicle_step"]
                                                       / one["200"]["cpu_ms_per_vehicle_step"])
    out["ratio_reference_over_new_cpu"] = (five["1000_reference"]["cpu_ms_per_vehicle_step"]
                                           / five["1000"]["cpu_ms_per_vehicle_step"])
    return out


def versus_reference(sc, base: Path, name: str) -> dict:
    """The controller against its Python reference path (:func:`python_reference`, issue 28's
    controller) on the same steps: ``sc``'s observations recorded in closed loop, replayed through a
    fresh fleet of each, interleaved step by step (both make the same decisions,
    tests/test_reference_fast.py); CPU ms per connected vehicle-step and the ratio reference / new."""
    steps, _ = record_steps(sc, base / f"{name}-record")
    r = replay_variants(steps, {"new": (sc, None), "reference": (sc, None, True)})
    return {"vehicle_steps": r["vehicle_steps"], "new": r["new"], "reference": r["reference"],
            "ratio_reference_over_new_cpu": r["reference"]["cpu_ms_per_vehicle_step"]
            / r["new"]["cpu_ms_per_vehicle_step"]}


def scaling(sc, base: Path, quick: bool) -> dict:
    out = {}
    for n in SIZES:
        if n > 500:
            out[str(n)] = _guard(many_platoons, sc, base, quick)
            continue
        out[str(n)] = _guard(lambda n=n: _pair(_platoon(sc, n, SCALING_DURATION_S), base, f"platoon{n}"))
        if "error" not in out[str(n)]:
            out[str(n)]["duration_s"] = SCALING_DURATION_S
            out[str(n)]["versus_reference"] = _guard(versus_reference, _platoon(sc, n, SCALING_DURATION_S), base,
                                                     f"platoon{n}-vs-reference")
    return out


def _zoo_scenarios(base: Path) -> dict[str, Path] | str:
    root = os.environ.get("COSIM_ZOO_DIR")
    city = Path(root) / "dataset" / ZOO_CITY if root else None
    if city is None or not city.is_dir():
        return f"skipped: no IntersectionZoo data root (COSIM_ZOO_DIR={root!r} has no dataset/{ZOO_CITY})"
    exe = Path(sys.executable).parent / "cosim"
    out = {}
    for label, pen in (("zoo_1_3", "0.333333"), ("zoo_1_0", "1.0")):
        dest = base / label
        subprocess.run([str(exe), "zoo", "import", str(city), "--out", str(dest), "--intersections",
                        ZOO_INTERSECTION, "--approach", "all", "--penetration", pen],
                       check=True, capture_output=True, text=True)
        out[label] = dest / ZOO_INTERSECTION / "all" / "scenario.toml"
    return out


def real_networks(base: Path, quick: bool) -> dict:
    cut = {"sim.end_s": QUICK_END_S} if quick else {}
    art = ROOT / "scenarios" / "arterial.toml"
    out = {"arterial_50": _guard(lambda: _pair(load_scenario(art, {"traffic.connected_share": 0.5, **cut}), base,
                                               "arterial50"))}
    if "error" not in out["arterial_50"]:
        out["arterial_50"]["end_s"] = QUICK_END_S if quick else "as shipped"
    zoo = _zoo_scenarios(base)
    if isinstance(zoo, str):
        out["zoo"] = zoo
        return out
    for label, path in zoo.items():
        out[label] = _guard(lambda path=path, label=label: _pair(load_scenario(path, cut), base, label))
        if "error" not in out[label]:
            out[label]["end_s"] = QUICK_END_S if quick else "as imported (1000 s)"
    return out


def _cut(k: int):
    def cut(obs):
        return dataclasses.replace(obs, lights_ahead=obs.lights_ahead[:k])
    return cut


def replay_variants(steps: list[dict], variants: dict) -> dict:
    """Every variant (label -> (scenario, observation transform or None[, True: the Python reference
    path, :func:`python_reference`])) on the same recorded steps, interleaved step by step; CPU and wall
    ms of ``make_steps`` per connected vehicle-step. The replay runs under the step loop's own garbage
    collector setting (:func:`cosim.sim.loop.rare_collections`), so every variant is measured as a run
    calls it."""
    fleets = {k: (make_fleet("mpc", ControllerContext.from_scenario(v[0])), v[1]) for k, v in variants.items()}
    on_reference = {k: len(v) > 2 and v[2] for k, v in variants.items()}
    cpu = dict.fromkeys(variants, 0.0)
    wall = dict.fromkeys(variants, 0.0)
    n = 0
    with rare_collections():
        for obs in steps:
            if not obs:
                continue
            n += len(obs)
            for k, (fleet, f) in fleets.items():
                o = obs if f is None else {vid: f(v) for vid, v in obs.items()}
                with python_reference() if on_reference[k] else contextlib.nullcontext():
                    t0, c0 = time.perf_counter(), time.process_time()
                    fleet.make_steps(o)
                    wall[k] += time.perf_counter() - t0
                    cpu[k] += time.process_time() - c0
    return {"vehicle_steps": n, **{k: {"cpu_ms_per_vehicle_step": cpu[k] / n * 1e3,
                                        "wall_ms_per_vehicle_step": wall[k] / n * 1e3} for k in variants}}


def growth(sc, base: Path, quick: bool = False) -> dict:
    dur = QUICK_GROWTH_S if quick else GROWTH_DURATION_S
    s = sc.with_overrides({"sim.duration_s": dur})
    steps, _ = record_steps(s, base / "growth-record")
    lights_seen = [len(o.lights_ahead) for obs in steps for o in obs.values()]
    hz = replay_variants(steps, {f"horizon_{h}": (s.with_overrides({"mpc.horizon_steps": h}), None)
                                 for h in HORIZONS})
    ref_h = hz[f"horizon_{s.mpc.horizon_steps}"]["cpu_ms_per_vehicle_step"]
    lt = replay_variants(steps, {f"lights_{k}": (s, _cut(k)) for k in LIGHTS})
    ref_l = lt[f"lights_{max(LIGHTS)}"]["cpu_ms_per_vehicle_step"]
    return {"duration_s": dur, "mean_lights_ahead_recorded": float(np.mean(lights_seen)),
            "horizon": hz, "lights": lt,
            "horizon_ratio_to_default": {h: hz[f"horizon_{h}"]["cpu_ms_per_vehicle_step"] / ref_h for h in HORIZONS},
            "lights_ratio_to_all": {k: lt[f"lights_{k}"]["cpu_ms_per_vehicle_step"] / ref_l for k in LIGHTS}}


def run(quick: bool = False) -> dict:
    sc = load_scenario(ROOT / "scenarios" / "corridor8.toml")
    figures: dict = {"quick": quick, "target": {"ratio_mpc_over_sumo_wall": 2.0}}
    keep = os.environ.get(KEEP)
    with tempfile.TemporaryDirectory() as d:
        base = Path(keep) if keep else Path(d)
        base.mkdir(parents=True, exist_ok=True)
        figures["run_folders"] = str(base) if keep else "deleted (set COSIM_BENCH_KEEP=DIR to keep them)"
        for name, fn, args in (("growth", growth, (sc, base, quick)), ("scaling", scaling, (sc, base, quick)),
                               ("real_networks", real_networks, (base, quick))):
            t0 = time.perf_counter()
            figures[name] = _guard(fn, *args)
            figures[name + "_bench_s"] = time.perf_counter() - t0
    figures["scaling_table"] = [
        {"connected": int(k), "controller_ms": v["controller_ms_per_connected_vehicle_step"],
         "steady_cpu_ms": v["steady_controller_cpu_ms_per_connected_vehicle_step"],
         "sumo_ms": v["reference_sumo_loop_ms_per_vehicle_step"],
         "sumo_cpu_ms": v["reference_sumo_run_cpu_ms_per_vehicle_step"],
         "ratio": v["ratio_controller_per_connected_step_over_sumo_per_step"],
         "steady_ratio": v["ratio_steady_controller_cpu_over_sumo_run_cpu_per_step"],
         "wall_ratio": v["ratio_mpc_over_sumo_wall"], "cpu_ratio": v["ratio_mpc_over_sumo_cpu"]}
        for k, v in figures["scaling"].items() if isinstance(v, dict) and "sumo" in v] \
        if isinstance(figures.get("scaling"), dict) else []
    figures["versus_reference_table"] = reference_table(figures.get("scaling"))
    return figures


def reference_table(scaling_figures) -> list[dict]:
    """Per size: CPU ms per connected vehicle-step of the controller and of its Python reference path
    in the same replay, and reference / new (issue 29: at least 4 at 200)."""
    rows = []
    if not isinstance(scaling_figures, dict):
        return rows
    for k, v in scaling_figures.items():
        vr = v.get("versus_reference") if isinstance(v, dict) else None
        if isinstance(vr, dict) and "new" in vr:
            rows.append({"connected": int(k), "new_cpu_ms": vr["new"]["cpu_ms_per_vehicle_step"],
                         "reference_cpu_ms": vr["reference"]["cpu_ms_per_vehicle_step"],
                         "ratio": vr["ratio_reference_over_new_cpu"]})
        elif isinstance(v, dict) and "1000_reference_replayed" in v:
            rows.append({"connected": int(k), "new_cpu_ms": v["1000_replayed"]["cpu_ms_per_vehicle_step"],
                         "reference_cpu_ms": v["1000_reference_replayed"]["cpu_ms_per_vehicle_step"],
                         "ratio": v["ratio_reference_over_new_cpu"]})
    return rows


if __name__ == "__main__":
    print(json.dumps(run("--quick" in sys.argv), indent=2))
