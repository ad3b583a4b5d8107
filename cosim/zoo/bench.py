"""``cosim zoo bench``: every intersection x approach x controller x penetration x seed, scored as
IntersectionZoo scores them (:mod:`cosim.zoo.score`).

One *unit* is one intersection, approach (IntersectionZoo's ``single_approach``), penetration and seed:
it imports that scenario once (:func:`cosim.zoo.importer.import_scenario`; each vType without an
emission class then gets its HBEFA4 class, :func:`cosim.zoo.emissions.apply_hbefa4_classes`) and runs each controller on
the same route file, so vehicles pair one to one: ``sumo`` is the all-human baseline (nobody
controlled: SUMO's IDM drives every vehicle, ``rl`` ones included), ``glosa`` and ``mpc`` equip the
vehicles of vType ``rl``. Layout of ``OUT``::

    OUT/bench.json                 the plan (intersections, approaches, controllers, shares, seeds)
    OUT/scenarios/<id>/a<k>/p<share>/s<seed>/   the imported scenario of a unit
    OUT/rows/<unit>__<controller>.json          one scored run, written atomically when it finishes
    OUT/runs/<unit>__<controller>/              its run folder while it is scored (kept with --keep-runs)
    OUT/results.parquet            every row (rebuilt atomically at the end of each invocation)

A finished row is never rerun: an interrupted bench resumes where it stopped (a failed run is tried
again). Units run in-process with one worker, else on a local process pool (``forkserver``, one
simulation per process: libsumo allows one), or on a Dask cluster (:mod:`cosim.dask_cluster`: a
worker per core of every machine it has; ``OUT`` on a filesystem they share).

GLOSA as its best users configure it (SUMO 1.28 ``device.glosa.*``): ``range`` = the approach's length
to the stop line (rounded up to 10 m, at least 100 m), so every equipped vehicle is advised from the
approach's start; SUMO's defaults otherwise (``min-speed`` 5 m/s, ``max-speedfactor`` 1.1,
``add-switchtime`` 0 s, ``override-safety`` false, ``ignore-cfmodel`` false). ``use-queue`` needs E2
detectors that IntersectionZoo's nets do not have, so it is off.
"""
from __future__ import annotations

import json
import math
import os
import re
import shutil
import time
import traceback
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable

import pandas as pd

CONTROLLERS = ("sumo", "glosa", "mpc")
PENETRATIONS = (0.1, 1 / 3, 1.0)
BASELINE = "sumo"
ROW_FIELDS = ("intersection", "approach", "approach_name", "penetration", "seed", "controller", "status", "error",
              "wall_s", "score_s", "glosa_range_m")


@dataclass(frozen=True)
class BenchPlan:
    """What ``cosim zoo bench`` runs."""

    city_dir: Path
    """IntersectionZoo city folder (``.../dataset/salt-lake-city``)"""
    out_dir: Path
    """the bench folder (see module docstring)"""
    intersections: tuple[str, ...]
    """intersection ids"""
    controllers: tuple[str, ...] = CONTROLLERS
    """controllers; the baseline ``sumo`` is always run"""
    penetrations: tuple[float, ...] = PENETRATIONS
    """shares of connected (vType ``rl``) vehicles drawn by the generator [-]"""
    seeds: tuple[int, ...] = (1, 2, 3)
    """generator and SUMO seeds (IntersectionZoo evaluates each task 3 times)"""
    workers: int = 1
    """processes (1: in this process)"""
    keep_runs: bool = False
    """keep each run folder (fcd.xml about 10 MB per run)"""
    resources_dir: Path | None = None
    """IntersectionZoo's resources/ (default: two levels above city_dir)"""
    scheduler: str | None = None
    """a Dask scheduler (``tcp://HOST:PORT`` or ``"local"``: ``workers`` processes here); None: no Dask"""
    scheduler_file: str | None = None
    """a Dask scheduler file instead of ``scheduler``"""


def share_label(p: float) -> str:
    """``0.333..`` -> ``p0.333``: the folder name of a penetration."""
    return f"p{p:.3f}"


def unit_id(intersection: str, approach: int, penetration: float, seed: int) -> str:
    return f"{intersection}_a{approach}_{share_label(penetration)}_s{seed}"


def approach_length_m(net_file: Path, approach: str) -> float:
    """Longest lane of the approach ``<X>2TL`` (its ``_intern`` half added) in a net file [m]."""
    text = Path(net_file).read_text()
    best: dict[str, float] = {}
    for m in re.finditer(r'<lane id="' + re.escape(approach) + r'2TL(_intern)?_(\d+)"[^>]*?length="([0-9.]+)"', text):
        best[m.group(2) + (m.group(1) or "")] = float(m.group(3))
    per_lane = [best.get(i, 0.0) + best.get(i + "_intern", 0.0) for i in {k.replace("_intern", "") for k in best}]
    return max(per_lane) if per_lane else 0.0


def glosa_range_m(net_file: Path, approach: str) -> float:
    """GLOSA's range for an approach: its length rounded up to 10 m, at least 100 m [m]."""
    return max(100.0, math.ceil(approach_length_m(net_file, approach) / 10.0) * 10.0)


def write_json_atomic(path: Path, data: dict) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(data, indent=1, allow_nan=True))
    os.replace(tmp, path)


def plan_units(plan: BenchPlan) -> list[dict]:
    """Every unit of the plan with the controllers it still needs (rows already done are skipped)."""
    from cosim.zoo.importer import approaches

    units = []
    rows = Path(plan.out_dir) / "rows"
    ctrls = (BASELINE,) + tuple(c for c in plan.controllers if c != BASELINE)
    for i in plan.intersections:
        names = approaches(plan.city_dir, i)
        for k, name in enumerate(names):
            for p in plan.penetrations:
                for s in plan.seeds:
                    uid = unit_id(i, k, p, s)
                    todo = [c for c in ctrls if not _done(rows / f"{uid}__{c}.json")]
                    units.append({"unit": uid, "intersection": i, "approach": k, "approach_name": name,
                                  "penetration": p, "seed": s, "todo": todo, "all": list(ctrls)})
    return units


def _done(path: Path) -> bool:
    try:
        return json.loads(path.read_text()).get("status") == "done"
    except (OSError, ValueError):
        return False


def run_unit(task: dict) -> list[dict]:
    """Import one unit's scenario and run + score each controller still to do; write each row
    atomically; return the rows. A failing run is a row with status 'failed' and its error."""
    from cosim.settings.config import load_scenario
    from cosim.runner import run_once
    from cosim.zoo.emissions import apply_hbefa4_classes
    from cosim.zoo.importer import import_scenario
    from cosim.zoo.moves import load_moves
    from cosim.zoo.score import ZooCounting, run_score

    out = Path(task["out_dir"])
    scen_dir = out / "scenarios" / task["intersection"] / f"a{task['approach']}" / share_label(task["penetration"]) \
        / f"s{task['seed']}"
    toml = scen_dir / "scenario.toml"
    rows = []
    try:
        if not toml.is_file():
            import_scenario(Path(task["city_dir"]), task["intersection"], task["approach"], seed=task["seed"],
                            penetration=task["penetration"], out_dir=scen_dir,
                            resources_dir=Path(task["resources_dir"]) if task.get("resources_dir") else None)
        apply_hbefa4_classes(scen_dir / "routes.rou.xml")      # idempotent: vTypes without a class only
        meta = json.loads((scen_dir / "zoo.json").read_text())
        counting = ZooCounting(warmup_steps=int(meta.get("warmup_steps", 50)), step_s=float(meta.get("step_s", 0.5)))
        sc = load_scenario(toml)
        rng = glosa_range_m(scen_dir / "net.net.xml", task["approach_name"])
    except Exception as exc:                 # the unit cannot start: every run of it failed
        err = f"{type(exc).__name__}: {' '.join(str(exc).split())}"
        return [_write_row(out, task, c, {"status": "failed", "error": err, "traceback": traceback.format_exc()})
                for c in task["todo"]]
    moves = load_moves(counting.step_s)
    for ctrl in task["todo"]:
        run_dir = out / "runs" / f"{task['unit']}__{ctrl}"
        t0 = time.perf_counter()
        try:
            res = run_once(sc, ctrl, run_dir, glosa_range_m=rng if ctrl == "glosa" else None, reuse=True,
                           keep_sumo_outputs=True)
            t1 = time.perf_counter()
            score = run_score(run_dir, counting, moves)
            fields = {"status": "done", "error": "", "wall_s": float(res.wall_s), "score_s": time.perf_counter() - t1,
                      "glosa_range_m": rng if ctrl == "glosa" else math.nan, **score}
        except Exception as exc:
            fields = {"status": "failed", "error": f"{type(exc).__name__}: {' '.join(str(exc).split())}",
                      "traceback": traceback.format_exc(limit=20), "wall_s": time.perf_counter() - t0}
        finally:
            if not task.get("keep_runs"):
                shutil.rmtree(run_dir, ignore_errors=True)
        rows.append(_write_row(out, task, ctrl, fields))
    return rows


def _write_row(out: Path, task: dict, ctrl: str, fields: dict) -> dict:
    row = {"intersection": task["intersection"], "approach": task["approach"], "approach_name": task["approach_name"],
           "penetration": task["penetration"], "seed": task["seed"], "controller": ctrl, **fields}
    (out / "rows").mkdir(parents=True, exist_ok=True)
    write_json_atomic(out / "rows" / f"{task['unit']}__{ctrl}.json", row)
    return row


def read_rows(out_dir: Path) -> pd.DataFrame:
    """Every row file of a bench folder as one table (done and failed)."""
    rows = []
    for p in sorted((Path(out_dir) / "rows").glob("*.json")):
        try:
            rows.append(json.loads(p.read_text()))
        except (OSError, ValueError):
            continue
    return pd.DataFrame(rows)


def write_results(out_dir: Path) -> Path:
    """Rebuild ``OUT/results.parquet`` from the row files, atomically; return its path."""
    df = read_rows(out_dir).drop(columns=["traceback"], errors="ignore")
    path = Path(out_dir) / "results.parquet"
    tmp = path.with_name(f".results.{os.getpid()}.tmp.parquet")
    df.to_parquet(tmp, index=False)
    os.replace(tmp, path)
    return path


Event = Callable[[str, dict], None]


def run_bench(plan: BenchPlan, emit: Event | None = None) -> Path:
    """Run every unit of ``plan`` still to do; ``emit(kind, info)`` reports 'plan' (units, runs to do)
    and 'unit' (its rows) as they finish. Returns the results table's path."""
    emit = emit or (lambda kind, info: None)
    out = Path(plan.out_dir)
    (out / "rows").mkdir(parents=True, exist_ok=True)
    desc = {k: (str(v) if isinstance(v, Path) else v) for k, v in asdict(plan).items()}
    write_json_atomic(out / "bench.json", desc)
    units = plan_units(plan)
    pending = [dict(u, out_dir=str(out), city_dir=str(plan.city_dir), keep_runs=plan.keep_runs,
                    resources_dir=str(plan.resources_dir) if plan.resources_dir else None)
               for u in units if u["todo"]]
    emit("plan", {"units": len(units), "pending_units": len(pending),
                  "runs": sum(len(u["all"]) for u in units), "pending_runs": sum(len(u["todo"]) for u in pending)})
    try:
        if plan.scheduler or plan.scheduler_file:
            _run_dask(plan, pending, emit)
        elif plan.workers <= 1:
            for task in pending:
                emit("unit", {"task": task, "rows": run_unit(task)})
        else:                # cosim's one process pool (cosim.pool), as `cosim scenario` and sweeps use
            import multiprocessing as mp

            from cosim.pool import Task, WorkerPool

            with WorkerPool(mp.get_context("forkserver"), plan.workers) as pool:
                for t in pending:
                    pool.submit(Task(t, run_unit, (t,)))
                pool.start()
                for task, ok, rows in pool.results():
                    if not ok:       # run_unit records a failing run as a row; this is a crash
                        raise RuntimeError(f"zoo unit {task.key['unit']}: {rows}")
                    emit("unit", {"task": task.key, "rows": rows})
    finally:
        path = write_results(out)
    return path


def _run_dask(plan: BenchPlan, pending: list[dict], emit: Event) -> None:
    """Every pending unit as one Dask task (:func:`run_unit` by reference); rows arrive as units end."""
    from cosim.dask_cluster import connect, submit_all, worker_warnings

    by_name = {t["unit"]: t for t in pending}

    def done(name: str, ok: bool, rows) -> None:
        if not ok:           # run_unit records a failing run as a row; this is a crash
            raise RuntimeError(f"zoo unit {name}: {rows}")
        emit("unit", {"task": by_name[name], "rows": rows})

    with connect(plan.scheduler, plan.scheduler_file, plan.workers) as client:
        workers, warnings = worker_warnings(client)
        emit("cluster", {"address": client.scheduler.address, "workers": workers, "warnings": warnings})
        submit_all(client, run_unit, by_name, done, prefix="cosim-zoo")
