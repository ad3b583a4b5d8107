"""Penetration figures of a mixed-traffic sweep (issue 11): per class, against the connected share.

For a sweep over ``traffic.connected_share``, each other swept key (e.g. ``demand.flow_vph``) gives one
panel column, and each class a row (``connected``, ``human_behind_connected``, ``network``):

- fuel saving [%] = 100 (1 - f_class(share) / f_network(share 0)), with f the HBEFA4 fuel per km over the
  finished vehicles' km (:mod:`cosim.results.fleet`);
- delay change [s] = d_class(share) - d_network(share 0), with d the mean delay against each vehicle's
  own bound.

The reference is the all-human network of the *same* flow, seed and controller at share 0 (every
controller is SUMO there), so each seed gives one paired difference; lines are the means over seeds,
bands their 95 % t-intervals (:func:`cosim.results.classes.mean_ci95`). One figure per quantity, written into
``OUT/report/`` as PNG and PDF.
"""

from __future__ import annotations

import math
from pathlib import Path

from cosim.results.classes import mean_ci95
from cosim.figures import style

SHARE = "traffic.connected_share"
ROWS = ("connected", "human_behind_connected", "network")
QUANTITIES = {"fuel_saving": ("fuel_per_km_g", "fuel saving [%]"),
              "delay_change": ("mean_delay_s", "delay change [s]")}


def paired_effects(ok, facet: list[str], quantity: str):
    """Rows (controller, facet values..., share, class, seed, effect) of one quantity (see module doc)."""
    import pandas as pd

    metric = QUANTITIES[quantity][0]
    keys = ["controller", *facet, "seed"]
    ref = ok[ok[SHARE] == 0.0].set_index(keys)[f"network_{metric}"]
    rows = []
    for r in ok.to_dict("records"):
        k = tuple(r[c] for c in keys)
        base = ref.get(k if len(k) > 1 else k[0])
        if base is None or not math.isfinite(base):
            continue
        for cls in ROWS:
            val = r.get(f"{cls}_{metric}")
            if val is None or not math.isfinite(val):
                continue
            eff = 100.0 * (1.0 - val / base) if quantity == "fuel_saving" else val - base
            rows.append({"controller": r["controller"], **{f: r[f] for f in facet}, "share": r[SHARE],
                         "class": cls, "seed": r["seed"], "effect": eff})
    return pd.DataFrame(rows)


def class_figures(ok, swept_keys: tuple[str, ...], order: list[str], report: Path) -> list[Path]:
    """The fuel-saving and delay-change figures; [] unless the sweep varies the connected share and
    has share-0 reference points."""
    from matplotlib.figure import Figure

    if SHARE not in swept_keys or not (ok[SHARE] == 0.0).any() or "network_fuel_per_km_g" not in ok:
        return []
    facet = [k for k in swept_keys if k != SHARE]
    files = []
    for quantity, (_, ylabel) in QUANTITIES.items():
        eff = paired_effects(ok, facet, quantity)
        if eff.empty:
            continue
        cols = sorted(eff.groupby(facet).groups) if facet else [()]
        fig = Figure(figsize=(2.3 * max(len(cols), 1) + 0.6, 5.4), layout="constrained")
        axes = fig.subplots(len(ROWS), max(len(cols), 1), sharex=True, squeeze=False)
        for j, col in enumerate(cols):
            col = col if isinstance(col, tuple) else (col,)
            sub = eff
            for f, v in zip(facet, col):
                sub = sub[sub[f] == v]
            for i, cls in enumerate(ROWS):
                ax = axes[i][j]
                for ctrl in (c for c in order if c in set(sub["controller"])):
                    g = sub[(sub["class"] == cls) & (sub["controller"] == ctrl)]
                    stats = [(s, *mean_ci95(gg["effect"].tolist())) for s, gg in g.groupby("share")]
                    if not stats:
                        continue
                    xs = [s for s, _, _ in stats]
                    ms = [m for _, m, _ in stats]
                    hw = [0.0 if math.isnan(h) else h for _, _, h in stats]
                    line, = ax.plot(xs, ms, ls=style.linestyle(ctrl), marker=style.marker(ctrl), ms=3, mfc="none",
                                    lw=1.0, color=style.color(ctrl), label=ctrl)
                    ax.fill_between(xs, [m - h for m, h in zip(ms, hw)], [m + h for m, h in zip(ms, hw)],
                                    color=line.get_color(), alpha=0.18, lw=0)
                ax.axhline(0.0, color="0.5", lw=0.5)
                ax.grid(True, lw=0.3, alpha=0.5)
                ax.tick_params(labelsize=6.5)
                if i == 0:
                    ax.set_title(", ".join(f"{f.split('.')[-1]}={v:g}" for f, v in zip(facet, col)), fontsize=7)
                if j == 0:
                    ax.set_ylabel(f"{cls.replace('_', ' ')}\n{ylabel}", fontsize=7)
                if i == len(ROWS) - 1:
                    ax.set_xlabel("connected share", fontsize=7)
                    shares = sorted(set(float(v) for v in ok[SHARE]))
                    ax.set_xticks(shares, [f"{v:g}" for v in shares])
        shown = {}                          # every panel's lines, once per controller
        for ax in axes.flat:
            for h, lab in zip(*ax.get_legend_handles_labels()):
                shown.setdefault(lab, h)
        spread = "mean over seeds, band: 95 % CI" if eff["seed"].nunique() > 1 else "1 seed, no interval"
        if shown:                           # no line at all: no legend (and no matplotlib warning)
            fig.legend(list(shown.values()), list(shown), loc="outside upper center", ncol=4, fontsize=6.5,
                       frameon=False, title=f"{spread}\nreference: all-human network at share 0",
                       title_fontsize=6.5)
        files += save_figure(fig, report, f"classes_{quantity}_vs_share")
    return files


def save_figure(fig, report: Path, stem: str) -> list[Path]:
    """``stem``.png (300 dpi) and .pdf in ``report``, at the figure's own size (never a tight bbox,
    whatever another module set globally)."""
    import matplotlib

    files = []
    for ext in ("png", "pdf"):
        path = Path(report) / f"{stem}.{ext}"
        with matplotlib.rc_context({"savefig.bbox": "standard"}):
            fig.savefig(path, dpi=300)
        files.append(path)
    return files
