"""One look for every figure: IEEE column width (3.5 in), 8 pt text, PNG (300 dpi) and PDF, Agg only."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402

from cosim import controllers  # noqa: E402
from cosim.energy.names import LABELS as ENERGY_LABELS  # noqa: E402

COLUMN_W_IN = 3.5        # one IEEE column [in]
DPI = 300

RC = {
    "font.size": 8, "axes.titlesize": 8.5, "axes.labelsize": 8, "xtick.labelsize": 7, "ytick.labelsize": 7,
    "legend.fontsize": 7, "legend.frameon": False, "legend.handlelength": 1.6, "legend.borderaxespad": 0.3,
    "lines.linewidth": 0.9, "axes.linewidth": 0.6, "xtick.major.width": 0.6, "ytick.major.width": 0.6,
    "xtick.major.size": 2.5, "ytick.major.size": 2.5, "axes.grid": True, "grid.linewidth": 0.3,
    "grid.alpha": 0.5, "figure.dpi": 100, "savefig.dpi": DPI, "savefig.bbox": "tight",
    "savefig.pad_inches": 0.02, "pdf.fonttype": 42, "font.family": "DejaVu Sans",
    "axes.spines.top": False, "axes.spines.right": False,
}

# Controllers' colours, line styles, markers and labels are rows of the table cosim.controllers
# (Okabe-Ito palette); energy strategies' colours are here.
STRATEGY_COLORS = {"rl": "#D55E00", "rl_paper": "#CC79A7", "mpc_ems": "#0072B2", "dp": "#009E73",
                   "rule": "#7f7f7f"}
STRATEGY_LABELS = dict(ENERGY_LABELS)     # one name per energy strategy: cosim.energy.names
RED, GREEN, YELLOW = "#d62728", "#2ca02c", "#f2c80f"


def apply() -> None:
    plt.rcParams.update(RC)


def color(name: str) -> str:
    """Colour of a controller label ('glosa@300m' -> glosa) or an energy strategy."""
    row = controllers.find(name)
    return row.color if row is not None else STRATEGY_COLORS.get(name.split("@")[0], "#333333")


def linestyle(name: str) -> str:
    """Line style of a controller label ('glosa@300m' -> glosa); solid for anything else."""
    row = controllers.find(name)
    return row.linestyle if row is not None else "-"


def marker(name: str) -> str:
    """Scatter marker of a controller label, so that points differ by shape as well as colour."""
    row = controllers.find(name)
    return row.marker if row is not None else "o"


def caption(fig, text: str) -> None:
    """A small caption line under the axes naming what the figure shows (run folder, vehicles)."""
    fig.text(0.0, 0.0, text, ha="left", va="top", fontsize=6, color="0.3", transform=fig.transFigure)


def label(name: str) -> str:
    base, _, rest = name.partition("@")
    row = controllers.find(base)
    text = row.label if row is not None else STRATEGY_LABELS.get(base, base)
    return f"{text} ({rest})" if rest else text


def figure(height_in: float, nrows: int = 1, ncols: int = 1, **kw):
    apply()
    return plt.subplots(nrows, ncols, figsize=(COLUMN_W_IN, height_in), **kw)


def save(fig, out_dir: Path, stem: str) -> list[Path]:
    """Write ``stem``.png and ``stem``.pdf into ``out_dir`` and close the figure."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [out_dir / f"{stem}.png", out_dir / f"{stem}.pdf"]
    for p in paths:
        fig.savefig(p)
    plt.close(fig)
    return paths
