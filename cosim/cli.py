"""The ``cosim`` command line. Only this layer prints; library modules return data.

Subcommands: ``run`` (one controller on one scenario), ``compare`` (side-by-side table of run
folders), ``keys`` (every scenario key with its default and allowed range), plus those registered
by the feature modules (``scenario``, ``energy``, ``sweep``, ``sweep-report``, ``export``, ``replay``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from cosim.config import CONTROLLER_NAMES, ScenarioError

COMPARE_COLUMNS = (("travel_time_s", "travel [s]", "{:.1f}"), ("exit_time_s", "exit [s]", "{:.1f}"),
                   ("stops", "stops", "{:.2f}"), ("stopped_time_s", "stopped [s]", "{:.1f}"),
                   ("fuel_sumo_g", "fuel HBEFA4 [g]", "{:.1f}"), ("min_gap_m", "min gap [m]", "{:.2f}"),
                   ("max_decel_mps2", "max decel [m/s2]", "{:.2f}"),
                   ("red_light_violations", "red viol.", "{:.0f}"), ("collisions", "coll.", "{:.0f}"),
                   ("overrides", "overrides", "{:.0f}"))


def parse_sets(items: list[str] | None) -> dict:
    from cosim.config import parse_override

    return dict(parse_override(s) for s in (items or []))


def console():
    """A rich console; when output is not a terminal (make, CI, pipes) it is 160 columns wide, so that
    tables are never truncated."""
    import shutil

    from rich.console import Console

    con = Console()
    if not con.is_terminal:
        con = Console(width=max(160, shutil.get_terminal_size((160, 24)).columns))
    return con


def _cmd_run(args) -> int:
    from cosim.config import load_scenario
    from cosim.runner import run_once

    sc = load_scenario(args.file, parse_sets(args.set))
    out = Path(args.out) if args.out else Path("runs") / sc.name / f"{args.controller}-seed{sc.seed}"
    res = run_once(sc, args.controller, out, glosa_range_m=args.glosa_range, reuse=not args.force)
    print_vehicles(res.vehicles, f"{sc.name} · {args.controller} · seed {sc.seed}", res.summary)
    console().print(f"[dim]{'reused' if res.reused else 'wrote'} {res.out_dir} ({res.wall_s:.2f} s)[/]")
    return 0


def escape(text: str) -> str:
    """Keep unit brackets such as "[s]" from being read as rich markup."""
    from rich.markup import escape as _escape

    return _escape(text)


def print_vehicles(veh, title: str, summ: dict) -> None:
    from rich.table import Table

    tab = Table(title=title)
    tab.add_column("vehicle")
    for _, head, _ in COMPARE_COLUMNS:
        tab.add_column(escape(head), justify="right")
    for r in veh.to_dict("records"):
        tab.add_row(str(r["vehicle_id"]), *[fmt.format(r[c]) for c, _, fmt in COMPARE_COLUMNS])
    lb = summ.get("lower_bound") or {"travel_time_s": float("nan")}     # none on a user's network
    con = console()
    con.print(tab)
    mean_t, mean_f = summ["mean_travel_time_s"], summ["mean_fuel_sumo_g"]
    con.print(f"lower bound: travel {lb['travel_time_s']:.1f} s (front vehicle), mean travel "
              f"{float('nan') if mean_t is None else mean_t:.1f} s, "
              f"mean fuel {float('nan') if mean_f is None else mean_f:.1f} g, "
              f"stops {summ['total_stops']}, red-light violations {summ['total_red_light_violations']}, "
              f"collisions {summ['total_collisions']}, overrides {summ['total_overrides']}")


def compare_table(dirs: list[Path]):
    """Mean metrics per run folder (one row each) as a DataFrame."""
    import json

    import pandas as pd

    rows = []
    for d in dirs:
        veh = pd.read_csv(d / "vehicles.csv")
        summ = json.loads((d / "summary.json").read_text())
        opts = summ.get("controller_options") or {}
        label = summ["controller"] + (f"@{opts['range_m']:g}m" if "range_m" in opts else "")
        row = {"run": str(d), "controller": label, "seed": summ["seed"],
               "lower_bound_s": summ["lower_bound"]["travel_time_s"]}
        for c, _, _ in COMPARE_COLUMNS:
            row[c] = float(veh[c].mean()) if c not in ("red_light_violations", "collisions", "overrides") \
                else float(veh[c].sum())
        rows.append(row)
    return pd.DataFrame(rows)


def _cmd_compare(args) -> int:
    from rich.table import Table

    dirs = [Path(d) for d in args.dirs]
    missing = [d for d in dirs if not (d / "vehicles.csv").is_file()]
    if missing:
        raise ScenarioError(f"not a run folder (no vehicles.csv): {missing[0]}")
    df = compare_table(dirs)
    tab = Table(title="controllers side by side (means over vehicles; violations, collisions, overrides summed)")
    tab.add_column("run")
    tab.add_column("controller")
    tab.add_column("seed", justify="right")
    tab.add_column(escape("bound [s]"), justify="right")
    for _, head, _ in COMPARE_COLUMNS:
        tab.add_column(escape(head), justify="right")
    for r in df.to_dict("records"):
        tab.add_row(Path(r["run"]).name, r["controller"], str(r["seed"]), f"{r['lower_bound_s']:.1f}",
                    *[fmt.format(r[c]) for c, _, fmt in COMPARE_COLUMNS])
    console().print(tab)
    return 0


def _cmd_keys(args) -> int:
    from rich.table import Table

    from cosim.config import schema_rows

    tab = Table(title="scenario keys (use with --set key=value)")
    for head in ("key", "default", "allowed", "meaning"):
        tab.add_column(head)
    for row in schema_rows():
        tab.add_row(*row)
    console().print(tab)
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="cosim", description="Co-simulate connected HEVs on SUMO (Liu et al.)")
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="run one controller on one scenario")
    r.add_argument("file", help="scenario TOML file")
    r.add_argument("--controller", "-c", default="sumo", choices=CONTROLLER_NAMES)
    r.add_argument("--out", "-o", help="run folder (default runs/<scenario>/<controller>-seed<seed>)")
    r.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a scenario key (repeatable)")
    r.add_argument("--glosa-range", type=float, help="device.glosa.range [m] for --controller glosa")
    r.add_argument("--force", action="store_true", help="recompute even if a matching run exists")
    r.set_defaults(func=_cmd_run)
    c = sub.add_parser("compare", help="side-by-side table of run folders")
    c.add_argument("dirs", nargs="+")
    c.set_defaults(func=_cmd_compare)
    k = sub.add_parser("keys", help="list every scenario key with default and allowed range")
    k.set_defaults(func=_cmd_keys)
    for register in _registrars():
        register(sub)
    return p


def _registrars():
    """Feature modules' ``register(subparsers)`` functions (light imports only)."""
    from cosim import export, scenario_cmd
    from cosim.energy import command as energy_command
    from cosim.sweep import command as sweep_command

    return [scenario_cmd.register, energy_command.register, sweep_command.register, export.register]


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except ScenarioError as exc:
        print(f"cosim: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("cosim: interrupted; finished runs are kept, unfinished ones were discarded", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
