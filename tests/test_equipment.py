"""Who is connected (cosim.sim.equipment): seeded, nested across shares, every-k, vType and platoon rules,
and SUMO's GLOSA device on exactly those ids (real SUMO)."""

from __future__ import annotations

import math
import subprocess
import xml.etree.ElementTree as ET
from dataclasses import replace
from pathlib import Path

import pytest

from cosim.settings.config import load_scenario
from cosim.sim.equipment import choose_connected, glosa_device_options, scenario_connected
from cosim.settings.traffic import TrafficConfig
from cosim.sim.sumo_inputs import build
from sumo_net.build import sumo_binary

ROOT = Path(__file__).resolve().parents[1]
CORRIDOR8 = ROOT / "scenarios" / "corridor8.toml"
FLEET = [(f"d{i}", "human") for i in range(2000)]


def test_share_one_and_zero():
    assert choose_connected(FLEET, TrafficConfig(connected_share=1.0), 7) == {v for v, _ in FLEET}
    assert choose_connected(FLEET, TrafficConfig(connected_share=0.0), 7) == frozenset()


def test_random_share_is_binomial_seeded_and_nested():
    n, share = len(FLEET), 0.25
    a = choose_connected(FLEET, TrafficConfig(connected_share=share), 1)
    # Binomial(2000, 0.25): sd = 19.4 vehicles; 4 sd either side.
    assert abs(len(a) - n * share) < 4 * math.sqrt(n * share * (1 - share))
    assert a == choose_connected(FLEET, TrafficConfig(connected_share=share), 1)
    b = choose_connected(FLEET, TrafficConfig(connected_share=share), 2)
    assert a != b and len(a & b) < 0.4 * len(a)          # independent seeds overlap ~ share (25 %)
    prev = frozenset()
    for s in (0.1, 0.25, 0.5, 0.75, 1.0):                 # nested: paired points across a share sweep
        cur = choose_connected(FLEET, TrafficConfig(connected_share=s), 1)
        assert prev <= cur
        prev = cur
    # A vehicle's draw does not depend on the others: dropping half the fleet keeps the rest's status.
    half = choose_connected(FLEET[::2], TrafficConfig(connected_share=share), 1)
    assert half == {v for v, _ in FLEET[::2]} & a


def test_every_k_pattern():
    fleet = FLEET[:20]
    quarter = choose_connected(fleet, TrafficConfig(connected_share=0.25, connected_pattern="every_k"), 1)
    assert quarter == {f"d{i}" for i in (3, 7, 11, 15, 19)}
    third = choose_connected(fleet, TrafficConfig(connected_share=0.75, connected_pattern="every_k"), 9)
    assert len(third) == 15 and {"d0", "d4", "d8"}.isdisjoint(third)   # one human in every four


def test_connected_vtypes_and_platoon_rule():
    mixed = [("a", "car"), ("b", "truck"), ("c", "car"), ("d", "bus")]
    got = choose_connected(mixed, TrafficConfig(connected_vtypes=("car", "bus")), 1)
    assert got == {"a", "c", "d"}
    sc = load_scenario(CORRIDOR8)
    ids = [f"v{i}" for i in range(8)]
    assert scenario_connected(sc, [(v, "hev") for v in ids], ids) == set(ids)         # today's platoon
    sc3 = sc.with_overrides({"platoon.connected": 3})
    assert scenario_connected(sc3, [(v, "hev") for v in ids], ids) == {"v0", "v1", "v2"}
    assert glosa_device_options([]) == ()
    assert glosa_device_options({"v2", "v10"}) == ("--device.glosa.explicit", "v10,v2")


def _glosa_tripinfo(files, out: Path, options: tuple[str, ...]) -> ET.Element:
    cmd = [sumo_binary("sumo"), "-c", str(files.config), "--no-warnings", "true", "--fcd-output", str(out / "f.xml"),
           "--tripinfo-output", str(out / "trip.xml"), "--device.glosa.range", "300", *options]
    subprocess.run(cmd, check=True, capture_output=True)
    return ET.parse(out / "trip.xml").getroot()


def test_glosa_explicit_all_is_probability_one_on_corridor8(tmp_path):
    """The explicit list of every connected id gives byte-for-byte today's GLOSA run on corridor8."""
    sc = replace(load_scenario(CORRIDOR8), sim=replace(load_scenario(CORRIDOR8).sim, duration_s=600.0))
    files, init = build(sc, tmp_path / "sumo")
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    old = _glosa_tripinfo(files, tmp_path / "a", ("--device.glosa.probability", "1"))
    new = _glosa_tripinfo(files, tmp_path / "b", glosa_device_options(init.connected))
    assert len(old) == 8
    assert ET.tostring(old) == ET.tostring(new)
    assert all("glosa_" in t.get("devices") for t in new)
