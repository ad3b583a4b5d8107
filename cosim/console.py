"""Console helpers shared by the CLI handlers (``cosim.cli`` and the feature modules' commands).

Only command handlers use these; library code returns data and never prints.
"""

from __future__ import annotations

import json
from pathlib import Path

# (vehicles.csv column, heading, format) of the per-vehicle table and of `cosim compare`.
COMPARE_COLUMNS = (("travel_time_s", "travel [s]", "{:.1f}"), ("travel_time_lb_s", "own bound [s]", "{:.1f}"),
                   ("exit_time_s", "exit [s]", "{:.1f}"),
                   ("stops", "stops", "{:.2f}"), ("stopped_time_s", "stopped [s]", "{:.1f}"),
                   ("fuel_sumo_g", "fuel HBEFA4 [g]", "{:.1f}"), ("min_gap_m", "min gap [m]", "{:.2f}"),
                   ("max_decel_mps2", "max decel [m/s2]", "{:.2f}"),
                   ("red_light_violations", "red viol.", "{:.0f}"), ("collisions", "coll.", "{:.0f}"),
                   ("overrides", "overrides", "{:.0f}"))
SUMMED = ("red_light_violations", "collisions", "overrides")


def console():
    """A rich console; when output is not a terminal (make, CI, pipes) it is 160 columns wide, so that
    tables are never truncated."""
    import shutil

    from rich.console import Console

    con = Console()
    if not con.is_terminal:
        con = Console(width=max(160, shutil.get_terminal_size((160, 24)).columns))
    return con


def escape(text: str) -> str:
    """Keep unit brackets such as "[s]" from being read as rich markup."""
    from rich.markup import escape as _escape

    return _escape(text)


def parse_sets(items: list[str] | None) -> dict:
    """``--set key=value`` arguments as a dict of dotted overrides."""
    from cosim.config import parse_override

    return dict(parse_override(s) for s in (items or []))


def fmt(value, spec: str) -> str:
    """``spec.format(value)``, or "-" for a missing value (NaN, None: e.g. a vehicle that did not finish)."""
    try:
        if value is None or value != value:
            return "-"
    except TypeError:
        return str(value)
    return spec.format(value)


def front_bound_s(summ: dict) -> float:
    """The scenario-level (front vehicle's) travel-time bound of a summary.json [s] (NaN if absent)."""
    lb = summ.get("lower_bound") or {}
    v = lb.get("front_travel_time_lb_s", lb.get("travel_time_s"))
    return float("nan") if v is None else float(v)


def compare_table(dirs: list[Path]):
    """Mean metrics per run folder (one row each) as a DataFrame."""
    import pandas as pd

    rows = []
    for d in dirs:
        veh = pd.read_csv(d / "vehicles.csv")
        summ = json.loads((d / "summary.json").read_text())
        opts = summ.get("controller_options") or {}
        label = summ["controller"] + (f"@{opts['range_m']:g}m" if "range_m" in opts else "")
        row = {"run": str(d), "controller": label, "seed": summ["seed"], "lower_bound_s": front_bound_s(summ)}
        for c, _, _ in COMPARE_COLUMNS:
            if c in veh:
                row[c] = float(veh[c].sum()) if c in SUMMED else float(veh[c].mean())
            else:
                row[c] = float("nan")
        rows.append(row)
    return pd.DataFrame(rows)
