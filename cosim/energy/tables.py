"""Tables III and IV of the paper from an ``mpc`` run and a ``ccc`` run (CSV + Markdown).

Table III -- fuel and travel time per vehicle. Systems are (higher level, lower level): the baseline
is ``ccc`` + MPC-EMS (the paper's Table III baseline: the baseline speed planner of Section IV.A with
the benchmark lower level of Section IV.B); the proposed system is ``mpc`` + RL; ``mpc`` + MPC-EMS is
the benchmark of Section IV.B; DP is the optimum and ``rule`` the thermostat. Fuel is the SOC-corrected
fuel of :mod:`cosim.energy.correction` (engine starts included at ``engine_start_g``); engine starts
per km come from energy.csv; travel time comes from each run's vehicles.csv. Savings are
relative to the baseline of the same vehicle. ``table3.csv`` holds every (higher, lower) pair.

The paper's own lower level (``rl_paper``: its state, reward and 10 000-transition schedule) is not a
row of Table III: charged as every other strategy is, it is not a system anyone would run but a
formulation that fails, and its rows read as a broken table (on corridor8 about 470 g against 90-110 g
and 59 engine starts per km against 0.2-0.8). :func:`ablation` shows it where it belongs, in its own
table (``table3_ablation.csv/.md``) that says what it is charged and why it fails, beside this
project's ``rl`` design, the exact (value-iteration) policy of each MDP and the DP. ``table3.csv``
still holds every (higher, lower) pair, ``rl_paper`` included.

Table IV -- computation time per vehicle: the higher level's MPC solve time (sum of ``solve_ms`` of
the mpc run's steps) plus the lower level's ``compute_s``, for the benchmark (mpc + MPC-EMS) and the
proposed system (mpc + RL), measured on this machine.

The paper's numbers (its vehicles 2 and 7, i.e. our v1 and v6) are printed beside ours.
"""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd

from cosim.energy.ablation import ABLATION_ONLY, ablation_table, markdown as ablation_markdown
from cosim.energy.names import LABELS
from cosim.energy.stage import ENERGY_DIR, run_energy


PAPER_III = {"v1": [("Baseline", 137.1, None, 685.9, None), ("RL", 118.8, 13.3, 479.3, 30.1)],
             "v6": [("Baseline", 145.5, None, 707.4, None), ("RL", 126.4, 13.1, 496.5, 29.8)]}
PAPER_IV = {"v1": [("Benchmark", 106.8, None), ("MPC+RL", 43.5, 59.3)],
            "v6": [("Benchmark", 112.7, None), ("MPC+RL", 48.9, 56.6)]}


def _energy(run: Path) -> pd.DataFrame:
    path = run / ENERGY_DIR / "energy.csv"
    return pd.read_csv(path) if path.is_file() else run_energy(run)


def _vehicles(run: Path) -> pd.DataFrame:
    return pd.read_csv(run / "vehicles.csv").set_index("vehicle_id")


def table3(mpc_run: Path, ccc_run: Path) -> pd.DataFrame:
    """Every (higher, lower) pair per vehicle with savings against ccc + MPC-EMS (module doc)."""
    frames = []
    for higher, run in (("ccc", ccc_run), ("mpc", mpc_run)):
        e = _energy(run).copy()
        veh = _vehicles(run)
        e.insert(1, "higher", higher)
        e["travel_time_s"] = e["vehicle_id"].map(veh["travel_time_s"])
        if "travel_time_lb_s" in veh.columns:
            e["travel_time_lb_s"] = e["vehicle_id"].map(veh["travel_time_lb_s"])
        frames.append(e)
    t = pd.concat(frames, ignore_index=True).rename(columns={"strategy": "lower"})
    base = t[(t.higher == "ccc") & (t.lower == "mpc_ems")].set_index("vehicle_id")
    t["fuel_saving_pct"] = 100.0 * (1.0 - t["fuel_corrected_g"] / t["vehicle_id"].map(base["fuel_corrected_g"]))
    t["travel_time_saving_pct"] = 100.0 * (1.0 - t["travel_time_s"] / t["vehicle_id"].map(base["travel_time_s"]))
    cols = ["vehicle_id", "higher", "lower", "fuel_g", "soc_final", "fuel_corrected_g", "fuel_saving_pct",
            "gap_to_dp_pct", "engine_starts", "engine_starts_per_km", "travel_time_s", "travel_time_saving_pct"]
    cols = [c for c in cols if c in t.columns]
    cols += [c for c in ("travel_time_lb_s",) if c in t.columns] + ["compute_s"]
    return t[cols]


def table4(mpc_run: Path) -> pd.DataFrame:
    """Computation time per vehicle of the benchmark and the proposed system (module doc)."""
    steps = pd.read_parquet(mpc_run / "steps.parquet")
    if "solve_ms" in steps.columns:
        higher = steps.groupby("vehicle_id")["solve_ms"].sum(min_count=1).fillna(0.0) / 1000.0
    else:
        higher = pd.Series(dtype=float)
    e = _energy(mpc_run).set_index(["vehicle_id", "strategy"])["compute_s"]
    rows = []
    for vid in e.index.get_level_values(0).unique():
        h = float(higher.get(vid, 0.0))
        bench = h + float(e[(vid, "mpc_ems")])
        for system, lower in (("Benchmark: mpc + MPC-EMS", "mpc_ems"), ("mpc + RL", "rl")):
            low = float(e[(vid, lower)])
            rows.append({"vehicle_id": vid, "system": system, "higher_level_s": h, "lower_level_s": low,
                         "total_s": h + low, "saving_pct": 100.0 * (1.0 - (h + low) / bench) if bench > 0 else 0.0})
    return pd.DataFrame(rows)


def ablation(mpc_run: Path) -> pd.DataFrame:
    """The paper's lower level against the rl design and the DP on the mpc run (:mod:`cosim.energy.ablation`)."""
    return ablation_table(_energy(mpc_run), mpc_run)


def _md_ablation(ab: pd.DataFrame, mpc_run: Path) -> str:
    path = Path(mpc_run) / ENERGY_DIR / "summary.json"
    start_g = json.loads(path.read_text()).get("engine", {}).get("start_g") if path.is_file() else None
    return ablation_markdown(ab, start_g)


def _fmt(x, nd: int = 1) -> str:
    return "—" if x is None or pd.isna(x) else f"{x:.{nd}f}"


def _md_table3(t: pd.DataFrame) -> str:
    systems = [("ccc", "mpc_ems", f"Baseline: ccc + {LABELS['mpc_ems']}"),
               ("mpc", "rl", f"mpc + {LABELS['rl']} (proposed)"),
               ("mpc", "mpc_ems", f"mpc + {LABELS['mpc_ems']} (benchmark)"),
               ("mpc", "dp", f"mpc + {LABELS['dp']} (optimum)"), ("mpc", "rule", f"mpc + {LABELS['rule']}")]
    t = t[~t["lower"].isin(ABLATION_ONLY)]        # the paper's formulation: its own table (ablation)
    out = ["# Table III: fuel consumption (SOC-corrected) and travel time", "",
           "| Vehicle | System | Fuel (g) | Saving (%) | Final SOC | Engine starts/km | Travel time (s) | Saving (%) |",
           "|---|---|---|---|---|---|---|---|"]
    for vid in t["vehicle_id"].unique():
        first = True
        for higher, lower, label in systems:
            r = t[(t.vehicle_id == vid) & (t.higher == higher) & (t.lower == lower)]
            if r.empty:
                continue
            r = r.iloc[0]
            base = higher == "ccc" and lower == "mpc_ems"
            out.append(f"| {vid if first else ''} | {label} | {_fmt(r.fuel_corrected_g)} | "
                       f"{'—' if base else _fmt(r.fuel_saving_pct)} | {r.soc_final:.3f} | "
                       f"{_fmt(r.get('engine_starts_per_km'), 2)} | {_fmt(r.travel_time_s)} | "
                       f"{'—' if base else _fmt(r.travel_time_saving_pct)} |")
            first = False
        for name, fuel, fs, tt, ts in PAPER_III.get(vid, []):
            out.append(f"| | *paper (its vehicle {int(vid[1:]) + 1}): {name}* | *{fuel}* | *{_fmt(fs)}* | | | *{tt}* | "
                       f"*{_fmt(ts)}* |")
    if "engine_starts_per_km" not in t.columns:
        t = t.assign(engine_starts_per_km=float("nan"))
    mean = t.groupby(["higher", "lower"])[["fuel_g", "soc_final", "fuel_corrected_g", "gap_to_dp_pct",
                                            "engine_starts_per_km", "travel_time_s", "compute_s"]].mean().reset_index()
    out += ["", "Platoon means per (higher level, lower level); gap = corrected fuel above the DP optimum of the "
            f"same run. The paper's own lower level ({LABELS['rl_paper']}) is in the ablation table below, not "
            "here.", "",
            "| Higher | Lower | Raw fuel (g) | Final SOC | Corrected fuel (g) | Gap to DP (%) | Engine starts/km | "
            "Travel time (s) | Lower-level compute (s) |", "|---|---|---|---|---|---|---|---|---|"]
    for r in mean.itertuples():
        out.append(f"| {r.higher} | {LABELS.get(r.lower, r.lower)} | {r.fuel_g:.1f} | {r.soc_final:.3f} | "
                   f"{r.fuel_corrected_g:.1f} | {r.gap_to_dp_pct:.2f} | {_fmt(r.engine_starts_per_km, 2)} | "
                   f"{r.travel_time_s:.1f} | {r.compute_s:.3f} |")
    return "\n".join(out) + "\n"


def _md_table4(t: pd.DataFrame) -> str:
    out = ["# Table IV: computation time per vehicle", "",
           "| Vehicle | System | Higher level (s) | Lower level (s) | Total (s) | Saving (%) |",
           "|---|---|---|---|---|---|"]
    for vid in t["vehicle_id"].unique():
        first = True
        for r in t[t.vehicle_id == vid].itertuples():
            bench = r.system.startswith("Benchmark")
            out.append(f"| {vid if first else ''} | {r.system} | {r.higher_level_s:.2f} | {r.lower_level_s:.3f} | "
                       f"{r.total_s:.2f} | {'—' if bench else _fmt(r.saving_pct)} |")
            first = False
        for name, tot, sv in PAPER_IV.get(vid, []):
            out.append(f"| | *paper (its vehicle {int(vid[1:]) + 1}): {name}* | | | *{tot}* | *{_fmt(sv)}* |")
    out += ["", "Measured on this machine; the paper used a 2.7 GHz CPU with 3.8 GB RAM and MATLAB's fmincon / MDP "
            "toolbox."]
    return "\n".join(out) + "\n"


def write_tables(mpc_run: Path, ccc_run: Path, out_dir: Path) -> dict[str, Path]:
    """Write table3.csv/.md, table3_ablation.csv/.md (the paper's lower level, :func:`ablation`) and
    table4.csv/.md into ``out_dir`` (runs the energy stage where missing)."""
    mpc_run, ccc_run, out_dir = Path(mpc_run), Path(ccc_run), Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    t3, t4, ab = table3(mpc_run, ccc_run), table4(mpc_run), ablation(mpc_run)
    paths = {"table3_csv": out_dir / "table3.csv", "table3_md": out_dir / "table3.md",
             "ablation_csv": out_dir / "table3_ablation.csv", "ablation_md": out_dir / "table3_ablation.md",
             "table4_csv": out_dir / "table4.csv", "table4_md": out_dir / "table4.md"}
    t3.to_csv(paths["table3_csv"], index=False)
    ab.to_csv(paths["ablation_csv"], index=False)
    t4.to_csv(paths["table4_csv"], index=False)
    paths["table3_md"].write_text(_md_table3(t3))
    paths["ablation_md"].write_text(_md_ablation(ab, mpc_run))
    paths["table4_md"].write_text(_md_table4(t4))
    return paths
