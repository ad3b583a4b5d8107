"""Traffic demand on the corridor: explicit vehicles drawn from the seed, human and connected vTypes.

Vehicles enter the first edge at ``demand.flow_vph`` [veh/h] during ``[0, demand.duration_s)`` [s]:
Poisson arrivals (exponential headways of mean ``3600 / flow`` s) or uniform ones (one every
``3600 / flow`` s, the first at t = 0). SUMO inserts them with its own checks on
(``departLane="best"``, ``departSpeed="max"``: the highest speed SUMO deems safe at the insertion
point, so a queue reaching back to the entry delays insertions instead of forcing them).

Why explicit ``<vehicle>`` elements and not a SUMO ``<flow period="exp(...)">``: the comparison of
controllers is paired, so every controller must see the same vehicles (ids, depart times, vTypes) and
the same connected ids for a seed. A ``<flow>`` draws its headways from SUMO's RNG during the run,
and what else draws from that RNG (a controller's vehicles, GLOSA's devices) would shift them; here
cosim draws the departures once from ``[seed, DEMAND_STREAM]`` before SUMO starts, so the route file
is a pure function of the scenario. Which vehicles are connected is decided by the caller's rule
(:func:`cosim.sim.equipment.scenario_connected`); connected vehicles get the vType ``connected``, the others
``human``. Both carry the same driver model and chassis (a connected vehicle that no controller
commands, as under ``sumo`` or ``glosa``, drives like a human), so the vType only names the class;
SUMO still draws each vehicle's speedFactor from the vType's distribution with its route-parsing RNG,
which no controller touches.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from sumo_net.spec import Chassis, CorridorDemand, Drivers

HUMAN_VTYPE = "human"
CONNECTED_VTYPE = "connected"
DEMAND_STREAM = 0xDE3A          # second word of the demand RNG's seed ([seed, DEMAND_STREAM])


class RouteVehicle(NamedTuple):
    """One vehicle as written to the route file: ``(vehicle_id, vtype, depart_s)``, the tuple
    :func:`cosim.sim.equipment.choose_connected` takes (as :class:`sumo_net.routes_xml.ExternalVehicle`)."""

    vehicle_id: str
    vtype: str
    depart_s: float


def arrival_times_s(d: CorridorDemand, seed: int) -> list[float]:
    """Departure times of the demand vehicles, ascending, in [0, d.duration_s) [s] (2 decimals)."""
    if d.flow_vph <= 0:
        return []
    headway_s = 3600.0 / d.flow_vph
    if d.arrivals == "uniform":
        n = int(np.ceil(d.duration_s / headway_s - 1e-9))
        times = [i * headway_s for i in range(n)]
    else:
        rng = np.random.default_rng([seed, DEMAND_STREAM])
        times, t = [], float(rng.exponential(headway_s))
        while t < d.duration_s:
            times.append(t)
            t += float(rng.exponential(headway_s))
    # Written with 2 decimals: the route file and the returned list must agree exactly.
    return [round(t, 2) for t in times if round(t, 2) < d.duration_s]


def demand_ids(n: int) -> list[str]:
    return [f"d{i}" for i in range(n)]


def vtypes_xml(v: Chassis, t: Drivers) -> str:
    """The ``human`` and ``connected`` vTypes: SUMO's driver model on the chassis of Table II."""
    model = t.car_follow_model
    extra = ""
    if model == "EIDM":
        extra = (f' treaction="{t.eidm_reaction_s:g}" sigmagap="{t.eidm_gap_error:g}" '
                 f'sigmaleader="{t.eidm_leader_speed_error:g}"')
    lines = [f"  <!-- Demand vehicles (issue 11): {model} drivers with SUMO's parameters; 'connected' differs "
             f"only by name. -->"]
    for vid in (HUMAN_VTYPE, CONNECTED_VTYPE):
        lines.append(
            f'  <vType id="{vid}" carFollowModel="{model}" length="{v.length_m:.3f}" minGap="{v.min_gap_m:.3f}" '
            f'accel="{v.max_accel_mps2:.3f}" decel="{v.max_decel_mps2:.3f}" '
            f'emergencyDecel="{v.emergency_decel_mps2:.3f}" sigma="{t.sigma:g}" tau="{t.tau_s:g}" '
            f'speedFactor="{t.speed_factor}" mass="{v.mass_kg:.1f}"{extra}/>')
    return "\n".join(lines) + "\n"


def vehicle_xml(veh: RouteVehicle) -> str:
    return (f'  <vehicle id="{veh.vehicle_id}" type="{veh.vtype}" route="corridor" depart="{veh.depart_s:.2f}" '
            f'departLane="best" departSpeed="max"/>')

