"""The whole corridor8 evaluation (`cosim scenario`, issue 5): every controller x 5 seeds, the energy
stage, tables, figures and report, from a fresh process into an empty folder, split by phase.

Reference (same run): the total wall time of the bare ``sumo`` runs of the evaluation (SUMO's own
driver, no cosim controller), and a bare ``python -c "import cosim.cli"`` start. Figures: the time
split (start-up, run jobs, energy jobs, tables, figures, report), the share of the wall time that went
into the pool's work, the ratio total / bare sumo runs, and a second call that reuses every run.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "corridor8.toml"


def _cosim(args: list[str]) -> tuple[float, subprocess.CompletedProcess]:
    exe = Path(sys.executable).parent / "cosim"
    cmd = [str(exe)] if exe.is_file() else [sys.executable, "-m", "cosim.cli"]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd + args, capture_output=True, text=True, cwd=ROOT, env={**os.environ, "COLUMNS": "100"})
    return time.perf_counter() - t0, proc


def _python_start_s() -> float:
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", "import cosim.cli"], check=True, cwd=ROOT)
    return time.perf_counter() - t0


def run() -> dict:
    workers = os.cpu_count() or 1
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "corridor8"
        wall, proc = _cosim(["scenario", str(SCENARIO), "--out", str(out), "--workers", str(workers)])
        if not (out / "timing.json").is_file():
            raise RuntimeError(f"cosim scenario failed (exit {proc.returncode}): {proc.stderr[-2000:]}")
        t = json.loads((out / "timing.json").read_text())
        reuse_wall, _ = _cosim(["scenario", str(SCENARIO), "--out", str(out), "--workers", str(workers)])
        t_reuse = json.loads((out / "timing.json").read_text())
        n_figs = len(list((out / "figures").glob("*.png")))
        incomplete = "## Incomplete" in (out / "report.md").read_text()
    startup = t.get("startup_s") or 0.0
    inner = {k: t.get(k, 0.0) for k in ("pool_wall_s", "tables_s", "figures_s", "report_s")}
    other = wall - startup - sum(inner.values())
    ref = t["sumo_runs_wall_s"]
    return {
        "total_wall_s": wall,
        "exit_code": proc.returncode,
        "incomplete_stages": incomplete,
        "split_s": {"startup": startup, **{k.removesuffix("_s"): v for k, v in inner.items()},
                    "other (load, tables of runs, exit)": other},
        "pool_work_s": {"run_jobs": t["run_jobs_s"], "energy_jobs": t["energy_jobs_s"], "workers": t["workers"],
                        "meaning": "summed over worker processes; the pool's wall time is pool_wall"},
        "work_share_of_wall": inner["pool_wall_s"] / wall,
        "plotting_share_of_wall": inner["figures_s"] / wall,
        "startup_share_of_wall": startup / wall,
        "runs": t["runs_total"], "figures_png": n_figs,
        "reference": {"bare_sumo_runs_total_s": ref, "python_import_cosim_cli_s": _python_start_s(),
                      "meaning": "wall time of the evaluation's own `sumo` runs (SUMO's driver, no cosim "
                                 "controller), summed"},
        "ratio_total_over_bare_sumo_runs": wall / ref if ref else None,
        "second_call_all_reused": {"wall_s": reuse_wall, "runs_reused": t_reuse["runs_reused"],
                                   "runs_total": t_reuse["runs_total"]},
        "target": "whole evaluation in at most a few minutes; most of it in the pool (runs + energy)",
    }


if __name__ == "__main__":
    print(json.dumps(run(), indent=2))
