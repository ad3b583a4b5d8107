"""`cosim sweep-report` of a connected-share sweep as a newcomer runs it (issue 30, defect 5).

Real small sweeps (2 lights, 2 minutes of 600 veh/h, ``ccc``): every per-class output is written or
its absence explained in one line, one seed prints no ``± nan``, nothing leaks a warning, and the
unfinished-trips warning names the key the user set.
"""

from __future__ import annotations

import json
import warnings

import pytest

from cosim.cli import main
from cosim.sweep.execute import run_sweep
from cosim.sweep.spec import load_sweep
from tests.conftest import ROOT, small_penetration_sweep


def _sweep(tmp_path, base: str, shares: list[float], extra: str = "", metrics: list[str] | None = None):
    report = f'[report]\nmetrics = {json.dumps(metrics)}\n' if metrics else ""
    path = small_penetration_sweep(tmp_path, ["ccc"], shares, base=base, seeds=(1,), extra=extra, report=report)
    run_sweep(load_sweep(path), tmp_path / "out", workers=2)
    return path


def _report(path, capsys) -> tuple[str, list]:
    capsys.readouterr()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert main(["sweep-report", str(path)]) == 0
    return capsys.readouterr().out, caught


def test_without_share_zero_it_says_why_there_are_no_class_figures(tmp_path, capsys):
    path = _sweep(tmp_path, "corridor_demand.toml", [0.5, 1.0])
    (tmp_path / "out" / "report").mkdir(parents=True)
    (tmp_path / "out" / "report" / "class_effects.csv").write_text("controller\nold\n")   # an earlier report's
    out, _ = _report(path, capsys)
    names = {p.name for p in (tmp_path / "out" / "report").iterdir()}
    assert "class_effects.csv" not in names and "classes_fuel_saving_vs_share.png" not in names
    text = " ".join(out.split())
    assert "note: no per-class figures and no class_effects.csv" in text, out
    assert "all-human network at share 0" in text and "traffic.connected_share = 0.5, 1" in text
    assert "add 0.0 to the grid" in text
    assert "removed class_effects.csv from report/: an earlier report's" in text


def test_one_seed_on_actuated_lights_prints_no_nan_and_leaks_no_warning(tmp_path, capsys):
    # actuated lights: the forecast table too; ccc has no solver, so total_solver_failures has no data
    path = _sweep(tmp_path, "corridor_actuated.toml", [0.0, 0.5], '"demand.cross_flow_vph" = 300.0',
                  metrics=["mean_fuel_sumo_g", "total_solver_failures"])
    out, caught = _report(path, capsys)
    assert "± nan" not in out and "nan" not in out.lower(), out
    assert "1 seed, no interval" in out
    assert [str(w.message) for w in caught] == []
    names = {p.name for p in (tmp_path / "out" / "report").iterdir()}
    assert {"class_effects.csv", "forecast_errors.csv", "classes_fuel_saving_vs_share.png"} <= names
    text = " ".join(out.split())
    assert "total_solver_failures_vs_connected_share: no data" in text     # the empty figure is explained
    assert "no wake_reach.csv" in text and "add 1.0 to the grid" in text    # it needs share 1 too


@pytest.mark.parametrize("command", ["run", "sweep"])
def test_the_unfinished_warning_names_sim_end_s_when_the_user_set_it(tmp_path, capsys, command):
    arterial = ROOT / "scenarios" / "arterial.toml"
    if command == "run":
        args = ["run", str(arterial), "-c", "sumo", "--out", str(tmp_path / "run"), "--set", "sim.end_s=60"]
    else:
        path = tmp_path / "art.toml"
        path.write_text(f'base = "{arterial}"\ncontrollers = ["sumo"]\nseeds = [1]\nout = "{tmp_path / "out"}"\n'
                        '[grid]\n"traffic.connected_share" = [0.1]\n[set]\n"sim.end_s" = 60.0\n')
        args = ["sweep", str(path), "--workers", "1"]
    assert main(args) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "sim.end_s = 60" in text and "sim.duration_s" not in text, text


def test_effects_on_runs_that_left_vehicles_on_the_road_are_flagged(tmp_path):
    import pandas as pd

    from cosim.sweep.report_notes import share_notes

    ok = pd.DataFrame({"traffic.connected_share": [0.0, 0.5, 1.0], "controller": "mpc", "seed": 1,
                       "network_fuel_per_km_g": [80.0, 70.0, 60.0], "unfinished_vehicles": [0, 3, 0]})
    keys = ("traffic.connected_share",)
    notes = share_notes(ok, keys, tmp_path, {"class_effects.csv", "wake_reach.csv"})
    assert len(notes) == 1 and "1 of 3 points ended with vehicles still on their way" in notes[0]
    assert share_notes(ok.assign(unfinished_vehicles=0), keys, tmp_path, {"class_effects.csv", "wake_reach.csv"}) == []
    assert share_notes(ok, ("demand.flow_vph",), tmp_path, set()) == []          # not a share sweep
