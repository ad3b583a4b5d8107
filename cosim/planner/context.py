"""What a controller family is given besides its observations: :class:`ControllerContext`.

Controllers (:class:`cosim.planner.ccc.CCCController`, :class:`cosim.planner.mpc.MPCController` and
its :class:`cosim.planner.mpc_reference.Planner`) and fleets (:mod:`cosim.planner.registry`,
:class:`cosim.planner.mpc_fleet.BatchFleet`) receive a context, never the whole
:class:`cosim.settings.config.Scenario`: the scenario's road geometry (``[corridor]``, ``[signals]``, a user's
``[network]``) is not theirs to read. Everything about the road reaches them through the
:class:`~cosim.sim.observation.Observation`: the lane's speed limit (``speed_limit_mps``, v_max of
eqs. 2-4 and the NLP's speed bound of eq. 7), v_min (``min_speed_mps``), the lights ahead with their
SPaT (``lights_ahead``), the leader, the vehicle's own vType gap.

What is left is what an observation cannot carry: the family's own settings, the control step, the
chassis of eq. 7's energy model and the run-level facts that are settings rather than geometry (the
platoon size for group sizing, whether the MPC runs in traffic mode). :meth:`ControllerContext.from_scenario`
is the one place that reads them from a scenario; the runner, the gym environment and the tests call it.
"""

from __future__ import annotations

from dataclasses import dataclass

from cosim.planner.baseline_settings import CCCConfig, GlosaConfig
from cosim.planner.settings import MPCConfig
from cosim.settings.vehicle import VehicleConfig


@dataclass(frozen=True)
class ControllerContext:
    """Settings and vehicle parameters of one run's controller family (frozen, no road geometry)."""

    step_s: float
    """control step = SUMO step [s] (``sim.step_s``): the Euler step of eq. 1 in the MPC and the schedule"""
    vehicle: VehicleConfig
    """the chassis of Table II used by eq. 7's fuel term (mass, frontal area, drag, rolling resistance,
    air density, grade) and the kinematics the NLP is built with (length, stand-still gap S0, SUMO's
    reaction time tau, accel/decel limits) [SI units, see :class:`cosim.settings.vehicle.VehicleConfig`]"""
    mpc: MPCConfig
    """the MPC's own settings (``[mpc]``, :mod:`cosim.planner.settings`)"""
    ccc: CCCConfig
    """the connected cruise control's gains and range policy (``[ccc]``)"""
    glosa: GlosaConfig
    """SUMO's GLOSA device options (``[glosa]``; the loop hands that family to SUMO)"""
    platoon_vehicles: int = 0
    """platoon size used to size the MPC's platoon groups (a chain is sized to at least this many
    vehicles, :meth:`cosim.planner.mpc_reference.Planner.configure`) [vehicles]"""
    traffic_mode: bool = False
    """the MPC plans among human drivers (:mod:`cosim.planner.mpc_traffic`): ``mpc.traffic = "on"``, or
    ``"auto"`` with a demand flow (``demand.flow_vph > 0``) or a user's network (``[network] sumocfg``)"""

    @classmethod
    def from_scenario(cls, sc) -> ControllerContext:
        """The context of a loaded :class:`cosim.settings.config.Scenario` ``sc``; the only place a scenario's
        sections are read on behalf of a controller."""
        auto = sc.demand.flow_vph > 0 or sc.network.external
        traffic = sc.mpc.traffic == "on" or (sc.mpc.traffic == "auto" and auto)
        return cls(step_s=sc.sim.step_s, vehicle=sc.vehicle, mpc=sc.mpc, ccc=sc.ccc, glosa=sc.glosa,
                   platoon_vehicles=sc.platoon.vehicles, traffic_mode=bool(traffic))
