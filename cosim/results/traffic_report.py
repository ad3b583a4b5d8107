"""`cosim scenario` on mixed traffic and users' networks: per-class tables, time-space figures, report.

The paper's evaluation (Tables III-IV, Figs. 6-13, the energy stage) is about one platoon on the
generated corridor. A scenario with demand and no platoon, or a user's own network, is evaluated per
vehicle class instead (:mod:`cosim.results.classes`): every controller on every seed on the same vehicles,
then per (controller, class) the mean and 95 % t-interval over seeds of travel time, delay, stops,
hard brakings and fuel, the safety counts summed, and one time-space figure along the busiest route
per controller (:mod:`cosim.figures.timespace`). Outputs in the scenario folder: ``classes.csv``
(aggregates), ``runs_classes.csv`` (one row per run and class), ``figures/timespace_<controller>.*``
and ``report.md``.
"""

from __future__ import annotations

import json
from pathlib import Path

from cosim.results.class_table import METRICS, aggregate, cell, read_class_rows


# what the terminal summary shows (report.md and classes.csv have every metric)
TERMINAL = ("mean_travel_time_s", "mean_delay_s", "stops_per_vehicle", "fuel_per_km_g", "red_light_violations",
            "collisions")


def is_traffic(sc) -> bool:
    """True for a scenario evaluated per vehicle class (a user's network, or demand without a platoon)."""
    return bool(sc.network.external) or sc.platoon.vehicles == 0


def _md_table(agg) -> list[str]:
    heads = ["controller", "class", "runs", "vehicles", "left out"] + [h for _, h, _ in METRICS]
    lines = ["| " + " | ".join(heads) + " |", "|" + "---|" * len(heads)]
    for r in agg.to_dict("records"):
        cells = [r["controller"], r["class"], str(r["runs"]), f"{r['vehicles']:.0f}", f"{r['left_out_vehicles']:.0f}"]
        cells += [cell(r[k], r[f"{k}_ci95"], f) for k, _, f in METRICS]
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def finish_traffic(sc, out: Path, seeds: list[int], results: list[dict], notes: list[str], timing: dict) -> dict:
    """After the pool: class tables, figures and report.md; returns what the CLI prints."""
    import time

    from cosim.figures.timespace import timespace

    t0 = time.perf_counter()
    runs = {(r["label"], r["seed"]): Path(r["out_dir"]) for r in results if r["kind"] == "run"}
    labels = sorted({lb for lb, _ in runs}, key=lambda lb: (lb.split("@")[0] != "sumo", lb))
    rows = read_class_rows([runs[k] for k in sorted(runs)]) if runs else None
    agg = aggregate(rows) if rows is not None and not rows.empty else None
    if agg is not None:
        rows.to_csv(out / "runs_classes.csv", index=False)
        agg.to_csv(out / "classes.csv", index=False)
    t1 = time.perf_counter()
    rep_seed = next((s for s in seeds if all((lb, s) in runs for lb in labels)), seeds[0] if seeds else None)
    figures = []
    for lb in labels:
        if (lb, rep_seed) in runs:
            try:
                figures += timespace(runs[(lb, rep_seed)], out / "figures", f"timespace_{lb.replace('@', '_')}")
            except Exception as exc:       # a figure must not cost the report; the reason goes into it
                notes.append(f"time-space figure of {lb} failed: {type(exc).__name__}: {exc}")
    t2 = time.perf_counter()
    timing.update({"tables_s": t1 - t0, "figures_s": t2 - t1})
    safety = {}
    if rows is not None and not rows.empty:
        for cls, g in rows.groupby("class"):
            safety[cls] = (int(g["red_light_violations"].fillna(0).sum()), int(g["collisions"].fillna(0).sum()))
    lines = [f"# {sc.name}: every controller on the same vehicles, per vehicle class", "",
             sc.description or "", "",
             f"Seeds {seeds}; controllers {', '.join(labels)}; classes: `connected` (equipped: commanded by "
             "ccc/mpc, advised by GLOSA), `human_behind_connected` (its leader when it entered was connected), "
             "`human`; `network` = every vehicle. Cells: mean ± 95 % t half-width over seeds of each run's means "
             "over the vehicles that finished (fuel per finished vehicle; fuel per km = the finished vehicles' "
             "fuel over their km); red-light violations and collisions are summed over every run.", ""]
    if agg is not None:
        lines += ["Paired (issue 30): on each seed every controller is measured on the vehicles that finished, "
                  "with the same class, under every controller (`vehicles`: their number, mean over seeds); "
                  "`left out`: finished in that run but not under every controller (mean over seeds); red-light "
                  "violations and collisions count every vehicle.", ""]
        lines += _md_table(agg) + [""]
    lines += ["Safety (summed over every run): " + ", ".join(
        f"{cls} {red} red-light violations / {coll} collisions" for cls, (red, coll) in sorted(safety.items())), ""]
    for p in figures:
        if p.suffix == ".png":
            lines += [f"![{p.stem}](figures/{p.name})", ""]
    if notes:
        lines += ["## Notes", ""] + [f"- {n}" for n in notes] + [""]
    lines += ["## Timing", "", "```", json.dumps(timing, indent=2), "```", ""]
    (out / "report.md").write_text("\n".join(lines))
    timing["report_s"] = time.perf_counter() - t2
    (out / "timing.json").write_text(json.dumps(timing, indent=2))
    shown = [m for m in METRICS if m[0] in TERMINAL]
    heads = ["controller", "class", "runs"] + [h for _, h, _ in shown]
    table_rows = []
    if agg is not None:
        for r in agg.to_dict("records"):
            table_rows.append([r["controller"], r["class"], str(r["runs"])]
                              + [cell(r[k], r[f"{k}_ci95"], f) for k, _, f in shown])
    return {"scenario": sc.name, "seeds": seeds, "summary_columns": heads, "summary_rows": table_rows,
            "glosa_note": None, "timing": timing, "figures": figures, "energy_lines": [],
            "caption": "per vehicle class, mean ± 95 % CI over seeds of the means over the vehicles that "
                       "finished; travel and delay in s (delay against each vehicle's own bound, or SUMO's time "
                       "loss on a user's network), fuel per km over the finished vehicles' km in g/km; red-light "
                       "violations and collisions summed",
            "safe": all(red == 0 and coll == 0 for red, coll in safety.values())}
