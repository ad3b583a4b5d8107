"""Mixed-traffic sweeps: per-class columns in the tidy table and the penetration figures."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from cosim.cli import main
from cosim.sweep.class_effects import effects_table
from cosim.sweep.class_plots import paired_effects
from cosim.sweep.execute import run_sweep
from cosim.sweep.plots import sweep_report
from cosim.sweep.results import build_table
from cosim.sweep.spec import load_sweep
from tests.conftest import small_penetration_sweep


def test_paired_effect_is_against_the_all_human_network_of_the_same_seed():
    rows = []
    for seed, base in ((1, 1000.0), (2, 1200.0)):
        rows.append({"controller": "ccc", "demand.flow_vph": 600.0, "seed": seed, "traffic.connected_share": 0.0,
                     "network_fuel_per_km_g": base, "connected_fuel_per_km_g": math.nan})
        rows.append({"controller": "ccc", "demand.flow_vph": 600.0, "seed": seed, "traffic.connected_share": 0.5,
                     "network_fuel_per_km_g": base * 0.95, "connected_fuel_per_km_g": base * 0.9,
                     "human_behind_connected_fuel_per_km_g": base})
    eff = paired_effects(pd.DataFrame(rows), ["demand.flow_vph"], "fuel_saving")
    assert eff[eff["share"] == 0.0]["effect"].tolist() == [0.0, 0.0]       # the reference itself
    eff = eff[eff["share"] == 0.5]
    con = eff[eff["class"] == "connected"].sort_values("seed")["effect"].tolist()
    net = eff[eff["class"] == "network"]["effect"].tolist()
    hbc = eff[eff["class"] == "human_behind_connected"]["effect"].tolist()
    assert con == pytest.approx([10.0, 10.0]) and net == pytest.approx([5.0, 5.0]) and hbc == pytest.approx([0.0, 0.0])


def test_small_penetration_sweep_reports_per_class(tmp_path):
    path = small_penetration_sweep(tmp_path, ["glosa", "ccc"], [0.0, 0.5])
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
    assert {"classes_fuel_saving_vs_share.png", "classes_delay_change_vs_share.png", "class_effects.csv"} <= names
    # the command prints the network table from the same file
    assert main(["sweep-report", str(path)]) == 0
    tab = pd.read_csv(tmp_path / "out" / "report" / "class_effects.csv")
    ccc = tab[(tab["controller"] == "ccc") & (tab["share"] == 0.5)].iloc[0]
    assert ccc["seeds"] == 2 and math.isfinite(ccc["fuel_vs_glosa"]) and math.isfinite(ccc["network_fuel_saving_pct"])
    assert tab[tab["controller"] == "glosa"]["fuel_vs_glosa"].isna().all()          # not against itself
    assert tab["share_of_full_saving_pct"].isna().all()                              # no share 1 in this sweep


def test_effects_table_by_hand():
    # two seeds; all-human network 1000 / 1200 (fuel per km, any unit) and delay 10 / 20 s at share 0; mpc saves 20 % at
    # share 1 and 6 / 4 % at share 0.1 (so 30 % and 20 % of the full saving); glosa at 0.1 uses 980 / 1180
    rows = []
    for seed, base, d0 in ((1, 1000.0, 10.0), (2, 1200.0, 20.0)):
        for ctrl in ("glosa", "mpc"):
            rows.append({"controller": ctrl, "demand.flow_vph": 600.0, "seed": seed, "traffic.connected_share": 0.0,
                         "network_fuel_per_km_g": base, "network_mean_delay_s": d0})
        cut = {1: 0.06, 2: 0.04}[seed]
        rows.append({"controller": "mpc", "demand.flow_vph": 600.0, "seed": seed, "traffic.connected_share": 0.1,
                     "network_fuel_per_km_g": base * (1 - cut), "network_mean_delay_s": d0 + 1.0})
        rows.append({"controller": "mpc", "demand.flow_vph": 600.0, "seed": seed, "traffic.connected_share": 1.0,
                     "network_fuel_per_km_g": base * 0.8, "network_mean_delay_s": d0 - 2.0})
        rows.append({"controller": "glosa", "demand.flow_vph": 600.0, "seed": seed, "traffic.connected_share": 0.1,
                     "network_fuel_per_km_g": base - 20.0, "network_mean_delay_s": d0 + 3.0})
    tab = effects_table(pd.DataFrame(rows), ("traffic.connected_share", "demand.flow_vph"))
    m = tab[(tab["controller"] == "mpc") & (tab["share"] == 0.1)].iloc[0]
    assert m["network_fuel_saving_pct"] == pytest.approx(5.0) and m["seeds"] == 2
    assert m["share_of_full_saving_pct"] == pytest.approx(25.0)
    # t(0.975, 1) = 12.706; sample std of (30, 20) = 7.071; half-width = 12.706 * 7.071 / sqrt(2) = 63.53
    assert m["share_of_full_saving_pct_ci95"] == pytest.approx(63.53, abs=0.01)
    assert m["fuel_vs_glosa"] == pytest.approx(np.mean([940.0 / 980.0, 1152.0 / 1180.0]))
    assert m["delay_vs_glosa_s"] == pytest.approx(-2.0) and m["delay_vs_glosa_s_ci95"] == pytest.approx(0.0)
    assert m["network_delay_change_s"] == pytest.approx(1.0)
    full = tab[(tab["controller"] == "mpc") & (tab["share"] == 1.0)].iloc[0]
    assert full["share_of_full_saving_pct"] == pytest.approx(100.0) and math.isnan(full["fuel_vs_glosa"])
