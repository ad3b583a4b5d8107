"""Shared fixtures: real scenarios from scenarios/, real SUMO runs in tmp folders."""

from __future__ import annotations

from pathlib import Path

import pytest

from cosim.config import Scenario, load_scenario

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
