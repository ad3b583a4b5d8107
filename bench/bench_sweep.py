"""Sweep throughput: points per second with 1 worker and with every core, measured in the same run.

One sweep (the paper's corridor, sumo + glosa@300, 6 green times x 4 seeds = 48 points of ~0.2 s each,
``--keep runs``) runs twice, each time in a fresh interpreter (so both pay the same worker start-up):
once with 1 worker (the reference), once with ``os.cpu_count()`` workers, into separate folders.

Figures:
- ``throughput_pps_1`` / ``throughput_pps_all`` [points/s] over the whole ``run_sweep`` call (plan,
  pool start, runs, results table); ``speedup`` = their ratio (target >= 1.8 on 2 cores);
- ``outside_share_*``: share of the workers' time not spent inside runs, 1 - sum(run wall) /
  (sweep wall x workers), i.e. everything the sweep adds: pool start, scheduling, writing points and the
  table, idle tail (target < 5 %); ``outside_share_after_startup_*`` leaves out the one-off pool start
  (the forkserver importing the simulation stack once, ~0.6 s); ``steady_outside_share_*`` counts only
  scheduling and writing between a worker's first start and last finish; ``startup_s_*`` is the time to the first point's start and
  ``tail_s_*`` the time from the last point's end to the table being written [s];
- ``per_point_overhead_ms_*``: mean worker time per point outside the run itself [ms].
These runs are short on purpose (the worst case for overhead); an mpc point costs 5-10 s. The
1-minute load average before and after is recorded: a speed-up measured while other jobs hold the
cores says nothing about the pool.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SWEEP = f'''base = "{ROOT / 'scenarios' / 'corridor8.toml'}"
controllers = ["sumo", "glosa@300"]
seeds = [1, 2, 3, 4]
[grid]
"signals.green_s" = [10.0, 12.0, 15.0, 18.0, 20.0, 25.0]
'''
CHILD = r'''
import json, sys, time
from cosim.sweep.spec import load_sweep
from cosim.sweep.execute import run_sweep
spec = load_sweep(sys.argv[1])
o = run_sweep(spec, sys.argv[2], workers=int(sys.argv[3]), keep="runs")
rows = [json.load(open(f"{sys.argv[2]}/points/{p.point_id}.json")) for p in spec.points]
print(json.dumps({"elapsed_s": o.elapsed_s, "run_s": o.run_s, "sim_s": o.sim_s, "worker_s": o.worker_s,
                  "done": o.done, "failed": o.failed, "workers": o.workers, "t_end": time.time(),
                  "rows": [{k: r[k] for k in ("pid", "started", "finished", "wall_s", "worker_s")} for r in rows]}))
'''


def _one(path: Path, out: Path, workers: int) -> dict:
    res = subprocess.run([sys.executable, "-c", CHILD, str(path), str(out), str(workers)], capture_output=True,
                         text=True, check=True, cwd=ROOT)
    d = json.loads(res.stdout.strip().splitlines()[-1])
    rows = d.pop("rows")
    n = len(rows)
    t_start = d["t_end"] - d["elapsed_s"]
    spans = {}
    for r in rows:
        lo, hi = spans.get(r["pid"], (r["started"], r["finished"]))
        spans[r["pid"]] = (min(lo, r["started"]), max(hi, r["finished"]))
    busy = sum(hi - lo for lo, hi in spans.values())
    return {"points": n, "done": d["done"], "failed": d["failed"], "workers": d["workers"],
            "elapsed_s": d["elapsed_s"], "sim_s": d["sim_s"],
            "throughput_pps": n / d["elapsed_s"],
            "outside_share": 1.0 - d["sim_s"] / (d["elapsed_s"] * d["workers"]),
            "steady_outside_share": 1.0 - d["sim_s"] / busy,
            "outside_share_after_startup": 1.0 - d["sim_s"] / ((d["t_end"] - min(r["started"] for r in rows))
                                                               * d["workers"]),
            "startup_s": min(r["started"] for r in rows) - t_start,
            "tail_s": d["t_end"] - max(r["finished"] for r in rows),
            "per_point_overhead_ms": 1000.0 * (d["worker_s"] - d["sim_s"]) / n,
            "mean_run_s": d["sim_s"] / n}


def run() -> dict:
    cores = os.cpu_count() or 1
    load_before = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="bench_sweep_") as tmp:
        path = Path(tmp) / "bench.toml"
        path.write_text(SWEEP)
        one = _one(path, Path(tmp) / "w1", 1)
        many = _one(path, Path(tmp) / "wall", cores)
    out = {"cores": cores, "points": one["points"], "mean_run_s_1": one["mean_run_s"],
           "mean_run_s_all": many["mean_run_s"]}
    for key in ("throughput_pps", "elapsed_s", "outside_share", "outside_share_after_startup",
                "steady_outside_share", "startup_s", "tail_s", "per_point_overhead_ms"):
        out[f"{key}_1"] = one[key]
        out[f"{key}_all"] = many[key]
    out["speedup"] = many["throughput_pps"] / one["throughput_pps"]
    out["speedup_target"] = 1.8
    out["speedup_per_core"] = out["speedup"] / cores
    out["outside_share_target"] = 0.05
    out["failed_points"] = one["failed"] + many["failed"]
    # other processes on the machine distort the speed-up: the 1-minute load before and after
    out["loadavg_1min_before"], out["loadavg_1min_after"] = load_before, os.getloadavg()[0]
    return out


if __name__ == "__main__":
    print(json.dumps(run(), indent=2))
