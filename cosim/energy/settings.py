"""Settings of the offline energy stage (Section III). Owned by cosim.energy; validated by cosim.config."""

from __future__ import annotations

from dataclasses import dataclass

from cosim.schema import spec


@dataclass(frozen=True)
class EnergyConfig:
    soc_initial: float = spec(0.6, 0.4, 0.8, "SOC(0) [-]")
