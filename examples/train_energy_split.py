"""Train a stable-baselines3 agent on ``cosim/EnergySplit-v0`` and compare it with the energy stage's
strategies and the DP optimum of the same traces.

    pip install torch==2.13.0        # CPU build first (a bare 'torch' may pull a multi-GB CUDA build)
    pip install -e .[rl]
    cosim run scenarios/corridor8.toml -c mpc --out runs/c8-mpc && cosim energy runs/c8-mpc
    python examples/train_energy_split.py runs/c8-mpc --timesteps 100000

The agent trains on every vehicle's trace of the run (one episode = one vehicle, drawn at random),
then is evaluated deterministically on each; the table gives its SOC-corrected fuel (engine starts
included), its gap to the DP optimum of the same trace (``info`` of the environment) and, when
RUN/energy/energy.csv exists, the gaps of the stage's RL, MPC-EMS and rule on the same vehicles.
The agent is trained and evaluated on the same traces: an optimistic, in-sample comparison.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import gymnasium
import numpy as np
import pandas as pd

import cosim.gym  # noqa: F401  (registers the environments)


def evaluate(model, env) -> pd.DataFrame:
    rows = []
    for vid in sorted(env.unwrapped.traces):
        obs, info = env.reset(options={"vehicle_id": vid})
        done = False
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, _, term, trunc, info = env.step(action)
            done = term or trunc
        rows.append({"vehicle_id": vid, "fuel_corrected_g": info["fuel_corrected_g"],
                     "gap_to_dp_pct": info["gap_to_dp_pct"], "engine_starts": info["engine_starts"],
                     "invalid_actions": info["invalid_actions"], "dp_fuel_corrected_g": info["dp_fuel_corrected_g"]})
    return pd.DataFrame(rows).set_index("vehicle_id")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("run_dir", help="an mpc or ccc run folder")
    ap.add_argument("--timesteps", type=int, default=100_000)
    ap.add_argument("--algo", choices=("ppo", "dqn"), default="ppo")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()

    from stable_baselines3 import DQN, PPO

    env = gymnasium.make("cosim/EnergySplit-v0", run_dir=args.run_dir)
    algo = PPO if args.algo == "ppo" else DQN
    model = algo("MlpPolicy", env, seed=args.seed, verbose=0)
    t0 = time.perf_counter()
    model.learn(total_timesteps=args.timesteps)
    train_s = time.perf_counter() - t0
    res = evaluate(model, env)
    csv = Path(args.run_dir) / "energy" / "energy.csv"
    if csv.is_file():
        stage = pd.read_csv(csv).pivot(index="vehicle_id", columns="strategy", values="gap_to_dp_pct")
        for s in ("rl", "mpc_ems", "rule"):
            if s in stage.columns:
                res[f"{s}_gap_pct"] = stage[s]
    pd.set_option("display.width", 160)
    print(res.round(3).to_string())
    print(f"{args.algo} {args.timesteps} steps in {train_s:.0f} s: mean gap to DP {res.gap_to_dp_pct.mean():.2f} % "
          f"(max {res.gap_to_dp_pct.max():.2f} %), {res.engine_starts.mean():.1f} engine starts per vehicle, "
          f"{int(res.invalid_actions.sum())} invalid actions")


if __name__ == "__main__":
    np.set_printoptions(precision=3)
    main()
