"""Per-class tables of mixed-traffic runs, over seeds with 95 % confidence intervals (issue 11).

``summary.json`` carries ``classes`` (``connected``, ``human_behind_connected``, ``human``) and
``network`` figures of one run (:mod:`cosim.classes`). Here they are gathered over run folders and
aggregated per (controller, class) as mean and the half-width of its 95 % t-interval over the runs
(seeds); tables print ``mean ± half-width``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pandas as pd

from cosim.classes import mean_ci95
from cosim.columns import CLASS_FIGURES

# (summary.json class figure, heading, format): headings and formats from the table of output columns
METRICS = tuple((c.name, c.label, c.fmt) for c in CLASS_FIGURES.columns
                if c.name not in ("vehicles", "completed_vehicles", "throughput_last_light_vph"))
GROUPS = ("connected", "human_behind_connected", "human", "network")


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
    return class_rows([json.loads((Path(d) / "summary.json").read_text()) for d in dirs])


def aggregate(rows: pd.DataFrame) -> pd.DataFrame:
    """Per (controller, class): runs, and for each metric its mean and 95 % half-width over the runs
    (counts such as violations are summed instead)."""
    out = []
    for (ctrl, cls), g in rows.groupby(["controller", "class"], sort=False):
        rec = {"controller": ctrl, "class": cls, "runs": len(g), "vehicles": float(g["vehicles"].mean())}
        for key, _, _ in METRICS:
            if key in ("red_light_violations", "collisions"):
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

    from cosim.console import console, escape

    tab = Table(title=escape(title))
    for head in ("controller", "class", "runs", "vehicles"):
        tab.add_column(head, justify="right" if head in ("runs", "vehicles") else "left", no_wrap=True)
    for _, head, _ in METRICS:
        tab.add_column(escape(head), justify="right")
    for r in agg.to_dict("records"):
        tab.add_row(r["controller"], r["class"], str(r["runs"]), f"{r['vehicles']:.0f}",
                    *[escape(cell(r[k], r[f"{k}_ci95"], f)) for k, _, f in METRICS])
    console().print(tab)
