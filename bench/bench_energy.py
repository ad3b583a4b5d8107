"""Energy stage (issue 4): Q-learning's 10 000 iterations and the DP over one vehicle's full trace.

Data: a real corridor8 ``ccc`` run (SUMO), its platoon TPM and its front vehicle's trace (~870 steps).

* ``qlearning``: the paper's schedule (10 000 transitions) on the paper-design MDP (SOC x demand bin,
  21 SOC points so that pymdptoolbox's dense matrices stay small) against pymdptoolbox's QLearning
  (10 000 iterations, the toolbox the paper used) on the very same MDP (dense P, reward = -cost).
  Target: at least 20x faster. The ``rl`` design's synchronous schedule (every (s, a) per sweep) is
  timed too, against the same pymdptoolbox run, for scale.
* ``dp``: every DP pass (201 SOC points on [0.4, 0.8], then 201 on a +-0.02 and a +-0.005 band) plus
  the forward pass, against a textbook DP of the same model: a Python loop over the SOC grid, numpy over the
  throttle grid, one powertrain call per (step, SOC point); measured on the last 40 steps and scaled
  to the trace length. Target: well under 1 s.
"""

from __future__ import annotations

import dataclasses
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
REPEATS = 3


def _median_time(fn, repeats: int = REPEATS) -> float:
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return statistics.median(out)


def _textbook_dp_s(pt, drives, n_soc: int, steps: int) -> float:
    """Seconds per step of a per-SOC-point loop DP (reference), over the last ``steps`` steps."""
    from cosim.energy.powertrain import Drive

    soc = np.linspace(pt.soc_min, pt.soc_max, n_soc)
    v = np.zeros(n_soc)
    rows = drives.rows()[-steps:]
    t0 = time.perf_counter()
    for row in reversed(rows):
        new = np.empty(n_soc)
        for i, s in enumerate(soc):
            st = pt.battery(s, Drive(**{f.name: getattr(row, f.name) for f in dataclasses.fields(Drive)}))
            q = row.fuel_gps * pt.dt_s + np.interp(st.soc_next, soc, v)
            new[i] = np.min(np.where(st.feasible, q, 1e7))
        v = new
    return (time.perf_counter() - t0) / steps


def run() -> dict:
    import mdptoolbox.mdp

    from cosim.settings.config import load_scenario
    from cosim.energy.demand import read_run
    from cosim.energy.dp import solve_dp, dp_rollout
    from cosim.energy.mdp import build_mdp, dense_mdp, designs
    from cosim.energy.powertrain import Powertrain
    from cosim.energy.qlearning import q_learning_paper, q_learning_sync
    from cosim.energy.rollout import Drives
    from cosim.energy.tpm import DemandGrid, estimate_tpm
    from cosim.runner import run_once

    with tempfile.TemporaryDirectory() as d:
        res = run_once(load_scenario(ROOT / "scenarios" / "corridor8.toml"), "ccc", Path(d) / "run")
        sc, traces, _, _ = read_run(res.out_dir)
    cfg = dataclasses.replace(sc.energy, rl_soc_points=21)
    pt = Powertrain.from_config(cfg, sc.sim.step_s)
    tpm = estimate_tpm(traces, DemandGrid.from_config(cfg))

    # ---- Q-learning, 10 000 iterations -------------------------------------------------------------
    paper = build_mdp(pt, tpm, cfg, designs(cfg)["rl_paper"])
    p, r = dense_mdp(paper)
    ours_s = _median_time(lambda: q_learning_paper(paper, np.random.default_rng(1), 10000))

    def toolbox():
        np.random.seed(1)
        mdptoolbox.mdp.QLearning(p, -r, paper.discount, n_iter=10000).run()

    toolbox_s = _median_time(toolbox)
    rl = build_mdp(pt, tpm, sc.energy, designs(sc.energy)["rl"])
    sync_s = _median_time(lambda: q_learning_sync(rl, np.random.default_rng(1), sc.energy.rl_sweeps))

    # ---- DP over the front vehicle's trace ---------------------------------------------------------
    tr = traces[0]
    drives = Drives.of_trace(pt, tr)
    n_soc = sc.energy.dp_soc_points

    def dp():
        sol = solve_dp(pt, drives, cfg.soc_initial, n_soc, cfg.dp_marginal_delta_soc, cfg.dp_refine_points,
                       cfg.dp_refine_half_width, cfg.dp_refine_passes)
        return dp_rollout(pt, drives, sol, cfg.soc_initial)

    dp_s = _median_time(dp)
    textbook_s = _textbook_dp_s(pt, drives, n_soc, 40) * len(tr)
    return {
        "qlearning": {
            "mdp_states": paper.n_states, "mdp_actions": int(paper.shape[2]), "iterations": 10000,
            "paper_schedule_s": ours_s, "reference_pymdptoolbox_qlearning_s": toolbox_s,
            "speedup": toolbox_s / ours_s, "target_speedup": 20.0,
            "rl_sync_schedule": {"states": rl.n_states, "actions": int(rl.shape[2]), "sweeps": sc.energy.rl_sweeps,
                                 "updates": int(sc.energy.rl_sweeps * rl.allowed.sum()), "seconds": sync_s,
                                 "ratio_to_pymdptoolbox_10k": sync_s / toolbox_s}},
        "dp": {
            "steps": len(tr), "soc_points": n_soc, "refine_points": cfg.dp_refine_points,
            "refine_passes": cfg.dp_refine_passes, "actions": pt.throttle.size,
            "dp_s": dp_s, "reference_textbook_dp_s": textbook_s, "speedup": textbook_s / dp_s,
            "reference_note": "per-SOC-point loop DP, 40 steps measured, scaled to the trace",
            "target_s": 1.0},
        "paper_mpc_plus_rl_s_per_vehicle": 43.5,
    }
