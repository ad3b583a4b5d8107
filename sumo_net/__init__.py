"""SUMO inputs of a run: the generated corridor (:mod:`sumo_net.build`) or a user's own scenario
(:mod:`sumo_net.external`), chosen by ``[network] sumocfg``."""

from __future__ import annotations

from pathlib import Path


def build_any(sc, folder: Path):
    """``build(sc, folder)`` on the corridor, ``build_external(sc, folder)`` on a user's sumocfg:
    ``(SumoFiles, InitialState)`` or ``(ExternalFiles, RouteDemand)``."""
    if sc.network.external:
        from sumo_net.external import build_external
        return build_external(sc, folder)
    from sumo_net.build import build
    return build(sc, folder)
