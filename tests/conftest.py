"""Shared fixtures: real scenarios from scenarios/, real SUMO runs in tmp folders."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from cosim.settings.config import Scenario, load_scenario

ROOT = Path(__file__).resolve().parents[1]
CORRIDOR8 = ROOT / "scenarios" / "corridor8.toml"


@pytest.fixture(scope="session")
def corridor8() -> Scenario:
    return load_scenario(CORRIDOR8)


def small(sc: Scenario, **over) -> Scenario:
    """A shorter corridor for fast tests: 3 lights, 4 vehicles unless overridden."""
    base = {"corridor.signal_count": 3, "platoon.vehicles": 4, "sim.duration_s": 400.0}
    base.update(over)
    return sc.with_overrides(base)


def small_penetration_sweep(tmp_path: Path, controllers: list[str], shares: list[float], *,
                            base: str = "corridor_demand.toml", seeds: tuple[int, ...] = (1, 2),
                            extra: str = "", report: str = "") -> Path:
    """A penetration sweep file of a demand scenario (default corridor_demand) cut to 2 lights and 2
    minutes of 600 veh/h, seeds 1 and 2 unless ``seeds`` says otherwise, written into ``tmp_path`` (its
    output goes to ``tmp_path / "out"``). ``extra`` adds lines to ``[set]``; ``report`` appends a
    ``[report]`` section."""
    path = tmp_path / "pen.toml"
    path.write_text(f'''base = "{ROOT / 'scenarios' / base}"
controllers = {json.dumps(controllers)}
seeds = {json.dumps(list(seeds))}
out = "{tmp_path / 'out'}"
[grid]
"traffic.connected_share" = {json.dumps(shares)}
[set]
"corridor.signal_count" = 2
"demand.duration_s" = 120.0
"demand.flow_vph" = 600.0
"sim.duration_s" = 400.0
{extra}
{report}''')
    return path
