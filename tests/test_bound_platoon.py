"""The platoon-aware lower bound (cosim.results.bound.platoon_exit_times_lb, min_crossing_headway_s) against
hand calculations, and in real SUMO runs: no vehicle of any controller crosses a line before it."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest

from cosim.results.bound import (Light, crossing_windows, launch_time_s, min_crossing_headway_s, own_exit_time_lb,
                         platoon_exit_times_lb)
from cosim.results.metrics import platoon_headway_s
from tests.conftest import small


def run(shared_run, sc, ctrl, rng=None):
    """One shared run; GLOSA in a fresh interpreter: libsumo keeps the device's explicit ids per process,
    and a later test of this worker that starts SUMO's GLOSA by hand (tests/test_external.py) would
    inherit them."""
    return shared_run(sc, ctrl, rng, fresh=ctrl == "glosa")


def test_least_crossing_headway_by_hand():
    # L 5 m, S0 2 m, t_hw 0.8 s, v_max 20 m/s, a_max 2.6 m/s^2, dt 0.5 s. The worst case: the leader
    # crosses at the end of a step in which the follower moved at 17.4 m/s (= v_max - 2 a dt) with the
    # gap at its rule, 2 + 0.8 * 17.4 = 15.92 m: the follower has 5 + 15.92 = 20.92 m to go, covers
    # 18.7 * 0.5 = 9.35 m and 20 * 0.5 = 10 m in the next two steps and the last 1.57 m at 20 m/s in
    # 0.0785 s: 1.0785 s, less the 2 ms kept for the grid's resolution.
    h = min_crossing_headway_s(5.0, 2.0, 0.8, 20.0, 2.6, 0.5)
    assert h == pytest.approx(1.0785 - 0.002, abs=1e-9)
    # below the steady following headway at v_max, t_hw + (L + S0) / v_max = 1.15 s, and below the
    # continuous-time minimum t_hw + (L + S0) / v_max - a t_hw^2 / (2 v_max) = 1.1084 s (an Euler step
    # jumps by a dt at once)
    assert h < 1.1084 < 1.15
    # with tiny steps it tends to the continuous minimum
    assert min_crossing_headway_s(5.0, 2.0, 0.8, 20.0, 2.6, 0.05) == pytest.approx(1.1084, abs=0.006)
    # without acceleration room (v_max reached in one step from any speed >= v_max - a dt) and no time
    # headway: L + S0 = 7 m at 20 m/s = 0.35 s
    assert min_crossing_headway_s(5.0, 2.0, 0.0, 20.0, 2.6, 0.5) == pytest.approx(0.35 - 0.002, abs=1e-9)


def lights_2():
    # light 1 at 500 m: green [30, 33), [75, 78), ...; light 2 at 1000 m: 25 s later (a green wave at
    # 20 m/s): [55, 58), [100, 103), ... Logged crossings may fall in [a - dt, b - dt) (dt = 0.5 s).
    return [Light(500.0, tuple((30.0 + 45 * n, 33.0 + 45 * n) for n in range(5))),
            Light(1000.0, tuple((55.0 + 45 * n, 58.0 + 45 * n) for n in range(5)))]


def test_three_vehicles_two_lights_by_hand():
    # v_max 20, a_max 2, dt 0.5, h 1.5 s. Entries at 0, 1, 2 s with 19 m/s: each bound starts from
    # min(19 + 2 * 0.5, 20) = 20 m/s, so a leg of 500 m takes 25 s.
    # v0: 500 m at 25 s, light 1 opens for crossings at 29.5 -> 29.5; light 2 at 54.5, in [54.5, 57.5).
    # v1: own 26 -> 29.5; behind v0: 29.5 + 1.5 = 31.0, inside [29.5, 32.5) -> 31.0; light 2: 31 + 25
    #     = 56.0 (= 54.5 + 1.5) -> 56.0.
    # v2: own 29.5; behind v1: 32.5, the end of the window (the last step's row would be red) -> next
    #     window from 74.5; light 2: 74.5 + 25 = 99.5 -> 99.5. Its own bound stays 54.5.
    lb = platoon_exit_times_lb([(0.0, 19.0), (1.0, 19.0), (2.0, 19.0)], lights_2(), 1000.0, 20.0, 2.0, 0.5, 1.5)
    assert [c for _, c in lb] == [pytest.approx([29.5, 54.5]), pytest.approx([31.0, 56.0]),
                                  pytest.approx([74.5, 99.5])]
    assert [e for e, _ in lb] == pytest.approx([54.5, 56.0, 99.5])
    assert own_exit_time_lb(2.0, 19.0, lights_2(), 1000.0, 20.0, 2.0, 0.5) == pytest.approx(54.5)
    # the segment end 200 m past light 2 is one more line with the headway: 64.5, 66.0 (= 64.5 + 1.5,
    # v1's own 56 + 10 is earlier), 109.5
    lb = platoon_exit_times_lb([(0.0, 19.0), (1.0, 19.0), (2.0, 19.0)], lights_2(), 1200.0, 20.0, 2.0, 0.5, 1.5)
    assert [e for e, _ in lb] == pytest.approx([64.5, 66.0, 109.5])


def test_launch_envelope_by_hand():
    # SUMO's red-light rule: at the last red decision a vehicle with next-step speed v is at least
    # v^2 / (2 b) short of the line. b 4.5, a_max 2, v_max 20, 500 m to the next line: the best launch
    # speed is v_max b / (a + b) = 13.846 m/s, 21.302 m short; it reaches v_max after 3.077 s and
    # 52.071 m, and the remaining 469.231 m take 23.462 s: 26.538 s = D / v_max + v_max / (2 (a + b)),
    # less the grid's 2 ms. Any other launch is later (slower: late at v_max; faster: farther back).
    t = launch_time_s(500.0, 4.5, 20.0, 2.0)
    assert t == pytest.approx(500.0 / 20.0 + 20.0 / (2 * 6.5) - 0.002, abs=2e-4)
    assert t == pytest.approx(26.5385 - 0.002, abs=2e-4)
    # without the rule (b infinite) there is no envelope
    assert launch_time_s(500.0, math.inf, 20.0, 2.0) == 0.0
    # Three vehicles as in test_three_vehicles_two_lights_by_hand, now with b = 4.5: the envelope counts
    # from one step before light 1's first logged crossing, 29.5 - 0.5 = 29.0 s (one step earlier than
    # SUMO's last red decision can be, which only lowers the bound).
    # v0: light 2 at 29.0 + 26.5365 = 55.5365 (was 54.5: credited v_max on the line at the onset);
    # v1: light 1 31.0 (as before), light 2 max(31 + 25, 55.5365 + 1.5) = 57.0365, inside [54.5, 57.5);
    # v2: light 1 74.5 (next window), light 2 74.0 + 26.5365 = 100.5365 (was 99.5).
    lb = platoon_exit_times_lb([(0.0, 19.0), (1.0, 19.0), (2.0, 19.0)], lights_2(), 1000.0, 20.0, 2.0, 0.5, 1.5,
                               decel_mps2=4.5)
    assert [c for _, c in lb] == [pytest.approx([29.5, 55.5365], abs=2e-4), pytest.approx([31.0, 57.0365], abs=2e-4),
                                  pytest.approx([74.5, 100.5365], abs=2e-4)]
    # the same with b = inf is the bound without the envelope
    assert platoon_exit_times_lb([(0.0, 19.0), (1.0, 19.0), (2.0, 19.0)], lights_2(), 1000.0, 20.0, 2.0, 0.5,
                                 1.5) == platoon_exit_times_lb([(0.0, 19.0), (1.0, 19.0), (2.0, 19.0)], lights_2(),
                                                               1000.0, 20.0, 2.0, 0.5, 1.5, decel_mps2=math.inf)


def test_two_vehicles_slow_entry_by_hand():
    # The follower enters at 5 s with 4 m/s and a_max 2, dt 0.5: it starts from 5 m/s, reaches 20 m/s
    # after 7.5 s and 93.75 m, and 500 m at 5 + 7.5 + 406.25 / 20 = 32.8125 s, past the end of light
    # 1's window [29.5, 32.5) -> 74.5 (the front, entry 0 s at 20 m/s, crosses at 29.5: the headway does
    # not bind). At 500 m it can be at v_max, so light 2 comes 74.5 + 25 = 99.5, inside [99.5, 102.5).
    lb = platoon_exit_times_lb([(0.0, 20.0), (5.0, 4.0)], lights_2(), 1000.0, 20.0, 2.0, 0.5, 1.5)
    assert lb[1][1] == pytest.approx([74.5, 99.5])
    assert lb[1][0] == pytest.approx(own_exit_time_lb(5.0, 4.0, lights_2(), 1000.0, 20.0, 2.0, 0.5))


def test_a_vehicle_that_never_entered_is_skipped():
    # v1 never reached x = 0 (NaN): v2 chains to v0, so its light-1 crossing is 29.5 + 1.5 = 31.0
    lb = platoon_exit_times_lb([(0.0, 19.0), (math.nan, math.nan), (2.0, 19.0)], lights_2(), 1000.0, 20.0, 2.0,
                               0.5, 1.5)
    assert math.isnan(lb[1][0]) and lb[2][1] == pytest.approx([31.0, 56.0])


def test_never_below_the_own_bound_nor_the_leader_plus_headway():
    rng = random.Random(3)
    for _ in range(30):
        red, green, dt = rng.uniform(10, 40), rng.uniform(5, 30), rng.choice((0.1, 0.5, 1.0))
        off = [rng.uniform(0, 45) for _ in range(3)]
        lights = [Light(400.0 * (k + 1), tuple((off[k] + red + n * (red + green), off[k] + (n + 1) * (red + green))
                                               for n in range(-1, 40))) for k in range(3)]
        entries = sorted((rng.uniform(0, 20), rng.uniform(0, 20)) for _ in range(6))
        h = rng.uniform(0.5, 2.0)
        lb = platoon_exit_times_lb(entries, lights, 1300.0, 20.0, 2.6, dt, h, decel_mps2=rng.choice((4.5, math.inf)))
        for i, ((t0, v0), (exit_lb, at)) in enumerate(zip(entries, lb)):
            assert exit_lb >= own_exit_time_lb(t0, v0, lights, 1300.0, 20.0, 2.6, dt) - 1e-9
            if i:
                assert all(a >= b + h - 1e-9 for a, b in zip(at + [exit_lb], lb[i - 1][1] + [lb[i - 1][0]]))
            for k, tc in enumerate(at):     # every crossing lies in a window where a logged crossing may fall
                assert any(a <= tc < b for a, b in crossing_windows(lights[k].green_windows, dt))


@pytest.fixture(scope="module")
def corridor8_runs(corridor8, shared_run):
    return {c: run(shared_run, corridor8, c, 300.0 if c == "glosa" else None) for c in ("sumo", "glosa", "ccc", "mpc")}


def test_corridor8_no_controller_beats_the_platoon_bound(corridor8_runs, corridor8):
    h = platoon_headway_s(corridor8)
    assert h == pytest.approx(1.0515, abs=1e-9)    # S0 = 2 - 0.5 m: 20.42 m from 17.4 m/s, as above
    for ctrl, res in corridor8_runs.items():
        v, summ = res.vehicles, res.summary
        assert summ["total_platoon_bound_violations"] == 0, ctrl
        assert summ["lower_bound"]["platoon"]["platoon_bound_violations"] == 0, ctrl
        assert (v["exit_time_s"] >= v["platoon_exit_time_lb_s"]).all(), ctrl
        assert (v["platoon_exit_time_lb_s"] >= v["exit_time_lb_s"] - 1e-9).all(), ctrl
        assert np.allclose(v["platoon_travel_time_lb_s"], v["platoon_exit_time_lb_s"] - v["entry_time_s"])
    # corridor8: every vehicle's own bound exits at 434.5 s (light 10's window opens for crossings at
    # 435 - dt); behind the front, vehicle i exits no earlier than 434.5 + i h: 441.8605 s for v7
    v = corridor8_runs["mpc"].vehicles.set_index("vehicle_id")
    assert v["platoon_exit_time_lb_s"].to_numpy() == pytest.approx(434.5 + h * np.arange(8), abs=1e-9)
    p = corridor8_runs["mpc"].summary["lower_bound"]["platoon"]
    assert p["last_vehicle_id"] == "v7" and p["last_exit_time_lb_s"] == pytest.approx(441.8605, abs=1e-9)
    # the MPC sits within 1 % of the platoon bound on every vehicle (measured: at most 2.2 s over it)
    assert (v["travel_time_s"] <= 1.01 * v["platoon_travel_time_lb_s"]).all()


@pytest.mark.parametrize("name, over", [
    ("12 vehicles, green 15 s", {"platoon.vehicles": 12}),
    ("8 vehicles, green 10 s", {"platoon.vehicles": 8, "signals.red_s": 35.0, "signals.green_s": 10.0}),
    ("14 vehicles, 600 m, yellow 3 s", {"platoon.vehicles": 14, "corridor.signal_spacing_m": 600.0,
                                        "signals.yellow_s": 3.0}),
])
def test_overflowing_platoons_never_beat_the_bound(name, over, corridor8, shared_run):
    # three lights keep it short; the platoon does not fit one green, so the tail's bound waits a cycle
    sc = small(corridor8, **over)
    for ctrl, rng in (("mpc", None), ("glosa", 300.0), ("sumo", None), ("ccc", None)):
        res = run(shared_run, sc, ctrl, rng)
        assert res.summary["total_platoon_bound_violations"] == 0, (name, ctrl)
        assert res.summary["unfinished_vehicles"] == 0, (name, ctrl)


def test_a_crossing_before_the_bound_is_counted(corridor8):
    # two platoon vehicles on a 2-light plan (lights_2, h = platoon_headway_s = 1.0515 s): v1 crosses light
    # 1 at 30.0 s, only 0.5 s behind v0 (29.5 s): one line crossed before its bound (29.5 + 1.0515). At
    # light 2 v0's bound is the launch envelope from light 1 (b = 4.5 m/s^2, a_max 2.6):
    # 29.0 + 500 / 20 + 20 / (2 * 7.1) - 0.002 = 55.4065 s, and v1's that plus h
    from cosim.results.metrics import apply_platoon_bound
    sc = corridor8.with_overrides({"corridor.signal_count": 2, "platoon.vehicles": 2})
    rows = [{"vehicle_id": vid, "entry_time_s": t0, "entry_speed_mps": 19.0, "exit_time_lb_s": 54.5,
             "_crossings": cr, "_start": (0.0, -x0, 15.0)}
            for vid, t0, x0, cr in (("v0", 0.0, 0.0, [29.5, 55.5]), ("v1", 1.0, 20.0, [30.0, 57.0]))]
    apply_platoon_bound(rows, sc, lights_2())
    assert [r["platoon_bound_violations"] for r in rows] == [0, 1]
    assert rows[0]["platoon_exit_time_lb_s"] == pytest.approx(29.0 + 25.0 + 20.0 / 14.2 - 0.002, abs=2e-4)
    assert rows[1]["platoon_exit_time_lb_s"] == pytest.approx(29.0 + 25.0 + 20.0 / 14.2 - 0.002 + 1.0515, abs=2e-4)
