"""What makes the slow solves of a run slow (issue 29 item 2), read from its step log.

``python -m bench.solve_tail RUN_DIR [RUN_DIR ...]`` prints, per run folder, the percentiles over all
solves and a table of causes for the solves above the run's 95th percentile (``--json`` for the
machine-readable form). Every solve (a step-log row with a finite ``solve_ms``) gets the first cause
that applies, in this order:

1. ``run_first_step``: the first step with solves in the run (the batch solver's C library is loaded or
   compiled, CasADi's functions are built);
2. ``vehicle_first_solve``: a vehicle's first solve (no warm start: a cold start);
3. ``batch_miss_fatrop``: the batched solve did not converge and the per-vehicle fatrop path re-solved
   it (its status reads ``batch ... -> ...``); its time is the batch's share plus fatrop's;
4. ``fallback``: no usable solution (failed, or an unsafe first move), the braking fallback commanded;
5. ``stalled``: wall time per iteration (``solve_ms / (iterations + 1)``) above :data:`STALL_FACTOR`
   times the run's median: the work was ordinary, the wall clock was not (the process waited for a core
   on a loaded machine: measured with CPU time beside wall time, docs/planner_cost.md);
6. ``new_leader``: the leader changed since the vehicle's previous step (a lane change, a cut-in, a
   merge);
7. ``new_light``: the next light changed since the previous step (a line was crossed);
8. ``high_iterations``: more interior-point iterations than the run's 95th percentile of iterations;
9. ``other``.

Below the table, the run's batch misses and fallbacks as issue 29 item 2 read them (:func:`miss_report`):
how many stood (v < 0.1 m/s), had a leader and at what median gap, were within 30 m of the stop line
or saw red, followed a miss of the same vehicle on the previous step (episodes), and how many
vehicles had one; before the start relief (cosim.planner.mpc_problem.relieve_start) these were the
standing vehicles of a queue.

In the batch backend a vehicle's ``solve_ms`` is its share of its batch's wall time, in proportion to
its iterations + 1 (:mod:`cosim.planner.mpc_fleet`), so a big batch raises every member's time; the
table therefore also gives, per cause, the median batch size of the step (connected vehicles solved
at that time).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd

CAUSES = ("run_first_step", "vehicle_first_solve", "batch_miss_fatrop", "fallback", "stalled", "new_leader",
          "new_light", "high_iterations", "other")
STALL_FACTOR = 10.0
COLUMNS = ["time_s", "vehicle_id", "solve_ms", "solve_status", "solve_iterations", "fallback", "leader_id", "tls_id"]
MISS_COLUMNS = ["speed_mps", "gap_m", "signal_distance_m", "signal_state"]
STANDING_MPS = 0.1       # a solve of a vehicle slower than this is a standing start [m/s]
NEAR_LINE_M = 30.0       # "near the stop line" [m]


def classify(steps: pd.DataFrame) -> pd.DataFrame:
    """The solves of a step log (rows with a finite ``solve_ms``), in time order, with a ``cause``
    column (see the module doc) and ``batch_size`` (solves at that time)."""
    df = steps.loc[np.isfinite(steps["solve_ms"].to_numpy(dtype=float)), COLUMNS].copy()
    df = df.sort_values(["time_s"], kind="stable").reset_index(drop=True)
    df["batch_size"] = df.groupby("time_s")["time_s"].transform("size")
    g = df.groupby("vehicle_id", sort=False)
    first = g.cumcount() == 0
    prev_leader = g["leader_id"].shift()
    prev_tls = g["tls_id"].shift()
    status = df["solve_status"].astype(str)
    it95 = float(np.percentile(df["solve_iterations"], 95)) if len(df) else 0.0
    fb = df["fallback"].fillna("").astype(str) != ""
    per_it = df["solve_ms"] / (df["solve_iterations"] + 1)
    stalled = per_it > STALL_FACTOR * float(per_it.median()) if len(df) else per_it > 0
    conds = [
        df["time_s"] == df["time_s"].min(),
        first,
        status.str.startswith("batch ") & status.str.contains("->", regex=False),
        fb,
        stalled,
        ~first & (df["leader_id"].fillna("").astype(str) != prev_leader.fillna("").astype(str)),
        ~first & (df["tls_id"].fillna("").astype(str) != prev_tls.fillna("").astype(str)),
        df["solve_iterations"] > it95,
    ]
    df["cause"] = np.select(conds, CAUSES[:-1], default="other")
    return df


def tail_report(steps: pd.DataFrame, q: float = 95.0) -> dict:
    """Percentiles over all solves and, per cause, the solves above the ``q``-th percentile: their count,
    their share of the slow solves' time, median and max ms, median batch size, and the cause's count
    among all solves."""
    df = classify(steps)
    if df.empty:
        return {"solves": 0}
    ms = df["solve_ms"].to_numpy(dtype=float)
    p50, p95, p99 = (float(v) for v in np.percentile(ms, [50, 95, 99]))
    cut = float(np.percentile(ms, q))
    slow = df[df["solve_ms"] > cut]
    total_slow_ms = float(slow["solve_ms"].sum())
    causes = {}
    for c in CAUSES:
        s = slow[slow["cause"] == c]
        causes[c] = {"slow": int(len(s)), "all": int((df["cause"] == c).sum()),
                     "slow_time_share": float(s["solve_ms"].sum() / total_slow_ms) if total_slow_ms else 0.0,
                     "median_ms": float(s["solve_ms"].median()) if len(s) else None,
                     "max_ms": float(s["solve_ms"].max()) if len(s) else None,
                     "median_iterations": float(s["solve_iterations"].median()) if len(s) else None,
                     "median_batch": float(s["batch_size"].median()) if len(s) else None}
    statuses = slow["solve_status"].astype(str).str.replace(r"\d+(\.\d+)?", "#", regex=True).value_counts()
    return {"solves": int(len(df)), "solve_ms_p50": p50, "solve_ms_p95": p95, "solve_ms_p99": p99,
            "slow_threshold_ms": cut, "slow_solves": int(len(slow)), "slow_time_ms": total_slow_ms,
            "all_time_ms": float(ms.sum()), "iterations_p50": float(np.percentile(df["solve_iterations"], 50)),
            "iterations_p95": float(np.percentile(df["solve_iterations"], 95)),
            "median_batch_all": float(df["batch_size"].median()),
            "median_batch_slow": float(slow["batch_size"].median()) if len(slow) else None,
            "causes": causes, "slow_statuses": {k: int(v) for k, v in statuses.head(8).items()}}


def miss_report(steps: pd.DataFrame, step_s: float = 0.5) -> dict:
    """The batch misses (the batch did not converge, fatrop re-solved) and the fallbacks of a step log
    (``COLUMNS`` + ``MISS_COLUMNS``): counts, the share standing (< :data:`STANDING_MPS`), with a
    leader, near the line (< :data:`NEAR_LINE_M`), seeing red; the median gap [m]; misses that follow
    a miss of the same vehicle ``step_s`` earlier; vehicles with a miss; the misses fatrop failed too."""
    df = steps.loc[np.isfinite(steps["solve_ms"].to_numpy(dtype=float))]
    status = df["solve_status"].astype(str)
    miss = status.str.startswith("batch ") & status.str.contains("->", regex=False)
    fb = df["fallback"].fillna("").astype(str) != ""
    m = df[miss]
    keys = set(zip(m["vehicle_id"], np.round(m["time_s"].to_numpy(dtype=float) / step_s).astype(int)))
    follow = sum((v, k - 1) in keys for v, k in keys)

    def share(mask) -> float | None:
        return float(np.mean(mask)) if len(m) else None

    gap = m["gap_m"].to_numpy(dtype=float)
    return {"solves": int(len(df)), "batch_misses": int(miss.sum()), "fallbacks": int(fb.sum()),
            "misses_fatrop_failed": int((miss & fb).sum()),
            "standing_share": share(m["speed_mps"].to_numpy(dtype=float) < STANDING_MPS),
            "standing_share_all": float(np.mean(df["speed_mps"].to_numpy(dtype=float) < STANDING_MPS)) if len(df) else None,
            "leader_share": share(np.isfinite(gap)),
            "median_gap_m": float(np.nanmedian(gap)) if np.isfinite(gap).any() else None,
            "near_line_share": share(m["signal_distance_m"].to_numpy(dtype=float) < NEAR_LINE_M),
            "red_share": share(m["signal_state"].astype(str).str.lower().str.startswith("r")),
            "follow_previous_miss": int(follow), "vehicles_with_miss": int(m["vehicle_id"].nunique())}


def _misses(r: dict) -> str:
    if not r["batch_misses"]:
        return f"batch misses 0, fallbacks {r['fallbacks']}"
    gap = f"{r['median_gap_m']:.2f} m" if r["median_gap_m"] is not None else "-"
    return (f"batch misses {r['batch_misses']} ({r['batch_misses'] / r['solves']:.1%} of the solves; fatrop failed too "
            f"in {r['misses_fatrop_failed']}), fallbacks {r['fallbacks']}; of the misses {r['standing_share']:.0%} "
            f"standing (all solves {r['standing_share_all']:.0%}), {r['leader_share']:.0%} with a leader at a median gap "
            f"of {gap}, {r['near_line_share']:.0%} within {NEAR_LINE_M:.0f} m of the line, {r['red_share']:.0%} at red; "
            f"{r['follow_previous_miss']} follow a miss of the same vehicle; {r['vehicles_with_miss']} vehicles")


def _table(name: str, r: dict) -> str:
    if not r.get("solves"):
        return f"{name}: no solves"
    lines = [f"{name}: {r['solves']} solves, p50 {r['solve_ms_p50']:.3f} / p95 {r['solve_ms_p95']:.3f} / "
             f"p99 {r['solve_ms_p99']:.3f} ms; {r['slow_solves']} above p95 hold "
             f"{r['slow_time_ms'] / r['all_time_ms']:.0%} of the solve time",
             f"{'cause':<20} {'slow':>6} {'all':>7} {'time':>6} {'med ms':>8} {'max ms':>8} {'it':>5} {'batch':>6}"]
    for c, v in r["causes"].items():
        if v["slow"] or v["all"]:
            med = f"{v['median_ms']:.2f}" if v["median_ms"] is not None else "-"
            mx = f"{v['max_ms']:.1f}" if v["max_ms"] is not None else "-"
            it = f"{v['median_iterations']:.0f}" if v["median_iterations"] is not None else "-"
            b = f"{v['median_batch']:.0f}" if v["median_batch"] is not None else "-"
            lines.append(f"{c:<20} {v['slow']:>6} {v['all']:>7} {v['slow_time_share']:>6.0%} {med:>8} {mx:>8} "
                         f"{it:>5} {b:>6}")
    lines.append(f"slow statuses: {r['slow_statuses']}")
    return "\n".join(lines)


def _step_s(steps: pd.DataFrame) -> float:
    """The run's step [s]: the smallest positive difference of its times (0.5 if it has one time)."""
    d = np.diff(np.unique(steps["time_s"].to_numpy(dtype=float)))
    return float(d[d > 0].min()) if (d > 0).any() else 0.5


def main(argv: list[str]) -> int:
    as_json = "--json" in argv
    out = {}
    for d in (a for a in argv if a != "--json"):
        steps = pd.read_parquet(Path(d) / "steps.parquet", columns=COLUMNS + MISS_COLUMNS)
        out[d] = tail_report(steps)
        out[d]["misses"] = miss_report(steps, _step_s(steps))
    if as_json:
        print(json.dumps(out, indent=2))
    else:
        print("\n\n".join(_table(k, v) + "\n" + _misses(v["misses"]) for k, v in out.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
