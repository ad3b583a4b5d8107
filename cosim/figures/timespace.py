"""Time-space diagram along the busiest route through lights, on any network (issue 13).

The busiest route is the sequence of signal links ``(tls_id, link_index)`` that most vehicles crossed
(``crossings.csv``). Each of those vehicles is drawn in its own route frame (``route_m`` of the step
log), shifted so that 0 is its crossing of the route's first stop line; the stop lines of the later
lights sit at the median distance at which the vehicles crossed them. Each light's bar shows the state
of *that route's* link over time (``signals.csv``, every state change), so a line crossing a red bar
would be a red-light violation. Connected vehicles are drawn in colour, human drivers in grey.
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np
import pandas as pd

from cosim.figures import style

MAX_VEHICLES = 80          # lines drawn at most (the first ones to cross the first light)
STATE_COLORS = {"r": style.RED, "u": style.RED, "y": style.YELLOW, "Y": style.YELLOW, "G": style.GREEN,
                "g": style.GREEN, "s": style.GREEN, "o": "0.8", "O": "0.8"}


def busiest_route(crossings: pd.DataFrame) -> tuple[tuple[str, int], ...]:
    """The light sequence with the most stop-line crossings (vehicles that crossed exactly those lights
    in that order, times its lights; ties: the longer), each light with the link most of them used
    (lanes of one approach have links of their own); () if no vehicle crossed a light."""
    per = {vid: g for vid, g in crossings.sort_values("time_s").groupby("vehicle_id")}
    seqs = Counter(tuple(g["tls_id"]) for g in per.values())
    if not seqs:
        return ()
    best = max(seqs.items(), key=lambda kv: (kv[1] * len(kv[0]), len(kv[0])))[0]
    links = [Counter() for _ in best]
    for g in per.values():
        if tuple(g["tls_id"]) == best:
            for k, link in enumerate(g["link_index"].astype(int)):
                links[k][link] += 1
    return tuple((tls, c.most_common(1)[0][0]) for tls, c in zip(best, links))


def _route_at(steps_v: pd.DataFrame, t_s: float) -> float:
    """Route position [m] of one vehicle at time t (interpolated in its step log)."""
    return float(np.interp(t_s, steps_v["time_s"].to_numpy(), steps_v["route_m"].to_numpy()))


def link_intervals(signals: pd.DataFrame, tls_id: str, link: int, t_end_s: float) -> list[tuple[float, float, str]]:
    """(start, end, state char) of one link over [first change, t_end] from the state-change log."""
    rows = signals[signals["tls_id"] == tls_id].sort_values("time_s")
    t = rows["time_s"].to_numpy()
    chars = [s[link] if link < len(s) else "o" for s in rows["state"]]
    out = []
    for i, (t0, ch) in enumerate(zip(t, chars)):
        t1 = t[i + 1] if i + 1 < len(t) else t_end_s
        if out and out[-1][2] == ch:
            out[-1] = (out[-1][0], t1, ch)
        elif t1 > t0:
            out.append((float(t0), float(t1), ch))
    return out


def timespace(run_dir: Path, out_dir: Path, stem: str = "timespace_busiest_route") -> list[Path]:
    """Draw the figure of one run folder into ``out_dir`` (PNG and PDF); [] if no vehicle crossed a
    light."""
    run_dir = Path(run_dir)
    crossings = pd.read_csv(run_dir / "crossings.csv")
    route = busiest_route(crossings)
    if not route:
        return []
    signals = pd.read_csv(run_dir / "signals.csv")
    steps = pd.read_parquet(run_dir / "steps.parquet", columns=["time_s", "vehicle_id", "route_m", "connected"])
    seq = {vid: tuple(g["tls_id"]) for vid, g in crossings.sort_values("time_s").groupby("vehicle_id")}
    lights = tuple(t for t, _ in route)
    first = crossings[crossings["tls_id"] == route[0][0]]
    ids = [v for v in first.sort_values("time_s")["vehicle_id"] if seq.get(v) == lights][:MAX_VEHICLES]
    by_vid = {vid: g.sort_values("time_s") for vid, g in steps[steps["vehicle_id"].isin(ids)].groupby("vehicle_id")}
    cross_t = {(r.vehicle_id, r.tls_id): r.time_s for r in crossings.itertuples() if r.vehicle_id in by_vid}
    offset = {vid: _route_at(by_vid[vid], cross_t[(vid, route[0][0])]) for vid in ids}
    lines_m = [0.0] + [float(np.median([_route_at(by_vid[v], cross_t[(v, tls)]) - offset[v] for v in ids]))
                       for tls, _ in route[1:]]
    t_end = float(steps["time_s"].max())
    style.apply()
    fig, ax = style.figure(2.6)
    h = max(lines_m[-1], 100.0) * 0.012
    for (tls, link), y in zip(route, lines_m):
        iv = link_intervals(signals, tls, link, t_end)
        for ch in set(c for _, _, c in iv):
            spans = [(a, b - a) for a, b, c in iv if c == ch]
            ax.broken_barh(spans, (y - h / 2, h), facecolors=STATE_COLORS.get(ch, "0.5"), edgecolor="none", zorder=3)
    for vid in ids:
        g = by_vid[vid]
        conn = bool(g["connected"].iloc[0])
        ax.plot(g["time_s"], g["route_m"] - offset[vid], lw=0.8 if conn else 0.5,
                color=style.color("mpc") if conn else "0.6", zorder=4 if conn else 2)
    ax.plot([], [], color=style.color("mpc"), label="connected")
    ax.plot([], [], color="0.6", label="human")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("distance from the first stop line [m]")
    ax.set_ylim(min(lines_m) - 150.0, lines_m[-1] + 150.0)
    ax.legend(loc="upper left")
    ax.set_title(f"busiest route: {' -> '.join(t for t, _ in route)} ({len(ids)} vehicles)")
    fig.text(0.0, -0.06, f"run {run_dir.parent.name}/{run_dir.name}; bars: state of this route's link at each "
             f"light", ha="left", va="top", fontsize=6, color="0.3", transform=fig.transFigure)
    return style.save(fig, Path(out_dir), stem)
