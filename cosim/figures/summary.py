"""The figure the paper lacks: fuel and travel time of every controller against the scenario's
travel-time lower bound (cosim.results.bound), one point per run and one larger marker per controller mean."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from cosim.controllers import display_rank
from cosim.figures import style


def fuel_travel_vs_bound(per_run: pd.DataFrame, out_dir: Path, best_glosa: str | None,
                         stem: str = "fig13_fuel_travel_vs_bound") -> list[Path]:
    """``per_run``: one row per run with controller (label), seed, travel_time_s, travel_lb_s and
    fuel_sumo_g (means per vehicle) and optionally fuel_hev_g (SOC-corrected HEV fuel of the energy
    stage's proposed strategy). Panel (a): HBEFA4 fuel of every controller (every GLOSA range, the
    best one solid); panel (b), when present: HEV fuel of the energy stage."""
    hev = "fuel_hev_g" in per_run and per_run["fuel_hev_g"].notna().any()
    fig, axes = style.figure(2.5 if not hev else 4.2, 2 if hev else 1, 1, sharex=True, squeeze=False)
    lb = float(per_run["travel_lb_s"].mean())
    panels = [("fuel_sumo_g", "fuel, HBEFA4 [g/veh]")] + ([("fuel_hev_g", "fuel, HEV SOC-corr. [g/veh]")] if hev else [])
    for ax, (col, ylab) in zip(axes[:, 0], panels):
        names = sorted(per_run.controller.unique(), key=lambda n: (display_rank(n), n != best_glosa, n))
        for name in names:
            g = per_run[per_run.controller == name]
            g = g[g[col].notna()]
            if g.empty:
                continue
            faded = name.startswith("glosa@") and name != best_glosa
            c = style.color(name)
            ax.scatter(g.travel_time_s, g[col], s=6, color=c, alpha=0.35 if faded else 0.6, lw=0, zorder=5)
            # hollow diamonds (ranges not selected) under the filled markers: a controller that coincides
            # with one (sumo and glosa@100m here) stays visible inside it
            ax.scatter([g.travel_time_s.mean()], [g[col].mean()], s=40 if faded else 26, color="none" if faded else c,
                       edgecolor=c, lw=1.0, zorder=3 if faded else 4, marker="D" if faded else style.marker(name),
                       label=style.label(name) + (" *" if name == best_glosa else ""))
        # the bound is named in the legend, not by a text on the plot: a label at the line sat under the
        # markers that crowd the bound (sumo and glosa@100m at the top of corridor8's panel, issue 30)
        ax.axvline(lb, color="k", ls="--", lw=0.8, zorder=2,
                   label="front vehicle's bound" if ax is axes[0, 0] else None)
        ax.set_ylabel(ylab)
    ax0 = axes[0, 0]
    xmax = float(np.nanmax(per_run.travel_time_s))
    axes[-1, 0].set_xlim(lb - 0.08 * (xmax - lb + 1.0), xmax + 0.08 * (xmax - lb + 1.0))
    axes[-1, 0].set_xlabel("mean travel time over the segment [s/veh]")
    ax0.legend(loc="lower left", bbox_to_anchor=(0, 1.0), ncol=2)
    return style.save(fig, out_dir, stem)
