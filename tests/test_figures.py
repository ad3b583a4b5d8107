"""Figures from real small runs: files exist, are non-trivial and column-width; the data behind Figs. 6/7
never has a vehicle cross a stop line while its light is red; the signal plan drawn is the one SUMO ran."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from PIL import Image

from cosim.figures import make_all
from cosim.figures.signals import Light, read_lights, red_crossings
from cosim.results.report_md import per_run_table
from cosim.runner import run_once
from tests.conftest import small

CONTROLLERS = ("sumo", "ccc", "mpc")


@pytest.fixture(scope="module")
def scenario(corridor8):
    return small(corridor8, **{"signals.offset_step_s": 7.0})     # offsets differ per light


@pytest.fixture(scope="module")
def runs(scenario, tmp_path_factory):
    from cosim.energy.stage import run_energy

    root = tmp_path_factory.mktemp("fig")
    out = {c: run_once(scenario, c, root / f"{c}-seed{scenario.seed}").out_dir for c in CONTROLLERS}
    run_energy(out["mpc"])                     # Figs. 9-12 read RUN_DIR/energy/steps.parquet
    return out


def test_lights_read_from_the_net_are_the_scenario_plan(scenario, runs):
    lights = read_lights(runs["sumo"] / "sumo" / "net.net.xml")
    assert [lt.stop_line_m for lt in lights] == pytest.approx(scenario.light_positions_m())
    t = np.arange(0.0, 300.0, 0.5)
    for lt, off in zip(lights, scenario.light_offsets_s()):
        expect = np.where(np.mod(t - off, scenario.cycle_s) < scenario.signals.red_s, "r", "g")
        assert (lt.state_at(t) == expect).all()


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_no_vehicle_crosses_a_stop_line_on_red(runs, controller, scenario):
    steps = pd.read_parquet(runs[controller] / "steps.parquet", columns=["time_s", "vehicle_id", "x_m"])
    lights = read_lights(runs[controller] / "sumo" / "net.net.xml")
    # every vehicle crossed every stop line (the check looked at real crossings) ...
    last_x = steps.groupby("vehicle_id").x_m.max()
    assert (last_x > scenario.segment_end_m).all()
    # ... and none of those crossings happened on red
    bad = red_crossings(steps, lights)
    assert bad.empty, bad.to_string()


def test_red_crossing_check_catches_a_violation_and_passes_a_green_crossing():
    light = Light("J1", 100.0, 0.0, ((30.0, "r"), (15.0, "g")))
    t = np.arange(0.0, 40.0, 0.5)
    on_red = pd.DataFrame({"time_s": t, "vehicle_id": "a", "x_m": 80.0 + 1.0 * t})       # crosses at t = 20
    on_green = pd.DataFrame({"time_s": t, "vehicle_id": "b", "x_m": np.minimum(99.0, 80 + t) + np.where(t >= 32, 5.0, 0)})
    bad = red_crossings(pd.concat([on_red, on_green]), [light])
    assert bad.vehicle_id.tolist() == ["a"]
    assert bad.time_s.iloc[0] == pytest.approx(20.0)


def test_figures_are_written_non_trivial_and_column_width(scenario, runs, tmp_path):
    per_run = per_run_table({(c, scenario.seed): d for c, d in runs.items()})
    figs, notes = make_all(scenario, runs, per_run, tmp_path, best_glosa=None)
    stems = {f.stem for f in figs}
    assert stems == {"fig06_mpc", "fig07_sumo", "fig07_ccc", "fig08_speed_profiles", "fig09_speed_tracking",
                     "fig10_soc", "fig11_power_split", "fig12_engine_points", "fig13_fuel_travel_vs_bound"}
    assert notes == []
    for f in figs:
        png, pdf = f.paths
        assert png.stat().st_size > 20_000 and pdf.stat().st_size > 5_000, f.stem
        width_in = Image.open(png).size[0] / 300.0
        assert 3.0 <= width_in <= 4.0, (f.stem, width_in)       # one paper column at 300 dpi
        assert f.caption


def test_a_figure_that_cannot_be_drawn_is_said(scenario, runs, tmp_path):
    figs, notes = make_all(scenario, {"sumo": runs["sumo"]}, None, tmp_path, best_glosa=None)
    assert {f.stem for f in figs} == {"fig07_sumo", "fig08_speed_profiles"}
    assert any("Fig. 6" in n for n in notes) and any("Figs. 9-12" in n for n in notes)
