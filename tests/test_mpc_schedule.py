"""The platoon schedule behind the MPC's target: slots, gates and the taut string, by hand.

corridor8: lights every 500 m, red [0, 30) then green [30, 45) on every light, v_max 20 m/s."""

from __future__ import annotations

import pytest

from cosim.results.bound import Light, exit_time_lb
from cosim.planner.mpc_schedule import (Kinematics, LightProgram, chain_gates, crossing_headway_s, leg_speeds,
                                        onset_delay_s, settle_speed, slot, taut_string)

LIGHTS = [LightProgram(500.0 * k, 0.0, 30.0, 15.0, 45.0) for k in range(1, 11)]
H = crossing_headway_s(1.0, 5.0, 2.0, 1.0, 500.0 / 45.0)      # 1 + 8 / 11.11 = 1.72 s
KIN = Kinematics(20.0, 2.6, 4.5, 0.5, 1.1, 0.25, 1.0, 0.1, 1.0, 8.0, H)


def test_programs_number_windows_absolutely_with_their_offset():
    lp = LightProgram(500.0, 7.0, 30.0, 15.0, 45.0)          # red from 7: green [37, 52) + 45 n
    assert lp.window(0) == (37.0, 52.0) and lp.window(2) == (127.0, 142.0)
    assert lp.first_open_after(10.0) == 0 and lp.first_open_after(52.0) == 1
    assert lp.anchored(82.0).window(0) == (37.0, 52.0)              # numbers survive re-anchoring
    assert lp.anchored(82.5).window(1) == (82.5, 97.5)


def test_programs_from_spat_windows():
    # SUMO's windows of a light red from 7 s: green [37, 52) every 45 s, seen from t = 100 s
    lp = LightProgram.from_windows(500.0, [(127.0, 142.0), (172.0, 187.0), (217.0, 232.0)])
    assert (lp.green_s, lp.cycle_s, lp.red_s) == (15.0, 45.0, 30.0)
    assert lp.window(lp.number_of(127.0)) == (127.0, 142.0) and lp.window(lp.number_of(127.0) + 2)[0] == 217.0
    early = LightProgram.from_windows(500.0, [(37.0, 52.0), (82.0, 97.0)])
    assert early.number_of(127.0) == lp.number_of(127.0)       # same green, same number, whenever seen
    lone = LightProgram.from_windows(500.0, [(37.0, 52.0)])
    assert lone.window(lone.number_of(37.0)) == (37.0, 52.0) and lone.cycle_s > 1000.0


def test_crossing_headway_and_onset_delay():
    assert H == pytest.approx(1.72)
    # SUMO's last red move needs x + D(v) <= line - 1.1; D(11.15) = (11.15 - 1.125)^2 / 9 = 11.17 m
    assert onset_delay_s(11.15, 4.5, 0.5, 1.1, 0.25) == pytest.approx((11.167 + 1.1) / 11.15 - 0.5, abs=1e-3)
    assert onset_delay_s(1.0, 4.5, 0.5, 1.1, 0.25) == pytest.approx((0.125 ** 2 / 9 + 1.1) / 1.0 - 0.5)
    assert onset_delay_s(30.0, 4.5, 0.5, 0.0, 0.25) > 1.0     # fast approaches cross later


def test_slots_fit_eight_in_one_green_and_split_sixteen():
    s0, s7 = slot(0, 8, 15.0, H, 0.25, 1.0), slot(7, 8, 15.0, H, 0.25, 1.0)
    assert (s0.group, s0.rank, s0.behind) == (0, 0, 7) and s7.before_s == pytest.approx(7 * H)
    # 13.75 s usable / 1.72 s -> 8 per green: 16 vehicles make two balanced groups of 8
    assert [slot(i, 16, 15.0, H, 0.25, 1.0).group for i in (0, 7, 8, 15)] == [0, 0, 1, 1]
    assert slot(8, 16, 15.0, H, 0.25, 1.0).rank == 0


def test_groups_are_filled_to_capacity_or_balanced():
    # capacity 8 (above): 12 vehicles fill the first green (8 + 4), or balance (6 + 6)
    assert [slot(i, 12, 15.0, H, 0.25, 1.0).group for i in (7, 8)] == [0, 1]
    assert slot(11, 12, 15.0, H, 0.25, 1.0).rank == 3 and slot(3, 12, 15.0, H, 0.25, 1.0).behind == 4
    assert [slot(i, 12, 15.0, H, 0.25, 1.0, fill=False).group for i in (5, 6)] == [0, 1]
    assert slot(0, 12, 15.0, H, 0.25, 1.0, fill=False).behind == 5
    # sized at the headway plus a 0.2 s lag: 13.75 / 1.92 -> 7 + 1 = 8 still; at 0.3 s: 13.75 / 2.02 -> 7
    assert slot(7, 12, 15.0, H, 0.25, 1.0, sizing_headway_s=H + 0.2).group == 0
    s7 = slot(7, 12, 15.0, H, 0.25, 1.0, sizing_headway_s=H + 0.3)
    assert (s7.group, s7.rank, s7.before_s) == (1, 0, 0.0)


def test_front_gates_are_one_light_per_cycle_and_match_the_bound():
    gates = chain_gates(0.0, 0.0, 12.0, LIGHTS, KIN, behind=7, strict=True)
    assert [g.number for g in gates] == list(range(10))        # green k-1 at light k
    assert all(45.0 * k + 30.0 < g.lo_s < 45.0 * k + 32.0 for k, g in enumerate(gates))
    bound, _ = exit_time_lb(0.0, 12.0, [Light(p.stop_line_m, tuple(p.window(n) for n in range(12)))
                                         for p in LIGHTS], 5000.0, 20.0, 2.6)
    assert bound == pytest.approx(435.0)
    assert bound <= gates[-1].lo_s < bound + 1.0               # the plan sits on the bound
    assert all(g.hi_s - g.lo_s <= KIN.flex_s + 1e-9 for g in gates)


def test_taut_string_crosses_each_gate_and_cruises_at_500_m_per_cycle():
    gates = chain_gates(0.0, 0.0, 12.0, LIGHTS, KIN, behind=7, strict=True)
    pts = taut_string(0.0, 0.0, gates, 20.0)
    assert pts[0] == (0.0, 0.0) and pts[-1][1] == 5000.0
    for g in gates:                                              # every gate is passed in its slot
        times = [t for t, x in pts if x == g.stop_line_m]
        if times:
            assert g.lo_s - 1e-6 <= times[0] <= g.hi_s + 1e-6
    first_leg = (pts[1][1] - pts[0][1]) / (pts[1][0] - pts[0][0])
    assert 15.0 < first_leg < 16.7                               # 500 m to the first gate
    speeds = leg_speeds(pts, [100.0, 250.0, 400.0], 20.0, 11.0)
    assert speeds == pytest.approx([500.0 / 45.0] * 3, rel=0.01)   # then one light per cycle


def test_a_follower_aligned_on_its_leader_keeps_the_window():
    # the leader crosses light 1 at 40.0 s: the follower's gate opens one headway later, same window
    gates = chain_gates(0.0, -150.0, 15.0, LIGHTS[:2], KIN, behind=0, aligned=[(0, 40.0 + H), (1, 85.0 + H)])
    assert gates[0].number == 0 and gates[0].lo_s == pytest.approx(40.0 + H)
    # a leader's window that is full sends the group front to the next one
    late = chain_gates(0.0, -150.0, 15.0, LIGHTS[:2], KIN, behind=7, aligned=[(1, None), (2, None)], strict=True)
    assert late[0].number == 1 and late[0].lo_s > 75.0


def test_window_choice_has_hysteresis():
    # reaching light 1 at 44.2 s: past the effective end 44 -> next window, unless already chosen
    kin = Kinematics(20.0, 2.6, 4.5, 0.5, 1.1, 0.25, 1.0, 0.1, 1.0, 8.0, H)
    new = chain_gates(40.0, 416.0, 20.0, LIGHTS[:1], kin, behind=0)
    kept = chain_gates(40.0, 416.0, 20.0, LIGHTS[:1], kin, behind=0, keep=0, keep_margin_s=0.6)
    assert new[0].number == 1 and kept[0].number == 0


def test_exit_sprint_and_launch_profiles():
    from cosim.planner.mpc_schedule import launch_speeds, sprint_speeds
    # 500 m in 45 s, leaving at 20 m/s with a 2 m/s^2 ramp: cruise v_c, ramp (20 - v_c) / 2 s:
    # v_c (45 - u/2) + (400 - v_c^2)/4 = 500 ... by hand u = 90 - sqrt(8100 - 4 (900 - 500)) = 9.377
    times = [0.5 * k for k in range(1, 91)]
    sp = sprint_speeds(0.0, 0.0, 45.0, 500.0, times, 20.0, 2.0)
    assert sp[0] == pytest.approx(20.0 - 9.3774, abs=1e-3) and sp[-1] == pytest.approx(20.0)
    dist = sum(0.5 * v for v in sp)                    # the profile covers the leg (Euler sum)
    assert dist == pytest.approx(500.0, abs=3.0)
    assert sprint_speeds(0.0, 0.0, 20.0, 500.0, times, 20.0, 2.0) is None      # already as fast
    # launch at 15 m/s on SUMO's stop envelope at onset - dt: x = 500 - 1.1 - (15 - 1.125)^2 / 9
    lv = launch_speeds(0.0, 0.0, 45.0, 500.0, times, 15.0, 2.6, 4.5, 0.5, 1.1, 20.0)
    k = times.index(44.5)
    assert lv[k] == pytest.approx(15.0, abs=1e-6) and lv[k + 1] == pytest.approx(16.3)
    x_l = sum(0.5 * v for v in lv[:k + 1])
    assert x_l == pytest.approx(500.0 - 1.1 - (15.0 - 1.125) ** 2 / 9.0, abs=3.0)


def test_settle_speed_arrives_on_time():
    # 15 m/s, 327 m to cover in 40 s: at 1 m/s^2 ramp 7.54 s down to c, then cruise at c
    c = settle_speed(15.0, 40.0, 327.0, 1.0)
    assert c == pytest.approx(15.0 - 40.0 + (1600.0 - 1200.0 + 654.0) ** 0.5)        # 7.465 m/s
    ramp = 15.0 - c
    assert (15.0 + c) / 2 * ramp + c * (40.0 - ramp) == pytest.approx(327.0)
    assert settle_speed(15.0, 40.0, 327.0, 0.3) is None       # a 0.3 m/s^2 ramp cannot absorb 273 m
    assert settle_speed(15.0, 20.0, 327.0, 1.0) is None       # 300 m at 15 m/s: nothing to absorb
