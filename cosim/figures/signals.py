"""The signal plans a run actually used, read back from its SUMO net, and the red-light check behind
Figs. 6/7.

Each light's stop line is the end x of the lane its tlLogic controls; its state follows
mod(t - offset, cycle) over the tlLogic phases (see ../CONTRACT.md, "Geometry and time conventions").
Nothing here comes from the scenario file, so a drawing or a check based on it tests what SUMO ran.

Crossing convention (cosim.sim.plant): positions are logged at SUMO label times t; a vehicle whose
position at label t is the first one at or past a stop line crossed it under the signal state at the
same label. A line drawn between the samples t - dt and t meets the stop line somewhere in
(t - dt, t], so on a figure a legal crossing may touch a red bar by at most one step (0.5 s, far
below what a 10-minute axis resolves).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd


@dataclass(frozen=True)
class Light:
    tls_id: str
    stop_line_m: float                      # x of the stop line [m]
    offset_s: float                         # phase 0 starts at t = offset [s]
    phases: tuple[tuple[float, str], ...]   # (duration_s, simple state 'r'/'y'/'g')

    @property
    def cycle_s(self) -> float:
        return sum(d for d, _ in self.phases)

    def state_at(self, t_s):
        """Simple state ('r', 'y', 'g') at times ``t_s`` [s] (array or scalar)."""
        t = np.mod(np.asarray(t_s, dtype=float) - self.offset_s, self.cycle_s)
        ends = np.cumsum([d for d, _ in self.phases])
        idx = np.minimum(np.searchsorted(ends, t, side="right"), len(self.phases) - 1)
        return np.asarray([s for _, s in self.phases])[idx]

    def intervals(self, t0_s: float, t1_s: float) -> list[tuple[float, float, str]]:
        """Every phase interval [start, end) overlapping [t0, t1], clipped to it: (start, end, state)."""
        out = []
        k = np.floor((t0_s - self.offset_s) / self.cycle_s)
        start = self.offset_s + k * self.cycle_s
        while start < t1_s:
            for dur, st in self.phases:
                a, b = start, start + dur
                if b > t0_s and a < t1_s:
                    out.append((max(a, t0_s), min(b, t1_s), st))
                start = b
        return out


def _simple(state: str) -> str:
    s = state[:1]
    return "g" if s in "Gg" else ("y" if s in "yY" else "r")


def read_lights(net_file: Path) -> list[Light]:
    """The lights of a SUMO net, ordered by stop-line x (tlLogic offsets and phases as SUMO loads them)."""
    root = ET.parse(net_file).getroot()
    lane_end = {}
    for edge in root.iter("edge"):
        for lane in edge.iter("lane"):
            last = lane.get("shape").split()[-1]
            lane_end[lane.get("id")] = float(last.split(",")[0])
    controlled = {}
    for c in root.iter("connection"):
        if c.get("tl") and c.get("tl") not in controlled:
            controlled[c.get("tl")] = f"{c.get('from')}_{c.get('fromLane')}"
    lights = []
    for tl in root.iter("tlLogic"):
        tid = tl.get("id")
        phases = tuple((float(p.get("duration")), _simple(p.get("state"))) for p in tl.iter("phase"))
        lights.append(Light(tid, lane_end[controlled[tid]], float(tl.get("offset", 0.0)), phases))
    return sorted(lights, key=lambda lt: lt.stop_line_m)


def red_crossings(steps: pd.DataFrame, lights: list[Light]) -> pd.DataFrame:
    """Every crossing of a stop line while that light is red (module doc): one row per (vehicle, light)
    with time_s (first label at or past the line), x_before_m, x_after_m. Empty = no violation."""
    rows = []
    for vid, g in steps.sort_values("time_s").groupby("vehicle_id", sort=False):
        t, x = g.time_s.to_numpy(), g.x_m.to_numpy()
        for lt in lights:
            k = np.flatnonzero((x[:-1] < lt.stop_line_m) & (x[1:] >= lt.stop_line_m))
            for j in k + 1:
                if lt.state_at(t[j]) == "r":
                    rows.append((vid, lt.tls_id, float(t[j]), float(x[j - 1]), float(x[j])))
    return pd.DataFrame(rows, columns=["vehicle_id", "tls_id", "time_s", "x_before_m", "x_after_m"])
