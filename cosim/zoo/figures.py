"""The CDF of per-approach emission benefit, one panel per penetration, one line per controller.

The benefit of an approach is ``(E_base - E_method) / E_base`` after the throughput rule (an approach
whose throughput fell scores 0; :func:`cosim.zoo.score.apply_throughput_rule`), as in the histogram of
IntersectionZoo's ``slc_analysis.ipynb`` (cell 11), drawn as a CDF so that several controllers and
shares read on one figure. Each legend entry gives the benchmark's mean benefit and the share of
approaches whose throughput held.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pandas as pd

STYLE = {"glosa": ("tab:orange", "--"), "mpc": ("tab:blue", "-"), "ccc": ("tab:green", "-.")}


def benefit_cdf(table: pd.DataFrame, summary: pd.DataFrame, path: Path, title: str = "") -> Path:
    """Write the figure to ``path`` (PNG or PDF by suffix, atomically) from :func:`cosim.zoo.score.benchmark_table`
    (per approach) and :func:`cosim.zoo.score.paper_table` (per controller and penetration)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pens = sorted(table["penetration"].unique())
    fig, axes = plt.subplots(1, len(pens), figsize=(max(5.6, 4.4 * len(pens)), 3.8), sharey=True, squeeze=False)
    for ax, pen in zip(axes[0], pens):
        sub = table[table["penetration"] == pen]
        for ctrl, g in sub.groupby("controller"):
            x = np.sort(g["benefit"].to_numpy() * 100.0)
            y = np.arange(1, len(x) + 1) / len(x)
            s = summary[(summary["controller"] == ctrl) & (summary["penetration"] == pen)]
            lab = ctrl
            if len(s):
                lab = (f"{ctrl}: {s['emission_benefit'].iloc[0] * 100:+.1f} %, held "
                       f"{s['throughput_held'].iloc[0] * 100:.0f} %")
            color, ls = STYLE.get(ctrl, ("tab:gray", ":"))
            ax.step(np.r_[x[0], x], np.r_[0.0, y], where="post", color=color, ls=ls, lw=1.6, label=lab)
        ax.axvline(0.0, color="k", lw=0.7)
        ax.set_title(f"{pen * 100:.0f} % connected" if pen < 0.999 else "100 % connected", fontsize=10)
        ax.set_xlabel("CO2 benefit per vehicle vs all-human [%]")
        ax.grid(True, ls=":", alpha=0.6)
        ax.legend(fontsize=7.5, loc="lower right")
    axes[0][0].set_ylabel("share of approaches")
    n = table.groupby(["intersection", "approach"]).ngroups
    fig.suptitle(title or f"IntersectionZoo, {n} approaches: CO2 benefit per approach\n"
                          "(approach-lane CO2, HBEFA4; an approach whose throughput fell scores 0)", fontsize=9.5)
    fig.tight_layout()
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp{path.suffix}")
    fig.savefig(tmp, dpi=200)
    plt.close(fig)
    os.replace(tmp, path)
    return path
