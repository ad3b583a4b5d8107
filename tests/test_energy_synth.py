"""Synthetic run folders for the energy-stage tests, and tests of reading them.

A trace accelerates, cruises at 11-17 m/s with small speed oscillations, brakes to a stop, waits and
starts again; power_demand_w follows eq. 11 in SI (cosim.sim.v2x.power_demand_w). Rows outside the
measured segment are added on purpose: the stage must ignore them.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from cosim.settings.config import load_scenario
from cosim.energy.demand import read_run, traces_from_steps
from cosim.sim.v2x import power_demand_w

ROOT = Path(__file__).resolve().parents[1]


def speed_profile(dt_s: float = 0.5, seed: int = 0, scale: float = 1.0) -> np.ndarray:
    """Speed trace [m/s]: launch, cruise ~15 m/s with oscillations, stop, wait, relaunch to ~12 m/s, stop."""
    rng = np.random.default_rng(seed)
    acc = []

    def phase(a: float, seconds: float) -> None:
        acc.extend([a] * int(round(seconds / dt_s)))

    phase(2.0 * scale, 7.5)                       # 0 -> 15 m/s
    for _ in range(4):                            # cruise 11-17 m/s
        phase(0.4, 5.0)
        phase(-0.4, 5.0)
        phase(rng.uniform(-0.2, 0.2), 10.0)
    phase(-3.0, 5.0)                              # brake to 0
    phase(0.0, 8.0)                               # wait at the light
    phase(1.5 * scale, 8.0)                       # 0 -> 12 m/s
    phase(0.0, 30.0)
    phase(0.3, 10.0)                              # 12 -> 15
    phase(-2.5, 6.0)                              # brake to 0
    phase(0.0, 3.0)
    v = np.maximum(np.concatenate([[0.0], np.cumsum(np.asarray(acc) * dt_s)]), 0.0)
    return v


def synthetic_steps(n_vehicles: int = 2, dt_s: float = 0.5, seed: int = 0) -> pd.DataFrame:
    """A steps.parquet-like table with the columns the energy stage reads (and a few it must ignore)."""
    v8 = load_scenario(ROOT / "scenarios" / "corridor8.toml").vehicle
    frames = []
    for i in range(n_vehicles):
        v = speed_profile(dt_s, seed + i, scale=1.0 - 0.05 * i)
        a = np.concatenate([[0.0], np.diff(v) / dt_s])
        t = 1.5 * i + dt_s * np.arange(v.size)
        p = power_demand_w(v, a, v8.mass_kg, v8.frontal_area_m2, v8.drag_coefficient, v8.rolling_resistance,
                           v8.air_density_kgpm3, v8.mass_factor)
        seg = np.ones(v.size, dtype=bool)
        seg[:3] = False                           # before x = 0: not in the measured segment
        p_out = p.copy()
        p_out[:3] = 5.0e5                         # absurd values that would show if used
        frames.append(pd.DataFrame({"time_s": t, "vehicle_id": f"v{i}", "index": i, "x_m": np.cumsum(v) * dt_s,
                                    "speed_mps": v, "accel_mps2": a, "power_demand_w": p_out, "in_segment": seg,
                                    "solve_ms": 2.0}))
    return pd.concat(frames, ignore_index=True).sort_values(["time_s", "index"], ignore_index=True)


def write_run(folder: Path, steps: pd.DataFrame, energy: dict | None = None, seed: int = 1) -> Path:
    """A minimal run folder (manifest.json, steps.parquet, vehicles.csv) the energy stage can read."""
    folder.mkdir(parents=True, exist_ok=True)
    sc = load_scenario(ROOT / "scenarios" / "corridor8.toml",
                       {f"energy.{k}": v for k, v in (energy or {}).items()} | {"seed": seed})
    (folder / "manifest.json").write_text(json.dumps({"scenario": sc.to_dict(), "seed": seed, "complete": True}))
    steps.to_parquet(folder / "steps.parquet", index=False)
    veh = steps.loc[steps.in_segment].groupby("vehicle_id")["time_s"].agg(lambda s: s.max() - s.min())
    pd.DataFrame({"vehicle_id": veh.index, "travel_time_s": veh.to_numpy()}).to_csv(folder / "vehicles.csv",
                                                                                     index=False)
    return folder


def test_profile_has_the_shape_the_tests_rely_on():
    v = speed_profile()
    assert v.min() == 0.0 and 16.0 < v.max() < 18.5 and v.size > 300
    cruise = v[16:170]
    assert 10.5 < cruise.min() and cruise.max() < 18.0
    assert (np.diff(v) < 0).sum() > 20 and (v == 0).sum() > 10       # braking and standstill present


def test_only_in_segment_rows_are_read(tmp_path):
    run = write_run(tmp_path / "run", synthetic_steps(2))
    sc, traces, veh, _ = read_run(run)
    assert [t.vehicle_id for t in traces] == ["v0", "v1"]
    assert all(t.p_dem_w.max() < 1.0e5 for t in traces)                # the 5e5 W rows were dropped
    assert traces[0].dt_s == sc.sim.step_s == 0.5
    assert traces[0].contiguous.all()
    assert veh is not None and set(veh.vehicle_id) == {"v0", "v1"}


def test_missing_column_is_named():
    steps = synthetic_steps(1).drop(columns=["power_demand_w"])
    with pytest.raises(ValueError, match="power_demand_w"):
        traces_from_steps(steps, 0.5)
