"""Mixed-traffic sweeps: per-class columns in the tidy table and the penetration figures."""

from __future__ import annotations

import math
from pathlib import Path

import pandas as pd
import pytest

from cosim.sweep.class_plots import paired_effects
from cosim.sweep.execute import run_sweep
from cosim.sweep.plots import sweep_report
from cosim.sweep.results import build_table
from cosim.sweep.spec import load_sweep

ROOT = Path(__file__).resolve().parents[1]


def test_paired_effect_is_against_the_all_human_network_of_the_same_seed():
    rows = []
    for seed, base in ((1, 1000.0), (2, 1200.0)):
        rows.append({"controller": "ccc", "demand.flow_vph": 600.0, "seed": seed, "traffic.connected_share": 0.0,
                     "network_fuel_per_100km_g": base, "connected_fuel_per_100km_g": math.nan})
        rows.append({"controller": "ccc", "demand.flow_vph": 600.0, "seed": seed, "traffic.connected_share": 0.5,
                     "network_fuel_per_100km_g": base * 0.95, "connected_fuel_per_100km_g": base * 0.9,
                     "human_behind_connected_fuel_per_100km_g": base})
    eff = paired_effects(pd.DataFrame(rows), ["demand.flow_vph"], "fuel_saving")
    assert eff[eff["share"] == 0.0]["effect"].tolist() == [0.0, 0.0]       # the reference itself
    eff = eff[eff["share"] == 0.5]
    con = eff[eff["class"] == "connected"].sort_values("seed")["effect"].tolist()
    net = eff[eff["class"] == "network"]["effect"].tolist()
    hbc = eff[eff["class"] == "human_behind_connected"]["effect"].tolist()
    assert con == pytest.approx([10.0, 10.0]) and net == pytest.approx([5.0, 5.0]) and hbc == pytest.approx([0.0, 0.0])


def test_small_penetration_sweep_reports_per_class(tmp_path):
    path = tmp_path / "pen.toml"
    path.write_text(f'''base = "{ROOT / 'scenarios' / 'corridor_demand.toml'}"
controllers = ["glosa", "ccc"]
seeds = [1, 2]
out = "{tmp_path / 'out'}"
[grid]
"traffic.connected_share" = [0.0, 0.5]
[set]
"corridor.signal_count" = 2
"demand.duration_s" = 120.0
"demand.flow_vph" = 600.0
"sim.duration_s" = 400.0
''')
    spec = load_sweep(path)
    run_sweep(spec, tmp_path / "out", workers=2)
    df = build_table(spec, tmp_path / "out")
    assert (df["status"] == "done").all() and len(df) == 8
    mixed = df[df["traffic.connected_share"] == 0.5]
    assert (mixed["connected_vehicles"] > 0).all() and (mixed["human_vehicles"] >= 0).all()
    assert (df[df["traffic.connected_share"] == 0.0]["connected_vehicles"].isna()).all()
    # safety is an invariant of every point, in every class
    for g in ("connected", "human_behind_connected", "human", "network"):
        assert (df[f"{g}_red_light_violations"].fillna(0) == 0).all()
        assert (df[f"{g}_collisions"].fillna(0) == 0).all()
    files = sweep_report(spec, tmp_path / "out")
    names = {p.name for p in files}
    assert {"classes_fuel_saving_vs_share.png", "classes_delay_change_vs_share.png"} <= names
