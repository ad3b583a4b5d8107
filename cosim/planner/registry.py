"""How the loop drives a controller family, by name: thin lookups in :mod:`cosim.controllers`.

Every factory takes a :class:`cosim.planner.context.ControllerContext` (the family's settings, the
step, the vehicle), built once per run by the caller with ``ControllerContext.from_scenario``."""

from __future__ import annotations

from cosim import controllers
from cosim.sim.observation import Controller, ControllerSpec
from cosim.planner.context import ControllerContext


def controller_spec(name: str, ctx: ControllerContext, glosa_range_m: float | None = None) -> ControllerSpec:
    """What SUMO options the family needs and whether it commands speeds itself (its table row)."""
    return controllers.entry(name).spec(ctx, glosa_range_m)


def make_controller(name: str, ctx: ControllerContext, index: int) -> Controller:
    """One controller instance for the vehicle at platoon position ``index`` (0 = front), of a family
    whose fleet is a :class:`cosim.planner.per_vehicle.PerVehicleFleet`."""
    fleet = make_fleet(name, ctx)
    factory = getattr(fleet, "factory", None)
    if factory is None:
        raise ValueError(f"controller {name!r} has no per-vehicle controllers")
    return factory(ctx, index)


def make_fleet(name: str, ctx: ControllerContext):
    """The fleet object the loop drives for controller family ``name`` (its table row's factory)."""
    e = controllers.entry(name)
    if e.fleet is None:
        raise ValueError(f"controller {name!r} is driven by SUMO, not by cosim")
    return e.fleet(ctx)
