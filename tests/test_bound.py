"""Travel-time lower bound against hand calculations."""

from __future__ import annotations

import math

import pytest

from cosim.results.bound import Light, entry_time_lb, exit_time_lb, free_flow


def plan(positions, offsets, red=30.0, green=15.0, horizon=2000.0):
    cyc = red + green
    out = []
    for x, off in zip(positions, offsets):
        wins = tuple((off + red + n * cyc, off + cyc + n * cyc) for n in range(-2, int(horizon / cyc)))
        out.append(Light(x, wins))
    return out


def test_free_flow_kinematics():
    # 12 -> 20 m/s at 2 m/s^2: 4 s over 64 m, then cruise 436 m / 20 = 21.8 s.
    t, v = free_flow(500.0, 12.0, 20.0, 2.0)
    assert t == pytest.approx(25.8) and v == 20.0
    # Short distance: never reaches v_max; v = sqrt(144 + 2*2*20) = sqrt(224).
    t, v = free_flow(20.0, 12.0, 20.0, 2.0)
    assert v == pytest.approx(math.sqrt(224.0)) and t == pytest.approx((math.sqrt(224.0) - 12.0) / 2.0)


def test_corridor8_bound_is_435_s():
    # Light 1 at 500 m reached freely at ~25.5 s, red until 30 -> cross at 30 with 20 m/s; every next
    # light is 25 s away, lands in red (45-75, 90-120, ...) and is crossed at the next onset: 30 + 45 k.
    lights = plan([500.0 * k for k in range(1, 11)], [0.0] * 10)
    t_exit, crossings = exit_time_lb(0.0, 12.849, lights, 5000.0, 20.0, 2.6)
    assert crossings == pytest.approx([30.0 + 45.0 * k for k in range(10)])
    assert t_exit == pytest.approx(435.0)


def test_green_wave_bound():
    # Offsets step 25 s = 500 m / 20 m/s: after waiting for the first onset the vehicle rides the wave.
    lights = plan([500.0 * k for k in range(1, 11)], [25.0 * k for k in range(10)])
    t_exit, crossings = exit_time_lb(0.0, 12.0, lights, 5000.0, 20.0, 2.6)
    assert t_exit == pytest.approx(30.0 + 225.0)


def test_arrival_at_the_end_of_green_counts_as_missed():
    # Green [9, 24) at 500 m; at 20 m/s the vehicle arrives at 25 s (missed) -> next green at 54 s.
    lights = plan([500.0], [-21.0])
    t_exit, crossings = exit_time_lb(0.0, 20.0, lights, 500.0, 20.0, 2.6)
    assert crossings == [54.0] and t_exit == 54.0
    # Green [9, 25.5): arrival at 25 s is inside, crossed on the fly at full speed.
    lights = plan([500.0], [-20.5], red=30.0, green=16.0)
    assert exit_time_lb(0.0, 20.0, lights, 500.0, 20.0, 2.6)[0] == pytest.approx(25.0)


def test_follower_entry_bound():
    assert entry_time_lb(-40.0, 20.0, 20.0, 2.6) == pytest.approx(2.0)
    assert entry_time_lb(0.0, 5.0, 20.0, 2.6) == 0.0
