"""Shared fixtures: real scenarios from scenarios/, real SUMO runs in tmp folders."""

from __future__ import annotations

import fcntl
import hashlib
import json
import os
from pathlib import Path

import pytest

from cosim.settings.config import Scenario, load_scenario

ROOT = Path(__file__).resolve().parents[1]
CORRIDOR8 = ROOT / "scenarios" / "corridor8.toml"


@pytest.fixture(scope="session")
def corridor8() -> Scenario:
    return load_scenario(CORRIDOR8)


@pytest.fixture(scope="session")
def shared_run(tmp_path_factory):
    """``shared_run(sc, controller, glosa_range_m=None, fresh=False)``: a real run that every test file of
    the session shares, across xdist workers, instead of each making its own.

    The same scenario, controller and range give the same numbers (one seed drives everything), so a
    test that only reads a run may take another file's. The folder is cosim's own run cache
    (``run_once`` reuses a complete folder of the same inputs and code); a lock per folder makes a
    second worker wait for the first. SUMO's outputs are always kept, so any reader finds them.
    ``fresh``: make it in a new interpreter (libsumo keeps the GLOSA device's ids per process). A test
    that writes into a run, or times one, makes its own."""
    from cosim.runner import _in_fresh_interpreter, run_once

    base = tmp_path_factory.getbasetemp()
    root = (base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base) / "shared-runs"
    root.mkdir(exist_ok=True)

    def run(sc: Scenario, controller: str, glosa_range_m: float | None = None, fresh: bool = False):
        name = hashlib.sha256(repr((sc, controller, glosa_range_m)).encode()).hexdigest()[:16]
        with open(root / f"{name}.lock", "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            out = root / f"{controller}-{name}"
            if fresh and not (out / "summary.json").is_file():     # made already: only read back
                return _in_fresh_interpreter((sc, controller, out, glosa_range_m, True, True, True))
            return run_once(sc, controller, out, glosa_range_m=glosa_range_m)
    return run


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
