"""SUMO keeps a device's explicit id list per process (a static in MSDevice): two GLOSA runs with other
equipped vehicles in one process must still equip exactly their own connected vehicles."""

from __future__ import annotations

import xml.etree.ElementTree as ET

from cosim.settings.config import load_scenario
from cosim.runner import run_once
from tests.conftest import ROOT


def _equipped(run_dir) -> set[str]:
    return {t.get("id") for t in ET.parse(run_dir / "tripinfo.xml").getroot().iter("tripinfo")
            if "glosa_" in (t.get("devices") or "")}


def test_two_glosa_runs_with_other_connected_vehicles_in_one_process(tmp_path):
    base = load_scenario(ROOT / "scenarios" / "corridor_demand.toml",
                         {"corridor.signal_count": 2, "demand.duration_s": 90.0, "sim.duration_s": 300.0,
                          "traffic.connected_share": 0.5})
    a = run_once(base, "glosa", tmp_path / "a", glosa_range_m=300.0)
    b = run_once(base.with_overrides({"seed": 2}), "glosa", tmp_path / "b", glosa_range_m=300.0)
    for res in (a, b):
        connected = set(res.vehicles.loc[res.vehicles["connected"], "vehicle_id"])
        assert connected and _equipped(res.out_dir) == connected
    assert set(a.vehicles["vehicle_id"][a.vehicles["connected"]]) != set(b.vehicles["vehicle_id"][b.vehicles["connected"]])
