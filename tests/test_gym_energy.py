"""``cosim/EnergySplit-v0``: gymnasium's checker, the DP optimum replayed through the environment gives
the DP's fuel (and the energy stage's), the Box variant, masks and reproducible resets."""

from __future__ import annotations

import gymnasium
import numpy as np
import pandas as pd
import pytest
from gymnasium.utils.env_checker import check_env

import cosim.gym  # noqa: F401  (registers the environments)
from cosim.energy.engine import count_starts
from cosim.energy.stage import run_energy
from tests.test_energy_synth import synthetic_steps, write_run


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    folder = write_run(tmp_path_factory.mktemp("gym_energy") / "run", synthetic_steps(2))
    run_energy(folder)
    return folder, pd.read_csv(folder / "energy" / "energy.csv")


def _replay(env, vid: str, actions) -> tuple[float, dict, list]:
    obs, info = env.reset(seed=3, options={"vehicle_id": vid})
    total, obs_seq = 0.0, [obs]
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        total += r
        obs_seq.append(obs)
        assert info["action_valid"] and not trunc
    assert term
    return total, info, obs_seq


def test_env_checker_passes_for_both_action_types(run):
    folder, _ = run
    for name in ("cosim/EnergySplit-v0", "cosim/EnergySplitBox-v0"):
        env = gymnasium.make(name, run_dir=folder, compute_dp=False)
        check_env(env.unwrapped, skip_render_check=True)
        env.close()


def test_dp_actions_through_the_env_give_the_dp_fuel(run):
    folder, table = run
    env = gymnasium.make("cosim/EnergySplit-v0", run_dir=folder).unwrapped
    dp = table[table.strategy == "dp"].set_index("vehicle_id")
    for vid in ("v0", "v1"):
        acts = env.dp_actions(vid)
        _, info, obs = _replay(env, vid, acts)
        # the environment's DP optimum is the energy stage's (same trace, settings and code)
        assert info["dp_fuel_g"] == pytest.approx(dp.loc[vid, "fuel_g"], rel=1e-12)
        assert info["dp_fuel_corrected_g"] == pytest.approx(dp.loc[vid, "fuel_corrected_g"], rel=1e-12)
        # ... and its actions, stepped through the environment, burn exactly that fuel and end at its SOC
        assert info["fuel_g"] == pytest.approx(info["dp_fuel_g"], rel=1e-12)
        assert info["soc"] == pytest.approx(dp.loc[vid, "soc_final"], abs=1e-12)
        assert abs(info["gap_to_dp_pct"]) < 1e-9
        assert info["engine_starts"] == dp.loc[vid, "engine_starts"] == count_starts(env.pt.throttle[acts])
        assert info["invalid_actions"] == 0
        # observations: SOC, demand [kW], speed, engine on, progress
        obs = np.stack(obs)
        assert obs.dtype == np.float32 and obs[0, 0] == pytest.approx(0.6) and obs[-1, 4] == 1.0
        assert ((obs[1:, 3] > 0) == (env.pt.throttle[acts] > 0)).all()


def test_box_variant_and_invalid_actions(run):
    folder, _ = run
    disc = gymnasium.make("cosim/EnergySplit-v0", run_dir=folder, vehicle_id="v0").unwrapped
    box = gymnasium.make("cosim/EnergySplitBox-v0", run_dir=folder, vehicle_id="v0", compute_dp=False).unwrapped
    acts = disc.dp_actions("v0")
    _, info_d, _ = _replay(disc, "v0", acts)
    _, info_b, _ = _replay(box, "v0", [np.array([disc.pt.throttle[a]], dtype=np.float32) for a in acts])
    # the continuous throttle is evaluated exactly (float32 grid values): the same fuel to 1e-6
    assert info_b["fuel_g"] == pytest.approx(info_d["fuel_g"], rel=1e-6)
    # full throttle at a standstill is not allowed: replaced by an allowed action and penalised
    disc.reset(seed=0)
    mask = disc._info()["action_mask"]
    bad = int(np.flatnonzero(mask == 0)[-1])
    _, r, _, _, info = disc.step(bad)
    assert not info["action_valid"] and info["invalid_actions"] == 1 and r <= -5.0


def test_reset_with_a_seed_reproduces_the_episode(run):
    folder, _ = run
    env = gymnasium.make("cosim/EnergySplit-v0", run_dir=folder, compute_dp=False)
    seqs = []
    for _ in range(2):
        obs, info = env.reset(seed=11)
        env.action_space.seed(11)
        out = [obs]
        for _ in range(40):
            obs, r, *_ = env.step(env.action_space.sample())
            out.append(np.append(obs, r))
        seqs.append((info["vehicle_id"], np.concatenate(out)))
    assert seqs[0][0] == seqs[1][0]
    np.testing.assert_array_equal(seqs[0][1], seqs[1][1])
