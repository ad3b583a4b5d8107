"""Platoons that do not fit one green at the nominal crossing speed (issue 14 part 2,
cosim.planner.mpc_overflow): group sizing by hand, the valley profile's kinematics, and closed loops
on shortened overflowing plans (3 lights) against SUMO's GLOSA at 300 m on the same plan."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from cosim.planner.context import ControllerContext
from cosim.planner.mpc_overflow import launch_delay_s, overflow_sizing, valley_speeds
from cosim.planner.mpc_reference import Planner
from cosim.planner.mpc_schedule import LightProgram, crossing_headway_s, slot
from tests.conftest import small


def test_launch_delay_and_capacity_by_hand():
    # launch at 15 m/s on SUMO's stop envelope at onset - 0.5 s (decel 4.5, margin 1.1 m): Euler braking
    # distance (15 - 4.5 * 0.5 / 2)^2 / 9 = 13.875^2 / 9 = 21.3906 m, + 1.1 = 22.4906 m to the line.
    # Ramp at 2.6 m/s^2 from 15: 18.5 is reached after 1.3462 s and 22.548 m > 22.4906 m, so the line
    # comes inside the ramp: t = (-15 + sqrt(225 + 5.2 * 22.4906)) / 2.6 = 1.34304 s, 0.84304 s after onset
    d = launch_delay_s(15.0, 2.6, 4.5, 0.5, 1.1, 18.5)
    assert d == pytest.approx(0.84304, abs=2e-5)
    # hard-gap headway at 18.5 m/s: 0.8 + (5 + 2 + 0.3) / 18.5 = 1.194595 s; capacity
    # floor((green - 1.0 - 0.84304) / 1.194595) + 1: 15 s -> floor(11.014) + 1 = 12; 10 s -> floor(6.828)
    # + 1 = 7; 12 s usable (600 m, yellow 3 s) -> floor(8.502) + 1 = 9
    for green, cap in ((15.0, 12), (10.0, 7), (12.0, 9)):
        delay, h, c = overflow_sizing(16, green, 18.5, 15.0, 2.6, 4.5, 0.5, 1.1, 0.8, 5.0, 2.0, 0.3, 0.0, 1.0)
        assert delay == pytest.approx(d) and h == pytest.approx(0.8 + 7.3 / 18.5) and c == cap
    # with the followers' measured lag of 0.06 s (mpc.overflow_follow_lag_s), h + lag = 1.254595 s:
    # 15 s -> floor(10.487) + 1 = 11; 10 s -> floor(6.502) + 1 = 7; 12 s -> floor(8.096) + 1 = 9
    for green, cap in ((15.0, 11), (10.0, 7), (12.0, 9)):
        assert overflow_sizing(16, green, 18.5, 15.0, 2.6, 4.5, 0.5, 1.1, 0.8, 5.0, 2.0, 0.3, 0.0, 1.0, 0.06)[2] == cap
    # the defaults (mpc.overflow_*): launch at 12.7 m/s, ramp 2.2 m/s^2, end margin 0.6 s, lag 0.02 s.
    # Envelope (12.7 - 1.125)^2 / 9 + 1.1 = 15.98674 m; the line inside the ramp after
    # (-12.7 + sqrt(12.7^2 + 4.4 * 15.98674)) / 2.2 = 1.14520 s, 0.64520 s after the onset; h + lag =
    # 1.214595 s: 15 s -> floor(11.325) + 1 = 12; 10 s -> floor(7.208) + 1 = 8; 12 s -> floor(8.855) + 1 = 9
    d = launch_delay_s(12.7, 2.2, 4.5, 0.5, 1.1, 18.5)
    assert d == pytest.approx(0.64520, abs=2e-5)
    for green, cap in ((15.0, 12), (10.0, 8), (12.0, 9)):
        assert overflow_sizing(16, green, 18.5, 12.7, 2.2, 4.5, 0.5, 1.1, 0.8, 5.0, 2.0, 0.3, 0.0, 0.6, 0.02)[2] == cap
    # never more than the platoon
    assert overflow_sizing(5, 15.0, 18.5, 15.0, 2.6, 4.5, 0.5, 1.1, 0.8, 5.0, 2.0, 0.3, 0.0, 1.0)[2] == 5


def _planner(corridor8, index, **over):
    sc = corridor8.with_overrides(over)
    p = Planner(ControllerContext.from_scenario(sc), index)
    p.vmax, p.vmin = sc.corridor.speed_limit_mps, 0.0
    s, g, r = sc.corridor.signal_spacing_m, sc.signals.green_s - sc.signals.yellow_s, sc.signals.red_s
    lights = [LightProgram(s * (k + 1), 0.0, r + sc.signals.yellow_s, g, r + sc.signals.green_s) for k in range(3)]
    p.configure(lights, 0.0)
    return p


def test_group_sizing_only_changes_when_the_platoon_overflows(corridor8):
    # 8 vehicles at green 15 s: v_cross = 500 / 45 = 11.11 m/s, h = 0.8 + 7 / 11.11 = 1.43 s, sized at
    # + 0.2 s: floor((15 - 1 - 0.25) / 1.63) + 1 = 9 >= 8: today's schedule, one group
    p = _planner(corridor8, 7)
    assert not p.overflow and p.v_cross == pytest.approx(500.0 / 45.0)
    h = crossing_headway_s(0.8, 5.0, 2.0, 0.0, 500.0 / 45.0)
    assert p.headway_s == pytest.approx(h)
    assert p.slot == slot(7, 8, 15.0, h, 0.25, 1.0, True, h + 0.2) and p.slot.group == 0
    # 12 vehicles: 12 > 9 overflows; at 0.925 x 20 = 18.5 m/s under the defaults the capacity is 12
    # (by hand above): one group, the slots one headway t_hw + 7 / 18.5 = 1.178 s apart
    p = _planner(corridor8, 10, **{"platoon.vehicles": 12})
    assert p.overflow and p.v_fast == pytest.approx(18.5) and p.hard_headway_s == pytest.approx(0.8 + 7.3 / 18.5)
    assert p.slot.group == 0 and p.slot.rank == 10 and p.slot.before_s == pytest.approx(10 * (0.8 + 7 / 18.5))
    # 16 vehicles: 12 + 4; green 10 s (red 35 s), 8 vehicles: one group of 8; 600 m, yellow 3 s, 14
    # vehicles: 9 + 5
    for over, idx, group, rank in (({"platoon.vehicles": 16}, 12, 1, 0),
                                   ({"signals.red_s": 35.0, "signals.green_s": 10.0}, 7, 0, 7),
                                   ({"platoon.vehicles": 14, "corridor.signal_spacing_m": 600.0,
                                     "signals.yellow_s": 3.0}, 9, 1, 0)):
        p = _planner(corridor8, idx, **over)
        assert p.overflow and (p.slot.group, p.slot.rank) == (group, rank), over
    # in traffic mode no groups, and mpc.overflow = false: nothing changes
    for over in ({"mpc.traffic": "on"}, {"mpc.overflow": False}):
        p = _planner(corridor8, 11, **{"platoon.vehicles": 12, **over})
        assert not p.overflow, over
    assert p.slot == slot(11, 12, 15.0, h, 0.25, 1.0, True, h + 0.2) and p.slot.group == 1


def test_valley_profile_covers_the_leg():
    # from 18.5 m/s at (0 s, 0 m) to (30 s, 400 m) at 15 m/s, slowing at 1 m/s^2, ramping at 2.6 m/s^2:
    # D(c) = 30 c + (18.5 - c)^2 / 2 + (15 - c)^2 / 5.2 = 400: 0.69231 c^2 + 5.73077 c - 185.6058 = 0,
    # c = (-5.73077 + sqrt(546.827)) / 1.38462 = 12.750 m/s
    ts = np.arange(0.0, 30.0 + 1e-9, 0.001)
    sp = np.asarray(valley_speeds(0.0, 0.0, 18.5, 30.0, 400.0, 15.0, 1.0, 2.6, ts))
    a, b, cc = 0.5 + 1 / 5.2, 30.0 - 18.5 - 15.0 / 2.6, 18.5 ** 2 / 2 + 15.0 ** 2 / 5.2 - 400.0
    c = (-b + math.sqrt(b * b - 4 * a * cc)) / (2 * a)
    assert sp.min() == pytest.approx(c, abs=1e-6) and c == pytest.approx(12.750, abs=0.001)
    assert np.trapezoid(sp, ts) == pytest.approx(400.0, abs=0.01)
    assert sp[-1] == pytest.approx(15.0, abs=0.01) and sp[0] == pytest.approx(18.5)
    assert np.diff(sp).min() >= -1.0 * 0.001 - 1e-9 and np.diff(sp).max() <= 2.6 * 0.001 + 1e-9
    # a leg that no ramp pair fits: None
    assert valley_speeds(0.0, 0.0, 18.5, 1.0, 50.0, 5.0, 1.0, 2.6, ts) is None


def _glosa(shared_run, sc):
    # a fresh interpreter: libsumo keeps GLOSA's explicit device ids per process (tests/test_bound_platoon.py)
    return shared_run(sc, "glosa", 300.0, fresh=True)


# seed 1, 3 lights, measured 22 Dec 2026: mpc 119.8 s / 81.6 g against glosa@300 123.1 s / 99.1 g
# (12 vehicles); 124.5 s / 85.0 g against 130.0 s / 103.8 g (16 vehicles); 124.7 s / 87.2 g against
# 130.0 s / 110.6 g (green 10 s); 129.1 s / 95.4 g against 132.1 s / 116.5 g (600 m, yellow 3 s, 14
# vehicles; 131.7 s / 97.5 g and one stop of the 9th vehicle before its followers took the group
# front's planned launch delay for their leader's crossing, cosim.planner.mpc_reference.Planner._aligned)
PLANS = {
    "12 vehicles, green 15 s": ({"platoon.vehicles": 12}, 0),
    "16 vehicles, green 15 s": ({"platoon.vehicles": 16}, 0),
    "8 vehicles, green 10 s": ({"platoon.vehicles": 8, "signals.red_s": 35.0, "signals.green_s": 10.0}, 0),
    "14 vehicles, 600 m, yellow 3 s": ({"platoon.vehicles": 14, "corridor.signal_spacing_m": 600.0,
                                        "signals.yellow_s": 3.0}, 0),
}


@pytest.mark.parametrize("name", list(PLANS))
def test_overflowing_plans_against_glosa(name, corridor8, shared_run):
    over, stops = PLANS[name]
    sc = small(corridor8, **over)
    res = shared_run(sc, "mpc")
    v, summ = res.vehicles, res.summary
    assert len(v) == sc.platoon.vehicles and np.isfinite(v["exit_time_s"]).all()
    assert (v["red_light_violations"] == 0).all() and (v["collisions"] == 0).all(), name
    assert v["stops"].sum() <= stops, (name, v["stops"].tolist())
    assert summ["total_platoon_bound_violations"] == 0, name
    g = _glosa(shared_run, sc).vehicles
    assert v["stops"].sum() <= g["stops"].sum(), name
    assert v["travel_time_s"].mean() <= g["travel_time_s"].mean(), (name, v["travel_time_s"].mean(),
                                                                    g["travel_time_s"].mean())
    assert v["fuel_sumo_g"].mean() <= 0.90 * g["fuel_sumo_g"].mean(), name


def test_two_lights_in_one_green_keeps_the_split_group_together(corridor8, shared_run):
    # red 15 s / green 30 s, 500 m: at 20 m/s a vehicle crossing a light early in its green reaches the
    # next one 25 s later in the same green. The front three pass two lights per green; the others
    # fall a cycle behind at light 3 and head what is left of the group. Their followers take their
    # leader's crossing from the leader's announced gate (the leader's slot offset, fixed when the
    # platoon was sized, put it 7 s late and made the followers give up light 5's green: measured
    # 160.36 s mean travel, 3 vehicles a cycle behind the front at light 5, against 155.42 s and 2).
    sc = corridor8.with_overrides({"corridor.signal_count": 5, "sim.duration_s": 400.0,
                                   "signals.red_s": 15.0, "signals.green_s": 30.0})
    res = shared_run(sc, "mpc")
    v = res.vehicles
    assert (v["red_light_violations"] == 0).all() and (v["collisions"] == 0).all() and v["stops"].sum() == 0
    assert res.summary["total_platoon_bound_violations"] == 0
    c = pd.read_csv(res.out_dir / "crossings.csv")
    last = c[c["tls_id"] == "J5"].set_index("vehicle_id")["time_s"]
    front = last["v0"]
    assert int((last > front + 15.0).sum()) <= 2, last.sort_values().tolist()
    g = _glosa(shared_run, sc).vehicles
    assert v["travel_time_s"].mean() < g["travel_time_s"].mean() - 1.0, (v["travel_time_s"].mean(),
                                                                          g["travel_time_s"].mean())
    assert v["fuel_sumo_g"].mean() <= 0.90 * g["fuel_sumo_g"].mean()


@pytest.mark.parametrize("name", ["12 vehicles, green 15 s", "8 vehicles, green 10 s",
                                  "14 vehicles, 600 m, yellow 3 s"])
def test_full_corridor_overflow_within_one_percent_of_the_bound(name, corridor8, shared_run):
    # The full corridor (10 lights), seed 1: every vehicle's travel time within 1 % of its platoon-aware
    # bound (issue 14). Measured 22 Dec 2026, worst vehicle: 1.0066 (v11), 1.0051 (v7), 1.0053 (v8);
    # before the overflow profile aimed followers at their gate's earliest slot and sized groups at the
    # log's green end: 1.0060 with 11 + 1 vehicles, 1.0904 (v7 a cycle behind), 1.0874 (v8: one stop).
    over, _ = PLANS[name]
    res = shared_run(corridor8.with_overrides(over), "mpc")
    v = res.vehicles
    assert (v["red_light_violations"] == 0).all() and (v["collisions"] == 0).all() and v["stops"].sum() == 0
    assert res.summary["total_platoon_bound_violations"] == 0
    ratio = v["travel_time_s"] / v["platoon_travel_time_lb_s"]
    assert (ratio <= 1.01).all(), (name, ratio.round(4).tolist())
