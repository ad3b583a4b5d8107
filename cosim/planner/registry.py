"""Controller families by name: how the loop drives each one, and a factory per vehicle.

Every factory takes a :class:`cosim.planner.context.ControllerContext` (the family's settings, the
step, the vehicle), built once per run by the caller with ``ControllerContext.from_scenario``."""

from __future__ import annotations

from cosim.config import CONTROLLER_NAMES
from cosim.observation import Controller, ControllerSpec
from cosim.planner.context import ControllerContext


def controller_spec(name: str, ctx: ControllerContext, glosa_range_m: float | None = None) -> ControllerSpec:
    """What SUMO options the family needs and whether it commands speeds itself."""
    if name == "sumo":
        return ControllerSpec("sumo", commands_speed=False)
    if name == "glosa":
        rng = ctx.glosa.range_m if glosa_range_m is None else glosa_range_m
        # Which vehicles carry the device is decided per run (cosim.equipment.glosa_device_options on
        # the connected ids), so GLOSA and the commanding controllers compare on the same vehicles.
        opts = ("--device.glosa.range", f"{rng:g}")
        if ctx.glosa.ignore_cfmodel:
            opts += ("--device.glosa.ignore-cfmodel", "true")
        return ControllerSpec("glosa", sumo_options=opts, commands_speed=False, options={"range_m": rng})
    if name == "ccc":
        return ControllerSpec(name)
    if name == "mpc":
        # The MPC may keep SUMO's car-following safe speed as a net (31) or rely on its own hard gap (30).
        mode = 31 if getattr(ctx.mpc, "sumo_safe_speed", True) else 30
        return ControllerSpec(name, speed_mode=mode, options={"speed_mode": mode})
    raise ValueError(f"unknown controller {name!r}; allowed: {', '.join(CONTROLLER_NAMES)}")


def make_controller(name: str, ctx: ControllerContext, index: int) -> Controller:
    """One controller instance for the vehicle at platoon position ``index`` (0 = front)."""
    if name == "ccc":
        from cosim.planner.ccc import CCCController
        return CCCController(ctx, index)
    if name == "mpc":
        from cosim.planner.mpc import MPCController
        return MPCController(ctx, index)
    raise ValueError(f"controller {name!r} is driven by SUMO, not by cosim")


class PerVehicleFleet:
    """All commanded vehicles of one run: one controller per vehicle, created on the vehicle's first
    observation (vehicles enter and leave during a run), called one after another each step.

    The loop talks only to a fleet (``make_steps``), so a family may plan every vehicle of a step in one
    batched call instead (see ``mpc.backend``); this class is the reference behaviour."""

    def __init__(self, name: str, ctx: ControllerContext):
        self.name, self.ctx = name, ctx
        self.controllers: dict[str, Controller] = {}

    def make_steps(self, observations: dict) -> dict:
        """Commands for every vehicle of ``observations`` (vehicle id -> Observation), same keys."""
        out = {}
        for vid, obs in observations.items():
            ctl = self.controllers.get(vid)
            if ctl is None:
                ctl = self.controllers[vid] = make_controller(self.name, self.ctx, obs.index)
            out[vid] = ctl.make_step(obs)
        return out

    def remove(self, vehicle_id: str) -> None:
        """Forget a vehicle that has left the network."""
        self.controllers.pop(vehicle_id, None)


def make_fleet(name: str, ctx: ControllerContext):
    """The fleet object the loop drives for controller family ``name`` (ccc, mpc)."""
    if name not in ("ccc", "mpc"):
        raise ValueError(f"controller {name!r} is driven by SUMO, not by cosim")
    if name == "mpc" and getattr(ctx.mpc, "backend", "fatrop") == "batch":
        from cosim.planner.mpc_fleet import BatchFleet
        return BatchFleet(ctx)
    return PerVehicleFleet(name, ctx)
