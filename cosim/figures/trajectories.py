"""Figs. 6/7 (distance-time trajectories with each light's red and green intervals) and Fig. 8 (speed
profiles of selected vehicles under each controller), from a run folder's steps.parquet.

Vehicles are named as in every CSV (``v0`` = the front vehicle); each figure carries a caption line
naming the run folder(s) it shows."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from cosim.figures import style
from cosim.figures.signals import read_lights

PAPER_FIG8_VEHICLES = (1, 3, 5, 6)   # the paper's Fig. 8 vehicles, counted from 1 (cosim: v0, v2, v4, v5)
BAR_FRACTION = 0.012                 # bar thickness as a fraction of the distance axis


def read_steps(run_dir: Path, columns: tuple[str, ...] = ("time_s", "vehicle_id", "index", "x_m", "speed_mps")):
    return pd.read_parquet(Path(run_dir) / "steps.parquet", columns=list(columns))


def pick_vehicles(n: int, paper: tuple[int, ...] = PAPER_FIG8_VEHICLES) -> list[int]:
    """0-based platoon indices: the paper's choice when the platoon is large enough, else spread evenly."""
    if n > max(paper) - 1:
        return [k - 1 for k in paper]
    return sorted(set(np.linspace(0, n - 1, min(n, len(paper))).round().astype(int).tolist()))


def _end_time_s(steps: pd.DataFrame, segment_end_m: float) -> float:
    """Time when the last vehicle leaves the measured segment, rounded up to 50 s [s]."""
    inside = steps[steps.x_m <= segment_end_m]
    t = float(inside.time_s.max()) if len(inside) else float(steps.time_s.max())
    return float(np.ceil((t + 10.0) / 50.0) * 50.0)


def _bars(ax, lights, t0_s: float, t1_s: float, h_m: float) -> None:
    for lt in lights:
        iv = lt.intervals(t0_s, t1_s)
        for st, col in (("r", style.RED), ("g", style.GREEN), ("y", style.YELLOW)):
            spans = [(a, b - a) for a, b, s in iv if s == st]
            if spans:
                ax.broken_barh(spans, (lt.stop_line_m, h_m), facecolors=col, edgecolor="none", zorder=2)


def _lines(ax, steps: pd.DataFrame, ids: list[str], y_hi: float, legend: bool) -> None:
    cmap = style.plt.get_cmap("Blues")
    for k, vid in enumerate(ids):
        g = steps[(steps.vehicle_id == vid) & (steps.x_m <= y_hi)]
        shade = 0.95 - 0.5 * k / max(len(ids) - 1, 1)
        lab = None
        if legend:
            lab = f"{vid} (front)" if k == 0 else (f"{vid}" if k == len(ids) - 1 else None)
        ax.plot(g.time_s.to_numpy(), g.x_m.to_numpy(), color=cmap(shade), lw=0.7, zorder=3, label=lab)


def run_caption(run_dir: Path) -> str:
    """"run <scenario>/<folder>, seed k" for a figure's caption line."""
    run_dir = Path(run_dir)
    return f"run {run_dir.parent.name}/{run_dir.name}"


def zoom_window(steps: pd.DataFrame, lights) -> tuple[float, float, float, float, object]:
    """(t0, t1, x0, x1, light) around the first light where a vehicle waits, else the first light."""
    slow = steps[steps.speed_mps < 0.5]
    target = lights[0]
    for lt in lights:
        near = slow[(slow.x_m < lt.stop_line_m) & (slow.x_m > lt.stop_line_m - 150.0)]
        if len(near):
            target = lt
            break
    xs = target.stop_line_m
    band = steps[(steps.x_m > xs - 160.0) & (steps.x_m < xs + 60.0)]
    t0, t1 = float(band.time_s.min()), float(band.time_s.max())
    return t0, t1, xs - 160.0, xs + 60.0, target


def distance_time(run_dir: Path, out_dir: Path, stem: str, title: str, segment_end_m: float) -> list[Path]:
    """Fig. 6/7: every vehicle's front-bumper x over time; red/green bars just past each stop line,
    plus a zoom on the first light where vehicles wait (as the paper's zoom-in plots).

    A bar spans [x_stop, x_stop + h] for each phase, so a vehicle queued at a red light stays below its
    bar and a vehicle crossing on red would have to cut through red."""
    steps = read_steps(run_dir)
    lights = read_lights(Path(run_dir) / "sumo" / "net.net.xml")
    t_end = _end_time_s(steps, segment_end_m)
    y_lo = min(float(steps.x_m.min()), 0.0)
    y_hi = segment_end_m * 1.04
    first = steps.sort_values("time_s").drop_duplicates("vehicle_id")
    ids = first.sort_values("index").vehicle_id.tolist()
    fig, ax = style.figure(2.8)
    _bars(ax, lights, 0.0, t_end, BAR_FRACTION * (y_hi - y_lo))
    _lines(ax, steps, ids, y_hi, legend=True)
    ax.plot([], [], color=style.RED, lw=3, label="red")
    ax.plot([], [], color=style.GREEN, lw=3, label="green")
    ax.set_xlim(0, t_end)
    ax.set_ylim(y_lo, y_hi)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("distance [m]")
    ax.set_title(title, pad=16)
    # Legend above the axes, so that no light's bars are hidden behind it.
    leg = ax.legend(loc="lower left", bbox_to_anchor=(0.0, 1.0), ncol=4, frameon=False, borderaxespad=0.2,
                    handlelength=1.4, columnspacing=1.0)
    leg.set_zorder(6)
    t0, t1, x0, x1, lt = zoom_window(steps, lights)
    ins = ax.inset_axes([0.60, 0.08, 0.38, 0.38], zorder=5)
    _bars(ins, [lt], t0, t1, 0.05 * (x1 - x0))
    _lines(ins, steps[(steps.time_s >= t0) & (steps.time_s <= t1)], ids, x1, legend=False)
    ins.set_xlim(t0, t1)
    ins.set_ylim(x0, x1)
    ins.tick_params(labelsize=6, length=1.5, pad=1)
    ins.text(0.03, 0.95, f"light {lights.index(lt) + 1}", transform=ins.transAxes, ha="left", va="top",
             fontsize=6.5)
    ins.grid(False)
    ax.indicate_inset_zoom(ins, edgecolor="0.4", lw=0.5)
    ax.text(0.0, -0.16, f"{run_caption(run_dir)}; vehicles {ids[0]}-{ids[-1]}", transform=ax.transAxes,
            ha="left", va="top", fontsize=6, color="0.3")
    return style.save(fig, out_dir, stem)


def speed_profiles(runs: dict[str, Path], out_dir: Path, stem: str = "fig08_speed_profiles",
                   n_vehicles: int | None = None) -> list[Path]:
    """Fig. 8: speed of the selected vehicles (one panel each) under every controller."""
    data = {name: read_steps(d) for name, d in runs.items()}
    n = n_vehicles or max(int(s["index"].max()) + 1 for s in data.values())
    picks = pick_vehicles(n)
    t_end = max(float(s.time_s.max()) for s in data.values())
    fig, axes = style.figure(0.85 * len(picks) + 0.5, len(picks), 1, sharex=True, squeeze=False)
    names = []
    for ax, idx in zip(axes[:, 0], picks):
        vid = f"v{idx}"
        for name, s in data.items():
            g = s[s["index"] == idx]
            if len(g):
                vid = str(g["vehicle_id"].iloc[0])
            ax.plot(g.time_s.to_numpy(), g.speed_mps.to_numpy(), color=style.color(name), lw=0.8,
                    ls=style.linestyle(name), label=style.label(name))
        names.append(vid)
        ax.set_ylabel(f"{vid}\nv [m/s]")
        ax.set_ylim(-0.5, 21.5)
        ax.set_yticks([0, 10, 20])
    axes[-1, 0].set_xlim(0, t_end)
    axes[-1, 0].set_xlabel("time [s]")
    axes[0, 0].legend(loc="lower left", bbox_to_anchor=(0, 1.0), ncol=2)
    runs_text = ", ".join(Path(d).name for d in runs.values())
    first = Path(next(iter(runs.values())))
    axes[-1, 0].text(0.0, -0.55, f"runs {first.parent.name}/{{{runs_text}}}; vehicles {', '.join(names)}",
                     transform=axes[-1, 0].transAxes, ha="left", va="top", fontsize=6, color="0.3", wrap=True)
    return style.save(fig, out_dir, stem)
