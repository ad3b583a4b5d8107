"""SUMO inputs of a run: the generated corridor (:mod:`sumo_net.build`) or a user's own scenario
(:mod:`sumo_net.external`), built from plain data (:mod:`sumo_net.spec`); ``sumo_net`` imports nothing
from ``cosim`` (:mod:`cosim.sim.sumo_inputs` fills the data from a scenario)."""

from __future__ import annotations

from pathlib import Path

from sumo_net.spec import ChooseConnected, CorridorSpec, ExternalSpec


def build_any(spec: CorridorSpec | ExternalSpec, folder: Path, choose_connected: ChooseConnected):
    """:func:`sumo_net.build.build` on a corridor, :func:`sumo_net.external.build_external` on a user's
    sumocfg: ``(SumoFiles, InitialState)`` or ``(ExternalFiles, RouteDemand)``."""
    if isinstance(spec, ExternalSpec):
        from sumo_net.external import build_external
        return build_external(spec, folder, choose_connected)
    from sumo_net.build import build
    return build(spec, folder, choose_connected)
