"""Eqs. 3-6 (target speed, speed window, control bounds) against hand calculations.

Light at the stop line, red [0, 30), green [30, 45), red [45, 75), green [75, 90); v_max = 20 m/s,
a_max = 2.6 m/s^2, end margin 1 s (so the effective green ends are 44 and 89)."""

from __future__ import annotations

import math

import pytest

from cosim.sim.observation import GreenWindow, Observation, SignalView
from cosim.planner.window import (END_MARGIN_S, choose_window, control_bounds, earliest_arrival_s,
                                  effective_windows, resistance_mps2, speed_window, target_speed_window)

WINDOWS = [(30.0, 45.0), (75.0, 90.0)]
VMAX, VMIN, AMAX = 20.0, 0.0, 2.6


def sw(t, d, v):
    return speed_window(t, d, v, WINDOWS, VMAX, VMIN, AMAX, END_MARGIN_S)


def test_red_now_aims_at_the_green_onset():
    w = sw(0.0, 500.0, 12.0)
    assert w.index == 0 and w.must_wait
    assert w.target_mps == pytest.approx(500.0 / 30.0)        # eq. 3, red: d / (t_start - t)
    assert w.upper_mps == w.target_mps                          # eq. 4: v_u = v_tar
    assert w.lower_mps == pytest.approx(500.0 / 44.0)          # eq. 4: d / (t_end_eff - t)
    assert (w.start_s, w.end_s) == (30.0, 44.0)


def test_green_reachable_drives_at_vmax():
    # 100 m from 12 m/s: accelerate 49.23 m in 3.077 s to 20 m/s, then 50.77 m in 2.538 s -> 40.6 s < 44
    assert earliest_arrival_s(35.0, 100.0, 12.0, VMAX, AMAX) == pytest.approx(35.0 + 8 / 2.6 + (100 - 256 / 5.2) / 20)
    w = sw(35.0, 100.0, 12.0)
    assert w.index == 0 and not w.must_wait
    assert w.target_mps == VMAX
    assert w.lower_mps == pytest.approx(100.0 / 9.0)


def test_green_missed_takes_the_next_window():
    # 300 m from 12 m/s: earliest arrival 35 + 3.077 + 12.54 = 50.6 s, after the effective end 44
    w = sw(35.0, 300.0, 12.0)
    assert w.index == 1 and w.must_wait
    assert w.target_mps == pytest.approx(300.0 / 40.0)          # d / (75 - 35)
    assert w.lower_mps == pytest.approx(300.0 / 54.0)           # d / (89 - 35)


def test_arrival_in_the_last_instant_counts_as_missed():
    # at 20 m/s, 90 m away at t = 40: arrival 44.5, inside the green [30, 45) but within the margin
    assert choose_window(40.0, 90.0, 20.0, WINDOWS, VMAX, AMAX, 0.0) == 0
    assert choose_window(40.0, 90.0, 20.0, WINDOWS, VMAX, AMAX, END_MARGIN_S) == 1
    assert effective_windows(WINDOWS, 1.0) == [(30.0, 44.0), (75.0, 89.0)]
    assert effective_windows([(30.0, 30.5)], 1.0) == []


def test_vehicle_standing_at_the_stop_line():
    red = sw(10.0, 0.0, 0.0)
    assert red.must_wait and red.target_mps == 0.0 and red.lower_mps == 0.0
    green = sw(31.0, 0.0, 0.0)
    assert not green.must_wait and green.target_mps == VMAX and green.lower_mps == 0.0


def test_window_is_clipped_to_the_speed_limits():
    w = sw(29.5, 400.0, 20.0)                                   # 400 m in 0.5 s: out of reach
    assert w.index == 1 and VMIN <= w.lower_mps <= w.upper_mps <= VMAX


def test_observation_wrapper_uses_its_own_windows():
    sig = SignalView("J1", 500.0, 500.0, "r", 30.0, (GreenWindow(30.0, 45.0), GreenWindow(75.0, 90.0)))
    obs = Observation(0.0, 0.5, "v0", 0, 0.0, 12.0, 0.0, 5.0, VMAX, VMIN, AMAX, 4.5, 5000.0, sig, None)
    w = target_speed_window(obs)
    assert w.target_mps == pytest.approx(500.0 / 30.0) and w.must_wait


def test_eq6_control_bounds_hand_calculation():
    p_hat = -0.1
    lo, hi = control_bounds(10.0, 12.0, 11.0, 0.5, p_hat, -4.5, 2.6)
    assert (lo, hi) == pytest.approx(((10 - 11) / 0.5 + 0.1, (12 - 11) / 0.5 + 0.1))
    # window out of reach in one step: the bound nearest to the window
    assert control_bounds(18.0, 20.0, 10.0, 0.5, p_hat, -4.5, 2.6) == (2.6, 2.6)
    assert control_bounds(0.0, 1.0, 10.0, 0.5, p_hat, -4.5, 2.6) == (-4.5, -4.5)


def test_eq5_resistance_table_ii():
    # -(1/2M) C_d rho A v^2 - mu g at 10 m/s: 0.5*0.3*1.205*2.25*100/1000 + 0.008*9.81
    p = resistance_mps2(10.0, 1000.0, 2.25, 0.3, 1.205, 0.008)
    assert p == pytest.approx(-(0.0406688 + 0.07848), rel=1e-5)
    assert resistance_mps2(0.0, 1000.0, 2.25, 0.3, 1.205, 0.008, road_grade_rad=0.01) == pytest.approx(
        -0.008 * 9.81 * math.cos(0.01) - 9.81 * math.sin(0.01))
