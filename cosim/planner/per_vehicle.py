"""The reference fleet: one controller per commanded vehicle, called one after another each step.

Its own module, below both the controller table (:mod:`cosim.controllers`, whose factories build it)
and :mod:`cosim.planner.registry` (which looks the table up), so neither imports the other back.
"""

from __future__ import annotations

from typing import Callable

from cosim.sim.observation import Controller
from cosim.planner.context import ControllerContext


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
