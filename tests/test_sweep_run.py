"""Sweeps in real SUMO: kill and resume, a Dask LocalCluster against the local pool, failing points."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from cosim.runner import is_complete
from cosim.sweep.execute import run_sweep
from cosim.sweep.plots import sweep_report
from cosim.sweep.results import METRIC_COLUMNS
from cosim.sweep.spec import SweepError, load_sweep

ROOT = Path(__file__).resolve().parents[1]
BASE = ROOT / "scenarios" / "corridor8.toml"
COSIM = str(Path(sys.executable).parent / "cosim")
# A short corridor (3 lights, 4 vehicles): about 0.1 s per run.
SMALL = {"corridor.signal_count": 3, "platoon.vehicles": 4, "sim.duration_s": 400.0}
# Columns that legitimately differ between two executions of the same point (code_hash: the shared
# tree may change between the two runs).
VOLATILE = {"wall_s", "worker_s", "host", "pid", "started", "finished", "reused_run", "code_hash"}


def sweep_file(tmp_path: Path, body: str, name: str = "s.toml") -> Path:
    """``body`` plus a [set] table making the corridor small (keys swept in ``body`` are left out)."""
    fixed = "".join(f'"{k}" = {v}\n' for k, v in SMALL.items() if f'"{k}"' not in body)
    path = tmp_path / name
    path.write_text(f'base = "{BASE}"\n' + body + "[set]\n" + fixed)
    return path


def point_files(out: Path) -> dict[str, tuple[int, bytes]]:
    return {p.stem: (p.stat().st_mtime_ns, p.read_bytes()) for p in (out / "points").glob("*.json")}


def test_killed_sweep_resumes_without_rerunning_finished_points(tmp_path):
    path = sweep_file(tmp_path, '''controllers = ["sumo", "glosa@300"]
seeds = [1, 2, 3]
[grid]
"signals.green_s" = [10.0, 15.0, 20.0, 25.0]
''')
    spec = load_sweep(path)
    total = len(spec.points)
    assert total == 24
    out = tmp_path / "out"
    cmd = [COSIM, "sweep", str(path), "--workers", "2", "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    deadline = time.monotonic() + 60
    while len(list((out / "points").glob("*.json"))) < 4:
        assert proc.poll() is None, proc.stderr.read().decode()
        assert time.monotonic() < deadline
        time.sleep(0.01)
    os.killpg(proc.pid, signal.SIGKILL)        # the CLI, the forkserver and both workers
    proc.wait(timeout=10)
    killed_at = time.time()
    before = point_files(out)
    assert 4 <= len(before) < total, "the sweep finished before it could be killed"
    assert set(before) <= set(spec.point_ids())

    res = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert f"done {total - len(before)}, skipped {len(before)}" in res.stdout
    after = point_files(out)
    assert sorted(after) == sorted(spec.point_ids())                    # every point exactly once
    assert all(after[pid] == before[pid] for pid in before)             # finished ones untouched
    rows = {pid: json.loads(after[pid][1]) for pid in after}
    assert all(r["status"] == "done" for r in rows.values())
    assert all(rows[pid]["started"] > killed_at for pid in set(after) - set(before))
    assert not [p for p in (out / "points").iterdir() if p.name.startswith(".")]
    runs = sorted(p.name for p in (out / "runs").iterdir())
    assert runs == sorted(spec.point_ids())                             # no temporary folders left
    assert all(is_complete(out / "runs" / pid) for pid in runs)
    table = pd.read_csv(out / "results.csv")
    assert len(table) == total and table["point_id"].is_unique
    assert {"signals.green_s", "controller", "seed", "mean_travel_time_s", "lb_travel_time_s"} <= set(table)


def test_dask_local_cluster_matches_local_pool(tmp_path):
    from dask.distributed import LocalCluster

    path = sweep_file(tmp_path, '''controllers = ["sumo", "glosa@500"]
seeds = [1, 2]
[grid]
"platoon.vehicles" = [2, 5]
''')
    spec = load_sweep(path)
    local = run_sweep(spec, tmp_path / "local", workers=2, keep="metrics")
    assert local.done == len(spec.points) == 8 and local.failed == 0
    with LocalCluster(processes=True, n_workers=2, threads_per_worker=1, host="127.0.0.1",
                      dashboard_address=None) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        remote = run_sweep(spec, tmp_path / "dask", keep="metrics", scheduler=cluster.scheduler_address)
    assert remote.engine == "dask" and remote.done == 8 and remote.failed == 0
    a = pd.read_parquet(local.table)
    b = pd.read_parquet(remote.table)
    assert set(a["pid"]).isdisjoint(set(b["pid"]))                       # really ran elsewhere
    keep = [c for c in a.columns if c not in VOLATILE]
    pd.testing.assert_frame_equal(a[keep], b[keep], check_exact=False, rtol=1e-9)
    assert a["mean_travel_time_s"].notna().all() and not list((tmp_path / "dask" / "runs").iterdir())


def test_failing_point_is_recorded_and_the_sweep_goes_on(tmp_path):
    path = sweep_file(tmp_path, '''controllers = ["sumo"]
seeds = [1]
[grid]
"signals.green_s" = [10.0, 15.0, 20.0, 25.0, 30.0, 35.0]
''')
    spec = load_sweep(path)
    out = tmp_path / "out"
    bad = spec.points[-1].point_id
    (out / "runs").mkdir(parents=True)
    (out / "runs" / bad).write_text("a file where the run folder should go")     # the run cannot be written
    killed: list[int] = []

    def crash_a_worker(kind, row):
        # kill the worker that just finished the first point: it already holds its next point
        if kind == "point" and not killed and row["point_id"] != bad:
            killed.append(row["point_id"])
            os.kill(row["pid"], signal.SIGKILL)

    o = run_sweep(spec, out, workers=2, on_event=crash_a_worker)
    assert o.done + o.failed == len(spec.points) == 6 and o.failed == 2
    table = pd.read_parquet(o.table).set_index("point_id")
    assert table.loc[bad, "status"] == "failed"
    assert table.loc[bad, "error"].startswith("ScenarioError") and "is not a folder" in table.loc[bad, "error"]
    died = table[table["error"].str.contains("worker process died")]
    assert len(died) == 1 and died.index[0] != bad
    assert (table.drop(index=[bad, died.index[0]])["status"] == "done").all()

    (out / "runs" / bad).unlink()                                        # fix the cause, start again
    again = run_sweep(spec, out, workers=2)
    assert (again.done, again.skipped, again.failed) == (2, 4, 0)
    assert (pd.read_parquet(again.table)["status"] == "done").all()


def test_report_draws_each_metric_per_controller(tmp_path):
    path = sweep_file(tmp_path, '''controllers = ["sumo", "glosa@300"]
seeds = [1, 2]
[[points]]
"signals.red_s" = 35.0
"signals.green_s" = 10.0
[[points]]
"signals.red_s" = 25.0
"signals.green_s" = 20.0
[report]
x = "signals.green_s"
metrics = ["mean_travel_time_s", "mean_fuel_sumo_g"]
''')
    spec = load_sweep(path)
    with pytest.raises(SweepError, match="no finished points"):
        sweep_report(spec, tmp_path / "out")
    run_sweep(spec, tmp_path / "out", workers=2, keep="metrics")
    files = sweep_report(spec, tmp_path / "out")
    names = sorted(f.name for f in files)
    assert names == ["mean_fuel_sumo_g_vs_green_s.pdf", "mean_fuel_sumo_g_vs_green_s.png",
                     "mean_travel_time_s_vs_green_s.pdf", "mean_travel_time_s_vs_green_s.png"]
    from matplotlib.image import imread

    img = imread(tmp_path / "out" / "report" / "mean_travel_time_s_vs_green_s.png")
    assert img.shape[1] == 1020                                          # 3.4 in at 300 dpi: one column
    assert all(f.stat().st_size > 5000 for f in files)
    assert "mean_travel_time_s" in METRIC_COLUMNS


def test_report_series_splits_only_the_controllers_that_read_the_key(tmp_path):
    # mpc.horizon_steps changes the MPC's runs, never SUMO's own driving: with report.series on it the
    # mpc line splits in two, sumo keeps one (its runs are identical at both values: checked here)
    path = sweep_file(tmp_path, '''controllers = ["sumo", "mpc"]
seeds = [1, 2]
[grid]
"signals.green_s" = [15.0, 20.0]
"mpc.horizon_steps" = [10, 30]
[report]
x = "signals.green_s"
series = "mpc.horizon_steps"
metrics = ["mean_fuel_sumo_g"]
''')
    spec = load_sweep(path)
    assert spec.report_series == "mpc.horizon_steps"
    run_sweep(spec, tmp_path / "out", workers=2, keep="metrics")
    from cosim.sweep.plots import _lines
    from cosim.sweep.results import build_table

    ok = build_table(spec, tmp_path / "out")
    sumo = ok[ok["controller"] == "sumo"].pivot_table(index=["signals.green_s", "seed"], columns="mpc.horizon_steps",
                                                       values="mean_fuel_sumo_g")
    assert (sumo[10] == sumo[30]).all()
    mpc = ok[ok["controller"] == "mpc"].pivot_table(index=["signals.green_s", "seed"], columns="mpc.horizon_steps",
                                                     values="mean_fuel_sumo_g")
    assert (mpc[10] != mpc[30]).any()
    labels = [line[0] for line in _lines(ok, "signals.green_s", "mean_fuel_sumo_g", ["sumo", "mpc"],
                                         "mpc.horizon_steps")]
    assert labels == ["sumo", "mpc, horizon_steps=10", "mpc, horizon_steps=30"]
    files = sweep_report(spec, tmp_path / "out")
    # one figure (the series key is not a facet), its band the 95 % t-interval over the two seeds
    assert sorted(f.name for f in files) == ["mean_fuel_sumo_g_vs_green_s.pdf", "mean_fuel_sumo_g_vs_green_s.png"]
