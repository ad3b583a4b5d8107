"""Per-class tables of mixed-traffic runs, over seeds with 95 % confidence intervals (issue 11).

``summary.json`` carries ``classes`` (``connected``, ``human_behind_connected``, ``human``) and
``network`` figures of one run (:mod:`cosim.results.classes`). Here they are gathered over run folders and
aggregated per (controller, class) as mean and the half-width of its 95 % t-interval over the runs
(seeds); tables print ``mean ± half-width``. Run folders are read paired (:func:`read_class_rows`,
:mod:`cosim.results.pairing`): every run of a scenario and seed on the same finished vehicles.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pandas as pd

from cosim.results.classes import mean_ci95
from cosim.results.columns import CLASS_FIGURES

# (summary.json class figure, heading, format): headings and formats from the table of output columns
METRICS = tuple((c.name, c.label, c.fmt) for c in CLASS_FIGURES.columns
                if c.name not in ("vehicles", "completed_vehicles", "throughput_last_light_vph"))
GROUPS = ("connected", "human_behind_connected", "human", "network")
SAFETY = ("red_light_violations", "collisions")          # summed, over every vehicle of a run


def controller_label(summ: dict) -> str:
    opts = summ.get("controller_options") or {}
    return summ["controller"] + (f"@{opts['range_m']:g}m" if "range_m" in opts else "")


def class_rows(summaries: list[dict]) -> pd.DataFrame:
    """One row per run and class (``network`` included): controller label, seed, class, METRICS."""
    rows = []
    for s in summaries:
        groups = dict(s.get("classes", {}))
        if isinstance(s.get("network"), dict):
            groups["network"] = s["network"]
        for cls, fig in groups.items():
            row = {"controller": controller_label(s), "seed": s.get("seed"), "class": cls,
                   "vehicles": fig.get("vehicles")}
            for key, _, _ in METRICS:
                v = fig.get(key)
                row[key] = math.nan if v is None else float(v)
            rows.append(row)
    return pd.DataFrame(rows)


def read_class_rows(dirs: list[Path]) -> pd.DataFrame:
    """:func:`class_rows` of run folders, paired (:mod:`cosim.results.pairing`): each run's figures per class
    over the vehicles that finished, with that class, in every run of its scenario and seed (a run
    without a partner keeps its ``summary.json`` figures), and ``left_out_vehicles`` per row (finished
    in this run, not paired)."""
    from cosim.results.classes import class_summary
    from cosim.results.pairing import pair_runs, paired_vehicles, read_vehicles

    pairs = pair_runs(dirs)
    frames = []
    for d in dirs:
        summ = json.loads((Path(d) / "summary.json").read_text())
        pair = pairs[Path(d)]
        veh = read_vehicles(d)
        if pair.group_runs > 1:
            same = paired_vehicles(veh, pair).copy()
            if "class" in same:          # a vehicle of another class in another run counts in no class
                of = {v: c for c, ids in pair.class_ids.items() for v in ids}
                same["class"] = same["vehicle_id"].map(of).fillna("")
            own = class_rows([summ]).set_index("class")
            paired = class_rows([{**summ, **class_summary(same)}]).set_index("class")
            # every class of the run keeps its row (0 paired vehicles: no figures, but still counted)
            rows = paired.reindex(own.index).reset_index()
            rows[["controller", "seed"]] = own[["controller", "seed"]].to_numpy()
            rows["vehicles"] = rows["vehicles"].fillna(0).astype(int)
            for key in SAFETY:         # safety counts stay over all of the run's vehicles: none is hidden
                rows[key] = rows["class"].map(own[key]).fillna(0.0)
        else:
            rows = class_rows([summ])
        done = veh[veh["vehicle_id"].isin(pair.finished)]
        left = []
        for cls in rows["class"] if not rows.empty else []:
            here = len(done) if cls == "network" else int((done["class"] == cls).sum()) if "class" in done else 0
            kept = len(pair.ids) if cls == "network" else len(pair.class_ids.get(cls, ()))
            left.append(here - kept if pair.group_runs > 1 else 0)
        frames.append(rows.assign(left_out_vehicles=left))
    return pd.concat(frames, ignore_index=True) if frames else class_rows([])


def aggregate(rows: pd.DataFrame) -> pd.DataFrame:
    """Per (controller, class): runs, and for each metric its mean and 95 % half-width over the runs
    (counts such as violations are summed instead)."""
    out = []
    for (ctrl, cls), g in rows.groupby(["controller", "class"], sort=False):
        rec = {"controller": ctrl, "class": cls, "runs": len(g), "vehicles": float(g["vehicles"].mean())}
        if "left_out_vehicles" in g:
            rec["left_out_vehicles"] = float(g["left_out_vehicles"].mean())
        for key, _, _ in METRICS:
            if key in SAFETY:
                rec[key], rec[f"{key}_ci95"] = float(g[key].sum()), 0.0
            else:
                rec[key], rec[f"{key}_ci95"] = mean_ci95(g[key].tolist())
        out.append(rec)
    df = pd.DataFrame(out)
    if not df.empty:
        df["_order"] = df["class"].map({c: i for i, c in enumerate(GROUPS)}).fillna(len(GROUPS))
        df = df.sort_values(["controller", "_order"], kind="stable").drop(columns="_order").reset_index(drop=True)
    return df


def cell(mean: float, half: float, spec: str) -> str:
    """``mean ± half`` (just the mean with one run or none to compare)."""
    if mean is None or (isinstance(mean, float) and math.isnan(mean)):
        return "-"
    text = spec.format(mean)
    if half is None or math.isnan(half) or half == 0.0:
        return text
    return f"{text} ± {spec.format(half)}"


def print_class_table(agg: pd.DataFrame, title: str) -> None:
    """The aggregate as a rich table (CLI layer only)."""
    from rich.table import Table

    from cosim.commands.console import console, escape

    left = "left_out_vehicles" in agg
    tab = Table(title=escape(title))
    for head in ("controller", "class", "runs", "vehicles") + (("left out",) if left else ()):
        tab.add_column(head, justify="left" if head in ("controller", "class") else "right", no_wrap=True)
    for _, head, _ in METRICS:
        tab.add_column(escape(head), justify="right")
    for r in agg.to_dict("records"):
        tab.add_row(r["controller"], r["class"], str(r["runs"]), f"{r['vehicles']:.0f}",
                    *([f"{r['left_out_vehicles']:.0f}"] if left else []),
                    *[escape(cell(r[k], r[f"{k}_ci95"], f)) for k, _, f in METRICS])
    console().print(tab)
