"""Planner constants derived from the road and the vehicle instead of fitted keys (issue 28 item 3)."""

from __future__ import annotations

import dataclasses
import math

import pytest

from cosim.results.bound import launch_time_s
from cosim.planner.mpc_exit import launch_speed_mps
from cosim.planner.settings import MPCConfig


def _time_from_launch_s(v_e: float, distance_m: float, decel: float, vmax: float, amax: float) -> float:
    """Free flow at a_max up to v_max over v_e^2 / (2 b) + distance, from v_e (cosim.results.bound.launch_time_s)."""
    d = v_e ** 2 / (2.0 * decel) + distance_m
    d_acc = (vmax ** 2 - v_e ** 2) / (2.0 * amax)
    if d >= d_acc:
        return (vmax - v_e) / amax + (d - d_acc) / vmax
    return (math.sqrt(v_e ** 2 + 2.0 * amax * d) - v_e) / amax


@pytest.mark.parametrize("vmax, amax, decel", [(20.0, 2.6, 4.5), (13.89, 2.6, 4.5), (16.7, 1.5, 3.0),
                                               (25.0, 3.0, 7.5)])
def test_launch_speed_reaches_a_far_line_soonest(vmax, amax, decel):
    v = launch_speed_mps(vmax, amax, decel)
    assert 0.0 < v < vmax
    d = 400.0                                # far enough that v_max is reached on the way
    best = launch_time_s(d, decel, vmax, amax) + 2e-3
    assert _time_from_launch_s(v, d, decel, vmax, amax) == pytest.approx(best, abs=2e-4)
    for dv in (-1.0, 1.0):                   # a launch 1 m/s off either way arrives later
        assert _time_from_launch_s(v + dv, d, decel, vmax, amax) > best + 1e-3


def test_corridor8_launch_speed():
    assert launch_speed_mps(20.0, 2.6, 4.5) == pytest.approx(12.676, abs=1e-3)


def test_removed_keys_are_gone():
    names = {f.name for f in dataclasses.fields(MPCConfig)}
    assert not names & {"overflow_launch_mps", "exit_accel_mps2", "exit_go_accel_mps2"}
