"""Run a sweep's points on a local process pool or on a Dask cluster, never losing finished work.

Layout of a sweep's output folder ``OUT``::

    OUT/sweep.json           the expanded sweep (point ids, swept values, controllers, seeds)
    OUT/points/<id>.json     one row per finished point, written atomically when the point finishes
    OUT/runs/<id>/           its run folder (cosim.runner layout), unless keep = "metrics"
    OUT/results.parquet/.csv the tidy table (cosim.sweep.results), rebuilt at the end of every sweep

A point counts as finished when its point file says ``status = "done"``; a restart skips those and
runs the rest (points recorded as failed are tried again). Pending points are dispatched largest first
(vehicles x segment length), so that the longest runs do not end up alone at the tail of the sweep. ``OUT/.lock`` keeps a second sweep from
writing into the same folder at the same time.

Engines:

- **local** (default): ``workers`` processes (default ``os.cpu_count()``) of
  :class:`cosim.pool.WorkerPool` (the pool `cosim scenario` uses too) from a ``forkserver`` context
  whose server has imported the runner once, so each worker starts in milliseconds with libsumo,
  pandas, ... already loaded. Each process runs one simulation at a time (libsumo allows one
  per process). A worker that dies (a crash inside SUMO or a solver) is recorded as a failed point and
  replaced.
- **dask**: the same tasks go to an existing ``dask.distributed`` cluster (``tcp://HOST:PORT`` or a
  scheduler file); Dask does the scheduling. ``scheduler = "local"`` starts a ``LocalCluster`` on
  127.0.0.1 only (one thread per worker process, no dashboard). Point files are written by this process
  as results arrive; run folders are written by the workers, so on a multi-machine cluster ``OUT`` must be
  on a shared filesystem (or use keep = "metrics").
"""

from __future__ import annotations

import fcntl
import math
import os
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from cosim.sweep.results import build_table, read_point, write_json_atomic, write_table
from cosim.sweep.spec import Point, SweepError, SweepSpec

KEEP_CHOICES = ("runs", "metrics")
Event = Callable[[str, dict], None]


@dataclass
class Outcome:
    """What one invocation of :func:`run_sweep` did."""

    total: int
    done: int = 0               # points finished by this invocation
    skipped: int = 0            # points finished earlier (not rerun)
    failed: int = 0             # points that failed in this invocation (recorded with their error)
    elapsed_s: float = 0.0      # wall time of the whole invocation, plan to table [s]
    run_s: float = 0.0          # wall time spent executing points (from the first dispatch to the last result) [s]
    sim_s: float = 0.0          # sum over points run now of the run's own wall time (run_once) [s]
    worker_s: float = 0.0       # sum over points run now of the worker's time per point [s]
    workers: int = 0
    engine: str = "local"
    failures: list[tuple[str, str, str]] = field(default_factory=list)   # (point id, label, error)
    warnings: list[str] = field(default_factory=list)
    table: Path | None = None

    @property
    def overhead_share(self) -> float:
        """Share of the workers' available time not spent inside runs (scheduling, writing, idle) [-]."""
        avail = self.run_s * max(1, min(self.workers, self.done + self.failed))
        return math.nan if avail <= 0 else max(0.0, 1.0 - self.sim_s / avail)


class _Lock:
    """An exclusive ``flock`` on ``OUT/.lock`` (released by the OS if the process dies)."""

    def __init__(self, out_dir: Path):
        self.path = out_dir / ".lock"

    def __enter__(self):
        self.fh = open(self.path, "w")
        try:
            fcntl.flock(self.fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            self.fh.close()
            raise SweepError(f"{self.path.parent}: another sweep is writing into this folder") from None
        return self

    def __exit__(self, *exc):
        fcntl.flock(self.fh, fcntl.LOCK_UN)
        self.fh.close()


def _clean_temporaries(out_dir: Path) -> None:
    for folder in (out_dir / "points", out_dir / "runs"):
        for p in folder.glob(".*.tmp-*"):
            shutil.rmtree(p, ignore_errors=True) if p.is_dir() else p.unlink(missing_ok=True)
    shutil.rmtree(out_dir / ".scratch", ignore_errors=True)


def _warm_table_writer() -> None:
    """Import pandas/pyarrow in a background thread while the workers run (the table needs them at the end)."""
    import importlib
    import threading

    def warm() -> None:
        for mod in ("pandas", "pyarrow.parquet"):
            importlib.import_module(mod)

    threading.Thread(target=warm, name="cosim-sweep-warm", daemon=True).start()


def _describe(spec: SweepSpec) -> dict:
    return {"name": spec.name, "file": str(spec.path), "base": str(spec.base_path), "description": spec.description,
            "fixed": dict(spec.fixed), "swept_keys": list(spec.swept_keys),
            "controllers": [c.label for c in spec.controllers], "seeds": list(spec.seeds),
            "points": [{"point_id": p.point_id, "values": dict(p.values), "controller": p.controller.label,
                        "seed": p.seed} for p in spec.points]}


def _task(p: Point, out_dir: Path, keep: str) -> dict[str, Any]:
    run_dir = out_dir / ("runs" if keep == "runs" else ".scratch") / p.point_id
    return {"point_id": p.point_id, "scenario": p.scenario, "controller": p.controller.name,
            "glosa_range_m": p.controller.glosa_range_m, "run_dir": str(run_dir.resolve()),
            "keep_runs": keep == "runs"}


def _identity(p: Point) -> dict[str, Any]:
    return {"point_id": p.point_id, "index": p.index, "controller": p.controller.label,
            "controller_name": p.controller.name, "glosa_range_m": p.controller.options(p.scenario).get("range_m"),
            "seed": p.seed, "values": dict(p.values), "scenario_digest": p.scenario.digest()}


def _crash_row(error: str) -> dict[str, Any]:
    return {"status": "failed", "error": error, "traceback": "", "wall_s": math.nan, "worker_s": math.nan}


def run_sweep(spec: SweepSpec, out_dir: Path | None = None, workers: int | None = None, keep: str = "runs",
              scheduler: str | None = None, scheduler_file: str | None = None,
              on_event: Event | None = None) -> Outcome:
    """Run every unfinished point of ``spec`` into ``out_dir`` (default ``spec.out_dir``) and write the table.

    ``on_event(kind, info)`` is called with kind ``"plan"`` (total, skipped, pending, workers, engine),
    then ``"point"`` once per finished point (the row written), from this process.
    """
    if keep not in KEEP_CHOICES:
        raise SweepError(f"--keep {keep!r}: allowed {', '.join(KEEP_CHOICES)}")
    if workers is not None and workers < 1:
        raise SweepError(f"--workers {workers}: allowed an integer >= 1")
    emit = on_event or (lambda kind, info: None)
    out_dir = Path(out_dir or spec.out_dir)
    t0 = time.perf_counter()
    if scheduler is None and scheduler_file is None:
        start_forkserver()          # it imports the runner while this process plans the sweep
    (out_dir / "points").mkdir(parents=True, exist_ok=True)
    (out_dir / "runs").mkdir(exist_ok=True)
    with _Lock(out_dir):
        _warm_table_writer()
        _clean_temporaries(out_dir)
        write_json_atomic(out_dir / "sweep.json", _describe(spec))
        by_id = {p.point_id: p for p in spec.points}
        pending = []
        for p in spec.points:
            row = read_point(out_dir / "points" / f"{p.point_id}.json")
            if row is None or row.get("status") != "done":
                pending.append(p)
        out = Outcome(total=len(spec.points), skipped=len(spec.points) - len(pending))
        engine = "local" if scheduler is None and scheduler_file is None else "dask"
        n_local = min(workers or os.cpu_count() or 1, max(1, len(pending)))
        out.engine, out.workers = engine, n_local
        # largest first (vehicles x segment length): long runs do not end up alone at the tail
        pending.sort(key=lambda p: -p.scenario.platoon.vehicles * p.scenario.segment_end_m)
        tasks = [_task(p, out_dir, keep) for p in pending]

        def finish(point_id: str, result: dict) -> None:
            p = by_id[point_id]
            row = {**_identity(p), **result}
            write_json_atomic(out_dir / "points" / f"{point_id}.json", row)
            if row["status"] == "done":
                out.done += 1
            else:
                out.failed += 1
                out.failures.append((point_id, p.controller.label, row["error"]))
            for attr, key in (("sim_s", "wall_s"), ("worker_s", "worker_s")):
                v = row.get(key)
                if isinstance(v, (int, float)) and math.isfinite(v):
                    setattr(out, attr, getattr(out, attr) + v)
            emit("point", row)

        if tasks and engine == "local":
            emit("plan", {"total": out.total, "skipped": out.skipped, "pending": len(tasks), "workers": n_local,
                          "engine": engine})
            t_run = time.perf_counter()
            run_local(tasks, n_local, finish)
            out.run_s = time.perf_counter() - t_run
        elif tasks:
            out.run_s = run_dask(tasks, finish, out, scheduler, scheduler_file, workers, emit)
        else:
            emit("plan", {"total": out.total, "skipped": out.skipped, "pending": 0, "workers": 0, "engine": engine})
        out.table, _ = write_table(build_table(spec, out_dir), out_dir)
    out.elapsed_s = time.perf_counter() - t0
    return out


# ---- local process pool ---------------------------------------------------------------------------

def _context():
    import multiprocessing as mp

    ctx = mp.get_context("forkserver")
    ctx.set_forkserver_preload(["cosim.sweep.worker"])
    return ctx


def start_forkserver() -> None:
    """Start the forkserver now (non-blocking); it preloads the runner once for every worker it forks."""
    from multiprocessing import forkserver

    _context()
    forkserver.ensure_running()


def run_local(tasks: list[dict], workers: int, finish: Callable[[str, dict], None]) -> None:
    """Run ``tasks`` on ``workers`` processes of the forkserver, one task per process at a time
    (:class:`cosim.pool.WorkerPool`, the pool `cosim scenario` uses too); call ``finish`` per task, a
    crashed worker's point with a failed row."""
    from cosim.pool import Task, WorkerPool

    with WorkerPool(_context(), workers) as pool:
        for t in tasks:     # by name: this process never imports the runner (the forkserver has it)
            pool.submit(Task(t["point_id"], "cosim.sweep.worker:run_point", (t,)))
        pool.start()
        for task, ok, row in pool.results():
            finish(task.key, row if ok else _crash_row(f"{row} while running this point"))


# ---- Dask distributed -----------------------------------------------------------------------------

def _dask_run_point(task: dict) -> dict:
    """Dask task: imported by reference, so the client never imports the runner itself."""
    from cosim.sweep.worker import run_point

    return run_point(task)


def run_dask(tasks: list[dict], finish: Callable[[str, dict], None], out: Outcome, scheduler: str | None,
             scheduler_file: str | None, workers: int | None, emit: Event) -> float:
    """Submit ``tasks`` to a Dask cluster (:mod:`cosim.dask_cluster`), write each result as it completes;
    return the run time [s]."""
    from cosim.dask_cluster import ClusterError, connect, submit_all, worker_warnings

    try:
        with connect(scheduler, scheduler_file, workers) as client:
            out.workers, warnings = worker_warnings(client)     # worker processes: one simulation each
            out.warnings.extend(warnings)
            emit("plan", {"total": out.total, "skipped": out.skipped, "pending": len(tasks), "workers": out.workers,
                          "engine": f"dask {client.scheduler.address}"})
            t_run = time.perf_counter()
            submit_all(client, _dask_run_point, {t["point_id"]: t for t in tasks},
                       lambda pid, ok, row: finish(pid, row if ok else _crash_row(row)), prefix="cosim-point")
            return time.perf_counter() - t_run
    except ClusterError as exc:
        raise SweepError(str(exc)) from None
