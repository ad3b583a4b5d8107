"""``cosim sweep FILE`` and ``cosim sweep-report FILE``: the CLI layer (progress bar, summary table).

Light at import time: argparse only; the sweep machinery is imported inside the handlers.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from cosim.outdir import allow_names, check_output_folder, make_dirs

# What `cosim sweep` and `cosim sweep-report` write into a sweep's folder: only such a folder (or an
# empty one) is used, so that --out never mixes a sweep into a folder of other files.
SWEEP_ENTRIES = allow_names(("points", "runs", ".scratch", ".lock", "sweep.json", "results.parquet",
                             "results.csv", "report"))


def register(subparsers) -> None:
    s = subparsers.add_parser("sweep", help="run a parameter sweep (every core, or a Dask cluster)",
                              description="Run every point of a sweep file; finished points are skipped on a "
                                          "restart. See cosim/sweep/spec.py for the file format. Exit code 0: "
                                          "every point done; 1: some points failed (recorded with their "
                                          "error); 2: bad sweep file or options (nothing ran).")
    s.add_argument("file", help="sweep TOML file (scenarios/sweeps/*.toml)")
    where = s.add_mutually_exclusive_group()
    where.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                       help="run on this Dask scheduler; 'local' starts a LocalCluster on 127.0.0.1")
    where.add_argument("--scheduler-file", metavar="F", help="run on the Dask scheduler described by this file")
    s.add_argument("--workers", type=int, help="local worker processes (default: one per core); with "
                                               "--scheduler local, the cluster's worker processes")
    s.add_argument("--keep", choices=("runs", "metrics"), default="runs",
                   help="keep each point's run folder (runs, default) or only its metrics row (metrics)")
    s.add_argument("--out", help="output folder (default: the sweep's out, else runs/sweeps/<name>)")
    s.add_argument("--dry-run", action="store_true", help="validate and list the points, run nothing")
    s.set_defaults(func=_cmd_sweep)
    r = subparsers.add_parser("sweep-report", help="plot a sweep's metrics against its swept key")
    r.add_argument("file", help="sweep TOML file")
    r.add_argument("--out", help="the sweep's output folder (default as for `cosim sweep`)")
    r.add_argument("--x", help="swept key on the x axis (default: the sweep's report.x)")
    r.add_argument("--metric", action="append", help="metric to plot (repeatable; default: report.metrics)")
    r.set_defaults(func=_cmd_report)


def _error(cmd: str, exc: Exception) -> int:
    import sys

    print(f"cosim {cmd}: error: {exc}", file=sys.stderr)
    return 2


def _console():
    """A rich console; wide when the output is a file or pipe (logs of `make sweep`)."""
    from cosim.commands.console import console

    return console()


def _cmd_sweep(args: argparse.Namespace) -> int:
    from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn,
                               TimeRemainingColumn)

    from cosim.settings.config import ScenarioError
    from cosim.sweep.execute import run_sweep
    from cosim.sweep.spec import load_sweep

    con = _console()
    try:
        spec = load_sweep(args.file)
    except ScenarioError as exc:
        return _error("sweep", exc)
    out_dir = Path(args.out) if args.out else spec.out_dir
    try:
        check_output_folder(out_dir, SWEEP_ENTRIES, "what `cosim sweep` writes")
    except ScenarioError as exc:
        return _error("sweep", exc)
    con.print(f"[bold]{spec.name}[/]: {len(spec.points)} points = "
              f"{len(spec.points) // (len(spec.seeds) * len(spec.controllers))} settings x "
              f"{len(spec.controllers)} controllers ({', '.join(c.label for c in spec.controllers)}) x "
              f"{len(spec.seeds)} seeds -> {out_dir}")
    if args.dry_run:
        for p in spec.points:
            con.print(f"  {p.point_id}  {p.controller.label:>10}  seed {p.seed:<4} "
                      + ", ".join(f"{k}={v}" for k, v in p.values), markup=False, highlight=False)
        return 0

    try:
        make_dirs(out_dir)
    except ScenarioError as exc:
        return _error("sweep", exc)
    progress = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                        TextColumn("[red]{task.fields[failed]} failed"), TimeElapsedColumn(),
                        TextColumn("ETA"), TimeRemainingColumn(), console=con, transient=False)
    state: dict = {}

    def on_event(kind: str, info: dict) -> None:
        if kind == "plan":
            con.print(f"{info['skipped']} finished earlier (skipped), {info['pending']} to run on "
                      f"{info['workers']} worker(s) ({info['engine']})")
            state["task"] = progress.add_task("points", total=info["pending"], failed=0,
                                              visible=info["pending"] > 0)
        elif kind == "point":
            state["failed"] = state.get("failed", 0) + (info["status"] != "done")
            progress.update(state["task"], advance=1, failed=state["failed"])

    try:
        with progress:
            outcome = run_sweep(spec, out_dir, workers=args.workers, keep=args.keep, scheduler=args.scheduler,
                                scheduler_file=args.scheduler_file, on_event=on_event)
    except ScenarioError as exc:
        return _error("sweep", exc)
    beating = _print_summary(con, spec, outcome)
    return 0 if outcome.failed == 0 and not beating else 1


def _print_summary(con, spec, outcome) -> int:
    """Print the summary table; return the number of points in which a vehicle beat its own bound."""
    import pandas as pd
    from rich import box
    from rich.markup import escape
    from rich.table import Table

    for w in outcome.warnings:
        con.print(f"[yellow]warning:[/] {w}")
    df = pd.read_parquet(outcome.table)
    ok = df[df["status"] == "done"]
    keys = list(spec.swept_keys)
    tab = Table(title=f"{spec.name}: means over {len(spec.seeds)} seed(s)", box=box.SIMPLE_HEAD, pad_edge=False)
    cols = (("mean_travel_time_s", "travel[s]", "{:.1f}"), ("lb_travel_time_s", "front bound[s]", "{:.1f}"),
            ("mean_fuel_sumo_g", "fuel[g]", "{:.1f}"), ("mean_stops", "stops", "{:.2f}"),
            ("min_gap_m", "gap[m]", "{:.2f}"), ("total_solver_failures", "solv.fail", "{:.0f}"),
            ("wall_s", "wall[s]", "{:.2f}"))
    tab.add_column("controller", no_wrap=True, min_width=10)
    for k in keys:
        tab.add_column(k.split(".")[-1], justify="right", min_width=len(k.split(".")[-1]))
    for _, head, _ in cols:
        tab.add_column(escape(head), justify="right", no_wrap=True, min_width=len(head))
    if len(ok):
        order = {c.label: i for i, c in enumerate(spec.controllers)}
        frame = ok.assign(**{k: ok[k].map(repr) for k in keys}) if keys else ok
        agg = frame.groupby(["controller", *keys], sort=False)[[c for c, _, _ in cols] + ["index"]]
        agg = agg.agg({**{c: "mean" for c, _, _ in cols}, "index": "min"})
        rows = sorted(agg.iterrows(), key=lambda kv: (order.get(kv[0][0] if keys else kv[0], 99), kv[1]["index"]))
        for idx, r in rows:
            idx = idx if isinstance(idx, tuple) else (idx,)
            tab.add_row(*map(str, idx), *["-" if pd.isna(r[c]) else f.format(r[c]) for c, _, f in cols])
        con.print(tab)
    versions = ok["code_hash"].replace("", pd.NA).dropna().nunique()
    if versions > 1:
        con.print(f"[yellow]note:[/] the finished points come from {versions} versions of the code (column "
                  f"code_hash); delete their files in {Path(outcome.table).parent / 'points'} to rerun them")
    failed_total = int((df["status"] == "failed").sum())
    timing = f" in {outcome.elapsed_s:.1f} s on {outcome.workers} worker(s)" if outcome.done + outcome.failed else ""
    if outcome.done:
        timing += f"; time outside runs {100 * outcome.overhead_share:.1f} %"
    colour = "red" if outcome.failed else "green"
    con.print(f"[bold]done {outcome.done}[/], skipped {outcome.skipped} (finished earlier), "
              f"[{colour}]failed {outcome.failed}[/] of {outcome.total} points{timing}")
    groups: dict[tuple[str, str], list[str]] = {}
    for pid, label, err in outcome.failures:
        groups.setdefault((label, err), []).append(pid)
    for (label, err), pids in list(groups.items())[:10]:
        con.print(f"  [red]failed[/] {label} x{len(pids)} (e.g. {pids[0]}): {escape(err[:300])}", highlight=False)
    if len(groups) > 10:
        con.print(f"  ... and {len(groups) - 10} more kinds of failure (see the error column of the table)")
    if failed_total and not outcome.failures:
        con.print(f"{failed_total} points are recorded as failed")
    beating = ok[ok["vehicles_beating_bound"].fillna(0) > 0] if "vehicles_beating_bound" in ok else ok.iloc[:0]
    for r in beating.itertuples():
        con.print(f"[red]wrong number:[/] point {r.point_id} ({r.controller}, seed {r.seed}): "
                  f"{int(r.vehicles_beating_bound)} vehicles beat a lower bound (a bug in cosim.results.bound "
                  f"or the simulation)", highlight=False)
    unfinished = int(ok["unfinished_vehicles"].fillna(0).sum()) if "unfinished_vehicles" in ok else 0
    if unfinished:
        from cosim.results.metrics import run_end_text

        by_id = {p.point_id: p.scenario for p in spec.points}
        late = ok[ok["unfinished_vehicles"].fillna(0) > 0]["point_id"]
        ends = sorted({run_end_text(by_id[p]) for p in late if p in by_id})      # the key the user set
        con.print(f"[yellow]warning:[/] {unfinished} vehicles over the finished points had not finished when "
                  f"their run ended ({'; '.join(ends) or 'the run end'}; column unfinished_vehicles); means are "
                  f"over the others", highlight=False)
    con.print(f"table: {outcome.table} (+ .csv)")
    return len(beating)


def _cmd_report(args: argparse.Namespace) -> int:
    from cosim.settings.config import ScenarioError
    from cosim.sweep.plots import sweep_report
    from cosim.sweep.spec import load_sweep

    from rich.markup import escape

    con = _console()
    notes: list[str] = []
    try:
        spec = load_sweep(args.file)
        out_dir = Path(args.out) if args.out else spec.out_dir
        files = sweep_report(spec, out_dir, x=args.x, metrics=args.metric, notes=notes)
    except ScenarioError as exc:
        return _error("sweep-report", exc)
    for f in files:
        con.print(f"wrote {f}")
    for n in notes:                  # an output left out or drawn empty says why (issue 30)
        con.print(f"[yellow]note:[/] {escape(n)}", highlight=False)
    forecast = [f for f in files if f.name == "forecast_errors.csv"]
    if forecast:
        _print_forecast(con, forecast[0])
    effects = [f for f in files if f.name == "class_effects.csv"]
    if effects:
        _print_effects(con, effects[0])
    reach = [f for f in files if f.name == "wake_reach.csv"]
    if reach:
        _print_reach(con, reach[0])
    return 0


def _print_reach(con, path: Path) -> None:
    """Per point, controller and share: the vehicles in connected vehicles' wakes and the most of the
    full-adoption saving they hold, beside what was achieved (cosim.sweep.wake_reach)."""
    import pandas as pd

    df = pd.read_csv(path)
    _print_share_table(con, df,
                       "wake reach: % of the full-adoption saving held by connected vehicles and the humans "
                       f"crossing their first light behind them in the same green ({_spread(df)})",
                       (("reachable % of vehicles", "reachable_pct", "{:.1f}"), ("ceiling %", "ceiling_pct", "{:.1f}"),
                        ("achieved %", "achieved_pct", "{:.1f}")))


def _print_effects(con, path: Path) -> None:
    """The network's fuel saving and delay change against the all-human share 0, per point, controller
    and share (cosim.sweep.class_effects)."""
    import pandas as pd

    df = pd.read_csv(path)
    _print_share_table(con, df[df["share"] > 0],
                       f"network against the all-human share 0 ({_spread(df)}); vs glosa: same "
                       "share, seed and equipped vehicles",
                       (("fuel saving %", "network_fuel_saving_pct", "{:.1f}"),
                        ("of share 1's %", "share_of_full_saving_pct", "{:.0f}"),
                        ("behind-connected saving %", "human_behind_connected_fuel_saving_pct", "{:.1f}"),
                        ("delay change s", "network_delay_change_s", "{:.2f}"),
                        ("fuel / glosa", "fuel_vs_glosa", "{:.3f}"), ("delay - glosa s", "delay_vs_glosa_s", "{:.2f}")))


def _print_share_table(con, df, title: str, shown) -> None:
    """A report table with one row per point of a connected-share sweep: the columns before ``share``
    (controller, the other swept keys), the share, the seeds, then each ``(header, column, format)`` of
    ``shown`` as mean ± its ``<column>_ci95``."""
    from rich.table import Table

    from cosim.results.class_table import cell

    keys = list(df.columns[:df.columns.get_loc("share")])          # controller, then the other swept keys
    table = Table(title=title)
    for c in keys + ["share", "seeds"] + [h for h, _, _ in shown]:
        table.add_column(c, justify="left" if c in keys else "right")
    for r in df.to_dict("records"):
        table.add_row(*[f"{r[c]:g}" if isinstance(r[c], float) else str(r[c]) for c in keys], f"{r['share']:g}",
                      str(r["seeds"]), *[cell(r[c], r[f"{c}_ci95"], spec) for _, c, spec in shown])
    con.print(table)


def _spread(df) -> str:
    """"mean over seeds ± 95 % CI", or "1 seed, no interval" when no row has two seeds."""
    from cosim.sweep.report_notes import spread_text

    return spread_text(int(df["seeds"].max()) if len(df) else 0)


def _print_forecast(con, path: Path) -> None:
    """The forecast MAE over switches >= 10 s away, per point and controller (cosim.sweep.spat_report)."""
    import pandas as pd
    from rich.table import Table

    from cosim.results.class_table import cell

    df = pd.read_csv(path)
    df = df[df["bin"] == ">=10"]
    keys = [c for c in df.columns if c not in ("bin", "rows", "seeds") and not c.startswith("mae_")]
    table = Table(title=f"SPaT forecast MAE over switches >= 10 s away, in seconds ({_spread(df)})")
    for c in keys + ["seeds", "forecast", "getNextSwitch"]:
        table.add_column(c, justify="left" if c in keys else "right")
    for r in df.to_dict("records"):
        table.add_row(*[f"{r[c]:g}" if isinstance(r[c], float) else str(r[c]) for c in keys], str(r["seeds"]),
                      cell(r["mae_likely_s"], r["mae_likely_ci95_s"], "{:.2f}"),
                      cell(r["mae_next_switch_s"], r["mae_next_switch_ci95_s"], "{:.2f}"))
    con.print(table)
