"""What a worker process does for one point: run it with :func:`cosim.runner.run_once`, return its row.

This module imports the runner (libsumo, pandas, ...) at import time on purpose: a worker process
imports it once and then runs many points, so a point costs only its simulation. The sweep's parent
process never imports this module's heavy dependencies itself.

libsumo allows one simulation per process. The local pool gives each process one point at a time;
on a Dask worker with several threads, :data:`_ONE_SIM` serialises the points of one process.
"""

from __future__ import annotations

import os
import shutil
import socket
import threading
import time
import traceback
from pathlib import Path
from typing import Any

from cosim.runner import code_hash, run_once
from cosim.sweep.results import metrics_from_run

_ONE_SIM = threading.Lock()


def run_point(task: dict[str, Any]) -> dict[str, Any]:
    """Run one point; never raises for a failing run (the row then has status 'failed' and the error).

    ``task``: point_id, scenario (the validated :class:`~cosim.settings.config.Scenario`), controller,
    glosa_range_m (or None), run_dir (its run folder), keep_runs (False: the folder is deleted after its
    metrics are read). Returns the point's worker fields: status, error, traceback, the metrics, wall_s
    (the run, or a failed run up to its failure, [s]), worker_s (everything this function did, [s]),
    host, pid, started/finished (epoch [s]).
    """
    with _ONE_SIM:
        t0 = time.perf_counter()
        started = time.time()
        row: dict[str, Any] = {"status": "done", "error": "", "traceback": ""}
        run_dir = Path(task["run_dir"])
        t_run = time.perf_counter()
        try:
            res = run_once(task["scenario"], task["controller"], run_dir, glosa_range_m=task["glosa_range_m"],
                           reuse=True, keep_sumo_outputs=task["keep_runs"])
            row.update(metrics_from_run(res.summary, res.vehicles, res.timing))
            # a reused run folder (finished before a kill, its point not yet recorded) costs only its reading
            row["wall_s"] = time.perf_counter() - t_run if res.reused else float(res.wall_s)
            row["reused_run"] = bool(res.reused)
        except Exception as exc:  # a failing point is data, not the end of the sweep
            row.update(status="failed", error=_one_line(exc), traceback=traceback.format_exc(limit=20),
                       wall_s=time.perf_counter() - t_run, reused_run=False)
        finally:
            if not task["keep_runs"]:
                shutil.rmtree(run_dir, ignore_errors=True)
        row.update(code_hash=code_hash(), host=socket.gethostname(), pid=os.getpid(), started=started,
                   finished=time.time(), worker_s=time.perf_counter() - t0)
        return row


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__
