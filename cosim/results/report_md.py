"""runs/<name>/report.md: the scenario's evaluation on one page (tables, figures, scenario, versions).

Data helpers (:func:`per_run_table`, :func:`controller_table`) turn run folders into the numbers shown
by `cosim scenario` and the report; :func:`write_report` renders markdown. Nothing here prints.
"""

from __future__ import annotations

import json
import platform
from pathlib import Path

import pandas as pd

from cosim.results.columns_tables import COMPARE

# (runs.csv column, header, format): headers and formats from the table of output columns
SUMMARY_COLUMNS = tuple((c, COMPARE.column(c).label, COMPARE.column(c).fmt) for c in (
    "travel_time_s", "travel_lb_s", "travel_over_lb", "travel_time_lb_s", "stops", "stopped_time_s", "fuel_sumo_g",
    "fuel_hev_g", "min_gap_m", "red_light_violations", "collisions", "overrides", "run_wall_s"))
PAPER_MAP = (
    ("Fig. 6", "fig06_mpc", "distance-time, proposed MPC"),
    ("Fig. 7", "fig07_ccc (and fig07_sumo, fig07_glosa)", "distance-time, baselines"),
    ("Fig. 8", "fig08_speed_profiles", "speed profiles of v0, v2, v4, v5 (the paper's vehicles 1, 3, 5, 6)"),
    ("Fig. 9", "fig09_speed_tracking", "speed tracking, v1 and v6 (the paper's vehicles 2 and 7)"),
    ("Fig. 10", "fig10_soc", "SOC per strategy"),
    ("Fig. 11", "fig11_power_split", "engine/battery power split"),
    ("Fig. 12", "fig12_engine_points", "engine operating points on the fuel map"),
    ("Table III", "tables/ (energy stage)", "fuel (SOC-corrected) and travel time, v1 and v6 (paper: 2 and 7)"),
    ("Table III (ablation)", "tables/table3_ablation (energy stage)", "the paper's own lower level (RL-paper): "
     "what it is charged and why it fails; not a system row of Table III"),
    ("Table IV", "tables/ (energy stage)", "computation time"),
    ("(new)", "fig13_fuel_travel_vs_bound", "every controller against the front vehicle's travel-time bound"),
)


TIMING_LABELS = {
    "startup_s": "start-up: process start to the command [s]", "before_pool_s": "load and checks [s]",
    "pool_wall_s": "runs + energy stage, pool wall time [s]", "run_jobs_s": "run jobs, summed over workers [s]",
    "energy_jobs_s": "energy jobs, summed over workers [s]", "tables_s": "Tables III/IV [s]",
    "figures_s": "figures [s]", "sumo_runs_wall_s": "reference: the bare `sumo` runs, summed [s]",
    "runs_reused": "runs reused", "runs_total": "runs", "workers": "worker processes", "seeds": "seeds",
    "report_s": "report.md [s]", "replay_snapshot_s": "replay snapshot in sumo-gui [s]",
}


def energy_fuel_g(run_dir: Path, strategy: str = "rl") -> float | None:
    """Mean SOC-corrected HEV fuel per vehicle [g] of ``strategy`` from RUN_DIR/energy/energy.csv."""
    path = Path(run_dir) / "energy" / "energy.csv"
    if not path.is_file():
        return None
    en = pd.read_csv(path)
    col = next((c for c in ("fuel_corrected_g", "fuel_soc_corrected_g", "corrected_fuel_g", "fuel_g")
                if c in en.columns), None)
    if col is None or "strategy" not in en.columns:
        return None
    sel = en[en.strategy == strategy]
    return float(sel[col].mean()) if len(sel) else None


def per_run_table(run_dirs: dict[tuple[str, int], Path]) -> pd.DataFrame:
    """One row per run folder: the means of :func:`cosim.commands.console.compare_table` (with travel_time_lb_s,
    the mean of every vehicle's own travel-time bound) plus travel_lb_s (the scenario-level bound of the
    front vehicle, summary.json ``lower_bound.front_travel_time_lb_s``), travel_over_lb, fuel_hev_g
    (energy stage, RL) and run_wall_s (the run's wall time, timing.json)."""
    from cosim.commands.console import compare_table

    keys = list(run_dirs)
    df = compare_table([run_dirs[k] for k in keys])
    df["controller"] = [k[0] for k in keys]
    walls, hev = [], []
    for k in keys:
        walls.append(_run_wall_s(run_dirs[k]))
        hev.append(energy_fuel_g(run_dirs[k]))
    df["travel_lb_s"] = df.lower_bound_s
    df["travel_over_lb"] = df.travel_time_s / df.travel_lb_s
    df["run_wall_s"] = walls
    df["fuel_hev_g"] = pd.array(hev, dtype="Float64").astype(float)
    return df


def _run_wall_s(run_dir: Path) -> float:
    """A run's wall time [s]: timing.json, else the manifest (runs made before timing.json existed)."""
    for name in ("timing.json", "manifest.json"):
        try:
            return float(json.loads((Path(run_dir) / name).read_text())["wall_s"])
        except (OSError, ValueError, KeyError, TypeError):
            continue
    return float("nan")


def pick_glosa(per_run: pd.DataFrame) -> tuple[str | None, pd.DataFrame]:
    """The best GLOSA range: lowest HBEFA4 fuel (mean per vehicle and over seeds), ties to the shorter
    mean travel time; and the per-range table (means over seeds)."""
    g = per_run[per_run.controller.str.startswith("glosa@")]
    if g.empty:
        return None, g
    tab = (g.groupby("controller")[["fuel_sumo_g", "travel_time_s", "stops"]].mean()
           .sort_values(["fuel_sumo_g", "travel_time_s"]))
    return str(tab.index[0]), tab.reset_index()


def energy_tables(runs: dict, seeds: list[int], energy_done: set[Path], out: Path, notes: list[str],
                  want: tuple[str, ...], write_tables) -> list:
    """Tables III/IV (``write_tables`` of cosim.energy) for every seed whose mpc and ccc runs both have
    energy output, into out/tables/seed<k>/; returns (title, markdown) pairs of the first seed's tables
    for the report, and adds a note when the scenario asks for them but they cannot be made."""
    pairs = [(s, runs[("mpc", s)], runs[("ccc", s)]) for s in seeds
             if ("mpc", s) in runs and ("ccc", s) in runs
             and runs[("mpc", s)] in energy_done and runs[("ccc", s)] in energy_done]
    if not {"mpc", "ccc"} <= {k[0] for k in runs} and not {"mpc", "ccc"} <= set(want):
        return []                  # the scenario does not ask for both: nothing to compare
    if write_tables is None:
        notes.append("Tables III/IV: no cosim.energy module defines write_tables(mpc_run, ccc_run, out_dir)")
        return []
    if not pairs:
        notes.append("Tables III/IV: need an mpc and a ccc run of the same seed with energy-stage output")
        return []
    md = []
    for seed, mpc_run, ccc_run in pairs:
        folder = out / "tables" / f"seed{seed}"
        folder.mkdir(parents=True, exist_ok=True)
        write_tables(mpc_run, ccc_run, folder)
        if not md:
            for f in sorted(folder.glob("*.md")):
                lines = f.read_text().strip().splitlines()
                title = f.stem
                if lines and lines[0].startswith("#"):         # the table's own title becomes the section's
                    title, lines = lines[0].lstrip("# ").strip(), lines[1:]
                md.append((f"{title} (seed {seed}; [every seed](tables/))", "\n".join(lines).strip()))
            if not md:
                for f in sorted(folder.glob("*.csv")):
                    md.append((f"{f.stem} (seed {seed})", df_markdown(pd.read_csv(f))))
    return md


def controller_table(per_run: pd.DataFrame, labels: list[str]) -> pd.DataFrame:
    """Means over seeds of ``per_run`` for ``labels`` (in that order), with the number of seeds."""
    cols = [c for c, _, _ in SUMMARY_COLUMNS if c in per_run.columns]
    g = per_run[per_run.controller.isin(labels)].groupby("controller")
    tab = g[cols].mean()
    tab["seeds"] = g.size()
    return tab.reindex([lb for lb in labels if lb in tab.index]).reset_index()


# the terminal's short version (80 columns)
TERMINAL_COLUMNS = (("travel_time_s", "travel", "{:.1f}"), ("travel_lb_s", "front bound", "{:.1f}"),
                    ("travel_over_lb", "ratio", "{:.3f}"), ("travel_time_lb_s", "own bound", "{:.1f}"), ("stops", "stops", "{:.2f}"),
                    ("fuel_sumo_g", "HBEFA", "{:.1f}"), ("fuel_hev_g", "HEV", "{:.1f}"),
                    ("red_light_violations", "red", "{:.0f}"), ("collisions", "coll", "{:.0f}"),
                    ("overrides", "ovr", "{:.0f}"))


def format_rows(tab: pd.DataFrame, columns=SUMMARY_COLUMNS) -> tuple[list[str], list[list[str]]]:
    heads = ["controller", "seeds"] + [h for c, h, _ in columns if c in tab.columns]
    rows = []
    for r in tab.to_dict("records"):
        cells = [str(r["controller"]), str(r["seeds"])]
        for c, _, fmt in columns:
            if c in tab.columns:
                cells.append("–" if pd.isna(r[c]) else fmt.format(r[c]))
        rows.append(cells)
    return heads, rows


def md_table(heads: list[str], rows: list[list[str]]) -> str:
    out = ["| " + " | ".join(heads) + " |", "|" + "|".join("---" for _ in heads) + "|"]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(out)


def df_markdown(df: pd.DataFrame, floatfmt: str = "{:.2f}") -> str:
    heads = [str(c) for c in df.columns]
    rows = [[(floatfmt.format(v) if isinstance(v, float) else str(v)) for v in r] for r in df.itertuples(index=False)]
    return md_table(heads, rows)


def versions(run_dir: Path | None) -> dict[str, str]:
    import matplotlib

    out = {}
    if run_dir is not None:
        out.update(json.loads((Path(run_dir) / "manifest.json").read_text()).get("versions", {}))
    out["matplotlib"] = matplotlib.__version__
    out["python"] = platform.python_version()
    out["platform"] = platform.platform()
    return out


def _scenario_block(sc) -> str:
    c, s, p = sc.corridor, sc.signals, sc.platoon
    lines = [f"- **{sc.name}**: {sc.description}",
             f"- corridor: {c.signal_count} lights every {c.signal_spacing_m:g} m (segment 0-{sc.segment_end_m:g} m), "
             f"speed limit {c.speed_limit_mps:g} m/s",
             f"- signals: red {s.red_s:g} s then green {s.green_s:g} s (yellow {s.yellow_s:g} s), offset "
             f"{s.offset_s:g} s + {s.offset_step_s:g} s per light",
             f"- platoon: {p.vehicles} vehicles, gaps U{list(p.gap_m)} m, speeds U{list(p.speed_mps)} m/s; "
             f"step {sc.sim.step_s:g} s",
             f"- seeds {list(sc.run.seeds)}, controllers {list(sc.run.controllers)}, GLOSA ranges "
             f"{[f'{r:g}' for r in sc.glosa.ranges_m]} m",
             f"- scenario digest `{sc.digest()}`; every key: `manifest.json` of any run folder"]
    return "\n".join(lines)


def _replay_block(out: Path, png: Path | None, caption: str) -> list[str]:
    """The replay snapshot (cosim.replay.media.report_snapshot) or the note why it is missing."""
    return ([f"![replay]({png.relative_to(out)})", "", caption, ""] if png is not None else [f"*{caption}*", ""])


def write_report(out: Path, sc, *, summary: pd.DataFrame, glosa: pd.DataFrame | None, best_glosa: str | None,
                 figures: list, tables_md: list[tuple[str, str]], notes: list[str], timing: dict,
                 rep_seed: int | None, rep_run: Path | None,
                 replay: tuple[Path | None, str] | None = None, glosa_reach: list[str] | None = None) -> Path:
    """Write ``out``/report.md and return its path (``glosa_reach``: the lines of
    :func:`cosim.results.glosa_reach.report_lines` under the GLOSA range table)."""
    heads, rows = format_rows(summary)
    md = [f"# {sc.name}: evaluation report", "",
          "Generated by `cosim scenario` (one command: `make scenario NAME=" + sc.name + "`). Paper: Liu et al., "
          "Section IV. Travel time and fuel are means over the vehicles that finished (inside the measured "
          "segment, paired: the same vehicles under every controller), then over seeds.", ""]
    if notes:
        md += ["## Incomplete", "", *[f"- **{n}**" for n in notes], ""]
    md += ["## Scenario", "", _scenario_block(sc), "",
           "## Controllers (means over seeds)", "", md_table(heads, rows), "",
           "*bound*: the scenario's travel-time lower bound for each vehicle (cosim.results.bound, no controller can "
           "beat it); *fuel HBEFA4*: SUMO's conventional-car fuel of the same trajectory; *fuel HEV*: the "
           "energy stage's SOC-corrected fuel of the parallel HEV under the RL strategy (mpc/ccc runs only); "
           "*overrides*: steps where SUMO's safety net changed a commanded speed.", ""]
    if glosa is not None and len(glosa):
        md += ["### GLOSA range", "", f"Selected: **{best_glosa}**: lowest HBEFA4 fuel (mean per vehicle and "
               "over seeds), ties to the shorter travel time.", "", df_markdown(glosa, "{:.2f}"), ""]
        md += list(glosa_reach or [])
    if tables_md:
        md += ["## Tables III and IV (energy stage), and the paper's lower level as an ablation", ""]
        for title, body in tables_md:
            md += [f"### {title}", "", body, ""]
    md += ["## Figures", ""]
    if rep_seed is not None:
        md += [f"Figures 6-12 show seed {rep_seed} (the first seed); Fig. 13 shows every seed.", ""]
    for f in figures:
        png = f.paths[0].relative_to(out) if f.paths else None
        pdf = f" ([PDF]({f.paths[1].relative_to(out)}))" if len(f.paths) > 1 else ""
        md += [f"### {f.paper}: {f.stem}", "", f"![{f.stem}]({png})", "", f.caption + pdf, ""]
    md += ["## Where the paper's results are", "", md_table(["paper", "here", "what"], [list(r) for r in PAPER_MAP]),
           "", "## Replay", "", f"`cosim replay {rep_run}` opens a run in sumo-gui; `cosim export RUN_DIR DEST` writes "
           "a self-contained SUMO folder (net, routes, vTypes, run.sumocfg, replay.sumocfg).", "",
           *(_replay_block(out, *replay) if replay else []),
           "## Time", "", md_table(["phase", "value"], [[TIMING_LABELS.get(k, k), f"{v:.2f}" if isinstance(v, float)
                                                        else str(v)] for k, v in timing.items()]), "",
           "## Software", "", md_table(["package", "version"], [[k, v] for k, v in versions(rep_run).items()]), ""]
    path = out / "report.md"
    path.write_text("\n".join(md))
    return path
