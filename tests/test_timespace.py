"""The time-space figure along the busiest route: route choice and link states by hand, then a real run."""

from __future__ import annotations

import pandas as pd

from cosim.settings.config import load_scenario
from cosim.figures.timespace import busiest_route, link_intervals, timespace
from cosim.runner import run_once
from tests.conftest import ROOT


def test_busiest_route_weighs_crossings_and_takes_the_modal_link():
    cr = pd.DataFrame([  # a, b, c cross J1 then J2 (b on another lane at J1); d, e, f only J3
        (1.0, "a", "J1", 3), (9.0, "a", "J2", 1), (2.0, "b", "J1", 4), (10.0, "b", "J2", 1),
        (3.0, "c", "J1", 3), (11.0, "c", "J2", 1), (1.0, "d", "J3", 0), (2.0, "e", "J3", 0),
        (3.0, "f", "J3", 0), (4.0, "g", "J3", 0)], columns=["time_s", "vehicle_id", "tls_id", "link_index"])
    assert busiest_route(cr) == (("J1", 3), ("J2", 1))     # 3 x 2 crossings beat 4 x 1
    assert busiest_route(cr.iloc[0:0]) == ()


def test_link_intervals_follow_the_state_changes_of_one_link():
    sig = pd.DataFrame([(0.0, "J1", "rG"), (30.0, "J1", "GG"), (42.0, "J1", "yr"), (45.0, "J1", "rr")],
                       columns=["time_s", "tls_id", "state"])
    assert link_intervals(sig, "J1", 0, 50.0) == [(0.0, 30.0, "r"), (30.0, 42.0, "G"), (42.0, 45.0, "y"),
                                                 (45.0, 50.0, "r")]
    assert link_intervals(sig, "J1", 1, 50.0) == [(0.0, 42.0, "G"), (42.0, 50.0, "r")]


def test_figure_of_a_real_arterial_run(tmp_path):
    sc = load_scenario(ROOT / "scenarios" / "arterial.toml", {"sim.end_s": 180.0})
    res = run_once(sc, "sumo", tmp_path / "run")
    sig = pd.read_csv(res.out_dir / "signals.csv")
    assert set(sig["tls_id"]) == {"J1", "J2", "J3", "J4", "J5"}
    paths = timespace(res.out_dir, tmp_path / "fig")
    assert [p.suffix for p in paths] == [".png", ".pdf"] and all(p.stat().st_size > 10_000 for p in paths)
