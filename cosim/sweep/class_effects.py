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
  100 km over GLOSA's at the same share, seed and flow (so the same equipped vehicles), and the mean
  delay minus GLOSA's [s], mean over seeds and 95 % half-width (NaN on GLOSA's own rows).

Only a sweep over ``traffic.connected_share`` with share-0 points writes it.
"""

from __future__ import annotations

import math
from pathlib import Path

from cosim.classes import mean_ci95
from cosim.sweep.class_plots import ROWS, SHARE, paired_effects

NETWORK_FUEL = "network_fuel_per_100km_g"
NETWORK_DELAY = "network_mean_delay_s"


def _stat(values) -> tuple[float, float]:
    m, h = mean_ci95([float(v) for v in values])
    return m, h


def effects_table(ok, swept_keys: tuple[str, ...]):
    """One row per (controller, facet values..., share): see the module docstring. Empty when the
    sweep does not vary the connected share or has no share-0 reference."""
    import pandas as pd

    if SHARE not in swept_keys or not (ok[SHARE] == 0.0).any() or NETWORK_FUEL not in ok:
        return pd.DataFrame()
    facet = [k for k in swept_keys if k != SHARE]
    keys = ["controller", *facet]
    fuel, delay = paired_effects(ok, facet, "fuel_saving"), paired_effects(ok, facet, "delay_change")
    if fuel.empty:
        return pd.DataFrame()
    by_seed = {}
    for r in ok.to_dict("records"):
        by_seed[(*(r[k] for k in keys), r[SHARE], r["seed"])] = r
    rows = []
    for group, sub in fuel.groupby([*keys, "share"], sort=True):
        group = group if isinstance(group, tuple) else (group,)
        *point, share = group
        row = dict(zip(keys, point), share=share)
        for q, eff, name in (("fuel_saving_pct", fuel, "fuel"), ("delay_change_s", delay, "delay")):
            mask = (eff["share"] == share)
            for k, v in zip(keys, point):
                mask &= eff[k] == v
            for cls in ROWS:
                vals = eff[mask & (eff["class"] == cls)]["effect"]
                row[f"{cls}_{q}"], row[f"{cls}_{q}_ci95"] = _stat(vals) if len(vals) else (math.nan, math.nan)
        net = sub[sub["class"] == "network"].set_index("seed")["effect"]
        full = fuel[(fuel["share"] == 1.0) & (fuel["class"] == "network")]
        for k, v in zip(keys, point):
            full = full[full[k] == v]
        full = full.set_index("seed")["effect"]
        ratios = [100.0 * net[s] / full[s] for s in net.index if s in full.index and abs(full[s]) > 1e-12]
        row["share_of_full_saving_pct"], row["share_of_full_saving_pct_ci95"] = (
            _stat(ratios) if ratios else (math.nan, math.nan))
        fr, dd = [], []
        for s in (sorted(set(sub["seed"])) if point[0] != "glosa" else []):
            mine = by_seed.get((*point, share, s))
            ref = by_seed.get(("glosa", *point[1:], share, s))
            if mine is None or ref is None or not math.isfinite(ref.get(NETWORK_FUEL, math.nan)) \
                    or ref[NETWORK_FUEL] <= 0.0:
                continue
            fr.append(mine[NETWORK_FUEL] / ref[NETWORK_FUEL])
            dd.append(mine[NETWORK_DELAY] - ref[NETWORK_DELAY])
        row["fuel_vs_glosa"], row["fuel_vs_glosa_ci95"] = _stat(fr) if fr else (math.nan, math.nan)
        row["delay_vs_glosa_s"], row["delay_vs_glosa_s_ci95"] = _stat(dd) if dd else (math.nan, math.nan)
        row["seeds"] = int(net.size)
        rows.append(row)
    return pd.DataFrame(rows)


def write_effects_table(ok, swept_keys: tuple[str, ...], out_dir: Path) -> list[Path]:
    """``OUT/report/class_effects.csv`` (module docstring); [] when there is nothing to tabulate."""
    df = effects_table(ok, swept_keys)
    if df.empty:
        return []
    path = Path(out_dir) / "report" / "class_effects.csv"
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".csv.tmp")
    df.to_csv(tmp, index=False, float_format="%.6g")
    tmp.replace(path)
    return [path]
