"""Wake reach of a connected share (issue 11): ``OUT/report/wake_reach.csv``.

How much of the saving at full adoption a share of connected vehicles can get at most, by the one
mechanism it has over the humans: holding them in its wake. A human is *reachable* when it crosses
the first light of its trip in the same green as a connected vehicle and after it (a connected
vehicle is reachable itself). The *ceiling* is the share of the full-adoption saving that the
reachable vehicles hold,

    ceiling = 100 sum_reachable (f0 - f1) / sum_all (f0 - f1)                              [%],

with f0 and f1 each vehicle's HBEFA4 fuel in the measured segment [g] at share 0 (all human) and at
share 1 (all connected, same controller) of the same seed, over the vehicles present in all three
runs; *achieved* is 100 sum_all (f0 - f_s) / sum_all (f0 - f1) at the share s (the same figure as
``share_of_full_saving_pct`` of :mod:`cosim.sweep.class_effects`, on totals instead of per km).

Why a ceiling, and where: on a corridor whose lights share one phase and sit farther apart than a
green lasts at the limit (corridor8: 500 m, 15 s at 20 m/s), a human that crossed its first light in
a green without a connected vehicle ahead of it meets every later light at the same point of its
cycle, stops at each, and can never close up to a connected vehicle a cycle ahead, while one a
cycle behind never reaches it; a connected vehicle could only take it into its wake by giving up a
green itself (a whole cycle of delay). The humans ahead of a connected vehicle in its green are
gone at the first red. So no controller that keeps its own greens gets more than the ceiling,
unless the humans it holds save more than they would at full adoption. On other networks (side
streets, offsets, greens that a vehicle can gain) the table is a measure of reach, not a bound.

Written by ``cosim sweep-report`` for a sweep over ``traffic.connected_share`` with share 0 and 1
points whose run folders were kept (``keep = "runs"``), per controller, other swept values and share
in (0, 1): mean over seeds and 95 % t half-width.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from cosim.results.classes import mean_ci95
from cosim.sweep.class_plots import SHARE, save_figure
from cosim.sweep.results import write_report_csv

COLUMNS = ("reachable_pct", "ceiling_pct", "achieved_pct")


def green_onsets(signals) -> dict[str, np.ndarray]:
    """Per light, the times [s] at which it turns from red to not red, ascending (``signals.csv``)."""
    out = {}
    for tls, g in signals.sort_values("time_s").groupby("tls_id", sort=False):
        red = g["state"].astype(str).str.lower().str.startswith("r").to_numpy()
        t = g["time_s"].to_numpy(float)
        on = np.flatnonzero(~red[1:] & red[:-1]) + 1
        out[str(tls)] = t[on]
    return out


def reachable(vehicles, crossings, signals) -> set[str]:
    """The connected vehicles and the humans that crossed their first light in the same green as a
    connected vehicle, after it (module docstring)."""
    onsets = green_onsets(signals)
    first = crossings.sort_values("time_s").groupby("vehicle_id", sort=False).first()
    connected = set(vehicles.loc[vehicles["connected"].astype(bool), "vehicle_id"].astype(str))
    earliest: dict[tuple[str, int], float] = {}        # (light, green number) -> first connected crossing [s]
    slot = {}
    for vid, r in first.iterrows():
        tls, t = str(r["tls_id"]), float(r["time_s"])
        k = int(np.searchsorted(onsets.get(tls, np.empty(0)), t, side="right")) - 1
        slot[str(vid)] = (tls, k, t)
        if str(vid) in connected:
            earliest[(tls, k)] = min(t, earliest.get((tls, k), np.inf))
    out = set(connected)
    for vid, (tls, k, t) in slot.items():
        if vid not in connected and t > earliest.get((tls, k), np.inf):
            out.add(vid)
    return out


def reach(share_dir: Path, zero_dir: Path, full_dir: Path) -> dict[str, float]:
    """``reachable_pct`` (of the vehicles), ``ceiling_pct`` and ``achieved_pct`` (of the full-adoption
    saving) of the run at a share, given the all-human and all-connected runs of the same seed."""
    import pandas as pd

    share_dir, zero_dir, full_dir = Path(share_dir), Path(zero_dir), Path(full_dir)
    v = pd.read_csv(share_dir / "vehicles.csv", usecols=["vehicle_id", "connected", "fuel_sumo_g"])
    f0 = pd.read_csv(zero_dir / "vehicles.csv", usecols=["vehicle_id", "fuel_sumo_g"]).rename(
        columns={"fuel_sumo_g": "f0"})
    f1 = pd.read_csv(full_dir / "vehicles.csv", usecols=["vehicle_id", "fuel_sumo_g"]).rename(
        columns={"fuel_sumo_g": "f1"})
    v = v.merge(f0, on="vehicle_id").merge(f1, on="vehicle_id")
    v = v[np.isfinite(v[["fuel_sumo_g", "f0", "f1"]]).all(axis=1)]
    reach_ids = reachable(v, pd.read_csv(share_dir / "crossings.csv"), pd.read_csv(share_dir / "signals.csv"))
    inside = v["vehicle_id"].astype(str).isin(reach_ids)
    full = float((v["f0"] - v["f1"]).sum())
    if v.empty or full <= 0.0:
        return dict.fromkeys(COLUMNS, float("nan"))
    return {"reachable_pct": 100.0 * float(inside.mean()),
            "ceiling_pct": 100.0 * float((v["f0"] - v["f1"])[inside].sum()) / full,
            "achieved_pct": 100.0 * float((v["f0"] - v["fuel_sumo_g"]).sum()) / full}


def reach_table(ok, swept_keys: tuple[str, ...], out_dir: Path):
    """One row per (controller, other swept values..., share in (0, 1)) with the seeds whose share-0 and
    share-1 run folders exist: ``seeds`` and each of :data:`COLUMNS` with its ``*_ci95``."""
    import pandas as pd

    if SHARE not in swept_keys or "point_id" not in ok:
        return pd.DataFrame()
    runs = Path(out_dir) / "runs"
    facet = [k for k in swept_keys if k != SHARE]
    folder = {}
    for r in ok.to_dict("records"):
        d = runs / str(r["point_id"])
        if (d / "vehicles.csv").is_file():
            folder[(r["controller"], *(r[f] for f in facet), float(r[SHARE]), r["seed"])] = d
    per_seed = {}
    for (ctrl, *vals, share, seed), d in folder.items():
        zero, full = folder.get((ctrl, *vals, 0.0, seed)), folder.get((ctrl, *vals, 1.0, seed))
        if 0.0 < share < 1.0 and zero is not None and full is not None:
            per_seed.setdefault((ctrl, *vals, share), []).append(reach(d, zero, full))
    rows = []
    for key in sorted(per_seed, key=str):
        row = dict(zip(["controller", *facet, "share"], key))
        row["seeds"] = len(per_seed[key])
        for c in COLUMNS:
            row[c], row[f"{c}_ci95"] = mean_ci95([s[c] for s in per_seed[key]])
        rows.append(row)
    return pd.DataFrame(rows)


def reach_figure(df, facet: list[str], report: Path) -> list[Path]:
    """``wake_reach_vs_share.png`` / ``.pdf``: per panel (other swept values), each controller's
    achieved share of the full-adoption saving (solid) under its ceiling (dashed) against the connected
    share, 95 % bands, with share 0 and 1 pinned at 0 and 100 %."""
    from matplotlib.figure import Figure

    from cosim.figures import style

    cols = sorted(df.groupby(facet).groups) if facet else [()]
    fig = Figure(figsize=(2.3 * len(cols) + 0.6, 2.5), layout="constrained")
    axes = fig.subplots(1, len(cols), sharey=True, squeeze=False)[0]
    for ax, col in zip(axes, cols):
        col = col if isinstance(col, tuple) else (col,)
        sub = df
        for f, v in zip(facet, col):
            sub = sub[sub[f] == v]
        for ctrl, g in sub.groupby("controller", sort=True):
            g = g.sort_values("share")
            xs = [0.0, *g["share"], 1.0]
            for c, ls, lab in (("achieved_pct", "-", "achieved"), ("ceiling_pct", "--", "ceiling")):
                ms = [0.0, *g[c], 100.0]
                hw = [0.0, *np.nan_to_num(g[f"{c}_ci95"].to_numpy(float)), 0.0]
                ax.plot(xs, ms, ls=ls, lw=1.0, marker=style.marker(ctrl), ms=3, mfc="none", color=style.color(ctrl),
                        label=f"{ctrl} {lab}")
                ax.fill_between(xs, np.subtract(ms, hw), np.add(ms, hw), color=style.color(ctrl), alpha=0.12, lw=0)
        ax.plot([0, 1], [0, 100], color="0.6", lw=0.5, ls=":", label="proportional")
        ax.grid(True, lw=0.3, alpha=0.5)
        ax.tick_params(labelsize=6.5)
        ax.set_xlabel("connected share", fontsize=7)
        ax.set_title(", ".join(f"{f.split('.')[-1]}={v:g}" for f, v in zip(facet, col)), fontsize=7)
    axes[0].set_ylabel("% of the saving at share 1", fontsize=7)
    handles, labels = axes[0].get_legend_handles_labels()
    spread = "mean over seeds, band: 95 % CI" if int(df["seeds"].max()) > 1 else "1 seed, no interval"
    fig.legend(handles, labels, loc="outside upper center", ncol=3, fontsize=6.5, frameon=False,
               title=f"{spread}; ceiling: connected vehicles and the humans behind them "
                     "in their first green", title_fontsize=6.5)
    return save_figure(fig, report, "wake_reach_vs_share")


def write_reach_table(ok, swept_keys: tuple[str, ...], out_dir: Path) -> list[Path]:
    """``OUT/report/wake_reach.csv`` (module docstring) and its figure (:func:`reach_figure`); [] when
    there is nothing to tabulate."""
    df = reach_table(ok, swept_keys, out_dir)
    files = write_report_csv(out_dir, "wake_reach.csv", df)
    if files:
        files += reach_figure(df, [k for k in swept_keys if k != SHARE], Path(out_dir) / "report")
    return files
