"""Loop cost per step over bare SUMO stepping of the same corridor8 scenario (issue 2).

Reference: the same net and routes stepped with ``simulationStep`` only, same number of steps.
Figure: (loop wall - controller wall - bare wall) / bare wall, i.e. what observation building and
command application add, as a multiple of bare stepping (target <= 3x for 8 vehicles).
"""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path

from cosim.settings.config import load_scenario
from cosim.sim.loop import run_loop
from cosim.planner.context import ControllerContext
from cosim.sim.plant import SumoPlant
from cosim.planner.registry import controller_spec, make_fleet
from cosim.sim.sumo_inputs import build

ROOT = Path(__file__).resolve().parents[1]
REPEATS = 5


def _bare(files, sc, steps: int, out: Path) -> float:
    with SumoPlant(files, sc.sim.step_s, out, write_outputs=False) as plant:
        t0 = time.perf_counter()
        for _ in range(steps):
            plant.step()
        return time.perf_counter() - t0


def _loop(files, sc, name: str, out: Path) -> tuple[float, float, int]:
    spec = controller_spec(name, ControllerContext.from_scenario(sc))
    ids = [f"v{i}" for i in range(sc.platoon.vehicles)]
    fleet = make_fleet(name, ControllerContext.from_scenario(sc)) if spec.commands_speed else None
    with SumoPlant(files, sc.sim.step_s, out, spec.sumo_options, write_outputs=False) as plant:
        t0 = time.perf_counter()
        res = run_loop(plant, sc, spec, fleet, {v: i for i, v in enumerate(ids)}, set(ids))
        return time.perf_counter() - t0, res.controller_s, res.steps


def run() -> dict:
    from cosim.runner import run_once

    sc = load_scenario(ROOT / "scenarios" / "corridor8.toml")
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        files, _ = build(sc, tmp / "sumo")
        ratios, per_step = {}, {}
        for name in ("sumo", "ccc"):
            over, bare_us, loop_us = [], [], []
            for _ in range(REPEATS):
                loop_s, ctrl_s, steps = _loop(files, sc, name, tmp)
                bare_s = _bare(files, sc, steps + 1, tmp)
                over.append((loop_s - ctrl_s - bare_s) / bare_s)
                bare_us.append(bare_s / (steps + 1) * 1e6)
                loop_us.append((loop_s - ctrl_s) / steps * 1e6)
            ratios[name] = statistics.median(over)
            per_step[name] = {"bare_step_us": statistics.median(bare_us), "loop_step_us": statistics.median(loop_us)}
        walls = []
        for k in range(REPEATS):
            walls.append(run_once(sc, "sumo", tmp / f"run{k}", reuse=False).wall_s)
    return {
        "loop_overhead_over_bare_step": {"sumo": ratios["sumo"], "ccc": ratios["ccc"], "target_max": 3.0,
                                         "meaning": "(loop - controller - bare) / bare, 8 vehicles"},
        "per_step_us": per_step,
        "corridor8_sumo_run_wall_s": {"median": statistics.median(walls), "min": min(walls),
                                      "reference_bare_steps_s": per_step["sumo"]["bare_step_us"] * 1e-6 * 900,
                                      "target": "well under 1 s"},
    }
