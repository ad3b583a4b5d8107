"""Component tables of the parallel HEV, loaded from a cited data file, and their interpolation.

The packaged file is ``cosim/data/hev_parallel.json``: engine, motor and battery tables of the DPM
toolbox's parallel-HEV example (Sundstrom & Guzzella, IEEE CCA 2009) plus Table II's driveline
efficiency. Every table is interpolated linearly (bilinearly for the motor map) and held constant
outside its grid; feasibility (speed and torque limits) is decided by :mod:`cosim.energy.powertrain`,
never by the interpolation.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

PACKAGED = Path(__file__).resolve().parent.parent / "data" / "hev_parallel.json"


@dataclass(frozen=True, eq=False)
class Components:
    """Numeric tables, SI units throughout (grids strictly increasing)."""

    # engine (Willans line)
    eng_speed_radps: np.ndarray
    eng_max_torque_nm: np.ndarray
    eng_eta_internal: np.ndarray
    eng_drag_torque_nm: np.ndarray
    eng_idle_radps: float
    eng_max_radps: float
    lhv_j_per_kg: float
    # motor (on the crankshaft)
    mot_speed_radps: np.ndarray
    mot_torque_nm: np.ndarray
    mot_max_torque_nm: np.ndarray
    mot_eta: np.ndarray              # (speed, torque)
    # battery (eq. 10)
    capacity_ah: float
    bat_soc: np.ndarray
    bat_voc_v: np.ndarray
    bat_r_dis_ohm: np.ndarray
    bat_r_chg_ohm: np.ndarray
    bat_i_dis_max_a: float
    bat_i_chg_max_a: float
    bat_eta_coulomb: float
    # driveline
    gear_ratios: np.ndarray          # wheel -> crankshaft, first gear first
    wheel_radius_m: float
    eta_tr: float
    source: str = ""

    @property
    def mot_max_radps(self) -> float:
        return float(self.mot_speed_radps[-1])

    @property
    def capacity_c(self) -> float:
        """Q_b of eq. 10 [A s]."""
        return 3600.0 * self.capacity_ah

    # ---- engine ------------------------------------------------------------------------------------
    def engine_max_torque_nm(self, w):
        return np.interp(w, self.eng_speed_radps, self.eng_max_torque_nm)

    def engine_fuel_gps(self, torque_nm, w):
        """Willans fuel rate [g/s] of an engine that runs and delivers ``torque_nm`` (eq. 9)."""
        eta = np.interp(w, self.eng_speed_radps, self.eng_eta_internal)
        drag = np.interp(w, self.eng_speed_radps, self.eng_drag_torque_nm)
        return 1000.0 * (torque_nm + drag) * w / (eta * self.lhv_j_per_kg)

    # ---- motor -------------------------------------------------------------------------------------
    def motor_max_torque_nm(self, w):
        return np.interp(w, self.mot_speed_radps, self.mot_max_torque_nm)

    def motor_eta(self, w, torque_abs_nm):
        """Bilinear efficiency map at (w, |T|), the same for motoring and generating [-]."""
        return bilinear(self.mot_speed_radps, self.mot_torque_nm, self.mot_eta, w, torque_abs_nm)

    def motor_eta_nodes(self, w):
        """Efficiency at every torque grid node for each speed in ``w`` (shape w.shape + (n_torque,))."""
        w = np.asarray(w, dtype=float)
        ix, fx = _cell(self.mot_speed_radps, w)
        return self.mot_eta[ix] * (1.0 - fx)[..., None] + self.mot_eta[ix + 1] * fx[..., None]

    # ---- battery -----------------------------------------------------------------------------------
    def battery_voc_v(self, soc):
        return np.interp(soc, self.bat_soc, self.bat_voc_v)

    def battery_r_ohm(self, soc, charging):
        return np.where(charging, np.interp(soc, self.bat_soc, self.bat_r_chg_ohm),
                        np.interp(soc, self.bat_soc, self.bat_r_dis_ohm))

    def ocv_antiderivative(self, soc):
        """F(soc) = integral of Voc from the first grid point to ``soc`` [V], exact for the piecewise-linear Voc."""
        g, v = self.bat_soc, self.bat_voc_v
        seg = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(g))])
        s = np.clip(np.asarray(soc, dtype=float), g[0], g[-1])
        i = np.clip(np.searchsorted(g, s, side="right") - 1, 0, g.size - 2)
        slope = (v[i + 1] - v[i]) / (g[i + 1] - g[i])
        d = s - g[i]
        return seg[i] + v[i] * d + 0.5 * slope * d * d

    def open_circuit_energy_j(self, soc_from, soc_to):
        """Q_b * integral of Voc dSOC from soc_from to soc_to [J] (positive when soc_to > soc_from)."""
        return self.capacity_c * (self.ocv_antiderivative(soc_to) - self.ocv_antiderivative(soc_from))


def _cell(grid: np.ndarray, x):
    """Index of the grid cell holding x (clipped to the grid) and the fraction inside it."""
    x = np.clip(x, grid[0], grid[-1])
    i = np.clip(np.searchsorted(grid, x, side="right") - 1, 0, len(grid) - 2)
    return i, (x - grid[i]) / (grid[i + 1] - grid[i])


def bilinear(xg: np.ndarray, yg: np.ndarray, table: np.ndarray, x, y):
    """Bilinear interpolation of ``table[len(xg), len(yg)]`` at (x, y), held constant outside the grid."""
    x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
    ix, fx = _cell(xg, x)
    iy, fy = _cell(yg, y)
    t00, t01 = table[ix, iy], table[ix, iy + 1]
    t10, t11 = table[ix + 1, iy], table[ix + 1, iy + 1]
    return (t00 * (1 - fx) * (1 - fy) + t01 * (1 - fx) * fy + t10 * fx * (1 - fy) + t11 * fx * fy)


def load_components(path: str | Path | None = None, motor_efficiency: str = "map") -> Components:
    """Read a powertrain data file (default: the packaged one). ``motor_efficiency='table2'`` replaces the
    map by Table II's constant eta_m. Raises ValueError naming the file and the key on bad input."""
    path = Path(path) if path else PACKAGED
    try:
        raw = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: cannot read powertrain file: {exc}") from None

    def get(section: str, key: str):
        try:
            return raw[section][key]
        except (KeyError, TypeError):
            raise ValueError(f"{path}: missing key '{section}.{key}'") from None

    def arr(section: str, key: str) -> np.ndarray:
        a = np.asarray(get(section, key), dtype=float)
        grid = key.endswith(("grid_radps", "grid_nm", "soc_grid"))
        if grid and a.ndim == 1 and a.size > 1 and np.any(np.diff(a) <= 0):
            raise ValueError(f"{path}: '{section}.{key}' must be strictly increasing")
        return a

    eta = arr("motor", "efficiency")
    if motor_efficiency == "table2":
        eta = np.full_like(eta, float(get("motor", "table2_efficiency")))
    comp = Components(
        eng_speed_radps=arr("engine", "speed_grid_radps"), eng_max_torque_nm=arr("engine", "max_torque_nm"),
        eng_eta_internal=arr("engine", "willans_internal_efficiency"),
        eng_drag_torque_nm=arr("engine", "drag_torque_nm"),
        eng_idle_radps=float(get("engine", "idle_speed_radps")), eng_max_radps=float(get("engine", "max_speed_radps")),
        lhv_j_per_kg=float(get("engine", "fuel_lhv_j_per_kg")),
        mot_speed_radps=arr("motor", "speed_grid_radps"), mot_torque_nm=arr("motor", "torque_grid_nm"),
        mot_max_torque_nm=arr("motor", "max_torque_nm"), mot_eta=eta,
        capacity_ah=float(get("battery", "capacity_ah")), bat_soc=arr("battery", "soc_grid"),
        bat_voc_v=arr("battery", "open_circuit_voltage_v"), bat_r_dis_ohm=arr("battery", "discharge_resistance_ohm"),
        bat_r_chg_ohm=arr("battery", "charge_resistance_ohm"),
        bat_i_dis_max_a=float(get("battery", "max_discharge_current_a")),
        bat_i_chg_max_a=float(get("battery", "max_charge_current_a")),
        bat_eta_coulomb=float(get("battery", "coulombic_efficiency_charging")),
        gear_ratios=arr("transmission", "gear_ratios"), wheel_radius_m=float(get("transmission", "wheel_radius_m")),
        eta_tr=float(get("transmission", "efficiency")), source=str(path))
    if comp.mot_eta.shape != (comp.mot_speed_radps.size, comp.mot_torque_nm.size):
        raise ValueError(f"{path}: 'motor.efficiency' must be {comp.mot_speed_radps.size} x {comp.mot_torque_nm.size}")
    for section, key, grid in (("engine", "max_torque_nm", comp.eng_speed_radps),
                               ("motor", "max_torque_nm", comp.mot_speed_radps),
                               ("battery", "open_circuit_voltage_v", comp.bat_soc)):
        if np.asarray(get(section, key)).size != grid.size:
            raise ValueError(f"{path}: '{section}.{key}' must have one value per grid point ({grid.size})")
    if np.any(np.diff(comp.gear_ratios) >= 0):
        raise ValueError(f"{path}: 'transmission.gear_ratios' must decrease from first to top gear")
    return comp
