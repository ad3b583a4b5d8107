"""Powertrain of the parallel HEV (eqs. 8-12): map points by hand, gear rule, masks, energy balance,
the eq. 10 SOC update against closed forms."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.optimize import brentq

from cosim.energy.components import load_components
from cosim.energy.powertrain import Powertrain
from cosim.energy.settings import EnergyConfig
from tests.test_energy_synth import synthetic_steps


@pytest.fixture(scope="module")
def pt() -> Powertrain:
    return Powertrain.from_config(EnergyConfig(), 0.5)


def test_hand_computed_map_points(pt):
    c = pt.comp
    # engine at a grid speed: T_max(280) = 194 N m; Willans fuel with eta_i = 0.445, drag 23.37 N m
    assert c.engine_max_torque_nm(280.0) == pytest.approx(194.0)
    assert c.engine_fuel_gps(194.0, 280.0) == pytest.approx(1000 * (194 + 23.37) * 280 / (0.445 * 42.5e6), rel=1e-12)
    # between grid speeds: linear, T_max(196) = (163 + 190) / 2
    assert c.engine_max_torque_nm(196.0) == pytest.approx(176.5)
    # motor map: bilinear between (200, 250) rad/s and (40, 50) N m -> mean of 0.88, 0.88, 0.88, 0.89
    assert c.motor_eta(225.0, 45.0) == pytest.approx(0.8825)
    assert c.motor_max_torque_nm(325.0) == pytest.approx(75.0)
    # battery: Voc(0.5) halfway between 245 V (0.4) and 250 V (0.6)
    assert c.battery_voc_v(0.5) == pytest.approx(247.5)
    assert c.battery_r_ohm(0.7, True) == pytest.approx(1.5) and c.battery_r_ohm(0.7, False) == pytest.approx(0.3)
    # 0.01 SOC of open-circuit energy at ~250 V: 6 Ah * 3600 * 250 V * 0.01 = 54 kJ
    assert c.open_circuit_energy_j(0.59, 0.60) == pytest.approx(21600 * 0.01 * 249.875, rel=1e-12)


def test_table2_mode_replaces_the_map_by_095():
    comp = load_components(None, "table2")
    assert comp.motor_eta(225.0, 45.0) == pytest.approx(0.95)
    assert comp.motor_eta(10.0, 150.0) == pytest.approx(0.95)


def test_gear_rule(pt):
    # cruising 15 m/s at 10 kW: top gear (3.5), engine at 175 rad/s
    g = pt.gearing(np.array([10e3, 40e3, -20e3, 2e3]), np.array([15.0, 15.0, 15.0, 1.0]))
    assert g.omega_radps[0] == pytest.approx(3.5 * 15 / 0.3)
    assert g.gear[0] == 5
    # 40 kW: top gear gives T_max(175) * 175 = 29 kW < 44.4 kW at the gearbox -> kick down to the 6.3 gear
    assert g.gear[1] == 2 and g.omega_radps[1] == pytest.approx(6.3 * 15 / 0.3)
    # braking: the gear with the largest motor regeneration capacity (~300 rad/s)
    regen = [pt.comp.motor_max_torque_nm(r * 50.0) * r * 50.0 for r in pt.comp.gear_ratios]
    assert g.gear[2] == int(np.argmax(regen))
    # 1 m/s puts the engine below idle in every gear: first gear, engine declutched
    assert not g.engine_ok[3] and g.gear[3] == 0 and g.engine_ok[:3].all()


def test_engine_off_is_free_and_infeasible_actions_are_masked_not_clipped(pt):
    st = pt.evaluate(0.6, np.array([[0.0], [2e3]]), np.array([[15.0], [1.0]]), pt.throttle[None, :])
    assert st.fuel_gps[0, 0] == 0.0 and st.fuel_gps[0, 1] > 0
    # coasting at 15 m/s with full throttle: the generator would need T_max(175) = 166 N m > 107.5 N m
    assert not st.feasible[0, -1]
    p_in = 0.0
    assert st.p_m_w[0, -1] == pytest.approx(p_in - st.p_en_w[0, -1])      # physics kept, only masked
    # below idle speed only th = 0 is allowed
    assert st.feasible[1, 0] and not st.feasible[1, 1:].any()


def _balance_error_w(st) -> float:
    eta = 0.9
    traction = st.p_dem_w >= 0
    wheel = np.where(traction, (st.p_en_w + st.p_m_w) * eta, (st.p_en_w + st.p_m_w) / eta - st.brake_w)
    return float(np.abs(np.where(st.feasible, wheel - st.p_dem_w, 0.0)).max())


def test_energy_balance_every_step_every_action(pt):
    steps = synthetic_steps(1)
    seg = steps[steps.in_segment]
    soc = np.linspace(0.4, 0.8, 41)[None, :, None]
    st = pt.evaluate(soc, seg.power_demand_w.to_numpy()[:, None, None], seg.speed_mps.to_numpy()[:, None, None],
                     pt.throttle[None, None, :])
    assert st.feasible.any(-1)[:, 1:].all()                  # every step has a feasible action above soc_min
    assert _balance_error_w(st) < 1e-6                       # wheel power = driveline power, to rounding [W]
    ok = st.feasible
    # motor: electrical = mechanical / eta (motoring) or * eta (generating), eta from the map
    eta = pt.comp.motor_eta(st.omega_radps, np.abs(st.t_m_nm))
    elec = np.where(st.p_m_w >= 0, st.p_m_w / eta, st.p_m_w * eta)
    assert np.abs(np.where(ok, elec - st.p_b_w, 0.0)).max() < 1e-6
    # battery terminal power = Voc i - R i^2 (eq. 10's circuit)
    voc = pt.comp.battery_voc_v(st.soc)
    r = pt.comp.battery_r_ohm(st.soc, st.p_b_w < 0)
    assert np.abs(np.where(ok, voc * st.i_a - r * st.i_a ** 2 - st.p_b_w, 0.0)).max() < 1e-6
    assert (st.brake_w[ok] >= -1e-9).all()
    assert ((st.soc_next[ok] >= 0.4 - 1e-12) & (st.soc_next[ok] <= 0.8 + 1e-12)).all()
    assert (np.abs(st.i_a[ok]) <= 125.0 + 1e-9).all() and (st.i_a[ok] <= 100.0 + 1e-9).all()


def test_regeneration_near_full_battery_goes_to_the_brakes(pt):
    soc = 0.8 - 2e-5                                         # headroom for ~2 kW over 0.5 s only
    st = pt.evaluate(soc, np.array([[-30e3]]), np.array([[12.0]]), np.array([0.0]))
    assert st.feasible[0, 0]
    assert st.soc_next[0, 0] <= 0.8 + 1e-12 and st.soc_next[0, 0] > soc
    assert st.brake_w[0, 0] > 20e3
    assert _balance_error_w(st) < 1e-6
    # the generator torque is solved so that the battery takes exactly what the headroom allows
    assert st.soc_next[0, 0] == pytest.approx(0.8, abs=1e-10)
    # the same braking at mid SOC regenerates up to the motor limit, so the brakes take less
    mid = pt.evaluate(0.6, np.array([[-30e3]]), np.array([[12.0]]), np.array([0.0]))
    assert mid.brake_w[0, 0] < st.brake_w[0, 0]
    w = mid.omega_radps[0, 0]
    assert -mid.t_m_nm[0, 0] == pytest.approx(pt.comp.motor_max_torque_nm(w))


def test_eq10_step_against_the_textbook_formula_at_constant_voc_and_r():
    comp = load_components()
    flat = dataclasses.replace(comp, bat_voc_v=np.full_like(comp.bat_voc_v, 250.0),
                               bat_r_dis_ohm=np.full_like(comp.bat_r_dis_ohm, 0.3))
    pt = Powertrain(flat, 0.5)
    p_b = 15e3
    i = (250.0 - math.sqrt(250.0 ** 2 - 4 * 0.3 * p_b)) / (2 * 0.3)
    soc = 0.6
    for _ in range(100):                                       # constant Voc, R: Euler is exact
        soc = float(pt.soc_per_step(p_b, soc))
    assert soc == pytest.approx(0.6 - 100 * i * 0.5 / (3600 * 6), abs=1e-13)


def test_eq10_against_the_closed_form_with_voc_linear_in_soc(pt):
    """Discharge at constant P in [0.6, 0.8], where Voc = 250 + 25 (SOC - 0.6) and R = 0.3 ohm. With
    c = 4 R P, 1/i = (V + sqrt(V^2 - c)) / (2P), so t(V) = -Q/(2 P b) [V^2/2 + (V sqrt(V^2-c) - c ln(V +
    sqrt(V^2-c)))/2] from V0 (b = dVoc/dSOC, Q in A s)."""
    p, b, q = 20e3, 25.0, 3600 * 6.0
    c = 4 * 0.3 * p

    def prim(v):
        r = math.sqrt(v * v - c)
        return v * v / 2 + (v * r - c * math.log(v + r)) / 2

    v0 = 250.0 + b * (0.78 - 0.6)
    t_end = 40.0
    v_end = brentq(lambda v: -q / (2 * p * b) * (prim(v) - prim(v0)) - t_end, 250.0, v0)
    soc_closed = 0.6 + (v_end - 250.0) / b
    assert 0.6 < soc_closed < 0.7                              # stayed on the linear segment
    errors = []
    for dt in (0.5, 0.005):                                    # explicit Euler in SOC: first order in dt
        fine = Powertrain(pt.comp, dt)
        soc = 0.78
        for _ in range(int(round(t_end / dt))):
            soc = float(fine.soc_per_step(p, soc))
        errors.append(abs(soc - soc_closed))
    assert errors[0] < 5e-5 and errors[1] < 5e-7
    assert errors[0] / errors[1] == pytest.approx(100.0, rel=0.05)


def test_the_powertrain_file_can_be_swapped(tmp_path):
    import json

    from cosim.energy.components import PACKAGED

    data = json.loads(PACKAGED.read_text())
    data["battery"]["capacity_ah"] = 12
    swapped = tmp_path / "big_battery.json"
    swapped.write_text(json.dumps(data))
    cfg = dataclasses.replace(EnergyConfig(), powertrain_file=str(swapped))
    pt2 = Powertrain.from_config(cfg, 0.5)
    assert pt2.comp.capacity_c == 12 * 3600
    base = Powertrain.from_config(EnergyConfig(), 0.5)
    d_big = 0.6 - float(pt2.soc_per_step(10e3, 0.6))
    assert d_big == pytest.approx(0.5 * (0.6 - float(base.soc_per_step(10e3, 0.6))))
    del data["motor"]["max_torque_nm"]
    swapped.write_text(json.dumps(data))
    with pytest.raises(ValueError, match="motor.max_torque_nm"):
        load_components(swapped)
