"""How the loop drives a controller family, by name: thin lookups in :mod:`cosim.controllers`.

Every factory takes a :class:`cosim.planner.context.ControllerContext` (the family's settings, the
step, the vehicle), built once per run by the caller with ``ControllerContext.from_scenario``."""

from __future__ import annotations

from typing import Callable

from cosim import controllers
from cosim.observation import Controller, ControllerSpec
from cosim.planner.context import ControllerContext


def controller_spec(name: str, ctx: ControllerContext, glosa_range_m: float | None = None) -> ControllerSpec:
    """What SUMO options the family needs and whether it commands speeds itself (its table row)."""
    return controllers.entry(name).spec(ctx, glosa_range_m)


def make_controller(name: str, ctx: ControllerContext, index: int) -> Controller:
    """One controller instance for the vehicle at platoon position ``index`` (0 = front), of a family
    whose fleet is a :class:`PerVehicleFleet`."""
    fleet = make_fleet(name, ctx)
    factory = getattr(fleet, "factory", None)
    if factory is None:
        raise ValueError(f"controller {name!r} has no per-vehicle controllers")
    return factory(ctx, index)


class PerVehicleFleet:
    """All commanded vehicles of one run: one controller per vehicle, created on the vehicle's first
    observation (vehicles enter and leave during a run), called one after another each step.

    ``factory(ctx, index)`` makes the controller of the vehicle at platoon position ``index``. The loop
    talks only to a fleet (``make_steps``), so a family may plan every vehicle of a step in one batched
    call instead (see ``mpc.backend``); this class is the reference behaviour."""

    def __init__(self, name: str, ctx: ControllerContext, factory: Callable[[ControllerContext, int], Controller]):
        self.name, self.ctx, self.factory = name, ctx, factory
        self.controllers: dict[str, Controller] = {}

    def make_steps(self, observations: dict) -> dict:
        """Commands for every vehicle of ``observations`` (vehicle id -> Observation), same keys."""
        out = {}
        for vid, obs in observations.items():
            ctl = self.controllers.get(vid)
            if ctl is None:
                ctl = self.controllers[vid] = self.factory(self.ctx, obs.index)
            out[vid] = ctl.make_step(obs)
        return out

    def remove(self, vehicle_id: str) -> None:
        """Forget a vehicle that has left the network."""
        self.controllers.pop(vehicle_id, None)


def make_fleet(name: str, ctx: ControllerContext):
    """The fleet object the loop drives for controller family ``name`` (its table row's factory)."""
    e = controllers.entry(name)
    if e.fleet is None:
        raise ValueError(f"controller {name!r} is driven by SUMO, not by cosim")
    return e.fleet(ctx)
