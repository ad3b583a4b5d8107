"""Controller families by name: how the loop drives each one, and a factory per vehicle."""

from __future__ import annotations

from cosim.config import CONTROLLER_NAMES, Scenario
from cosim.observation import Controller, ControllerSpec


def controller_spec(name: str, scenario: Scenario, glosa_range_m: float | None = None) -> ControllerSpec:
    """What SUMO options the family needs and whether it commands speeds itself."""
    if name == "sumo":
        return ControllerSpec("sumo", commands_speed=False)
    if name == "glosa":
        rng = scenario.glosa.range_m if glosa_range_m is None else glosa_range_m
        opts = ("--device.glosa.probability", "1", "--device.glosa.range", f"{rng:g}")
        if scenario.glosa.ignore_cfmodel:
            opts += ("--device.glosa.ignore-cfmodel", "true")
        return ControllerSpec("glosa", sumo_options=opts, commands_speed=False, options={"range_m": rng})
    if name == "ccc":
        return ControllerSpec(name)
    if name == "mpc":
        # The MPC may keep SUMO's car-following safe speed as a net (31) or rely on its own hard gap (30).
        mode = 31 if getattr(scenario.mpc, "sumo_safe_speed", True) else 30
        return ControllerSpec(name, speed_mode=mode, options={"speed_mode": mode})
    raise ValueError(f"unknown controller {name!r}; allowed: {', '.join(CONTROLLER_NAMES)}")


def make_controller(name: str, scenario: Scenario, index: int) -> Controller:
    """One controller instance for the vehicle at platoon position ``index`` (0 = front)."""
    if name == "ccc":
        from cosim.planner.ccc import CCCController
        return CCCController(scenario, index)
    if name == "mpc":
        from cosim.planner.mpc import MPCController
        return MPCController(scenario, index)
    raise ValueError(f"controller {name!r} is driven by SUMO, not by cosim")
