"""One co-simulation run into a run folder, written atomically (complete or absent).

``run_once`` builds the SUMO inputs, drives the loop, computes the metrics and writes everything into
a temporary sibling folder that is renamed into place at the end. A complete folder whose
``input_hash`` matches is reused instead of recomputed.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import time
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import pandas as pd

from cosim.config import Scenario
from cosim.classes import add_classes, class_summary
from cosim.equipment import glosa_device_options
from cosim.network_metrics import network_summary, network_vehicle_metrics, read_tripinfo
from cosim.loop import CROSSING_COLUMNS, LOG_COLUMNS, add_power_demand, run_loop
from cosim.metrics import summary, vehicle_metrics
from cosim.plant import SumoPlant
from cosim.planner.registry import controller_spec, make_fleet
from sumo_net import build_any

MANIFEST = "manifest.json"


@dataclass(frozen=True)
class RunResult:
    out_dir: Path
    vehicles: pd.DataFrame
    summary: dict
    wall_s: float
    reused: bool = False


# The sources a co-simulation run depends on; editing figures, reports, sweeps or the energy stage
# must not throw away finished SUMO runs.
RUN_SOURCES = ("cosim/config.py", "cosim/schema.py", "cosim/observation.py", "cosim/plant.py", "cosim/v2x.py",
               "cosim/loop.py", "cosim/bound.py", "cosim/metrics.py", "cosim/runner.py", "cosim/planner",
               "sumo_net")
# Scenario sections that do not change a run: what to run, the offline energy stage, free text.
NON_RUN_KEYS = ("run", "energy", "description", "name")


@lru_cache(maxsize=1)
def code_hash() -> str:
    """Hash of the sources a run depends on (:data:`RUN_SOURCES`): a change there invalidates cached runs."""
    h = hashlib.sha256()
    root = Path(__file__).resolve().parents[1]
    for rel in RUN_SOURCES:
        path = root / rel
        for p in sorted(path.rglob("*.py")) if path.is_dir() else [path]:
            h.update(p.relative_to(root).as_posix().encode())
            h.update(p.read_bytes())
    return h.hexdigest()[:16]


@lru_cache(maxsize=1)
def versions() -> dict[str, str]:
    from importlib.metadata import PackageNotFoundError, version

    out = {}
    for pkg in ("cosim", "libsumo", "eclipse-sumo", "casadi", "numpy", "pandas"):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            out[pkg] = "n/a"
    return out


def input_hash(sc: Scenario, controller: str, options: dict) -> str:
    """What a run's results depend on: the scenario's run-relevant keys, controller, options, code."""
    scen = {k: v for k, v in sc.to_dict().items() if k not in NON_RUN_KEYS}
    blob = json.dumps({"scenario": scen, "controller": controller, "options": options,
                       "code": code_hash()}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def load_run(out_dir: Path) -> RunResult:
    m = json.loads((out_dir / MANIFEST).read_text())
    return RunResult(out_dir, pd.read_csv(out_dir / "vehicles.csv"),
                     json.loads((out_dir / "summary.json").read_text()), m["wall_s"], reused=True)


def is_complete(out_dir: Path, ihash: str | None = None) -> bool:
    try:
        m = json.loads((Path(out_dir) / MANIFEST).read_text())
    except (OSError, ValueError):
        return False
    return bool(m.get("complete")) and (ihash is None or m.get("input_hash") == ihash)


def run_once(sc: Scenario, controller: str, out_dir: Path, glosa_range_m: float | None = None,
             reuse: bool = True, keep_sumo_outputs: bool = True) -> RunResult:
    """Run ``controller`` on ``sc`` into ``out_dir`` and return its metrics."""
    out_dir = Path(out_dir)
    spec = controller_spec(controller, sc, glosa_range_m)
    ihash = input_hash(sc, controller, spec.options)
    if reuse and is_complete(out_dir, ihash):
        return load_run(out_dir)
    t_start = time.perf_counter()
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = out_dir.parent / f".{out_dir.name}.tmp-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    try:
        files, init = build_any(sc, tmp / "sumo")  # corridor: InitialState; [network] sumocfg: RouteDemand
        ids = [v[0] for v in init.vehicles]              # every vehicle of the route files, depart order
        order = {vid: i for i, vid in enumerate(ids)}
        connected = set(init.connected)                   # cosim.equipment: one rule for every network
        options = spec.sumo_options + (glosa_device_options(connected) if spec.name == "glosa" else ())
        fleet = make_fleet(controller, sc) if spec.commands_speed else None
        t_loop = time.perf_counter()
        with SumoPlant(files, sc.sim.step_s, tmp, options, write_outputs=keep_sumo_outputs) as plant:
            res = run_loop(plant, sc, spec, fleet, order, connected, getattr(init, "end_s", None))
        loop_s = time.perf_counter() - t_loop
        df = pd.DataFrame(res.rows, columns=list(LOG_COLUMNS))
        add_power_demand(df, sc)
        df.to_parquet(tmp / "steps.parquet", index=False)
        crossings = pd.DataFrame(res.crossings, columns=list(CROSSING_COLUMNS))
        crossings.to_csv(tmp / "crossings.csv", index=False)
        if sc.network.external:       # the whole trip is the measured segment (cosim.network_metrics)
            veh = network_vehicle_metrics(df, read_tripinfo(tmp / "tripinfo.xml"), crossings, res.collisions,
                                          controller)
        else:
            veh = vehicle_metrics(df, sc, res.corridor, controller, res.collisions,
                                  dict(zip(ids, init.position_m)), dict(zip(ids, init.speed_mps)))
        veh = add_classes(veh, df, connected)
        veh.to_csv(tmp / "vehicles.csv", index=False)
        wall = time.perf_counter() - t_start
        extra = {"controller_options": spec.options, "steps": res.steps, "teleports": len(res.teleports),
                 "loop_s": loop_s, "controller_s": res.controller_s, "wall_s": wall}
        if sc.network.external:
            summ = network_summary(veh, sc, controller, extra)
        else:
            summ = summary(veh, sc, controller, extra)
        last_tls = res.corridor.programs[-1].tls_id if res.corridor and res.corridor.programs else ""
        summ.update(class_summary(veh, crossings, "" if sc.network.external else last_tls))
        (tmp / "summary.json").write_text(json.dumps(summ, indent=2))
        manifest = {"scenario": sc.to_dict(), "scenario_digest": sc.digest(), "controller": controller,
                    "controller_options": spec.options, "seed": sc.seed, "versions": dict(versions()),
                    "code_hash": code_hash(), "input_hash": ihash, "wall_s": wall, "steps": res.steps,
                    "connected": sorted(connected, key=order.__getitem__), "complete": True,
                    "created": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
        (tmp / MANIFEST).write_text(json.dumps(manifest, indent=2))
        if out_dir.exists():
            shutil.rmtree(out_dir)
        os.replace(tmp, out_dir)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return RunResult(out_dir, veh, summ, wall)
