"""The ``cosim`` command line. Only this layer prints; library modules return data.

Subcommands: ``run`` (one controller on one scenario), ``compare`` (side-by-side table of run
folders), ``keys`` (every scenario key with its default and allowed range), plus those registered
by the feature modules (``scenario``, ``energy``, ``sweep``, ``sweep-report``, ``export``, ``replay``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from cosim import controllers
from cosim.settings.config import ScenarioError
from cosim.commands.console import (
    COMPARE_COLUMNS, VEHICLE_COLUMNS, compare_table, console, escape, fmt, front_bound_s, parse_sets
)

__all__ = ["main", "build_parser", "console", "escape", "parse_sets", "compare_table", "print_vehicles"]


def default_run_dir(sc, controller: str, glosa_range_m: float | None, overrides: dict) -> Path:
    """``runs/<scenario>/<controller>-seed<k>``; GLOSA as ``glosa-<R>m-seed<k>`` (as `cosim scenario`
    names it), and ``-set-<digest>`` when --set overrides other than the seed are given, so that runs of
    different inputs never share a default folder."""
    import hashlib
    import json

    label = controller
    if controller == "glosa":
        label = f"glosa-{(sc.glosa.range_m if glosa_range_m is None else glosa_range_m):g}m"
    name = f"{label}-seed{sc.seed}"
    rest = {k: v for k, v in overrides.items() if k != "seed"}
    if rest:
        digest = hashlib.sha256(json.dumps(rest, sort_keys=True, default=str).encode()).hexdigest()[:8]
        name += f"-set-{digest}"
    return Path("runs") / sc.name / name


def check_glosa_range(controller: str, glosa_range_m: float | None) -> None:
    """One rule for the GLOSA range, the same as a sweep's ``glosa@R`` and ``glosa.range_m``."""
    if glosa_range_m is None:
        return
    from cosim.sweep.spec import GLOSA_RANGE_M

    lo, hi = GLOSA_RANGE_M
    if controller != "glosa":
        raise ScenarioError(f"--glosa-range {glosa_range_m:g}: only for --controller glosa (got {controller})")
    if not lo <= glosa_range_m <= hi:
        raise ScenarioError(f"--glosa-range {glosa_range_m:g}: allowed {lo:g} <= R <= {hi:g} m")


def _cmd_run(args) -> int:
    from cosim.settings.config import load_scenario
    from cosim.results.metrics import bound_violations, unfinished_warning
    from cosim.runner import run_once

    sets = parse_sets(args.set)
    sc = load_scenario(args.file, sets)
    check_glosa_range(args.controller, args.glosa_range)
    out = Path(args.out) if args.out else default_run_dir(sc, args.controller, args.glosa_range, sets)
    res = run_once(sc, args.controller, out, glosa_range_m=args.glosa_range, reuse=not args.force,
                   replace=args.force)
    con = console()
    for p in res.removed_tmp:
        con.print(f"removed {escape(str(p))}: a temporary folder left by a run that was killed", highlight=False)
    title = f"{sc.name} · {args.controller} · seed {sc.seed}"
    if len(res.vehicles) > PER_VEHICLE_MAX:      # mixed traffic or a user's network: one row per class
        from cosim.results.class_table import aggregate, class_rows, print_class_table

        print_class_table(aggregate(class_rows([res.summary])), f"{title} · {len(res.vehicles)} vehicles "
                          f"(per vehicle: {res.out_dir / 'vehicles.csv'})")
        print_totals(res.summary)
    else:
        print_vehicles(res.vehicles, title, res.summary)
    for line in res.summary.get("warnings", ()):
        con.print(f"[yellow]warning:[/] {escape(line)}", highlight=False)
    warn = unfinished_warning(res.summary, sc)
    if warn:
        con.print(f"[yellow]warning:[/] {escape(warn)}", highlight=False)
    bad = bound_violations(res.vehicles)
    if bad:
        con.print(f"[red]error:[/] {len(bad)} vehicles beat a lower bound ({escape('; '.join(bad[:3]))}): "
                  f"a bug in cosim.results.bound or the simulation", highlight=False)
    con.print(f"[dim]{'reused' if res.reused else 'wrote'} {escape(str(res.out_dir))} ({res.wall_s:.2f} s)[/]")
    return 1 if bad else 0


PER_VEHICLE_MAX = 24     # runs with more vehicles print one row per vehicle class instead


def print_vehicles(veh, title: str, summ: dict) -> None:
    from rich.table import Table

    tab = Table(title=escape(title))
    tab.add_column("vehicle")
    for _, head, _ in VEHICLE_COLUMNS:
        tab.add_column(escape(head), justify="right")
    for r in veh.to_dict("records"):
        tab.add_row(str(r["vehicle_id"]), *[fmt(r.get(c), f) for c, _, f in VEHICLE_COLUMNS])
    console().print(tab)
    print_totals(summ)


def print_totals(summ: dict) -> None:
    """The one-line summary of a run under its table."""
    con = console()
    if summ.get("network") == "external" or "lower_bound" not in summ:
        con.print(f"mean travel {fmt(summ.get('mean_travel_time_s'), '{:.1f}')} s, mean time loss "
                  f"{fmt(summ.get('mean_time_loss_s'), '{:.1f}')} s, fuel per finished vehicle "
                  f"{fmt(summ.get('mean_fuel_sumo_g'), '{:.1f}')} g and per km over their km "
                  f"{fmt(summ.get('fuel_per_km_g'), '{:.1f}')} g/km, stops {summ['total_stops']}, red-light violations {summ['total_red_light_violations']}, "
                  f"collisions {summ['total_collisions']}, overrides {summ['total_overrides']}, teleports "
                  f"{summ.get('teleports', 0)}, finished {summ['completed_vehicles']} of {summ['vehicles']}",
                  highlight=False)
        return
    con.print(f"front vehicle's travel-time lower bound {fmt(front_bound_s(summ), '{:.1f}')} s, mean travel "
              f"{fmt(summ['mean_travel_time_s'], '{:.1f}')} s, fuel per finished vehicle {fmt(summ['mean_fuel_sumo_g'], '{:.1f}')} g, "
              f"stops {summ['total_stops']}, red-light violations {summ['total_red_light_violations']}, "
              f"collisions {summ['total_collisions']}, overrides {summ['total_overrides']}, finished "
              f"{summ['completed_vehicles']} of {summ['vehicles']}", highlight=False)


def _cmd_compare(args) -> int:
    from rich.table import Table

    dirs = [Path(d) for d in args.dirs]
    missing = [d for d in dirs if not (d / "vehicles.csv").is_file()]
    if missing:
        raise ScenarioError(f"not a run folder (no vehicles.csv): {missing[0]}")
    df = compare_table(dirs)
    tab = Table(title="controllers side by side (means over the vehicles that finished in every run of the same "
                      "scenario and seed; violations, collisions, overrides summed over all vehicles)")
    tab.add_column("run")
    tab.add_column("controller")
    tab.add_column("seed", justify="right")
    tab.add_column("paired", justify="right")
    tab.add_column("left out", justify="right")
    tab.add_column(escape("front bound [s]"), justify="right")
    for _, head, _ in COMPARE_COLUMNS:
        tab.add_column(escape(head), justify="right")
    for r in df.to_dict("records"):
        tab.add_row(escape(Path(r["run"]).name), r["controller"], str(r["seed"]), str(r["paired_vehicles"]),
                    str(r["left_out_vehicles"]), fmt(r["lower_bound_s"], "{:.1f}"),
                    *[fmt(r[c], f) for c, _, f in COMPARE_COLUMNS])
    console().print(tab)
    from cosim.results.pairing import describe, pair_runs

    for line in describe(pair_runs(dirs)):          # issue 30: say what was paired and what was left out
        console().print(escape(line), highlight=False)
    from cosim.results.class_table import aggregate, read_class_rows, print_class_table

    rows = read_class_rows(dirs)
    if not rows.empty and rows["class"].nunique() > 2:     # mixed traffic: humans beside connected vehicles
        seeds = rows["seed"].nunique()
        print_class_table(aggregate(rows), "per vehicle class, on the vehicles that finished with that class in "
                                           "every run of their seed (left out: finished in a run, not paired), "
                                           + ("mean ± 95 % CI half-width over seeds" if seeds > 1
                                              else "1 seed, no interval"))
    return 0


def _cmd_keys(args) -> int:
    from rich.table import Table

    from cosim.settings.config import schema_rows

    tab = Table(title="scenario keys (use with --set key=value)")
    for head in ("key", "default", "allowed", "meaning"):
        tab.add_column(head)
    for row in schema_rows():
        tab.add_row(*(escape(str(cell)) for cell in row))
    console().print(tab)
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="cosim", description="Co-simulate connected HEVs on SUMO (Liu et al.)")
    p.add_argument("--version", action="version", version=f"cosim {_version()}")
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="run one controller on one scenario")
    r.add_argument("file", help="scenario TOML file")
    r.add_argument("--controller", "-c", default="sumo", choices=controllers.names(),
                   help="higher-level controller (cosim.controllers): sumo (Krauss, no V2X), glosa (SUMO's "
                        "device.glosa), ccc (eq. 3 + connected cruise control), mpc (the paper's planner); "
                        "default: %(default)s")
    r.add_argument("--out", "-o", help="run folder (default runs/<scenario>/<controller>-seed<seed>, plus "
                                       "-set-<digest> with --set overrides; GLOSA as glosa-<R>m-seed<seed>). "
                                       "Only a run folder that cosim wrote is ever replaced")
    r.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a scenario key (repeatable)")
    r.add_argument("--glosa-range", type=float, metavar="R",
                   help="device.glosa.range [m] for --controller glosa, 10 <= R <= 5000 (default glosa.range_m)")
    r.add_argument("--force", action="store_true", help="recompute even if a matching run exists, and replace "
                                                        "a run of other inputs in --out")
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
    from cosim.results import bound_joint
    from cosim.replay import command as replay_cmd
    from cosim.commands import scenario as scenario_cmd
    from cosim.energy import command as energy_command
    from cosim.sweep import command as sweep_command
    from cosim.zoo import command as zoo_command

    return [scenario_cmd.register, energy_command.register, sweep_command.register, replay_cmd.register,
            bound_joint.register, zoo_command.register]


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("cosim")
    except PackageNotFoundError:
        return "unknown"


def main(argv: list[str] | None = None) -> int:
    from cosim import interrupts

    interrupts.install()
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except ScenarioError as exc:
        print(f"cosim: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("cosim: interrupted; finished runs are kept, unfinished ones were discarded", file=sys.stderr)
        return 130
    except OSError as exc:
        # a file system that refuses (read-only, full, a path under a file): one line, not a traceback
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"cosim: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
