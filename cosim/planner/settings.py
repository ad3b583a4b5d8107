"""Settings of the MPC speed planner (eq. 7). Owned by the planner; validated by cosim.config."""

from __future__ import annotations

from dataclasses import dataclass

from cosim.schema import spec


@dataclass(frozen=True)
class MPCConfig:
    horizon_steps: int = spec(20, 3, 200, "prediction horizon T of eq. 7 [steps]")
    time_headway_s: float = spec(1.0, 0.1, 5.0, "t_hw of eq. 7: safe gap = S0 + t_hw * v [s]")
