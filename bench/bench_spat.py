"""Forecast accuracy of the statistical SPaT forecast on actuated lights (issue 12's acceptance).

``scenarios/corridor_actuated.toml`` (10 actuated lights, corridor green 5-40 s, cross streets) at
300 / 600 / 900 veh/h, seeds 1-5, ``spat.forecast = "statistical"``. Each run is SUMO's own driving
(controller ``sumo``): SUMO steps, the roadside units forecast every step, nothing is commanded, so
the rows are those of ``spat.parquet`` of ``cosim run ... -c sumo`` (checked identical on seed 1; the
forecast is logged whatever the controller, and only the planners read it).

Protocol (no run ever learns from its own future):

1. **from scratch**: each seed runs with an empty model and learns online within the run (a forecast
   uses only the phases of its light that ended before it); its learned model is kept;
2. **with a model of other seeds**: seed s runs again starting from the merged models of the four
   other seeds at the same flow (:func:`cosim.sim.spat_learn.merge_models`; those models were learned
   from scratch on their own seed only, never on seed s), and keeps learning online.

Figures per flow and mode: the mean absolute error of ``likely_end_s`` and of ``getNextSwitch``
(J2735 minEndTime) against the real switch, by horizon bin (0-10, 10-30, 30-60 s; rows pooled over
the seeds), and over switches 10 s or more away per seed and its mean over seeds (the acceptance
figure: target <= 2.3 s at 600 veh/h for both modes), and for the statistical forecast the share of
forecasts within 2 s by their confidence (a meaningful confidence: more of them within 2 s when high). ``COSIM_BENCH_QUICK=1``: 600 veh/h, seeds 1-3,
10 minutes of demand (a smoke test); ``COSIM_BENCH_JOBS=N`` runs N seeds at a time (default 1).
``python -m bench.bench_spat`` prints the table.
"""

from __future__ import annotations

import math
import os
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "corridor_actuated.toml"
FLOWS_VPH = (300.0, 600.0, 900.0)
SEEDS = (1, 2, 3, 4, 5)
FAR_S = 10.0                   # the acceptance counts switches this far away or more [s]
TARGET_S = 2.3                 # at 600 veh/h [s]
BINS = ("0-10", "10-30", "30-60")
CONFIDENCE_BINS = ((0.0, 0.5), (0.5, 0.8), (0.8, 1.01))


def _overrides(flow_vph: float, seed: int, quick: bool) -> dict:
    over = {"seed": seed, "demand.flow_vph": flow_vph, "spat.forecast": "statistical"}
    if quick:
        over.update({"demand.duration_s": 600.0, "sim.duration_s": 800.0})
    return over


def forecast_run(flow_vph: float, seed: int, quick: bool, model: dict | None, folder: Path):
    """One actuated run under SUMO's own driving: (spat rows DataFrame, learned model, wall [s])."""
    from cosim.settings.config import load_scenario
    from cosim.sim.plant import SumoPlant
    from cosim.sim.spat import SPAT_COLUMNS, SpatProvider
    from cosim.sim.v2x import WINDOW_HORIZON_S
    from cosim.sim.v2x_info import spat_risk
    from cosim.sim.sumo_inputs import build

    t0 = time.perf_counter()
    sc = load_scenario(SCENARIO, _overrides(flow_vph, seed, quick))
    files, _init = build(sc, folder)
    with SumoPlant(files, sc.sim.step_s, folder, write_outputs=False) as plant:
        plant.step()
        prov = SpatProvider(plant, "statistical", spat_risk(sc), sc.spat.radar_range_m, sc.sim.step_s,
                            WINDOW_HORIZON_S, model)
        while plant.expected_vehicles() > 0 and plant.time_s <= sc.sim.duration_s + 1e-9:
            prov.snapshot(plant.time_s)
            plant.step()
    return pd.DataFrame(prov.rows, columns=list(SPAT_COLUMNS)), prov.model(), time.perf_counter() - t0


def _job(args):
    flow, seed, quick, model, folder = args
    df, mdl, wall = forecast_run(flow, seed, quick, model, Path(folder))
    cols = ["time_s", "likely_end_s", "next_switch_s", "actual_end_s", "confidence"]
    return flow, seed, df[cols], mdl, wall


def _errors(df: pd.DataFrame) -> pd.DataFrame:
    df = df[np.isfinite(df["actual_end_s"])]
    return pd.DataFrame({"h_s": df["actual_end_s"] - df["time_s"],
                         "likely": (df["likely_end_s"] - df["actual_end_s"]).abs(),
                         "next_switch": (df["next_switch_s"] - df["actual_end_s"]).abs(),
                         "confidence": df["confidence"]})


def _table(errs: dict[int, pd.DataFrame], col: str) -> dict:
    """MAE of one column by horizon bin (rows pooled over seeds), and >= FAR_S per seed + its mean."""
    allr = pd.concat(errs.values())
    out = {}
    for name, (lo, hi) in zip(BINS, ((0.0, 10.0), (10.0, 30.0), (30.0, 60.0))):
        sel = allr[(allr["h_s"] >= lo) & (allr["h_s"] < hi)]
        out[f"mae_{name}_s"] = float(sel[col].mean()) if len(sel) else math.nan
        out[f"rows_{name}"] = int(len(sel))
    per_seed = {s: float(e.loc[e["h_s"] >= FAR_S, col].mean()) for s, e in errs.items()}
    out["mae_far_by_seed_s"] = per_seed
    out["mae_far_mean_over_seeds_s"] = float(np.mean(list(per_seed.values())))
    if col == "likely":           # is the confidence meaningful: share within 2 s by confidence
        cal = {}
        for lo, hi in CONFIDENCE_BINS:
            sel = allr[(allr["confidence"] >= lo) & (allr["confidence"] < hi)]
            cal[f"{lo:.1f}-{min(hi, 1.0):.1f}"] = {"rows": int(len(sel)),
                                                   "within_2s": float((sel[col] <= 2.0).mean()) if len(sel) else None}
        none = allr[allr["confidence"].isna()]
        cal["none_yet"] = {"rows": int(len(none)), "within_2s": float((none[col] <= 2.0).mean()) if len(none) else None}
        out["within_2s_by_confidence"] = cal
    return out


def measure(flows=FLOWS_VPH, seeds=SEEDS, quick: bool = False, jobs: int = 1) -> dict:
    from cosim.sim.spat_learn import merge_models

    out: dict = {}
    with tempfile.TemporaryDirectory() as d, ProcessPoolExecutor(max(jobs, 1)) as pool:
        tmp = Path(d)
        first = list(pool.map(_job, [(f, s, quick, None, tmp / f"{int(f)}-{s}-a") for f in flows for s in seeds]))
        models = {(f, s): m for f, s, _df, m, _w in first}
        second = list(pool.map(_job, [
            (f, s, quick, merge_models(models[(f, o)] for o in seeds if o != s), tmp / f"{int(f)}-{s}-b")
            for f in flows for s in seeds]))
    for f in flows:
        scratch = {s: _errors(df) for ff, s, df, _m, _w in first if ff == f}
        prior = {s: _errors(df) for ff, s, df, _m, _w in second if ff == f}
        out[f"{int(f)}vph"] = {"statistical_from_scratch": _table(scratch, "likely"),
                               "statistical_model_of_other_seeds": _table(prior, "likely"),
                               "get_next_switch": _table(scratch, "next_switch")}
    out["run_wall_s"] = float(sum(w for *_x, w in first + second))
    return out


def run() -> dict:
    quick = os.environ.get("COSIM_BENCH_QUICK") == "1"
    jobs = int(os.environ.get("COSIM_BENCH_JOBS", "1"))
    flows, seeds = ((600.0,), (1, 2, 3)) if quick else (FLOWS_VPH, SEEDS)
    figures = measure(flows, seeds, quick, jobs)
    key = "600vph"
    if key in figures:
        far = {m: figures[key][m]["mae_far_mean_over_seeds_s"]
               for m in ("statistical_from_scratch", "statistical_model_of_other_seeds")}
        figures["target_600vph_far_s"] = TARGET_S
        figures["target_met"] = bool(all(v <= TARGET_S for v in far.values()))
    figures.update({"quick": quick, "seeds": list(seeds),
                    "meaning": "MAE [s] of the forecast end of a running actuated green against the real "
                               "switch, by time to the switch; 'far' = switches >= 10 s away; the model of "
                               "other seeds never saw the evaluated seed"})
    return figures


def markdown(figures: dict) -> str:
    """The MAE table (one line per flow and forecast)."""
    lines = ["| flow | forecast | 0-10 s | 10-30 s | 30-60 s | >= 10 s, mean over seeds | per seed |",
             "|---|---|---|---|---|---|---|"]
    for key, res in figures.items():
        if not key.endswith("vph"):
            continue
        for mode, t in res.items():
            per = " / ".join(f"{v:.2f}" for v in t["mae_far_by_seed_s"].values())
            lines.append(f"| {key} | {mode} | {t['mae_0-10_s']:.2f} | {t['mae_10-30_s']:.2f} | "
                         f"{t['mae_30-60_s']:.2f} | {t['mae_far_mean_over_seeds_s']:.2f} | {per} |")
    return "\n".join(lines)


if __name__ == "__main__":
    import json

    figs = run()
    print(markdown(figs))
    if "-v" in sys.argv[1:]:
        print(json.dumps(figs, indent=1))
