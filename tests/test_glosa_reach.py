"""Why glosa@100m is plain sumo on corridor8 (issue 30, defect 6): SUMO's GLOSA manoeuvre does not fit
in 100 m (cosim.results.glosa_reach), measured on real runs."""

from __future__ import annotations

import math

import pandas as pd
import pytest

from cosim.settings.config import load_scenario
from cosim.results.glosa_reach import can_slow, max_absorb_s, reach, report_lines
from tests.conftest import CORRIDOR8


def test_the_manoeuvre_by_hand():
    # from 20 m/s, a = 2.6, d = 4.5: braking to x and back needs (400 - x^2)(1/9 + 1/5.2) m; in 100 m the
    # lowest x is sqrt(42.74 / 0.6068) = 8.39 m/s and the manoeuvre takes 2.58 + 4.46 s instead of 5 s
    x = math.sqrt((400 / 4.5 + 400 / 2.6 - 200) / (1 / 4.5 + 1 / 2.6))
    assert max_absorb_s(100.0, 20.0, 20.0, 2.6, 4.5) == pytest.approx((20 - x) / 4.5 + (20 - x) / 2.6 - 5.0)
    assert max_absorb_s(100.0, 20.0, 20.0, 2.6, 4.5) == pytest.approx(2.044, abs=1e-3)
    # beyond 114 m (x at the 5 m/s floor) the rest is held at 5 m/s: 300 m absorb far more
    assert max_absorb_s(300.0, 20.0, 20.0, 2.6, 4.5) > 30.0
    # SUMO's own test: 10 s of red to absorb fits in 300 m, not in 100 m
    assert can_slow(300.0, 25.0, 20.0, 20.0, 2.6, 4.5)
    assert not can_slow(100.0, 15.0, 20.0, 20.0, 2.6, 4.5)
    assert not can_slow(100.0, 4.0, 20.0, 20.0, 2.6, 4.5)          # arrives after the green: nothing to do


def test_glosa_at_100m_cannot_act_on_corridor8(corridor8, shared_run):
    done = {"sumo": shared_run(corridor8, "sumo"), "glosa100": shared_run(corridor8, "glosa", 100.0),
            "glosa300": shared_run(corridor8, "glosa", 300.0)}
    runs = {label: pd.read_csv(r.out_dir / "vehicles.csv") for label, r in done.items()}
    sumo = done["sumo"].out_dir
    near = reach(sumo, 100.0, 20.0, 2.6, 4.5)
    far = reach(sumo, 300.0, 20.0, 2.6, 4.5)
    # measured (seed 1): 79 of 80 approaches enter 100 m at red and early, 10.7 s of red to absorb, at most 1.8 s
    # absorbable, GLOSA can act on 1; at 300 m on 58 of 62
    assert near["early"] >= 0.9 * near["approaches"] and near["can_act"] <= 0.05 * near["early"]
    assert near["red_to_absorb_s"] > 3 * near["most_absorbed_s"]
    assert far["can_act"] >= 0.8 * far["early"]
    fuel = {k: float(v["fuel_sumo_g"].mean()) for k, v in runs.items()}
    assert fuel["glosa100"] == pytest.approx(fuel["sumo"], rel=2e-3)              # 407.996 vs 407.705 g
    assert fuel["glosa300"] < 0.9 * fuel["sumo"]                                  # 347.983 g
    lines = report_lines(load_scenario(CORRIDOR8), sumo, (100.0, 300.0))
    assert any(ln.startswith("- 100 m:") and f"GLOSA can act on {near['can_act']} of" in ln for ln in lines)
