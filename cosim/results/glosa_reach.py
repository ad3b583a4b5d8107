"""Where SUMO's GLOSA can act: why a short ``device.glosa.range`` drives exactly as plain ``sumo``.

SUMO's ``device.glosa`` (``MSDevice_GLOSA::adaptSpeed``, SUMO 1.28) slows a vehicle that would reach a
red light before it turns green by one manoeuvre only: brake at the vType's ``decel`` d to a speed x,
hold x, accelerate at its ``accel`` a back to the lane's v_max, and cross the stop line at v_max just
as the light turns green, with ``device.glosa.min-speed`` (SUMO's default 5 m/s, which cosim keeps)
<= x <= v_max. It looks only within ``range`` of the light, so the manoeuvre's braking and
re-acceleration distances, (v^2 - x^2)/2d + (v_max^2 - x^2)/2a, must fit inside it; from 20 m/s with
a = 2.6 and d = 4.5 m/s^2 that is 114 m at x = 5 m/s, and in 100 m the manoeuvre can add at most
2.04 s to the time of cruising to the line (:func:`max_absorb_s`). On corridor8 a vehicle enters the
last 100 m before a light at red with about 11 s of red still to wait beyond its cruise time, so
GLOSA at 100 m can almost never act, and its runs are plain ``sumo`` to within a few tenths of a gram.

:func:`reach` measures that on a plain ``sumo`` run's trajectories (``steps.parquet``,
``signals.csv``): per range, the approaches that see a red inside it and would arrive early, how many
of them the manoeuvre fits (SUMO's own test, :func:`can_slow`, at any step inside the range before
the green), the red they would need absorbed and the most the manoeuvre absorbs when they first see
that red.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

GLOSA_MIN_SPEED_MPS = 5.0       # device.glosa.min-speed: SUMO's default, not changed by cosim [m/s]


def can_slow(distance_m: float, time_to_green_s: float, speed_mps: float, v_max_mps: float,
             accel_mps2: float, decel_mps2: float, min_speed_mps: float = GLOSA_MIN_SPEED_MPS) -> bool:
    """SUMO's test in ``MSDevice_GLOSA::adaptSpeed``: the vehicle would arrive early, drives faster
    than min-speed, and a brake-hold-accelerate manoeuvre with min-speed <= x <= v_max and a slow-down
    duration in (0, t) reaches the line at v_max at the green [m, s, m/s, m/s^2]."""
    s, t, v, w, a, d = distance_m, time_to_green_s, speed_mps, v_max_mps, accel_mps2, decel_mps2
    if not (t > 0 and s / max(v, 1e-9) < t and v > min_speed_mps):
        return False
    root = a * d * (2.0 * d * (s - w * t) - (v - w) ** 2 + a * (d * t * t + 2.0 * (s - t * v)))
    if root < 0:
        return False
    x = (a * (v - d * t) + d * w + math.sqrt(root)) / (d + a)
    y = t - (w - x) / d
    return min_speed_mps <= x <= w and 0 < y < t


def max_absorb_s(distance_m: float, speed_mps: float, v_max_mps: float, accel_mps2: float, decel_mps2: float,
                 min_speed_mps: float = GLOSA_MIN_SPEED_MPS) -> float:
    """The most time [s] that the manoeuvre (module docstring) inside ``distance_m`` adds to cruising
    the distance at ``speed_mps``: the lowest hold speed x whose braking and re-acceleration still fit,
    held for the rest of the distance (0 when none fits)."""
    v, w, a, d, s = speed_mps, v_max_mps, accel_mps2, decel_mps2, distance_m
    if v <= min_speed_mps or s <= 0:
        return 0.0
    # braking + re-acceleration distance falls as x rises: the lowest x that fits is the best
    need_at = (lambda x: (v * v - x * x) / (2 * d) + (w * w - x * x) / (2 * a))
    if need_at(min(v, w)) > s:
        return 0.0
    x = min_speed_mps if need_at(min_speed_mps) <= s else \
        math.sqrt(max((v * v / d + w * w / a - 2 * s) / (1 / d + 1 / a), 0.0))
    hold_m = s - need_at(x)
    return (v - x) / d + (w - x) / a + hold_m / x - s / v


def _green_onsets(signals) -> dict[str, np.ndarray]:
    out = {}
    for tls, g in signals.sort_values("time_s").groupby("tls_id"):
        st = g["state"].astype(str).str.lower().str[0].to_numpy()
        t = g["time_s"].to_numpy(float)
        out[str(tls)] = t[1:][(st[1:] == "g") & (st[:-1] != "g")]
    return out


def reach(run_dir: Path, range_m: float, v_max_mps: float, accel_mps2: float, decel_mps2: float) -> dict:
    """On a plain ``sumo`` run (module docstring): ``approaches`` (vehicle x light, inside ``range_m``),
    ``at_red`` (inside the range while their light is red), ``early`` (of those, reaching the line
    before the green at their speed when they first see that red inside the range), ``can_act`` (of
    those), and over the early ones the medians ``red_to_absorb_s`` (time to green minus the cruise
    time at that moment) and ``most_absorbed_s``."""
    import pandas as pd

    steps = pd.read_parquet(Path(run_dir) / "steps.parquet",
                            columns=["time_s", "vehicle_id", "tls_id", "signal_state", "signal_distance_m",
                                     "speed_mps"])
    onsets = _green_onsets(pd.read_csv(Path(run_dir) / "signals.csv"))
    steps = steps[steps["tls_id"].astype(str) != ""]
    inside = steps[steps["signal_distance_m"] <= range_m]
    n, red, acts, need, most = 0, 0, 0, [], []
    for (_, tls), g in inside.groupby(["vehicle_id", "tls_id"], sort=False):
        n += 1
        g = g[g["signal_state"].astype(str).str[:1].str.lower() != "g"]      # inside the range, at red
        if g.empty:
            continue
        first = g.iloc[0]
        later = onsets.get(str(tls), np.array([]))
        later = later[later > first["time_s"]]
        if not later.size:
            continue
        green = float(later[0])
        red += 1
        rows = g[g["time_s"] < green]
        v = max(float(first["speed_mps"]), 1e-9)
        slack = green - float(first["time_s"]) - float(first["signal_distance_m"]) / v
        if slack > 0:                     # at cruise speed it would reach the line before the green
            acts += any(can_slow(r.signal_distance_m, green - r.time_s, r.speed_mps, v_max_mps, accel_mps2,
                                 decel_mps2) for r in rows.itertuples())
            need.append(slack)
            most.append(max_absorb_s(float(first["signal_distance_m"]), v, v_max_mps, accel_mps2, decel_mps2))
    med = (lambda xs: float(np.median(xs)) if xs else math.nan)
    return {"range_m": float(range_m), "approaches": n, "at_red": red, "early": len(need), "can_act": int(acts),
            "red_to_absorb_s": med(need), "most_absorbed_s": med(most)}


def report_lines(sc, sumo_run: Path | None, ranges_m) -> list[str]:
    """Markdown for the report's GLOSA section: the mechanism, then :func:`reach` per range on the
    scenario's plain ``sumo`` run (none without one)."""
    if sumo_run is None or not (Path(sumo_run) / "steps.parquet").is_file():
        return []
    v = sc.vehicle
    args = (sc.corridor.speed_limit_mps, v.max_accel_mps2, v.max_decel_mps2)
    lines = ["Why a short range drives as plain `sumo` (cosim/results/glosa_reach.py): SUMO's GLOSA slows a vehicle "
             "that would reach a red early only by braking to a speed of at least "
             f"{GLOSA_MIN_SPEED_MPS:g} m/s (`device.glosa.min-speed`), holding it and accelerating back to "
             "v_max, crossing at v_max as the light turns green, and that manoeuvre must fit inside the range. "
             f"Measured on the `sumo` run {Path(sumo_run).name} (accel {args[1]:g}, decel {args[2]:g} m/s²):", ""]
    for r in ranges_m:
        m = reach(sumo_run, r, *args)
        if not m["early"]:
            lines.append(f"- {r:g} m: none of {m['approaches']} approaches would reach the line before the green")
            continue
        lines.append(f"- {r:g} m: {m['early']} of {m['approaches']} approaches see a red inside the range and "
                     f"would reach the line before the green, a median {m['red_to_absorb_s']:.1f} s early; the manoeuvre "
                     f"inside the range absorbs at most {m['most_absorbed_s']:.1f} s (median); GLOSA can act on "
                     f"{m['can_act']} of them")
    return lines + [""]
