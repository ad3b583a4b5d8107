"""The jobs of `cosim scenario` (:mod:`cosim.commands.scenario`): what each worker runs (a co-simulation
run, or the offline energy stage on a finished run), and the pipeline that queues each run's energy
job as the run finishes, on the one process pool of cosim (:mod:`cosim.pool`, also used by sweeps).
Reuse of runs and of the energy stage: :mod:`cosim.commands.scenario`. Workers import cosim.runner
themselves; this module never imports libsumo.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class Job:
    label: str                    # 'sumo', 'glosa@300m', 'ccc', 'mpc'
    controller: str
    seed: int
    out_dir: Path
    glosa_range_m: float | None = None


# ---- work done in the pool's processes --------------------------------------------------------------
def run_job(sc, job: Job, force: bool) -> dict:
    """One co-simulation run (in a worker process): returns its timing and reuse flag."""
    from cosim.results.metrics import bound_violations
    from cosim.runner import run_once

    t0 = time.perf_counter()
    res = run_once(sc.with_overrides({"seed": job.seed}), job.controller, job.out_dir,
                   glosa_range_m=job.glosa_range_m, reuse=not force)
    return {"kind": "run", "label": job.label, "seed": job.seed, "out_dir": str(res.out_dir), "reused": res.reused,
            "run_wall_s": res.wall_s, "job_s": time.perf_counter() - t0,
            "beats_bound": bound_violations(res.vehicles), "unfinished": res.summary.get("unfinished_vehicles") or 0,
            "removed_tmp": [str(p) for p in res.removed_tmp]}


def run_energy_fn():
    """The offline energy stage (:func:`cosim.energy.stage.run_energy`), or None in a checkout without it."""
    try:
        from cosim.energy.stage import run_energy
    except ImportError:
        return None
    return run_energy


def write_tables_fn():
    """Tables III/IV (:func:`cosim.energy.tables.write_tables`), or None in a checkout without them."""
    try:
        from cosim.energy.tables import write_tables
    except ImportError:
        return None
    return write_tables


ENERGY_STAMP = "cosim-scenario.stamp"


def energy_stamp(run_dir: Path) -> str:
    """What the energy output of ``run_dir`` depends on: the run (its input hash), its [energy]
    settings, and the energy package's code and data files."""
    import hashlib
    import importlib.util

    m = json.loads((Path(run_dir) / "manifest.json").read_text())
    h = hashlib.sha256(m.get("input_hash", "").encode())
    h.update(json.dumps(m["scenario"].get("energy"), sort_keys=True).encode())
    pkg = Path(next(iter(importlib.util.find_spec("cosim.energy").submodule_search_locations)))
    for p in sorted(pkg.glob("*.py")) + sorted((pkg.parent / "data").glob("*.json")):
        h.update(p.name.encode())
        h.update(p.read_bytes())
    return h.hexdigest()[:16]


def energy_job(run_dir: str, force: bool) -> dict:
    """The offline energy stage on one run folder (in a worker process); reused when its stamp (see
    :func:`energy_stamp`) matches."""
    t0 = time.perf_counter()
    folder = Path(run_dir) / "energy"
    stamp = energy_stamp(Path(run_dir))
    reused = (not force and (folder / "energy.csv").is_file() and (folder / "steps.parquet").is_file()
              and (folder / ENERGY_STAMP).is_file() and (folder / ENERGY_STAMP).read_text() == stamp)
    if not reused:
        run_energy_fn()(Path(run_dir))
        (folder / ENERGY_STAMP).write_text(stamp)
    return {"kind": "energy", "out_dir": run_dir, "reused": reused, "job_s": time.perf_counter() - t0}


# ---- the pipeline ------------------------------------------------------------------------------------
def run_all(sc, jobs: list[Job], workers: int, force: bool, energy_labels: set[str], display) -> dict:
    """Run ``jobs`` and then the energy stage of the runs labelled ``energy_labels`` in one process
    pool (:class:`cosim.pool.WorkerPool`, workers forked from this process). ``display(total)`` is a
    context manager yielding ``progress(done, total, text)``, called after each finished job; it is
    entered only after the workers are forked (no thread is running when they fork). A failed job is
    reported and the others go on; Ctrl-C stops every worker (each run removes its temporary folder)."""
    import multiprocessing as mp

    from cosim.pool import Task, WorkerPool

    ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else mp.get_context()
    results, failures = [], []
    total = len(jobs) + sum(1 for j in jobs if j.label in energy_labels)
    t0 = time.perf_counter()
    with WorkerPool(ctx, min(workers, len(jobs) or 1)) as pool:
        for j in jobs:
            pool.submit(Task(j, run_job, (sc, j, force)))
        pool.start()                                                   # forks
        with display(total) as progress:
            done = 0
            for task, ok, res in pool.results():
                item = task.key
                done += 1
                if not ok:
                    name = item.label if isinstance(item, Job) else f"energy {Path(item).name}"
                    failures.append({"what": name, "seed": getattr(item, "seed", None), "error": res})
                    if isinstance(item, Job) and item.label in energy_labels:
                        done += 1          # its energy job will never come
                    progress(done, total, f"FAILED {name}: {res.split(':')[0]}")
                    continue
                res["finished_s"] = time.perf_counter() - t0
                results.append(res)
                if res["kind"] == "run":
                    how = "reused" if res["reused"] else f"{res['run_wall_s']:.1f} s"
                    progress(done, total, f"{res['label']} seed {res['seed']} ({how})")
                    if res["label"] in energy_labels:
                        pool.submit(Task(res["out_dir"], energy_job, (res["out_dir"], force)))
                else:
                    progress(done, total, f"energy {Path(res['out_dir']).name}{' (reused)' if res['reused'] else ''}")
    return {"results": results, "failures": failures, "pool_wall_s": time.perf_counter() - t0}
