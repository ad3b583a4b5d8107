"""``cosim sweep-report``: each metric against the swept key, one line per controller, with 95 % bands.

Lines are means over seeds; the shaded band is the 95 % confidence interval of that mean (Student t,
:func:`cosim.results.classes.mean_ci95`). ``report.series`` (a swept key) splits each controller's line by
its value ("mpc, statistical"); a controller whose runs give the same numbers at every value of it
(it does not read the key: sumo and glosa do not read ``spat.forecast``) keeps one line. The other
swept keys that do not follow from the x key (e.g. an independent second grid axis) split the figures
into facets, one file set per combination. Figures are sized for one paper column (3.4 in wide, 8 pt text) and written as PNG
(300 dpi) and PDF into ``OUT/report/``. Uses matplotlib's object API (no pyplot, no global state).
"""

from __future__ import annotations

import matplotlib

import math
import re
from pathlib import Path

from cosim import controllers as controller_table
from cosim.results.columns_tables import SWEEP
from cosim.sweep.results import METRIC_COLUMNS, build_table, write_table
from cosim.sweep.spec import SweepError, SweepSpec

COLUMN_WIDTH_IN = 3.4
LABELS = {c.name: c.label for c in SWEEP.columns if c.label}     # from the table of output columns
UNITS = (("_mps2", "m/s$^2$"), ("_mps", "m/s"), ("_kw", "kW"), ("_w", "W"), ("_kg", "kg"), ("_m", "m"),
         ("_s", "s"), ("_g", "g"))
MARKERS = "osD^vP*X"
LINESTYLES = ("-", "--", "-.", ":")


def axis_label(key: str) -> str:
    """``signals.green_s`` -> ``signals.green [s]`` (unit from the name's suffix)."""
    for suffix, unit in UNITS:
        if key.endswith(suffix):
            return f"{key[: -len(suffix)]} [{unit}]"
    return key


def _facets(df, x: str, keys: tuple[str, ...]) -> list[str]:
    """Swept keys other than ``x`` that are not a function of ``x`` (they split the plots)."""
    out = []
    for k in keys:
        if k == x:
            continue
        col = df[k].map(repr)
        if col.groupby(df[x].map(repr)).nunique().max() > 1:
            out.append(k)
    return out


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.=-]+", "_", text).strip("_")


def sweep_report(spec: SweepSpec, out_dir: Path, x: str | None = None,
                 metrics: list[str] | None = None, notes: list[str] | None = None) -> list[Path]:
    """Draw the report of ``spec`` from the point files in ``out_dir``; return the files written.
    ``notes`` (if given) receives one line per output left out or drawn empty, saying why
    (:mod:`cosim.sweep.report_notes`)."""
    import pandas as pd

    from cosim.sweep.report_notes import empty_metric_note, remove_stale, share_notes

    notes = [] if notes is None else notes
    out_dir = Path(out_dir)
    x = x or spec.report_x
    if x not in spec.swept_keys:
        raise SweepError(f"{spec.path}: --x {x!r}: allowed one of the swept keys {', '.join(spec.swept_keys)}")
    metrics = list(metrics or spec.report_metrics)
    for m in metrics:
        if m not in METRIC_COLUMNS:
            raise SweepError(f"--metric {m!r}: allowed {', '.join(METRIC_COLUMNS)}")
    df = build_table(spec, out_dir)
    ok = df[df["status"] == "done"].copy()
    if ok.empty:
        raise SweepError(f"{out_dir}: no finished points of {spec.path}: run `cosim sweep {spec.path}` first")
    write_table(df, out_dir)
    if not all(isinstance(v, (int, float)) for v in ok[x]):
        raise SweepError(f"{spec.path}: swept key {x!r} is not numeric: allowed a numeric key on the x axis")
    series = spec.report_series
    facet_keys = [k for k in _facets(ok, x, spec.swept_keys) if k != series]
    groups = ok.groupby([ok[k].map(repr) for k in facet_keys], sort=True) if facet_keys else [((), ok)]
    report = out_dir / "report"
    report.mkdir(parents=True, exist_ok=True)
    order = [c.label for c in spec.controllers]
    files = []
    for key, sub in groups:
        # the facet values are reprs: a string shows without its quotes (actuated, not 'actuated')
        key = tuple(v.strip("'") for v in (key if isinstance(key, tuple) else (key,)))
        tag = "_".join(f"{k.split('.')[-1]}={v}" for k, v in zip(facet_keys, key))
        for m in metrics:
            stem = _slug(f"{m}_vs_{x.split('.')[-1]}" + (f"_{tag}" if tag else ""))
            fig = _figure(sub, x, m, order, title=", ".join(f"{k}={v}" for k, v in zip(facet_keys, key)),
                          series=series)
            if not any(math.isfinite(v) for v in pd.to_numeric(sub[m], errors="coerce").dropna()):
                notes.append(empty_metric_note(m, stem))
            for ext in ("png", "pdf"):
                path = report / f"{stem}.{ext}"
                # Exactly one column wide: never a tight bbox, whatever another module set globally.
                with matplotlib.rc_context({"savefig.bbox": "standard"}):
                    fig.savefig(path, dpi=300)
                files.append(path)
    from cosim.sweep.class_effects import write_effects_table
    from cosim.sweep.class_plots import class_figures
    from cosim.sweep.spat_report import write_forecast_table
    from cosim.sweep.wake_reach import write_reach_table

    files += class_figures(ok, spec.swept_keys, order, report)
    files += write_effects_table(ok, spec.swept_keys, out_dir)
    files += write_forecast_table(ok, spec.swept_keys, out_dir)
    files += write_reach_table(ok, spec.swept_keys, out_dir)
    notes += share_notes(ok, spec.swept_keys, out_dir, {p.name for p in files})
    notes += remove_stale(out_dir, {p.name for p in files})
    return files


def _lines(df, x: str, metric: str, order: list[str], series: str):
    """(label, rows, controller number, series number) of each line: one per controller, split by
    ``series`` unless the controller's metric is the same (to 1e-9, relative) at every value of it
    wherever two were run for the same x and seed; the merged line then keeps one row per x and seed
    (the repeats are the same runs, not more samples)."""
    out = []
    name = series.split(".")[-1]
    for ci, ctrl in enumerate(c for c in order if c in set(df["controller"])):
        rows = df[df["controller"] == ctrl]
        values = sorted(set(rows[series].map(repr))) if series else []
        if len(values) > 1:
            piv = rows.pivot_table(index=[x, "seed"], columns=rows[series].map(repr), values=metric)
            both = piv[piv.notna().sum(axis=1) > 1]
            spread = (both.max(axis=1) - both.min(axis=1)).abs() / both.abs().max(axis=1).clip(lower=1e-12)
            if both.empty or not (spread <= 1e-9).all():
                out += [(f"{ctrl}, {name}={v.strip(chr(39))}", rows[rows[series].map(repr) == v], ci, si)
                        for si, v in enumerate(values)]
                continue
            rows = rows.drop_duplicates(subset=[x, "seed"])
        out.append((ctrl, rows, ci, 0))
    return out


def _figure(df, x: str, metric: str, order: list[str], title: str = "", series: str = ""):
    from matplotlib.figure import Figure

    from cosim.results.classes import mean_ci95

    fig = Figure(figsize=(COLUMN_WIDTH_IN, 2.8), layout="constrained")
    ax = fig.add_subplot()
    n_seeds = int(df["seed"].nunique())
    colors = matplotlib.rcParams["axes.prop_cycle"].by_key()["color"]
    shown = [c for c in order if c in set(df["controller"])]          # _lines' controller numbers
    for i, (label, rows, ci, si) in enumerate(_lines(df, x, metric, order, series)):
        stats = [(xv, *mean_ci95(g[metric].tolist())) for xv, g in rows.groupby(x)]
        if not stats or all(math.isnan(m) for _, m, _ in stats):
            continue
        xs = [float(xv) for xv, _, _ in stats]
        ms = [m for _, m, _ in stats]
        hw = [0.0 if math.isnan(h) else h for _, _, h in stats]
        # colour, marker and line style of the controller's row (cosim.controllers); a second range of
        # the same family (glosa@100, glosa@300) or a series value takes the next marker and line style
        row = controller_table.find(shown[ci])
        k = si if series else ci
        own = row is not None and not series and sum(controller_table.find(c) is row for c in shown) == 1
        line, = ax.plot(xs, ms, marker=row.marker if own else MARKERS[k % len(MARKERS)], ms=4, mfc="none", mew=0.9,
                        lw=1.1, ls=row.linestyle if own else LINESTYLES[k % len(LINESTYLES)],
                        color=row.color if row is not None else colors[ci % len(colors)], label=label)
        if n_seeds > 1:
            ax.fill_between(xs, [m - h for m, h in zip(ms, hw)], [m + h for m, h in zip(ms, hw)],
                            color=line.get_color(), alpha=0.18, lw=0)
    if metric == "mean_travel_time_s" and "mean_travel_time_lb_s" in df:
        lb = df.groupby(x)["mean_travel_time_lb_s"].mean().sort_index()
        if lb.notna().any():
            ax.plot(lb.index.to_numpy(dtype=float), lb, color="0.3", ls=(0, (1, 1)), lw=1.6, label="lower bound")
    ticks = sorted(set(float(v) for v in df[x]))
    if len(ticks) <= 10:
        ax.set_xticks(ticks, [f"{t:g}" for t in ticks])
    ax.set_xlabel(axis_label(x), fontsize=8)
    ax.set_ylabel(LABELS.get(metric, axis_label(metric)), fontsize=8)
    ax.tick_params(labelsize=7)
    ax.grid(True, lw=0.4, alpha=0.5)
    if title:
        ax.set_title(title, fontsize=8)
    spread = f"lines: mean over {n_seeds} seeds, bands: 95 % CI (t)" if n_seeds > 1 else "1 seed, no interval"
    if ax.get_legend_handles_labels()[0]:          # no line (no data): no legend, and no matplotlib warning
        fig.legend(loc="outside upper center", fontsize=6.5, frameon=False, ncol=2 if series else 4, title=spread,
                   title_fontsize=6.5, handlelength=2.6, columnspacing=1.0)
    if not math.isfinite(float(df[metric].max() if len(df) else math.nan)):
        ax.text(0.5, 0.5, "no data", transform=ax.transAxes, ha="center", fontsize=8)
    return fig
