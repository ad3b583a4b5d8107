"""The forecast-accuracy table of a sweep (cosim.sweep.spat_report): hand-computed MAE on a written
spat.parquet, and a real actuated sweep whose report carries it."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from cosim.sim.spat import SPAT_COLUMNS
from cosim.sweep.execute import run_sweep
from cosim.sweep.plots import sweep_report
from cosim.sweep.spat_report import forecast_table
from cosim.sweep.spec import load_sweep

ROOT = Path(__file__).resolve().parents[1]


def _spat(rows):
    """A spat.parquet frame: rows of (time_s, likely_end_s, next_switch_s, actual_end_s)."""
    df = pd.DataFrame(0.0, index=range(len(rows)), columns=list(SPAT_COLUMNS))
    df[["time_s", "likely_end_s", "next_switch_s", "actual_end_s"]] = np.asarray(rows, float)
    return df


def test_forecast_table_by_hand(tmp_path):
    # seed 1: switch at 50 s, forecasts at 45 s (horizon 5 s: errors 1 / 3), 35 s (15 s: 2 / 10) and
    # 10 s (40 s: 4 / 30); one row with no real switch (NaN) is left out.
    # seed 2: at 48 s (2 s: 3 / 1) and 30 s (20 s: 6 / 12).
    runs = {"a": [(45, 51, 47, 50), (35, 48, 40, 50), (10, 54, 20, 50), (12, 60, 20, math.nan)],
            "b": [(48, 53, 49, 50), (30, 44, 38, 50)]}
    for pid, rows in runs.items():
        (tmp_path / "runs" / pid).mkdir(parents=True)
        _spat(rows).to_parquet(tmp_path / "runs" / pid / "spat.parquet")
    (tmp_path / "runs" / "c").mkdir()                          # fixed time: no spat.parquet
    ok = pd.DataFrame({"point_id": ["a", "b", "c"], "controller": "sumo", "seed": [1, 2, 3],
                       "demand.flow_vph": 600.0})
    t = forecast_table(ok, ("demand.flow_vph",), tmp_path).set_index("bin")
    assert list(t.index) == ["0-10", "10-30", "30-60", ">=10"]
    # 0-10: seed MAEs 1 and 3 (likely), 3 and 1 (getNextSwitch): means 2 and 2
    assert t.loc["0-10", "mae_likely_s"] == pytest.approx(2.0) and t.loc["0-10", "mae_next_switch_s"] == pytest.approx(2.0)
    # t-interval of {1, 3}: t(0.975, 1) = 12.7062 x sd 1.41421 / sqrt 2 = 12.7062
    assert t.loc["0-10", "mae_likely_ci95_s"] == pytest.approx(12.7062, abs=1e-3)
    # 10-30: 2 and 6 -> 4; 10 and 12 -> 11. 30-60: seed 1 only: 4 / 30, no interval
    assert t.loc["10-30", "mae_likely_s"] == pytest.approx(4.0) and t.loc["10-30", "mae_next_switch_s"] == pytest.approx(11.0)
    assert (t.loc["30-60", "seeds"], t.loc["30-60", "mae_likely_s"]) == (1, pytest.approx(4.0))
    assert math.isnan(t.loc["30-60", "mae_likely_ci95_s"])
    # >= 10 s: seed 1 (2 + 4) / 2 = 3 and (10 + 30) / 2 = 20; seed 2: 6 and 12 -> 4.5 and 16
    assert t.loc[">=10", "mae_likely_s"] == pytest.approx(4.5) and t.loc[">=10", "mae_next_switch_s"] == pytest.approx(16.0)
    assert t.loc[">=10", "rows"] == 3 and t.loc[">=10", "seeds"] == 2
    # nothing to read: no table
    assert forecast_table(ok[ok["point_id"] == "c"], ("demand.flow_vph",), tmp_path) is None


def test_actuated_sweep_report_writes_the_forecast_table(tmp_path):
    # two actuated lights with cross streets, 5 minutes of demand under SUMO's drivers, two seeds and two
    # forecasts: every run logs its forecasts, and the report pools them per point
    path = tmp_path / "act.toml"
    path.write_text(f'''base = "{ROOT / 'scenarios' / 'corridor_actuated.toml'}"
controllers = ["sumo"]
seeds = [1, 2]
[set]
"corridor.signal_count" = 2
"demand.duration_s" = 300.0
"sim.duration_s" = 420.0
[grid]
"spat.forecast" = ["min_end", "statistical"]
"demand.flow_vph" = [600.0]
''')
    spec = load_sweep(path)
    run_sweep(spec, tmp_path / "out", workers=2, keep="runs")
    files = sweep_report(spec, tmp_path / "out", x="demand.flow_vph", metrics=["mean_fuel_sumo_g"])
    table = pd.read_csv(tmp_path / "out" / "report" / "forecast_errors.csv")
    assert tmp_path / "out" / "report" / "forecast_errors.csv" in files
    far = table[table["bin"] == ">=10"].set_index("spat.forecast")
    assert set(far.index) == {"min_end", "statistical"} and (far["seeds"] == 2).all()
    assert (far["rows"] > 50).all() and np.isfinite(far[["mae_likely_s", "mae_next_switch_s"]]).all(axis=None)
    # the same SUMO drivers and seeds under both forecasts: getNextSwitch is the same on the same rows
    assert far.loc["min_end", "mae_next_switch_s"] == pytest.approx(far.loc["statistical", "mae_next_switch_s"])
    # the learned forecast is closer to the real switch than the earliest end
    assert far.loc["statistical", "mae_likely_s"] < far.loc["min_end", "mae_likely_s"]
