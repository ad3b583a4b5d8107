"""``cosim/CorridorSpeed-v0``: the MPC as a policy through the environment drives the same trajectory
as ``cosim run -c mpc`` for that vehicle, resets reload SUMO and replay exactly, SUMO's safe speed
overrides a reckless policy, gymnasium's checker, one SUMO per process, corridor8 by default."""

from __future__ import annotations

import gymnasium
import numpy as np
import pandas as pd
import pytest
from gymnasium.utils.env_checker import check_env

import cosim.gym  # noqa: F401  (registers the environments)
from cosim.sim.loop import LOG_COLUMNS
from cosim.planner.context import ControllerContext
from cosim.planner.registry import make_fleet
from cosim.runner import run_once
from tests.conftest import small

VID = "v1"


@pytest.fixture(scope="module")
def scenario(corridor8):
    return small(corridor8, **{"platoon.vehicles": 3, "corridor.signal_count": 2})


@pytest.fixture(scope="module")
def reference(scenario, tmp_path_factory):
    """``cosim run -c mpc`` of the same scenario (before the environment opens this process's SUMO)."""
    out = tmp_path_factory.mktemp("gym_corridor") / "mpc"
    run_once(scenario, "mpc", out, reuse=False, keep_sumo_outputs=False)
    return pd.read_parquet(out / "steps.parquet")


def _mpc_episode(env, seed):
    """Roll the MPC (a fleet of its own for the controlled vehicle) through the environment."""
    policy = make_fleet("mpc", ControllerContext.from_scenario(env.scenario))
    obs, info = env.reset(seed=seed)
    assert env.observation_space.contains(obs)
    total, steps = 0.0, 0
    while True:
        ob = info["observation"]
        cmd = policy.make_steps({VID: ob})[VID]
        obs, r, term, trunc, info = env.step(np.array([(cmd.speed_mps - ob.speed_mps) / ob.step_s]))
        total, steps = total + r, steps + 1
        if term or trunc:
            break
    log = pd.DataFrame(env.log(), columns=list(LOG_COLUMNS))
    return log[log.vehicle_id == VID].reset_index(drop=True), total, info, term


def test_mpc_as_a_policy_drives_the_cosim_run_trajectory(scenario, reference):
    ref = reference[reference.vehicle_id == VID].reset_index(drop=True)
    env = gymnasium.make("cosim/CorridorSpeed-v0", scenario=scenario, vehicle_id=VID, sumo_safe_speed=None).unwrapped
    try:
        first = _mpc_episode(env, scenario.seed)
        again = _mpc_episode(env, scenario.seed)           # reset = libsumo.load of the same run
    finally:
        env.close()
    log, total, info, term = first
    assert term and len(log) == len(ref) > 100
    np.testing.assert_allclose(log.time_s, ref.time_s)
    np.testing.assert_allclose(log.x_m, ref.x_m, atol=1e-9)
    np.testing.assert_allclose(log.speed_mps, ref.speed_mps, atol=1e-9)
    np.testing.assert_allclose(log.command_mps, ref.command_mps, atol=1e-9)
    # reward = -(SUMO fuel + time weight dt + penalties): no penalty for the MPC on this run
    assert info["fuel_g"] == pytest.approx(ref.fuel_sumo_mg.sum() / 1000.0, rel=1e-9)
    assert total == pytest.approx(-(info["fuel_g"] + 0.3 * 0.5 * len(log)), rel=1e-9)
    assert info["red_light_crossings"] == 0 and info["collisions"] == 0
    pd.testing.assert_frame_equal(again[0], log)


def test_safe_speed_overrides_a_reckless_policy_and_checker_passes(scenario, reference):
    env = gymnasium.make("cosim/CorridorSpeed-v0", scenario=scenario, vehicle_id=VID)
    u = env.unwrapped
    try:
        env.reset(seed=scenario.seed)
        other = gymnasium.make("cosim/CorridorSpeed-v0", scenario=scenario, vehicle_id="v2")
        with pytest.raises(RuntimeError, match="one SUMO per process"):
            other.reset(seed=1)
        other.close()
        overrides, penalty = 0, []
        for _ in range(40):                               # full throttle towards the leader 16 m ahead
            _, r, term, trunc, info = env.step(np.array([u.action_space.high[0]]))
            overrides += info["overridden"]
            penalty.append(-r - info["fuel_g"])
            assert not term
        assert overrides > 0 and info["collisions"] == 0
        lead = [r for r in u.log() if r[1] == VID and isinstance(r[7], float) and np.isfinite(r[7])]
        assert min(r[7] for r in lead) > 0.0                # SUMO kept a gap
        check_env(u, skip_render_check=True)
    finally:
        env.close()


def test_default_is_corridor8():
    env = gymnasium.make("cosim/CorridorSpeed-v0")
    try:
        u = env.unwrapped
        assert u.scenario.name == "corridor8" and u.scenario.platoon.vehicles == 8 and u.vehicle_id == "v1"
        assert u.action_space.low[0] == -u.scenario.vehicle.max_decel_mps2
    finally:
        env.close()
