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
is a pure function of the scenario. Which vehicles are connected is decided by
:func:`cosim.equipment.scenario_connected`; connected vehicles get the vType ``connected``, the others
``human``. Both carry the same driver model and chassis (a connected vehicle that no controller
commands, as under ``sumo`` or ``glosa``, drives like a human), so the vType only names the class;
SUMO still draws each vehicle's speedFactor from the vType's distribution with its route-parsing RNG,
which no controller touches.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from cosim.config import Scenario
from cosim.traffic_settings import SATURATION_FLOW_VPH, SUMO_CF_MODEL, insertion_capacity_vph, signal_capacity_vph

HUMAN_VTYPE = "human"
CONNECTED_VTYPE = "connected"
DEMAND_STREAM = 0xDE3A          # second word of the demand RNG's seed ([seed, DEMAND_STREAM])


class RouteVehicle(NamedTuple):
    """One vehicle as written to the route file: ``(vehicle_id, vtype, depart_s)``, the tuple
    :func:`cosim.equipment.choose_connected` takes (as :class:`sumo_net.routes_xml.ExternalVehicle`)."""

    vehicle_id: str
    vtype: str
    depart_s: float


def arrival_times_s(sc: Scenario) -> list[float]:
    """Departure times of the demand vehicles, ascending, in [0, demand.duration_s) [s] (2 decimals)."""
    d = sc.demand
    if d.flow_vph <= 0:
        return []
    headway_s = 3600.0 / d.flow_vph
    if d.arrivals == "uniform":
        n = int(np.ceil(d.duration_s / headway_s - 1e-9))
        times = [i * headway_s for i in range(n)]
    else:
        rng = np.random.default_rng([sc.seed, DEMAND_STREAM])
        times, t = [], float(rng.exponential(headway_s))
        while t < d.duration_s:
            times.append(t)
            t += float(rng.exponential(headway_s))
    # Written with 2 decimals: the route file and the returned list must agree exactly.
    return [round(t, 2) for t in times if round(t, 2) < d.duration_s]


def demand_ids(n: int) -> list[str]:
    return [f"d{i}" for i in range(n)]


def vtypes_xml(sc: Scenario) -> str:
    """The ``human`` and ``connected`` vTypes: SUMO's driver model on the chassis of Table II."""
    v, t = sc.vehicle, sc.traffic
    model = SUMO_CF_MODEL[t.human_model]
    extra = ""
    if t.human_model == "eidm":
        extra = (f' treaction="{t.eidm_reaction_s:g}" sigmagap="{t.eidm_gap_error:g}" '
                 f'sigmaleader="{t.eidm_leader_speed_error:g}"')
    lines = [f"  <!-- Demand vehicles (issue 11): {model} drivers with SUMO's parameters; 'connected' differs "
             f"only by name. -->"]
    for vid in (HUMAN_VTYPE, CONNECTED_VTYPE):
        lines.append(
            f'  <vType id="{vid}" carFollowModel="{model}" length="{v.length_m:.3f}" minGap="{v.min_gap_m:.3f}" '
            f'accel="{v.max_accel_mps2:.3f}" decel="{v.max_decel_mps2:.3f}" '
            f'emergencyDecel="{v.emergency_decel_mps2:.3f}" sigma="{t.sigma:g}" tau="{t.tau_s:g}" '
            f'speedFactor="{t.speed_factor()}" mass="{v.mass_kg:.1f}"{extra}/>')
    return "\n".join(lines) + "\n"


def vehicle_xml(veh: RouteVehicle) -> str:
    return (f'  <vehicle id="{veh.vehicle_id}" type="{veh.vtype}" route="corridor" depart="{veh.depart_s:.2f}" '
            f'departLane="best" departSpeed="max"/>')


def capacity_warnings(sc: Scenario) -> tuple[str, ...]:
    """One-line warnings (for the CLI to print) when the demand exceeds what the lane or the lights carry.

    Above the noise-free insertion capacity (:func:`insertion_capacity_of`, 2,667 veh/h at 20 m/s) the
    scenario is an error (:func:`cosim.config._traffic_checks`). Noisy drivers insert less: on the
    corridor without lights, uniform arrivals, SUMO 1.28 inserted of 2,600 veh/h: 2,599 with sigma 0 and
    speedFactor 1, 2,454 with speedFactor dev 0.1, 1,910 with sigma 0.5, and with SUMO's defaults (sigma
    0.5, dev 0.1) 1,868 (1,919 of 2,400; all of 1,800); so above 1,800 veh/h (HCM's saturation flow)
    this warns."""
    d, s = sc.demand, sc.signals
    if d.flow_vph <= 0:
        return ()
    out = []
    if d.flow_vph > SATURATION_FLOW_VPH:
        out.append(f"demand.flow_vph = {d.flow_vph:g} exceeds a lane's saturation flow ({SATURATION_FLOW_VPH:g} veh/h; "
                   f"SUMO's default drivers insert about 1,900 veh/h at most on this corridor): vehicles wait "
                   f"at the entry")
    served = signal_capacity_vph(s.green_s, sc.cycle_s)
    if d.flow_vph > served:
        out.append(f"demand.flow_vph = {d.flow_vph:g} exceeds what a light with {s.green_s:g} s of green in a "
                   f"{sc.cycle_s:g} s cycle serves (about {served:.0f} veh/h at {SATURATION_FLOW_VPH:g} veh/h of green): "
                   f"queues grow for the whole demand")
    if sc.sim.duration_s < d.duration_s:
        out.append(f"sim.duration_s = {sc.sim.duration_s:g} < demand.duration_s = {d.duration_s:g}: the run stops "
                   f"before the last vehicles enter")
    return tuple(out)


def insertion_capacity_of(sc: Scenario) -> float:
    """:func:`insertion_capacity_vph` of the scenario's lane and human drivers [veh/h]."""
    return insertion_capacity_vph(sc.corridor.speed_limit_mps, sc.traffic.tau_s, sc.vehicle.length_m,
                                  sc.vehicle.min_gap_m)
