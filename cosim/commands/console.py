"""Console helpers shared by the CLI handlers (``cosim.cli`` and the feature modules' commands).

Only command handlers use these; library code returns data and never prints.
"""

from __future__ import annotations

import json
from pathlib import Path

from cosim.results.columns import VEHICLES
from cosim.results.columns_tables import COMPARE_MEANS, COMPARE_SUMMED

# (vehicles.csv column, heading, format) of `cosim compare` (means over vehicles, counts summed) and of
# the per-vehicle table of `cosim run`: headings and formats from the table of output columns
COMPARE_COLUMNS = tuple((c.name, c.label, c.fmt) for c in COMPARE_MEANS)
VEHICLE_COLUMNS = tuple((c.name, VEHICLES.column(c.name).label or c.label, c.fmt) for c in COMPARE_MEANS)
SUMMED = COMPARE_SUMMED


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
    from cosim.settings.config import parse_override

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
    """Mean metrics per run folder (one row each) as a DataFrame: means over the vehicles that finished
    in every run of the same scenario and seed (:mod:`cosim.results.pairing`), the SUMMED counts over all of
    the run's vehicles (none is hidden); ``paired_vehicles``, ``left_out_vehicles`` (finished here, not
    in every run) and ``unfinished_vehicles``."""
    import pandas as pd

    from cosim.results.pairing import pair_runs, paired_vehicles, read_vehicles

    pairs = pair_runs(dirs)
    rows = []
    for d in dirs:
        every = read_vehicles(d)
        pair = pairs[Path(d)]
        veh = paired_vehicles(every, pair)
        summ = json.loads((d / "summary.json").read_text())
        opts = summ.get("controller_options") or {}
        label = summ["controller"] + (f"@{opts['range_m']:g}m" if "range_m" in opts else "")
        row = {"run": str(d), "controller": label, "seed": summ["seed"], "lower_bound_s": front_bound_s(summ)}
        for c, _, _ in COMPARE_COLUMNS:
            if c in veh:
                row[c] = float(every[c].sum()) if c in SUMMED else float(veh[c].mean())
            else:
                row[c] = float("nan")
        row.update(paired_vehicles=len(pair.ids), left_out_vehicles=pair.left_out,
                   unfinished_vehicles=pair.unfinished)
        rows.append(row)
    return pd.DataFrame(rows)
