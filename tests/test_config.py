"""Scenario schema: the required keys exist, overrides work, bad input gets one clear error."""

from __future__ import annotations

import subprocess
import sys

import pytest

from cosim.settings.config import ScenarioError, load_scenario, parse_override, schema_rows
from tests.conftest import CORRIDOR8, ROOT

REQUIRED = ["seed", "sim.step_s", "corridor.signal_spacing_m", "corridor.signal_count", "corridor.speed_limit_mps",
            "signals.red_s", "signals.green_s", "signals.yellow_s", "signals.offset_s", "signals.offset_step_s",
            "platoon.vehicles", "platoon.gap_m", "platoon.speed_mps"]


def test_required_keys_exist_under_their_names():
    keys = {r[0] for r in schema_rows()}
    assert set(REQUIRED) <= keys


def test_corridor8_is_the_papers_setup(corridor8):
    sc = corridor8
    assert sc.light_positions_m() == [500.0 * k for k in range(1, 11)]
    assert sc.segment_end_m == 5000.0
    assert (sc.signals.red_s, sc.signals.green_s, sc.cycle_s) == (30.0, 15.0, 45.0)
    assert sc.light_offsets_s() == [0.0] * 10
    assert sc.platoon.vehicles == 8 and sc.platoon.gap_m == (10.0, 20.0) and sc.platoon.speed_mps == (10.0, 15.0)
    assert (sc.vehicle.mass_kg, sc.vehicle.frontal_area_m2, sc.vehicle.drag_coefficient) == (1000.0, 2.25, 0.3)
    assert (sc.corridor.speed_limit_mps, sc.sim.step_s) == (20.0, 0.5)


def test_overrides_by_dotted_path():
    sc = load_scenario(CORRIDOR8, {"seed": 3, "signals.offset_step_s": 25, "platoon.gap_m": [5, 8]})
    assert sc.seed == 3 and sc.signals.offset_step_s == 25.0 and sc.platoon.gap_m == (5.0, 8.0)
    assert sc.light_offsets_s()[:3] == [0.0, 25.0, 50.0]
    assert sc.digest() != load_scenario(CORRIDOR8).digest()


@pytest.mark.parametrize("key,value,needle", [
    ("signals.red", 3, "unknown key 'signals.red'"),
    ("platoon.vehicles", -1, "platoon.vehicles = -1 (out of range): allowed a int in [0, 500]"),
    ("signals.red_s", -5, "signals.red_s = -5 (out of range)"),
    ("signals.green_s", "long", "signals.green_s = 'long' (wrong type)"),
    ("platoon.gap_m", [20, 10], "platoon.gap_m = [20, 10] (min > max)"),
    ("corridor.signal_spacing_m", 15.0, "corridor.signal_spacing_m = 15.0"),
    ("sim.step_s", 0.0, "sim.step_s = 0.0 (out of range): allowed a float in [0.05, 2.0]"),
])
def test_bad_values_name_file_key_value_and_range(key, value, needle):
    with pytest.raises(ScenarioError) as exc:
        load_scenario(CORRIDOR8, {key: value})
    msg = str(exc.value)
    assert str(CORRIDOR8) in msg and needle in msg


def test_spacing_too_short_for_the_vehicles(tmp_path):
    p = tmp_path / "short.toml"
    p.write_text("[corridor]\nsignal_spacing_m = 60.0\n[vehicle]\nlength_m = 16.0\n")
    with pytest.raises(ScenarioError, match=r"short.toml: corridor.signal_spacing_m = 60.0: allowed >= 64.0"):
        load_scenario(p)


def test_unknown_key_in_file(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text("[platoon]\nvehicles = 4\ncolour = 'red'\n")
    with pytest.raises(ScenarioError, match=r"bad.toml: unknown key 'platoon.colour'; allowed in platoon: "):
        load_scenario(p)


def test_parse_override_values():
    assert parse_override("seed=3") == ("seed", 3)
    assert parse_override("platoon.gap_m=[1, 2]") == ("platoon.gap_m", [1, 2])
    assert parse_override("name=foo") == ("name", "foo")


def test_cli_bad_input_is_one_line_and_leaves_no_folder(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "cosim.cli", "run", str(CORRIDOR8), "--out", str(out),
                           "--set", "platoon.vehicles=0"], capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert proc.stderr.strip().count("\n") == 0
    assert "platoon.vehicles = 0" in proc.stderr and "corridor8.toml" in proc.stderr
    assert not out.exists() and not list(tmp_path.iterdir())
