"""Sweep files: expansion, stable point ids, and clear one-line errors before any run starts."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from cosim.settings.config import Scenario
from cosim.sweep.spec import SweepError, canonical, load_sweep, point_id

ROOT = Path(__file__).resolve().parents[1]
BASE = ROOT / "scenarios" / "corridor8.toml"
COSIM = str(Path(sys.executable).parent / "cosim")


def write(tmp_path: Path, body: str, name: str = "s.toml") -> Path:
    path = tmp_path / name
    path.write_text(f'base = "{BASE}"\n' + body)
    return path


def test_shipped_sweeps_expand():
    gs = load_sweep(ROOT / "scenarios" / "sweeps" / "green_split.toml")
    assert gs.swept_keys == ("signals.red_s", "signals.green_s")
    cycles = {dict(p.values)["signals.red_s"] + dict(p.values)["signals.green_s"] for p in gs.points}
    assert cycles == {45.0}
    assert {p.scenario.signals.green_s for p in gs.points} == {10.0, 15.0, 20.0, 25.0, 30.0}
    assert len(gs.points) == 5 * len(gs.controllers) * len(gs.seeds)
    assert len(set(gs.point_ids())) == len(gs.points)
    ps = load_sweep(ROOT / "scenarios" / "sweeps" / "platoon_size.toml")
    sizes = sorted({p.scenario.platoon.vehicles for p in ps.points})
    assert sizes[0] == 2 and sizes[-1] == 16
    assert {c.label for c in ps.controllers} >= {"sumo", "ccc", "glosa@300"}


def test_grid_is_cartesian_and_points_multiply(tmp_path):
    spec = load_sweep(write(tmp_path, """
controllers = ["sumo", "glosa@100", "glosa"]
seeds = [1, 2]
[set]
"corridor.signal_count" = 3
[grid.platoon]
vehicles = [2, 4, 6]
[[points]]
"signals.red_s" = 35.0
"signals.green_s" = 10.0
[[points]]
"signals.red_s" = 30.0
"signals.green_s" = 15.0
"""))
    assert len(spec.points) == 2 * 3 * 3 * 2
    assert spec.swept_keys == ("signals.red_s", "signals.green_s", "platoon.vehicles")
    assert all(p.scenario.corridor.signal_count == 3 for p in spec.points)
    assert all(p.scenario.seed == p.seed for p in spec.points)
    ranges = {p.controller.label: p.controller.options(p.scenario)["range_m"] for p in spec.points
              if p.controller.name == "glosa"}
    assert ranges == {"glosa@100": 100.0, "glosa": spec.points[0].scenario.glosa.range_m}
    combos = {(dict(p.values)["signals.green_s"], dict(p.values)["platoon.vehicles"]) for p in spec.points}
    assert combos == {(g, n) for g in (10.0, 15.0) for n in (2, 4, 6)}


def test_point_ids_are_stable_and_distinguish(tmp_path):
    body = '[grid]\n"signals.green_s" = [10.0, 15.0]\n"platoon.vehicles" = [2, 4]\n'
    a = load_sweep(write(tmp_path, 'controllers = ["sumo"]\nseeds = [1]\n' + body, "a.toml"))
    # same points written in another order, with ints for floats: same resolved scenarios, same ids
    b = load_sweep(write(tmp_path, 'controllers = ["sumo"]\nseeds = [1]\n[grid]\n"platoon.vehicles" = [4, 2]\n'
                                   '"signals.green_s" = [15, 10]\n', "b.toml"))
    assert set(a.point_ids()) == set(b.point_ids())
    p = a.points[0]
    assert p.point_id == point_id(p.scenario, "sumo", {}, 1)
    other_seed = p.scenario.with_overrides({"seed": 2})
    assert point_id(other_seed, "sumo", {}, 2) != p.point_id
    assert point_id(p.scenario, "ccc", {}, 1) != p.point_id
    assert point_id(p.scenario, "glosa", {"range_m": 100.0}, 1) != point_id(p.scenario, "glosa",
                                                                            {"range_m": 300.0}, 1)


def test_point_id_ignores_what_does_not_change_a_run():
    sc = Scenario().with_overrides({"signals.green_s": 10.0})
    # pinned: an accidental change of the id recipe would orphan every finished point of every sweep
    assert point_id(sc, "sumo", {}, 1) == "66f2aa73289383fe"
    assert canonical(sc) == {"signals.green_s": 10.0}
    cosmetic = sc.with_overrides({"name": "other", "description": "x", "run.seeds": [7], "run.controllers": ["ccc"]})
    assert point_id(cosmetic, "sumo", {}, 1) == point_id(sc, "sumo", {}, 1)
    assert point_id(sc.with_overrides({"energy.soc_initial": 0.5}), "sumo", {}, 1) != point_id(sc, "sumo", {}, 1)


@pytest.mark.parametrize("body, needles", [
    ('[grid]\n"signals.gren_s" = [10.0]\n', ["unknown key 'signals.gren_s'", "signals.green_s", "allowed"]),
    ('[grid]\n"nosuch.key" = [1]\n', ["unknown key 'nosuch.key'", "allowed"]),
    ('[grid]\n', ["empty grid"]),
    ('[grid]\n"signals.green_s" = []\n', ["empty grid", "signals.green_s"]),
    ('points = []\n', ["empty points list"]),
    ('[grid]\n"signals.green_s" = 15.0\n', ["'signals.green_s' = 15.0 (wrong type)", "allowed a non-empty list"]),
    ('[grid]\n"signals.green_s" = ["long"]\n', ["signals.green_s = 'long' (wrong type)", "allowed a float"]),
    ('[grid]\n"platoon.vehicles" = [4.5]\n', ["platoon.vehicles = 4.5 (wrong type)", "allowed a int"]),
    ('[grid]\n"signals.green_s" = [700.0]\n', ["out of range", "[1.0, 600.0]"]),
    ('[grid]\n"signals.green_s" = [2.0]\n[set]\n"signals.yellow_s" = 3.0\n', ["yellow_s", "allowed < signals.green_s"]),
    ('controllers = ["pid"]\n[grid]\n"signals.green_s" = [10.0]\n', ["unknown controller 'pid'", "allowed"]),
    ('controllers = ["ccc@300"]\n[grid]\n"signals.green_s" = [10.0]\n', ["only glosa takes a range"]),
    ('controllers = ["glosa@far"]\n[grid]\n"signals.green_s" = [10.0]\n', ["'far' is not a number"]),
    ('seeds = [1, "2"]\n[grid]\n"signals.green_s" = [10.0]\n', ["seeds contains '2'", "allowed integers"]),
    ('seeds = []\n[grid]\n"signals.green_s" = [10.0]\n', ["seeds = []", "non-empty list"]),
    ('[grid]\n"seed" = [1, 2]\n', ["'seed' cannot be swept", "seeds = [...]"]),
    ('grids = 1\n', ["unknown key 'grids'", "allowed top-level keys"]),
    ('[grid]\n"signals.green_s" = [10.0, 10.0]\n', ["identical to an earlier point"]),
    ('controllers = ["glosa", "glosa@300"]\n[grid]\n"signals.green_s" = [10.0]\n', ["identical to an earlier"]),
    ('', ["nothing to sweep"]),
    ('[grid]\n"signals.green_s" = [10.0]\n[report]\nx = "platoon.vehicles"\n', ["report.x", "allowed one of"]),
    ('[grid]\n"signals.green_s" = [10.0]\n"mpc.horizon_steps" = [10]\n[report]\nseries = "signals.green_s"\n',
     ["report.series = 'signals.green_s'", "other than x (mpc.horizon_steps)"]),
])
def test_bad_sweep_files_name_file_key_and_allowed(tmp_path, body, needles):
    path = write(tmp_path, body)
    with pytest.raises(SweepError) as info:
        load_sweep(path)
    msg = str(info.value)
    assert "\n" not in msg and str(path) in msg
    for needle in needles:
        assert needle in msg


def test_base_must_exist(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text('base = "nope.toml"\n[grid]\n"signals.green_s" = [10.0]\n')
    with pytest.raises(SweepError, match="no such scenario file"):
        load_sweep(path)


def test_cli_rejects_bad_file_before_any_run(tmp_path):
    out = tmp_path / "out"
    path = write(tmp_path, 'controllers = ["sumo"]\n[grid]\n"signals.green_s" = [10.0]\n"platoon.vehicle" = [2]\n')
    res = subprocess.run([COSIM, "sweep", str(path), "--out", str(out)], capture_output=True, text=True,
                         timeout=60)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in res.stderr
    assert "unknown key 'platoon.vehicle'" in lines[0] and "did you mean 'platoon.vehicles'" in lines[0]
    assert not out.exists()
