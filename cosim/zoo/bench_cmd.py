"""``cosim zoo bench`` and ``cosim zoo score``: the argparse side of :mod:`cosim.zoo.bench`.

``bench`` runs (or resumes) a bench folder with a rich progress bar and ends with the summary table;
``score`` prints that table again from a bench folder's rows and draws the CDF figure. Both print the
published DDPG and PPO rows beside cosim's, and one line when the MOVES extra is missing. The table
scores the benchmark's CO2 (on the approach) with HBEFA4 and, when installed, MOVES; the row
"HBEFA4, whole trip" applies the same rule to each vehicle's whole-trip CO2 (tripinfo), which also
counts the re-acceleration after the stop line that the approach scope leaves out.
"""
from __future__ import annotations

import math
from fractions import Fraction
from pathlib import Path

from cosim.settings.config import ScenarioError


def _list(value: str, what: str, conv, allowed: str) -> tuple:
    try:
        items = tuple(conv(v.strip()) for v in value.split(",") if v.strip())
    except (ValueError, ZeroDivisionError):
        items = ()
    if not items:
        raise ScenarioError(f"--{what} {value}: allowed {allowed}")
    return items


def _share(text: str) -> float:
    p = float(Fraction(text))
    if not 0.0 <= p <= 1.0:
        raise ValueError(text)
    return p


def _controllers(value: str) -> tuple[str, ...]:
    from cosim.zoo.bench import CONTROLLERS

    ctrls = _list(value, "controllers", str, ", ".join(CONTROLLERS))
    bad = [c for c in ctrls if c not in CONTROLLERS]
    if bad:
        raise ScenarioError(f"--controllers {value}: {', '.join(bad)} unknown; allowed {', '.join(CONTROLLERS)}")
    return ctrls


def _city(value: str | None) -> Path:
    from cosim.zoo.dataset import check_city, find_data_root, missing_data_reason

    if value:
        return check_city(Path(value))
    root = find_data_root()
    if root is None:
        raise ScenarioError(f"DATASET_DIR not given and {missing_data_reason()}")
    return check_city(root / "dataset" / "salt-lake-city")


def _pct(v: float, ci: float | None = None) -> str:
    if v is None or not math.isfinite(v):
        return "-"
    s = f"{v * 100:+.2f}"
    return s + (f" ± {ci * 100:.2f}" if ci is not None and math.isfinite(ci) else "")


def print_summary(runs, con, title: str) -> None:
    """The paper-form table of ``runs`` (HBEFA4, and MOVES when scored) beside the published rows."""
    from rich.table import Table

    from cosim.commands.console import escape
    from cosim.zoo.score import PUBLISHED, paper_table

    tab = Table(title=escape(title))
    for head in ("method", "connected", "CO2 model", "approaches", "seeds", "mean CO2 benefit [%]",
                 "throughput held [%]", "throughput change [%]", "red-light", "collisions"):
        tab.add_column(head, justify="right")
    models = [("co2_per_vehicle_g", "HBEFA4"), ("trip_co2_per_vehicle_g", "HBEFA4, whole trip")]
    if "co2_moves_per_vehicle_g" in runs and runs["co2_moves_per_vehicle_g"].notna().any():
        models.append(("co2_moves_per_vehicle_g", "MOVES (neuralmoves)"))
    for col, label in models:
        table = paper_table(runs, co2=col)
        for _, r in table.iterrows():
            held = f"{r['throughput_held'] * 100:.1f}" + (f" ± {r['throughput_held_ci'] * 100:.1f}"
                                                         if math.isfinite(r["throughput_held_ci"]) else "")
            tab.add_row(r["controller"], f"{r['penetration']:.3g}", label, str(r["approaches"]), str(r["seeds"]),
                        _pct(r["emission_benefit"], r["emission_benefit_ci"]), held,
                        _pct(r["throughput_change"], r["throughput_change_ci"]), str(r["red_light_violations"]),
                        str(r["collisions"]))
    for p in PUBLISHED:
        tab.add_row(f"{p['method']} (published)", f"{p['penetration']:.3g}", "MOVES (IntersectionZoo)",
                    str(p["approaches"]), "3 evals", _pct(p["emission_benefit"]), f"{p['throughput_held'] * 100:.1f}",
                    _pct(p["throughput_change"]), "-", "-")
    con.print(tab)


def markdown_table(runs) -> str:
    """The paper-form table as Markdown (HBEFA4, MOVES when scored, then the published rows)."""
    from cosim.zoo.score import PUBLISHED, paper_table

    def ci(v, c, scale=100.0, fmt="+.2f"):
        if v is None or not math.isfinite(v):
            return "-"
        return f"{v * scale:{fmt}}" + (f" ± {c * scale:.2f}" if c is not None and math.isfinite(c) else "")

    lines = ["| method | connected | CO2 model | approaches | seeds | mean CO2 benefit [%] | throughput held [%] "
             "| throughput change [%] | red-light | collisions |", "|---|---|---|---|---|---|---|---|---|---|"]
    models = [("co2_per_vehicle_g", "HBEFA4"), ("trip_co2_per_vehicle_g", "HBEFA4, whole trip")]
    if "co2_moves_per_vehicle_g" in runs and runs["co2_moves_per_vehicle_g"].notna().any():
        models.append(("co2_moves_per_vehicle_g", "MOVES (neuralmoves)"))
    for col, label in models:
        for _, r in paper_table(runs, co2=col).iterrows():
            lines.append(f"| {r['controller']} | {r['penetration']:.3g} | {label} | {r['approaches']} | {r['seeds']} | "
                         f"{ci(r['emission_benefit'], r['emission_benefit_ci'])} | "
                         f"{ci(r['throughput_held'], r['throughput_held_ci'], fmt='.1f')} | "
                         f"{ci(r['throughput_change'], r['throughput_change_ci'])} | {r['red_light_violations']} | "
                         f"{r['collisions']} |")
    for p in PUBLISHED:
        lines.append(f"| {p['method']} (published) | {p['penetration']:.3g} | MOVES (IntersectionZoo) | "
                     f"{p['approaches']} | 3 evals | {p['emission_benefit'] * 100:+.2f} | "
                     f"{p['throughput_held'] * 100:.1f} | {p['throughput_change'] * 100:+.2f} | - | - |")
    return "\n".join(lines) + "\n"


def score_folder(out: Path, con) -> int:
    """Print the summary of a bench folder, write ``score.csv`` and ``benefit_cdf.png``; 0, or 1 with
    nothing scored."""
    from cosim.commands.console import escape
    from cosim.zoo.bench import read_rows
    from cosim.zoo.figures import benefit_cdf
    from cosim.zoo.moves import missing_reason
    from cosim.zoo.score import benchmark_table, paper_table

    rows = read_rows(out)
    if rows.empty:
        raise ScenarioError(f"{out}: no rows/*.json: not a cosim zoo bench folder, or nothing finished yet")
    failed = rows[rows["status"] != "done"]
    runs = rows[rows["status"] == "done"]
    units = runs.groupby(["intersection", "approach"]).ngroups
    print_summary(runs, con, f"cosim zoo bench · {escape(str(out))} · {units} approaches, {len(runs)} runs")
    summary = paper_table(runs)
    table = benchmark_table(runs)
    if not summary.empty:
        tmp = out / ".score.csv.tmp"
        summary.to_csv(tmp, index=False)
        tmp.replace(out / "score.csv")
        tmp = out / ".score.md.tmp"
        tmp.write_text(markdown_table(runs))
        tmp.replace(out / "score.md")
        fig = benefit_cdf(table, summary, out / "benefit_cdf.png")
        con.print(f"wrote {escape(str(out / 'score.csv'))}, score.md and {escape(str(fig))}", highlight=False)
    if len(failed):
        con.print(f"{len(failed)} runs failed (first: {escape(str(failed['error'].iloc[0]))}); rerun the bench "
                  f"to retry them", highlight=False)
    reason = missing_reason()
    if reason:
        con.print(reason, highlight=False)
    return 0 if not summary.empty else 1


def _cmd_bench(args) -> int:
    from rich.progress import (
        BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
    )

    from cosim.commands.console import console
    from cosim.zoo.bench import BenchPlan, run_bench
    from cosim.zoo.dataset import intersections
    from cosim.zoo.moves import missing_reason

    city = _city(args.dataset_dir)
    known = intersections(city)
    ids = known if not args.intersections else _list(args.intersections, "intersections", str, "ids of " + str(city))
    bad = [i for i in ids if i not in known]
    if bad:
        raise ScenarioError(f"--intersections {args.intersections}: {', '.join(bad)} not in {city}")
    if args.limit:
        ids = ids[:args.limit]
    if args.workers < 1:
        raise ScenarioError(f"--workers {args.workers}: allowed >= 1")
    if args.scheduler and args.scheduler_file:
        raise ScenarioError("--scheduler and --scheduler-file: allowed one of them")
    plan = BenchPlan(city_dir=city, out_dir=Path(args.out), intersections=tuple(ids),
                     controllers=_controllers(args.controllers),
                     penetrations=_list(args.penetrations, "penetrations", _share, "shares 0..1, e.g. 0.1,1/3,1"),
                     seeds=_list(args.seeds, "seeds", int, "integers, e.g. 1,2,3"), workers=args.workers,
                     keep_runs=args.keep_runs,
                     resources_dir=Path(args.resources) if args.resources else None,
                     scheduler=args.scheduler, scheduler_file=args.scheduler_file)
    from cosim.zoo.importer import check_draw

    for seed in plan.seeds:                  # the import's own ranges, before anything is written
        for p in plan.penetrations:
            check_draw(seed, p)
    con = console()
    reason = missing_reason()
    if reason:
        con.print(reason, highlight=False)
    cols = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
            TimeRemainingColumn())
    with Progress(*cols, console=con, transient=False) as prog:
        task = None

        def emit(kind: str, info: dict) -> None:
            nonlocal task
            if kind == "plan":
                done = info["runs"] - info["pending_runs"]
                task = prog.add_task(f"runs ({info['units']} units)", total=info["runs"], completed=done)
            elif kind == "cluster":
                con.print(f"Dask {info['address']}: {info['workers']} workers", highlight=False)
                for w in info["warnings"]:
                    con.print(f"warning: {w}", highlight=False)
            elif kind == "unit":
                t = info["task"]
                failed = sum(r["status"] != "done" for r in info["rows"])
                prog.update(task, advance=len(info["rows"]),
                            description=f"{t['intersection']} a{t['approach']} p{t['penetration']:.2f} s{t['seed']}"
                                        + (f" ({failed} failed)" if failed else ""))

        from cosim.dask_cluster import ClusterError

        try:
            run_bench(plan, emit)
        except ClusterError as exc:
            raise ScenarioError(str(exc)) from None
    return score_folder(Path(args.out), con)


def _cmd_score(args) -> int:
    from cosim.commands.console import console

    out = Path(args.bench_dir)
    if not out.is_dir():
        raise ScenarioError(f"{out}: no such bench folder")
    return score_folder(out, console())


def register_bench(zsub) -> None:
    """Add ``bench`` and ``score`` to the ``cosim zoo`` sub-commands."""
    b = zsub.add_parser("bench", help="run every intersection x approach x controller x penetration x seed and "
                                      "score it as IntersectionZoo does (resumable)")
    b.add_argument("dataset_dir", nargs="?", metavar="DATASET_DIR",
                   help="an IntersectionZoo city folder (default: $COSIM_ZOO_DIR or ../shared/intersectionzoo, "
                        "dataset/salt-lake-city)")
    b.add_argument("--out", "-o", required=True, help="the bench folder (resumed when it exists)")
    b.add_argument("--intersections", metavar="ID,...", help="only these ids (default: every id in the folder)")
    b.add_argument("--limit", type=int, default=0, help="only the first N of those ids")
    b.add_argument("--controllers", default="sumo,glosa,mpc", help="controllers (sumo, the baseline, always runs)")
    b.add_argument("--penetrations", default="0.1,1/3,1", help="shares of connected vehicles (default 0.1,1/3,1)")
    b.add_argument("--seeds", default="1,2,3", help="seeds (default 1,2,3: IntersectionZoo evaluates 3 times)")
    b.add_argument("--workers", type=int, default=1,
                   help="processes (default 1); with --scheduler local, the local Dask cluster's workers")
    b.add_argument("--scheduler", metavar="ADDRESS",
                   help="run the units on a Dask cluster: tcp://HOST:PORT, or 'local' for one on this machine")
    b.add_argument("--scheduler-file", metavar="FILE", help="the Dask cluster's scheduler file instead")
    b.add_argument("--keep-runs", action="store_true", help="keep each run folder (about 10 MB of fcd each)")
    b.add_argument("--resources", metavar="DIR", help="IntersectionZoo's resources/ folder")
    b.set_defaults(func=_cmd_bench)
    s = zsub.add_parser("score", help="the benchmark's score of a bench folder: table, score.csv, CDF figure")
    s.add_argument("bench_dir", metavar="BENCH_DIR")
    s.set_defaults(func=_cmd_score)
