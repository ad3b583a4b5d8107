"""Penetration table of a mixed-traffic sweep (issue 11): ``OUT/report/class_effects.csv``.

The numbers behind the figures of :mod:`cosim.sweep.class_plots`, and the two figures issue 11 judges
a controller by, for each controller, value of every other swept key (e.g. ``demand.flow_vph``) and
connected share:

- ``fuel_saving_pct`` / ``delay_change_s`` per class (``connected``, ``human_behind_connected``,
  ``network``): the paired effect against the all-human network of the same seed and flow at share 0
  (:func:`cosim.sweep.class_plots.paired_effects`), mean over seeds and 95 % t half-width (``*_ci95``);
- ``share_of_full_saving_pct``: the network's fuel saving at this share as a percentage of its saving
  at share 1 with the same seed (the published figure: 10 % adoption gives 25-50 % of the full cut),
  mean over the seeds that have both, and its 95 % half-width;
- ``fuel_vs_glosa`` / ``delay_vs_glosa_s`` (when ``glosa`` is in the sweep): the network fuel per
  km over GLOSA's at the same share, seed and flow (so the same equipped vehicles), and the mean
  delay minus GLOSA's [s], mean over seeds and 95 % half-width (NaN on GLOSA's own rows).

Only a sweep over ``traffic.connected_share`` with share-0 points writes it.
"""

from __future__ import annotations

import math
from pathlib import Path

from cosim.results.classes import mean_ci95
from cosim.sweep.class_plots import ROWS, SHARE, paired_effects
from cosim.sweep.results import write_report_csv

NETWORK_FUEL = "network_fuel_per_km_g"
NETWORK_DELAY = "network_mean_delay_s"
NAN2 = (math.nan, math.nan)


def effects_table(ok, swept_keys: tuple[str, ...]):
    """One row per (controller, facet values..., share): see the module docstring. Empty when the
    sweep does not vary the connected share or has no share-0 reference."""
    import pandas as pd

    if SHARE not in swept_keys or not (ok[SHARE] == 0.0).any() or NETWORK_FUEL not in ok:
        return pd.DataFrame()
    facet = [k for k in swept_keys if k != SHARE]
    point_keys = ["controller", *facet, "share"]
    fuel = paired_effects(ok, facet, "fuel_saving")
    if fuel.empty:
        return pd.DataFrame()
    stats = {}                                   # (point..., column) -> (mean, half-width)
    for q, eff in (("fuel_saving_pct", fuel), ("delay_change_s", paired_effects(ok, facet, "delay_change"))):
        for (*point, cls), g in eff.groupby([*point_keys, "class"]):
            stats[(*point, f"{cls}_{q}")] = mean_ci95(g["effect"])
    net = fuel[fuel["class"] == "network"].set_index([*point_keys, "seed"])["effect"]
    full = {k[:-2] + k[-1:]: e for k, e in net.items() if k[-2] == 1.0}     # (controller, facet..., seed)
    glosa = {(*(r[f] for f in facet), r[SHARE], r["seed"]): r for r in ok[ok["controller"] == "glosa"].to_dict("records")}
    mine = {(r["controller"], *(r[f] for f in facet), r[SHARE], r["seed"]): r for r in ok.to_dict("records")}
    rows = []
    for point, seeds in net.groupby(level=point_keys, sort=True):
        row = dict(zip(point_keys, point))
        for q in ("fuel_saving_pct", "delay_change_s"):
            for cls in ROWS:
                row[f"{cls}_{q}"], row[f"{cls}_{q}_ci95"] = stats.get((*point, f"{cls}_{q}"), NAN2)
        ratios, fr, dd = [], [], []
        for k, saving in seeds.items():
            seed = k[-1]
            whole = full.get((*point[:-1], seed))
            if whole is not None and abs(whole) > 1e-12:
                ratios.append(100.0 * saving / whole)
            ref = glosa.get((*point[1:], seed))
            if point[0] == "glosa" or ref is None or not math.isfinite(ref.get(NETWORK_FUEL, math.nan)) \
                    or ref[NETWORK_FUEL] <= 0.0:
                continue
            r = mine[(*point, seed)]
            fr.append(r[NETWORK_FUEL] / ref[NETWORK_FUEL])
            dd.append(r[NETWORK_DELAY] - ref[NETWORK_DELAY])
        row["share_of_full_saving_pct"], row["share_of_full_saving_pct_ci95"] = mean_ci95(ratios)
        row["fuel_vs_glosa"], row["fuel_vs_glosa_ci95"] = mean_ci95(fr)
        row["delay_vs_glosa_s"], row["delay_vs_glosa_s_ci95"] = mean_ci95(dd)
        row["seeds"] = int(seeds.size)
        rows.append(row)
    return pd.DataFrame(rows)


def write_effects_table(ok, swept_keys: tuple[str, ...], out_dir: Path) -> list[Path]:
    """``OUT/report/class_effects.csv`` (module docstring); [] when there is nothing to tabulate."""
    return write_report_csv(out_dir, "class_effects.csv", effects_table(ok, swept_keys))
