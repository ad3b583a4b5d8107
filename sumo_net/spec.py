"""The plain data ``sumo_net`` builds SUMO inputs from: frozen dataclasses of numbers, strings and paths.

``sumo_net`` imports nothing from ``cosim``. The caller (:mod:`cosim.sim.sumo_inputs`) fills these from a
scenario and passes the rule that picks connected vehicles as a function, so the net, route and config
writers here are plain functions of what they are given. Error messages name a value by the scenario
key it came from (``sim.step_s``, ``traffic.connected_vtypes``, ...): that is what a user can change.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

# (vehicles as (vehicle_id, vtype, depart_s) in depart order, platoon ids) -> the connected ids
ChooseConnected = Callable[[Sequence[tuple], Sequence[str]], frozenset[str]]


class InputError(ValueError):
    """Bad input to a builder (a user's file, or a value that does not fit it): one line naming the
    file, the key and what is allowed."""


@dataclass(frozen=True)
class Chassis:
    """The vehicle body and SUMO's kinematic limits shared by every vType."""

    length_m: float
    min_gap_m: float
    max_accel_mps2: float
    max_decel_mps2: float
    emergency_decel_mps2: float
    tau_s: float               # the platoon vType's SUMO tau (its own car-following fallback) [s]
    mass_kg: float


@dataclass(frozen=True)
class SignalPlan:
    """Every light's program: red first, then green (its last ``yellow_s`` yellow) [s]."""

    red_s: float
    green_s: float
    yellow_s: float
    type: str                  # "static" or "actuated" (SUMO's own actuated logic)
    min_green_s: float
    max_green_s: float


@dataclass(frozen=True)
class Drivers:
    """The human drivers of the demand: SUMO's car-following model and its parameters."""

    car_follow_model: str      # SUMO's name: "Krauss", "IDM", "EIDM"
    sigma: float
    tau_s: float
    speed_factor: str          # a SUMO distribution, e.g. "normc(1,0.1,0.2,2)"
    eidm_reaction_s: float = 0.0          # written only for "EIDM"
    eidm_gap_error: float = 0.0
    eidm_leader_speed_error: float = 0.0


@dataclass(frozen=True)
class CorridorDemand:
    """Vehicles entering the corridor at ``flow_vph`` during ``[0, duration_s)`` and the cross streets'
    flow (0 = none)."""

    flow_vph: float
    duration_s: float
    arrivals: str              # "poisson" or "uniform"
    cross_flow_vph: float


@dataclass(frozen=True)
class CorridorSpec:
    """The generated corridor of one run (see :mod:`sumo_net.build`)."""

    seed: int
    step_s: float
    duration_s: float                       # the run's hard stop [s]
    lead_in_m: float
    runout_m: float
    speed_limit_mps: float
    light_positions_m: tuple[float, ...]    # stop line of light k = 1..N [m]
    light_offsets_s: tuple[float, ...]      # phase-0 (red) start of each light [s]
    platoon_vehicles: int
    platoon_gap_m: tuple[float, float]      # gaps drawn uniformly in [lo, hi] [m]
    platoon_speed_mps: tuple[float, float]  # speeds drawn uniformly in [lo, hi] [m/s]
    chassis: Chassis
    signals: SignalPlan
    drivers: Drivers
    demand: CorridorDemand

    @property
    def signal_count(self) -> int:
        return len(self.light_positions_m)

    @property
    def segment_end_m(self) -> float:
        """The last stop line [m]."""
        return self.light_positions_m[-1] if self.light_positions_m else 0.0


@dataclass(frozen=True)
class ExternalSpec:
    """A user's own SUMO scenario (see :mod:`sumo_net.external`)."""

    sumocfg: Path
    netccfg: Path | None                    # build the net with netconvert from this (None = use the sumocfg's)
    seed: int
    step_s: float
    step_range_s: tuple[float, float]       # the step lengths the controllers support [s]
    end_s: float                            # 0 = the sumocfg's end, else begin + duration_s
    duration_s: float
    connected_vtypes: tuple[str, ...]       # vTypes whose vehicles may be connected (each must be used)
