"""The IntersectionZoo bench on Dask distributed: 1 worker against every core, the same units, one run
(issue 29 item 5: 2 workers at least 1.8x faster than 1).

Each case runs ``cosim.zoo.bench.run_bench`` with ``scheduler="local"`` (a ``LocalCluster`` of
``workers`` processes, one thread each) into its own folder, in a fresh interpreter, so both pay the
cluster's start-up. The units are Salt Lake City intersection 10's approaches at 1/3 connected under
``sumo`` and ``glosa`` (seed 1) when IntersectionZoo's data is found ($COSIM_ZOO_DIR or
../shared/intersectionzoo), else the synthetic city of ``tests/fixtures/zoo`` (3 intersections, 10
approaches; shorter units, so the start-up weighs more and the speed-up is a lower bound).

Figures: ``wall_s_1`` / ``wall_s_all`` over the whole ``run_bench`` call, ``speedup`` = their ratio,
``unit_s_sum_*`` (the runs' own wall time, summed) and ``workers_all``; the 1-minute load average
before and after, because a speed-up measured while other jobs hold the cores says nothing about the
cluster. ``quick``: on the synthetic city, intersections 2-3 only.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CHILD = r'''
import json, sys, time
from pathlib import Path
from cosim.zoo.bench import BenchPlan, run_bench
if __name__ == "__main__":
    a = json.loads(sys.argv[1])
    plan = BenchPlan(city_dir=Path(a["city"]), out_dir=Path(a["out"]), intersections=tuple(a["ids"]),
                     controllers=("sumo", "glosa"), penetrations=(1 / 3,), seeds=(1,), scheduler="local",
                     workers=a["workers"], resources_dir=Path(a["resources"]) if a["resources"] else None)
    rows, t0 = [], time.perf_counter()
    run_bench(plan, lambda kind, info: rows.extend(info["rows"]) if kind == "unit" else None)
    print(json.dumps({"wall_s": time.perf_counter() - t0, "runs": len(rows),
                      "failed": sum(r["status"] != "done" for r in rows),
                      "unit_s_sum": sum(r["wall_s"] + r["score_s"] for r in rows)}))
'''


def _city(tmp: Path, quick: bool) -> tuple[Path, list[str], Path | None, str]:
    from cosim.zoo.dataset import find_data_root

    root = find_data_root()
    if root is not None and (root / "dataset" / "salt-lake-city" / "10").is_dir():
        return root / "dataset" / "salt-lake-city", ["10"], root / "resources", "salt-lake-city 10"
    sys.path.insert(0, str(ROOT))
    from tests.zoo_nets import build_city

    city = build_city(tmp / "synthetic")
    return city, (["2", "3"] if quick else ["1", "2", "3"]), None, "synthetic city (tests/fixtures/zoo)"


def _one(city: Path, ids: list[str], resources: Path | None, out: Path, workers: int) -> dict:
    arg = json.dumps({"city": str(city), "ids": ids, "out": str(out), "workers": workers,
                      "resources": str(resources) if resources else None})
    res = subprocess.run([sys.executable, "-c", CHILD, arg], capture_output=True, text=True, check=True, cwd=ROOT)
    return json.loads(res.stdout.strip().splitlines()[-1])


def run(quick: bool = False) -> dict:
    n_all = os.cpu_count() or 1
    tmp = Path(tempfile.mkdtemp(prefix="cosim-bench-zoo-dask-"))
    try:
        city, ids, resources, label = _city(tmp, quick)
        load_before = os.getloadavg()[0]
        one = _one(city, ids, resources, tmp / "w1", 1)
        every = _one(city, ids, resources, tmp / "wall", n_all)
        load_after = os.getloadavg()[0]
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return {"units": label, "intersections": ids, "runs": one["runs"], "failed": one["failed"] + every["failed"],
            "workers_all": n_all, "wall_s_1": one["wall_s"], "wall_s_all": every["wall_s"],
            "speedup": one["wall_s"] / every["wall_s"], "unit_s_sum_1": one["unit_s_sum"],
            "unit_s_sum_all": every["unit_s_sum"], "load_1min_before": load_before, "load_1min_after": load_after}
