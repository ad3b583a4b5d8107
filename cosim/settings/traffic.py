"""Demand and traffic-mix settings: who enters the corridor, who is connected, how humans drive.

Two scenario sections (issue 11):

``[demand]`` (:class:`DemandConfig`) -- vehicles entering the first edge at ``flow_vph`` [veh/h] for
``duration_s`` [s], arrivals Poisson (exponential headways) or uniform (a fixed period). ``flow_vph = 0``
(the default) means no demand, so corridor8 stays the paper's platoon. Issue 12 adds cross flows here.

``[traffic]`` (:class:`TrafficConfig`) -- the penetration ``connected_share`` and its ``pattern``, and
the human-driver model that SUMO implements (``krauss`` | ``idm`` | ``eidm``) with SUMO's own
parameters written as vType attributes (cosim does not re-implement any of them).

Defaults and the paper's noise-free case. The paper's platoon keeps its own vType (Krauss, sigma 0,
speedFactor 1, chassis of Table II): these settings never touch it, so corridor8 is unchanged. The
driver parameters here apply to *demand* vehicles only, and their defaults are SUMO's own (Krauss
sigma 0.5, tau 1 s, speedFactor ``normc(1, 0.1, 0.2, 2)``; EIDM reaction 0.5 s, gap error 0.10,
leader-speed error 0.02). ``sigma = 0`` with ``speed_factor_dev = 0`` gives noise-free humans, the
paper's setting. Demand vehicles use the chassis of Table II (``vehicle.*``) so fuel figures compare.

Capacity (:func:`insertion_capacity_vph`, :func:`signal_capacity_vph`): one lane cannot take more
vehicles than the car-following headway allows, ``3600 / (tau + (length + minGap) / v)`` [veh/h]
(2,667 veh/h at 20 m/s, tau 1 s, 5 m + 2 m: noise-free drivers reach it; a flow above it is an error).
SUMO's default noisy drivers insert about 1,900 veh/h, so above 1,800 veh/h (HCM's base saturation
flow) cosim warns; a fixed-time light serves ``saturation_flow * green / cycle`` (about 600 veh/h at
a 15/45 s split; above it cosim warns too). Measurements: :func:`cosim.sim.sumo_inputs.capacity_warnings`.
"""

from __future__ import annotations

from dataclasses import dataclass

from cosim.settings.schema import spec

HUMAN_MODELS = ("krauss", "idm", "eidm")
ARRIVALS = ("poisson", "uniform")
PATTERNS = ("random", "every_k")
# SUMO's carFollowModel attribute value of each human model.
SUMO_CF_MODEL = {"krauss": "Krauss", "idm": "IDM", "eidm": "EIDM"}
SATURATION_FLOW_VPH = 1800.0      # HCM base saturation flow of one lane [veh/h of green]


@dataclass(frozen=True)
class DemandConfig:
    """Vehicles entering the corridor's first edge (SUMO's insertion, its checks on)."""

    flow_vph: float = spec(0.0, 0.0, 10000.0, "entering flow [veh/h]; 0 = no demand (the paper's platoon only)")
    duration_s: float = spec(3600.0, 0.0, 86400.0, "vehicles enter during [0, duration_s) [s]; at least one cycle")
    arrivals: str = spec("poisson", doc="poisson: exponential headways; uniform: one vehicle every 3600/flow s",
                         choices=ARRIVALS)
    cross_flow_vph: float = spec(0.0, 0.0, 3000.0, "flow on the cross street of every light (one lane, north to "
                                 "south, Poisson, SUMO's default human drivers) [veh/h]; 0 = none (issue 12)")


@dataclass(frozen=True)
class TrafficConfig:
    """Penetration of connected vehicles and the human drivers' model (SUMO vType attributes)."""

    connected_share: float = spec(1.0, 0.0, 1.0, "share of vehicles that are connected [-]; 1 = all (today's platoon)")
    connected_pattern: str = spec("random", doc="random: each vehicle connected with probability share, drawn "
                                  "from the seed; every_k: evenly spread in depart order (share 1/k = every k-th)",
                                  choices=PATTERNS)
    connected_vtypes: tuple[str, ...] = spec((), doc="only vehicles of these vTypes can be connected (users' networks); "
                                             "empty = every vehicle")
    human_model: str = spec("krauss", doc="car-following model SUMO drives human demand vehicles with",
                            choices=HUMAN_MODELS)
    sigma: float = spec(0.5, 0.0, 1.0, "driver imperfection (Krauss dawdling), SUMO default 0.5; 0 = the paper's noise-free driver [-]")
    tau_s: float = spec(1.0, 0.1, 5.0, "desired time headway of human drivers, SUMO default [s]")
    speed_factor_mean: float = spec(1.0, 0.2, 2.0, "mean of the speedFactor distribution normc(mean, dev, min, max) [-]")
    speed_factor_dev: float = spec(0.1, 0.0, 1.0, "deviation of speedFactor, SUMO default 0.1; 0 = everyone at the limit [-]")
    speed_factor_min: float = spec(0.2, 0.0, 2.0, "lower cut of speedFactor, SUMO default [-]")
    speed_factor_max: float = spec(2.0, 0.2, 5.0, "upper cut of speedFactor, SUMO default [-]")
    eidm_reaction_s: float = spec(0.5, 0.0, 3.0, "EIDM treaction, SUMO default [s]")
    eidm_gap_error: float = spec(0.1, 0.0, 1.0, "EIDM sigmagap: gap perception error, SUMO default [-]")
    eidm_leader_speed_error: float = spec(0.02, 0.0, 1.0, "EIDM sigmaleader: leader-speed perception error, SUMO default [-]")

    def speed_factor(self) -> str:
        """The vType ``speedFactor`` distribution, e.g. ``normc(1,0.1,0.2,2)``."""
        return (f"normc({self.speed_factor_mean:g},{self.speed_factor_dev:g},"
                f"{self.speed_factor_min:g},{self.speed_factor_max:g})")


def insertion_capacity_vph(speed_mps: float, tau_s: float, length_m: float, min_gap_m: float) -> float:
    """Most vehicles one lane can carry at ``speed_mps``: one per ``tau + (length + minGap) / v`` [veh/h]."""
    return 3600.0 / (tau_s + (length_m + min_gap_m) / speed_mps)


def signal_capacity_vph(green_s: float, cycle_s: float) -> float:
    """Vehicles a fixed-time light serves per hour: saturation flow times the green share [veh/h]."""
    return SATURATION_FLOW_VPH * green_s / cycle_s
