"""A scenario -> the plain data of :mod:`sumo_net`, and the SUMO inputs of a run built from it.

The one place in cosim that builds SUMO inputs. ``sumo_net`` takes frozen dataclasses of numbers and
paths (:mod:`sumo_net.spec`) and imports nothing from cosim; here they are filled from a
:class:`~cosim.settings.config.Scenario`, the connected vehicles are chosen by
:func:`cosim.sim.equipment.scenario_connected`, a bad user file comes back as :class:`ScenarioError` (one
line, the same text), and the corridor's capacity warnings are added (they name scenario keys).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from cosim.settings.config import Scenario, ScenarioError, SimConfig
from cosim.sim.equipment import scenario_connected
from cosim.settings.traffic import SATURATION_FLOW_VPH, SUMO_CF_MODEL, signal_capacity_vph
from sumo_net import build as corridor
from sumo_net import demand as corridor_demand
from sumo_net import external
from sumo_net.build import InitialState, SumoFiles
from sumo_net.external import ExternalFiles, RouteDemand
from sumo_net.spec import (Chassis, ChooseConnected, CorridorDemand, CorridorSpec, Drivers, ExternalSpec, InputError,
                           SignalPlan)


def corridor_spec(sc: Scenario) -> CorridorSpec:
    """The generated corridor of ``sc`` as :mod:`sumo_net` takes it."""
    v, s, d, t = sc.vehicle, sc.signals, sc.demand, sc.traffic
    return CorridorSpec(
        seed=sc.seed, step_s=sc.sim.step_s, duration_s=sc.sim.duration_s,
        lead_in_m=sc.corridor.lead_in_m, runout_m=sc.corridor.runout_m, speed_limit_mps=sc.corridor.speed_limit_mps,
        light_positions_m=tuple(sc.light_positions_m()), light_offsets_s=tuple(sc.light_offsets_s()),
        platoon_vehicles=sc.platoon.vehicles, platoon_gap_m=tuple(sc.platoon.gap_m),
        platoon_speed_mps=tuple(sc.platoon.speed_mps),
        chassis=Chassis(v.length_m, v.min_gap_m, v.max_accel_mps2, v.max_decel_mps2, v.emergency_decel_mps2,
                        v.tau_s, v.mass_kg),
        signals=SignalPlan(s.red_s, s.green_s, s.yellow_s, s.type, s.min_green_s, s.max_green_s),
        drivers=Drivers(SUMO_CF_MODEL[t.human_model], t.sigma, t.tau_s, t.speed_factor(), t.eidm_reaction_s,
                        t.eidm_gap_error, t.eidm_leader_speed_error),
        demand=CorridorDemand(d.flow_vph, d.duration_s, d.arrivals, d.cross_flow_vph))


def external_spec(sc: Scenario) -> ExternalSpec:
    """The user's scenario of ``sc`` (``[network] sumocfg``) as :mod:`sumo_net.external` takes it."""
    step = SimConfig.__dataclass_fields__["step_s"].metadata
    return ExternalSpec(
        sumocfg=Path(sc.network.sumocfg), netccfg=Path(sc.network.netccfg) if sc.network.netccfg else None,
        seed=sc.seed, step_s=sc.sim.step_s, step_range_s=(step["lo"], step["hi"]), end_s=sc.sim.end_s,
        duration_s=sc.sim.duration_s, connected_vtypes=tuple(sc.traffic.connected_vtypes))


def chooser(sc: Scenario) -> ChooseConnected:
    """``(vehicles, platoon_ids) -> connected ids`` by the scenario's equipment rule."""
    return lambda vehicles, platoon_ids: scenario_connected(sc, vehicles, platoon_ids)


def build(sc: Scenario, folder: Path) -> tuple[SumoFiles, InitialState]:
    """Every SUMO input of the corridor in ``folder`` (created): :func:`sumo_net.build.build`, with the
    scenario's capacity warnings."""
    files, init = corridor.build(corridor_spec(sc), folder, chooser(sc))
    return files, replace(init, warnings=capacity_warnings(sc))


def build_external(sc: Scenario, folder: Path) -> tuple[ExternalFiles, RouteDemand]:
    """cosim's copy of the user's scenario in ``folder``: :func:`sumo_net.external.build_external`."""
    try:
        return external.build_external(external_spec(sc), folder, chooser(sc))
    except InputError as exc:
        raise ScenarioError(str(exc)) from None


def build_any(sc: Scenario, folder: Path):
    """:func:`build` on the corridor, :func:`build_external` on a user's sumocfg:
    ``(SumoFiles, InitialState)`` or ``(ExternalFiles, RouteDemand)``."""
    return build_external(sc, folder) if sc.network.external else build(sc, folder)


def input_digest(sc: Scenario) -> str:
    """:func:`sumo_net.external.input_digest` of the scenario's sumocfg and netccfg."""
    return external.input_digest(Path(sc.network.sumocfg), Path(sc.network.netccfg) if sc.network.netccfg else None)


def initial_state(sc: Scenario) -> InitialState:
    """The platoon at t = 0 (:func:`sumo_net.build.initial_state`)."""
    return corridor.initial_state(corridor_spec(sc))


def arrival_times_s(sc: Scenario) -> list[float]:
    """Departure times of the corridor's demand vehicles [s] (:func:`sumo_net.demand.arrival_times_s`)."""
    return corridor_demand.arrival_times_s(corridor_spec(sc).demand, sc.seed)


def capacity_warnings(sc: Scenario) -> tuple[str, ...]:
    """One-line warnings (for the CLI to print) when the demand exceeds what the lane or the lights carry.

    Above the noise-free insertion capacity (:func:`cosim.settings.traffic.insertion_capacity_vph`, 2,667
    veh/h at 20 m/s) the scenario is an error (``cosim.settings.config``'s traffic checks). Noisy drivers insert
    less: on the corridor without lights, uniform arrivals, SUMO 1.28 inserted of 2,600 veh/h: 2,599 with
    sigma 0 and speedFactor 1, 2,454 with speedFactor dev 0.1, 1,910 with sigma 0.5, and with SUMO's
    defaults (sigma 0.5, dev 0.1) 1,868 (1,919 of 2,400; all of 1,800); so above 1,800 veh/h (HCM's
    saturation flow) this warns."""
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
