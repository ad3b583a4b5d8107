"""Settings of the vehicle (``[vehicle]``): the chassis of Table II plus SUMO's vType kinematics.

Its own module, below :mod:`cosim.settings.config` (which validates it as a section of the scenario), so that
the controllers' context (:mod:`cosim.planner.context`) can name it without importing the loader.
"""

from __future__ import annotations

from dataclasses import dataclass

from cosim.settings.schema import spec


@dataclass(frozen=True)
class VehicleConfig:
    """Chassis of Table II plus the SUMO vType kinematics."""

    mass_kg: float = spec(1000.0, 100.0, 40000.0, "M, Table II [kg]")
    frontal_area_m2: float = spec(2.25, 0.5, 15.0, "A, Table II [m^2]")
    drag_coefficient: float = spec(0.3, 0.05, 2.0, "C_d, Table II [-]")
    rolling_resistance: float = spec(0.008, 0.0, 0.05, "mu, Table II [-]")
    air_density_kgpm3: float = spec(1.205, 0.9, 1.5, "rho_a, Table II [kg/m^3]")
    road_grade_rad: float = spec(0.0, -0.2, 0.2, "theta, Table II [rad]")
    mass_factor: float = spec(1.05, 1.0, 1.5, "delta of eq. 11, rotating-mass factor [-]")
    length_m: float = spec(5.0, 2.0, 20.0, "vehicle length [m]")
    min_gap_m: float = spec(2.0, 0.5, 10.0, "stand-still gap S0 [m]")
    max_accel_mps2: float = spec(2.6, 0.5, 6.0, "u_max and SUMO accel [m/s^2]")
    max_decel_mps2: float = spec(4.5, 0.5, 9.0, "-u_min and SUMO decel [m/s^2]")
    emergency_decel_mps2: float = spec(9.0, 1.0, 12.0, "SUMO emergencyDecel [m/s^2]")
    tau_s: float = spec(1.0, 0.1, 5.0, "SUMO Krauss reaction time / desired headway of the sumo baseline [s]")
