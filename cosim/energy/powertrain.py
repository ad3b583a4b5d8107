"""Vectorised parallel-HEV step model (eqs. 8-12): throttle -> engine, motor, battery, brakes, SOC.

Topology (pre-transmission parallel, as the DPM example): engine and motor share the crankshaft; one
gearbox and the driveline (efficiency eta_tr of Table II) connect it to the wheels. A step of length
dt holds the wheel power demand P_dem of eq. 11 constant.

Gear rule (a function of the trace only, so every strategy sees the same gears). With
w_g = ratio_g v / r_wheel and the engine window [idle, max]:
  * traction (P_dem >= 0): the highest gear with w_g >= ``shift_min_engine_speed_radps`` whose
    full-load engine power covers the transmission-input power P_dem / eta_tr (a kick-down rule); if no
    gear covers it, the gear with the largest full-load power;
  * braking (P_dem < 0): the gear with the largest motor regeneration capacity T_m,max(w) w;
  * if no gear puts the engine in its window (v below ~1.8 m/s), first gear with the engine declutched:
    only th = 0 is feasible (electric launch / creep).

Control: throttle th on a grid in [0, 1]; T_en = th T_max(w); th = 0 means engine off and declutched
(no fuel, no drag). The motor supplies the rest, P_m = P_in - P_en, and the battery the electrical
power P_b = P_m / eta_m (motoring) or P_m eta_m (generating). Power balance (eq. 12):
  traction  P_dem = (P_en + P_m) eta_tr,      braking  P_dem = (P_en + P_m) / eta_tr - P_brake.
Braking with th = 0 regenerates up to the motor torque limit and the battery's charge-current and SOC
limits; the friction brakes take the rest. With th > 0 the brakes never dissipate engine power: the
generator must absorb P_en + |P_in|, or the action is infeasible.

Infeasible actions (engine off its speed window, motor torque or speed, battery current or power,
SOC leaving [soc_min, soc_max]) are *masked* in ``Step.feasible``; nothing is clipped into other physics.
``Step.relaxed`` is the same mask without the SOC bounds (used only when no action is feasible).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from cosim.energy.components import Components, load_components
from cosim.energy.settings import EnergyConfig

_TOL_W = 1e-6
_TOL_SOC = 1e-12


@dataclass(frozen=True, eq=False)
class Gearing:
    omega_radps: np.ndarray   # crankshaft = engine = motor speed
    gear: np.ndarray          # 0-based gear index
    engine_ok: np.ndarray     # the engine may run (its speed is in the window)


@dataclass(frozen=True, eq=False)
class Drive:
    """The SOC-independent part of a step (broadcast over demand and throttle)."""

    p_dem_w: np.ndarray
    omega_radps: np.ndarray
    throttle: np.ndarray
    t_en_nm: np.ndarray
    p_en_w: np.ndarray
    fuel_gps: np.ndarray
    p_m_w: np.ndarray
    t_m_nm: np.ndarray
    p_b_w: np.ndarray
    regen_split: np.ndarray   # braking with the engine off: brakes may take the rest
    ok: np.ndarray            # engine window and motor limits


@dataclass(frozen=True, eq=False)
class Step:
    """One step for every (SOC, demand, throttle) combination; all arrays share one shape."""

    soc: np.ndarray
    p_dem_w: np.ndarray
    omega_radps: np.ndarray
    throttle: np.ndarray
    t_en_nm: np.ndarray
    p_en_w: np.ndarray
    fuel_gps: np.ndarray
    t_m_nm: np.ndarray
    p_m_w: np.ndarray
    p_b_w: np.ndarray
    brake_w: np.ndarray
    i_a: np.ndarray           # battery terminal current, > 0 discharging
    soc_next: np.ndarray
    feasible: np.ndarray
    relaxed: np.ndarray


@dataclass(frozen=True, eq=False)
class Powertrain:
    comp: Components
    dt_s: float
    soc_min: float = 0.4
    soc_max: float = 0.8
    shift_min_radps: float = 150.0
    throttle: np.ndarray = field(default_factory=lambda: np.linspace(0.0, 1.0, 21))

    @classmethod
    def from_config(cls, cfg: EnergyConfig, dt_s: float) -> "Powertrain":
        comp = load_components(cfg.powertrain_file or None, cfg.motor_efficiency)
        return cls(comp, float(dt_s), cfg.soc_min, cfg.soc_max, cfg.shift_min_engine_speed_radps,
                   np.linspace(0.0, 1.0, cfg.throttle_points))

    # ---- gear rule -----------------------------------------------------------------------------------
    def gearing(self, p_dem_w, speed_mps) -> Gearing:
        """Gear, crankshaft speed and engine availability for each demand/speed pair (module doc)."""
        c = self.comp
        p = np.asarray(p_dem_w, dtype=float)
        v = np.asarray(speed_mps, dtype=float)
        w_all = v[..., None] * c.gear_ratios / c.wheel_radius_m
        valid = (w_all >= c.eng_idle_radps) & (w_all <= min(c.eng_max_radps, c.mot_max_radps))
        p_in = np.where(p >= 0, p / c.eta_tr, p * c.eta_tr)
        full = c.engine_max_torque_nm(w_all) * w_all
        idx = np.arange(c.gear_ratios.size)
        cover = valid & (w_all >= self.shift_min_radps) & (full >= p_in[..., None])
        g_traction = np.where(cover.any(-1), np.where(cover, idx, -1).max(-1),
                              np.argmax(np.where(valid, full, -np.inf), -1))
        regen = c.motor_max_torque_nm(w_all) * w_all
        g_brake = np.argmax(np.where(valid, regen, -np.inf), -1)
        engine_ok = valid.any(-1)
        gear = np.where(engine_ok, np.where(p >= 0, g_traction, g_brake), 0)
        omega = np.take_along_axis(w_all, gear[..., None], -1)[..., 0]
        return Gearing(omega, gear, engine_ok)

    # ---- SOC-independent part ------------------------------------------------------------------------
    def drive(self, p_dem_w, gearing: Gearing, throttle) -> Drive:
        c = self.comp
        p, w, ok_en, th = np.broadcast_arrays(np.asarray(p_dem_w, dtype=float), gearing.omega_radps,
                                              gearing.engine_ok, np.asarray(throttle, dtype=float))
        braking = p < 0
        p_in = np.where(braking, p * c.eta_tr, p / c.eta_tr)
        on = th > 0
        t_en = th * c.engine_max_torque_nm(w)
        p_en = t_en * w
        fuel = np.where(on, c.engine_fuel_gps(t_en, w), 0.0)
        p_m_cap = c.motor_max_torque_nm(w) * w
        regen_split = braking & ~on
        p_m = p_in - p_en
        p_m = np.where(regen_split, np.maximum(p_m, -p_m_cap), p_m)
        ok = (~on | ok_en) & (np.abs(p_m) <= p_m_cap * (1 + 1e-12) + _TOL_W) & (w <= c.mot_max_radps)
        t_m = np.where(w > 0, p_m / np.where(w > 0, w, 1.0), 0.0)
        eta = c.motor_eta(w, np.abs(t_m))
        p_b = np.where(p_m >= 0, p_m / eta, p_m * eta)
        return Drive(p, w, th, t_en, p_en, fuel, p_m, t_m, p_b, regen_split, ok)

    # ---- battery (eq. 10) ----------------------------------------------------------------------------
    def battery(self, soc, d: Drive, broadcast: bool = True) -> Step:
        """Battery current and SOC update of eq. 10 for ``d`` at ``soc`` (broadcast together). With
        ``broadcast=False`` the fields keep their natural shapes (each broadcasts to the full one)."""
        c = self.comp
        soc = np.asarray(soc, dtype=float)
        shape, p_b, p_m, t_m, i, soc_next, relaxed = self._battery_core(soc, d)
        feasible = relaxed & (soc_next >= self.soc_min - _TOL_SOC) & (soc_next <= self.soc_max + _TOL_SOC)
        brake = np.where(d.p_dem_w < 0, (d.p_en_w + p_m) / c.eta_tr - d.p_dem_w, 0.0)
        def b(a):
            return a if not broadcast or np.shape(a) == shape else np.broadcast_to(a, shape)

        return Step(b(soc), b(d.p_dem_w), b(d.omega_radps), b(d.throttle), b(d.t_en_nm), b(d.p_en_w), b(d.fuel_gps),
                    b(t_m), b(p_m), b(p_b), b(brake), b(i), b(soc_next), b(feasible), b(relaxed))

    def battery_next(self, soc, d: Drive) -> tuple[np.ndarray, np.ndarray]:
        """Only (next SOC, ``relaxed`` mask) of :meth:`battery`: what the DP's backward pass needs."""
        _, _, _, _, _, soc_next, relaxed = self._battery_core(np.asarray(soc, dtype=float), d)
        return soc_next, relaxed

    def _battery_core(self, soc: np.ndarray, d: Drive):
        c = self.comp
        shape = np.broadcast_shapes(soc.shape, d.p_b_w.shape)
        voc = c.battery_voc_v(soc)
        r_dis = np.interp(soc, c.bat_soc, c.bat_r_dis_ohm)
        r_chg = np.interp(soc, c.bat_soc, c.bat_r_chg_ohm)
        q, dt, eta_c = c.capacity_c, self.dt_s, c.bat_eta_coulomb
        p_b, p_m, t_m = d.p_b_w, d.p_m_w, d.t_m_nm
        # most negative terminal current the battery accepts: charge limit and SOC headroom
        i_min = np.maximum(-c.bat_i_chg_max_a, -(self.soc_max - soc) * q / (dt * eta_c))
        p_min = voc * i_min - r_chg * i_min ** 2
        split = np.asarray(d.regen_split)
        if split.any() and np.min(np.where(split, p_b, np.inf)) < np.max(p_min):
            limited = np.broadcast_to(split & (p_b < p_min), shape)
            if limited.any():
                p_b, p_m, t_m = (np.broadcast_to(a, shape).copy() for a in (p_b, p_m, t_m))
                w = np.broadcast_to(d.omega_radps, shape)[limited]
                t_abs = self._generator_torque_nm(w, -np.minimum(np.broadcast_to(p_min, shape)[limited], 0.0))
                t_m[limited] = -t_abs
                p_m[limited] = -t_abs * w
                p_b[limited] = p_m[limited] * c.motor_eta(w, t_abs)
        charging = p_b < 0
        r = np.where(charging, r_chg, r_dis)
        disc = voc * voc - (4.0 * p_b) * r
        i = (2.0 * p_b) / (voc + np.sqrt(np.maximum(disc, 0.0)))     # = (Voc - sqrt(disc)) / (2R), stable
        soc_next = soc - i * (np.where(charging, eta_c, 1.0) * (dt / q))
        # current limits and eq. 10's real root as power bounds: P(i) = Voc i - R i^2 is increasing up to
        # i = Voc / (2R), so  i <= I_dis  <=>  P_b <= P(min(I_dis, Voc/2R))  and  i >= -I_chg  <=>  P_b >= P(-I_chg)
        i_hi = np.minimum(c.bat_i_dis_max_a, voc / (2.0 * r_dis))
        p_hi = (voc * i_hi - r_dis * i_hi * i_hi) * (1 + 1e-12)
        p_lo = (-voc * c.bat_i_chg_max_a - r_chg * c.bat_i_chg_max_a ** 2) * (1 + 1e-12)
        relaxed = d.ok & (p_b <= p_hi) & (p_b >= p_lo)
        return shape, p_b, p_m, t_m, i, soc_next, relaxed

    def _generator_torque_nm(self, w: np.ndarray, p_elec_w: np.ndarray) -> np.ndarray:
        """Generator torque magnitude T >= 0 with T w eta(w, T) = p_elec_w, exact on the bilinear map
        (eta is linear in T inside each torque cell, so each cell is a quadratic)."""
        c = self.comp
        tg = c.mot_torque_nm
        eta_n = c.motor_eta_nodes(w)                                    # (n, K)
        y = p_elec_w / np.where(w > 0, w, 1.0)                          # T * eta(T) [N m]
        g = tg * eta_n
        j = np.clip((g <= y[:, None]).sum(-1) - 1, 0, tg.size - 2)
        rows = np.arange(w.size)
        e0, e1 = eta_n[rows, j], eta_n[rows, j + 1]
        b = (e1 - e0) / (tg[j + 1] - tg[j])
        a = e0 - b * tg[j]
        return np.where(w > 0, 2.0 * y / (a + np.sqrt(np.maximum(a * a + 4.0 * b * y, 0.0))), 0.0)

    # ---- convenience ---------------------------------------------------------------------------------
    def evaluate(self, soc, p_dem_w, speed_mps, throttle) -> Step:
        """Everything at once, broadcasting ``soc``, ``p_dem_w``/``speed_mps`` (same shape) and ``throttle``."""
        gear = self.gearing(p_dem_w, speed_mps)
        return self.battery(soc, self.drive(p_dem_w, gear, throttle))

    def soc_per_step(self, p_b_w, soc) -> np.ndarray:
        """Eq. 10 over one step at constant P_b (explicit Euler in SOC; Voc and R taken at ``soc``)."""
        c = self.comp
        voc = c.battery_voc_v(soc)
        r = c.battery_r_ohm(soc, np.asarray(p_b_w) < 0)
        i = 2.0 * p_b_w / (voc + np.sqrt(voc ** 2 - 4.0 * r * p_b_w))
        return soc - np.where(i < 0, c.bat_eta_coulomb * i, i) * self.dt_s / c.capacity_c
