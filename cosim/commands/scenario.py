"""`cosim scenario FILE`: one command from a scenario to the paper's evaluation (Section IV).

Runs every controller of ``run.controllers`` on every seed of ``run.seeds`` (``sumo``; ``glosa`` at
each of ``glosa.ranges_m``; ``ccc``; ``mpc``) in a process pool (one SUMO per process; workers import
cosim.runner themselves, this module never imports libsumo), then the offline energy stage on the
``mpc`` and ``ccc`` runs (in the same pool), Tables III/IV, the figures and ``runs/<name>/report.md``.

Best GLOSA range: the range with the lowest fuel (HBEFA4, SUMO's own emission model, mean per vehicle
and over the seeds); ties go to the shorter mean travel time. Fuel, not travel time, because GLOSA is
an eco-driving advisory and on this corridor signal timing fixes most of the travel time.

The jobs and their process pool are :mod:`cosim.commands.scenario_pool`.

Reuse: a run folder that is complete and whose input hash (scenario, controller options, code) is
unchanged is reused by :func:`cosim.runner.run_once`; ``--force`` recomputes. The energy stage is
reused when the stamp it leaves in RUN_DIR/energy/ (run input hash, [energy] settings, energy code and
data) is unchanged.
A stage that is not available in this checkout (no ``mpc`` planner, no energy stage) is skipped with
a line saying so, and the command then exits 1 instead of 0.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

from cosim import controllers
from cosim.settings.config import ScenarioError
from cosim.outdir import allow_names, check_output_folder, is_run_folder, make_dirs
from cosim.commands.scenario_pool import Job, run_all, run_energy_fn, write_tables_fn

EXIT_INCOMPLETE = 1
# What `cosim scenario` writes into its output folder: only such a folder (or an empty one) is used.
SCENARIO_ENTRIES = allow_names(("runs.csv", "summary.csv", "timing.json", "report.md", "tables", "figures",
                                "classes.csv", "runs_classes.csv"),
                               is_run_folder)


def process_age_s() -> float | None:
    """Seconds since this process started (Linux /proc), for the start-up share of the time split."""
    try:
        ticks = os.sysconf("SC_CLK_TCK")
        start = int(Path("/proc/self/stat").read_text().rsplit(")", 1)[1].split()[19]) / ticks
        uptime = float(Path("/proc/uptime").read_text().split()[0])
        return max(uptime - start, 0.0)
    except (OSError, ValueError, IndexError):
        return None


def list_scenarios(folder: Path) -> list[str]:
    return sorted(p.stem for p in folder.glob("*.toml"))


def resolve_file(arg: str) -> Path:
    """FILE as given, or a bare name looked up in scenarios/ (``cosim scenario corridor8``)."""
    p = Path(arg)
    if p.is_file():
        return p
    for cand in (Path("scenarios") / f"{arg}.toml", Path("scenarios") / arg):
        if cand.is_file():
            return cand
    folder = p.parent if p.parent.is_dir() and p.parent != Path(".") else Path("scenarios")
    names = list_scenarios(folder)
    listing = ", ".join(names) if names else "(none)"
    raise ScenarioError(f"no scenario '{arg}'. Scenarios in {folder}/: {listing} "
                        f"(run e.g. `make scenario NAME={names[0] if names else 'corridor8'}`)")


def default_out(name: str, sets: dict) -> Path:
    """``runs/<name>``, plus ``-set-<digest>`` when --set overrides change what runs (keys other than
    ``run.*``), so that an evaluation of other inputs never replaces the default one."""
    import hashlib

    rest = {k: v for k, v in sets.items() if not k.startswith("run.")}
    if not rest:
        return Path("runs") / name
    digest = hashlib.sha256(json.dumps(rest, sort_keys=True, default=str).encode()).hexdigest()[:8]
    return Path("runs") / f"{name}-set-{digest}"


def make_jobs(sc, out: Path, seeds: list[int], available: set[str]) -> list[Job]:
    """Every (controller, seed) run, in the controller table's run order (slowest families first, so
    the pool ends evenly); a family with ranges (GLOSA) gives one run per range."""
    jobs = []
    for ctrl in sorted(sc.run.controllers, key=controllers.run_rank):
        if ctrl not in available:
            continue
        row = controllers.entry(ctrl)
        for seed in seeds:
            for label, stem, rng in row.variants(sc):
                jobs.append(Job(label, ctrl, seed, out / f"{stem}-seed{seed}", rng))
    return jobs


def controller_availability(names: tuple[str, ...]) -> dict[str, str]:
    """Controllers that cannot run in this checkout, with the reason (the import error of the module
    their table row names)."""
    import importlib

    missing = {}
    for ctrl in names:
        row = controllers.find(ctrl)
        if row is not None and row.module:
            try:
                importlib.import_module(row.module)
            except ImportError as exc:
                missing[ctrl] = f"{type(exc).__name__}: {exc}"
    return missing


def finish(sc, out: Path, seeds: list[int], results: list[dict], notes: list[str], timing: dict) -> dict:
    """After the pool: per-run and per-controller tables, the GLOSA choice, Tables III/IV, figures and
    report.md. Returns what the CLI prints."""
    from cosim.results import report_md
    from cosim.figures import make_all

    runs = {(r["label"], r["seed"]): Path(r["out_dir"]) for r in results if r["kind"] == "run"}
    energy_done = {Path(r["out_dir"]) for r in results if r["kind"] == "energy"}
    per_run = report_md.per_run_table(runs) if runs else None
    best_glosa, glosa_tab = report_md.pick_glosa(per_run) if per_run is not None else (None, None)
    # the table's display order; GLOSA is shown at its chosen range
    shown_names = [best_glosa if row.name == "glosa" else row.name for row in controllers.CONTROLLERS]
    labels = [lb for lb in shown_names if lb and any(k[0] == lb for k in runs)]
    summary = report_md.controller_table(per_run, labels) if per_run is not None else None
    if per_run is not None:
        per_run.to_csv(out / "runs.csv", index=False)
        summary.to_csv(out / "summary.csv", index=False)
    # representative seed: the first one with a run of every shown controller
    rep_seed = next((s for s in seeds if all((lb, s) in runs for lb in labels)), seeds[0] if seeds else None)
    rep_runs = {lb: runs[(lb, rep_seed)] for lb in labels if (lb, rep_seed) in runs}
    t0 = time.perf_counter()
    tables_md = report_md.energy_tables(runs, seeds, energy_done, out, notes, sc.run.controllers,
                                        write_tables_fn())
    t1 = time.perf_counter()
    shown = per_run[per_run.controller.isin(labels) | per_run.controller.str.startswith("glosa@")] \
        if per_run is not None else None
    figures, fig_notes = make_all(sc, rep_runs, shown, out / "figures", best_glosa)
    for n in fig_notes:
        notes.append(n)
    t2 = time.perf_counter()
    replay = _replay_snapshot(sc, rep_runs, out / "figures")
    t3 = time.perf_counter()
    timing.update({"tables_s": t1 - t0, "figures_s": t2 - t1, "replay_snapshot_s": t3 - t2})
    try:                  # why a short GLOSA range drives as plain sumo, measured on the sumo run (issue 30)
        from cosim.results.glosa_reach import report_lines

        reach = report_lines(sc, runs.get(("sumo", rep_seed)), sc.glosa.ranges_m) if best_glosa else []
    except Exception as exc:              # a measurement must not cost the report; the reason goes into it
        reach = [f"*GLOSA reach not measured: {type(exc).__name__}: {exc}*", ""]
    report_md.write_report(out, sc, summary=summary, glosa=glosa_tab, best_glosa=best_glosa, figures=figures,
                           tables_md=tables_md, notes=notes, timing=timing, rep_seed=rep_seed,
                           rep_run=rep_runs.get("mpc") or next(iter(rep_runs.values()), None), replay=replay,
                           glosa_reach=reach)
    timing["report_s"] = time.perf_counter() - t3
    (out / "timing.json").write_text(json.dumps(timing, indent=2))
    heads, rows = (report_md.format_rows(summary, report_md.TERMINAL_COLUMNS) if summary is not None
                   else ([], []))
    glosa_note = None
    if best_glosa:
        g = glosa_tab.set_index("controller")
        glosa_note = ("GLOSA range chosen by lowest mean HBEFA4 fuel: " + ", ".join(
            f"{('[bold]' + k + '[/]') if k == best_glosa else k} {g.loc[k, 'fuel_sumo_g']:.1f} g"
            for k in g.index))
    return {"scenario": sc.name, "seeds": seeds, "summary_columns": heads, "summary_rows": rows,
            "glosa_note": glosa_note, "timing": timing, "figures": figures, "energy_lines": []}


def _replay_snapshot(sc, rep_runs: dict[str, Path], folder: Path) -> tuple[Path | None, str]:
    """One sumo-gui image of every shown controller (mpc first) as the mpc front reaches light 1
    (cosim.replay.media.report_snapshot); skipped with its reason without a display or Xvfb."""
    from cosim.replay.media import report_snapshot

    if not rep_runs:
        return None, "replay snapshot skipped: no runs"
    first = min(rep_runs, key=controllers.run_rank)          # the proposed system (mpc), then the report's order
    runs = {lb: rep_runs[lb] for lb in sorted(rep_runs, key=lambda lb: lb != first)}
    try:
        return report_snapshot(runs, folder, sc.corridor.signal_spacing_m - 20.0)
    except Exception as exc:     # an image must not cost the report; the reason goes into it
        return None, f"replay snapshot failed: {type(exc).__name__}: {exc}"


# ---- CLI ---------------------------------------------------------------------------------------------
def _cmd_scenario(args) -> int:
    from cosim.settings.config import load_scenario
    from cosim.commands.console import console, escape, parse_sets
    from cosim.results.traffic_report import finish_traffic, is_traffic

    t_enter = time.perf_counter()
    startup_s = process_age_s()
    con = console()            # wide when the output is a file (make's log): tables are never cut
    sets = parse_sets(args.set)
    sc = load_scenario(resolve_file(args.file), sets)
    seeds = list(args.seeds or sc.run.seeds)
    out = Path(args.out) if args.out else default_out(sc.name, sets)
    check_output_folder(out, SCENARIO_ENTRIES, "what `cosim scenario` writes")
    make_dirs(out)
    notes: list[str] = []          # stages that are unavailable or failed: loud, in the terminal and the report

    def loud(text: str, tag: str = "stage unavailable") -> None:
        notes.append(text)
        con.print(f"[bold red]\\[{tag}][/] {escape(text)}", highlight=False)

    missing = controller_availability(sc.run.controllers)
    for ctrl, why in missing.items():
        loud(f"controller '{ctrl}' cannot run in this checkout ({why}); its runs, and everything built on "
             f"them, are skipped")
    have_energy = run_energy_fn() is not None
    if not have_energy:
        loud("energy stage: no cosim.energy module defines run_energy(run_dir); Figs. 9-12 and Tables III/IV "
             "are skipped")
    energy_labels = {c for c in sc.run.controllers if controllers.entry(c).energy_stage and c not in missing} \
        if have_energy else set()
    if is_traffic(sc):     # the energy stage is the paper's evaluation of one platoon
        energy_labels = set()
    jobs = make_jobs(sc, out, seeds, set(sc.run.controllers) - set(missing))
    con.print(f"[bold]{sc.name}[/]: {len(jobs)} runs ({', '.join(sorted({j.label for j in jobs}))}) x seeds "
              f"{seeds}, energy stage on {', '.join(sorted(energy_labels)) or 'nothing'}, {args.workers} workers "
              f"-> {out}/")
    pool = _run_with_progress(con, sc, jobs, args.workers, args.force, energy_labels)
    for f in pool["failures"]:
        notes.append(f"FAILED {f['what']} seed {f['seed']}: {f['error']}")
        con.print(f"[bold red]FAILED[/] {f['what']} seed {f['seed']}: {escape(f['error'])}", highlight=False)
    for r in pool["results"]:
        for p in r.get("removed_tmp", []):
            con.print(f"removed {escape(p)}: a temporary folder left by a run that was killed", highlight=False)
        if r.get("beats_bound"):
            loud(f"{r['label']} seed {r['seed']}: {len(r['beats_bound'])} vehicles beat their own lower bound "
                 f"({'; '.join(r['beats_bound'][:3])}): a bug in cosim.results.bound or the simulation", "wrong number")
        from cosim.results.metrics import run_end_text

        if r.get("unfinished") and is_traffic(sc):     # on a road network, trips in progress at the end
            con.print(f"[dim]{r['label']} seed {r['seed']}: {r['unfinished']} trips still under way when the run "
                      f"ended at {escape(run_end_text(sc))} (means are over the finished ones)[/]", highlight=False)
        elif r.get("unfinished"):
            loud(f"{r['label']} seed {r['seed']}: {r['unfinished']} vehicles did not finish within "
                 f"{run_end_text(sc)}; their means are over the others", "unfinished")
    timing = {"startup_s": startup_s, "pool_wall_s": pool["pool_wall_s"],
              "run_jobs_s": sum(r["job_s"] for r in pool["results"] if r["kind"] == "run"),
              "energy_jobs_s": sum(r["job_s"] for r in pool["results"] if r["kind"] == "energy"),
              "sumo_runs_wall_s": sum(r["run_wall_s"] for r in pool["results"]
                                      if r["kind"] == "run" and r["label"] == "sumo"),
              "runs_reused": sum(1 for r in pool["results"] if r["kind"] == "run" and r["reused"]),
              "runs_total": len(jobs), "workers": args.workers, "seeds": seeds,
              "before_pool_s": None}
    timing["before_pool_s"] = pool["started_s"] - t_enter
    if is_traffic(sc):        # a user's network or demand without a platoon: per vehicle class
        rep = finish_traffic(sc, out, seeds, pool["results"], notes, timing)
    else:
        rep = finish(sc, out, seeds, pool["results"], notes, timing)
    _print_summary(con, rep)
    timing_total = (startup_s or 0.0) + time.perf_counter() - t_enter
    con.print(f"[dim]total {timing_total:.1f} s: start-up {startup_s or 0:.1f} s, runs+energy pool "
              f"{pool['pool_wall_s']:.1f} s (run jobs {timing['run_jobs_s']:.1f} s, energy jobs "
              f"{timing['energy_jobs_s']:.1f} s over {args.workers} workers), tables {rep['timing']['tables_s']:.1f} s, "
              f"figures {rep['timing']['figures_s']:.1f} s, report {rep['timing']['report_s']:.1f} s[/]")
    con.print(f"report: [bold]{out / 'report.md'}[/]")
    return EXIT_INCOMPLETE if notes else 0


def _run_with_progress(con, sc, jobs, workers: int, force: bool, energy_labels: set[str]) -> dict:
    from contextlib import contextmanager

    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    cols = (TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
            TextColumn("{task.fields[last]}"))

    @contextmanager
    def display(total: int):
        with Progress(*cols, console=con, transient=False) as bar:
            task = bar.add_task("runs + energy", total=total, last="")
            yield lambda done, n, text: bar.update(task, completed=done, total=n, last=text)

    started = time.perf_counter()
    pool = run_all(sc, jobs, workers, force, energy_labels, display)
    pool["started_s"] = started
    return pool


def _print_summary(con, rep: dict) -> None:
    from rich.table import Table

    tab = Table(title=f"{rep['scenario']}: means per vehicle over seeds {rep['seeds']}", box=None, header_style="bold",
                padding=(0, 1), pad_edge=False, show_edge=False,
                caption=rep.get("caption") or (
                    "travel, front bound (the front vehicle's travel-time lower bound), own bound (mean of every "
                    "vehicle's own bound) in s; ratio = travel/front bound; fuel in g: HBEFA = "
                    "SUMO's HBEFA4, HEV = energy stage (RL, SOC-corrected); red/coll/ovr = red-light "
                    "violations, collisions, SUMO overrides (sums)"), caption_justify="left")
    for head in rep["summary_columns"]:
        tab.add_column(head, justify="left" if head == "controller" else "right", no_wrap=True)
    for row in rep["summary_rows"]:
        tab.add_row(*row)
    con.print(tab)
    if rep.get("glosa_note"):
        con.print(rep["glosa_note"])
    for line in rep.get("energy_lines", []):
        con.print(line)


def register(subparsers) -> None:
    p = subparsers.add_parser("scenario", help="every controller x every seed, energy stage, tables, figures and "
                                               "report.md into runs/<name>/")
    p.add_argument("file", help="scenario TOML file (or a name in scenarios/)")
    p.add_argument("--seeds", type=int, nargs="+", help="seeds to run (default: the scenario's run.seeds)")
    p.add_argument("--workers", type=int, default=max(1, os.cpu_count() or 1),
                   help="processes (one SUMO each; default: every core)")
    p.add_argument("--force", action="store_true", help="recompute runs and energy even if they are up to date")
    p.add_argument("--out", help="output folder (default runs/<name>, runs/<name>-set-<digest> with --set "
                                 "overrides other than run.*); only a folder of cosim's own outputs is used")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a scenario key (repeatable)")
    p.set_defaults(func=_cmd_scenario)
