"""The offline energy stage: a run folder in, fuel / SOC / power split of every strategy out.

``run_energy(run_dir)`` reads RUN_DIR/steps.parquet (in-segment rows) and RUN_DIR/manifest.json (the
scenario, hence ``[energy]`` settings and the seed), runs every strategy on every vehicle and writes
RUN_DIR/energy/ atomically:
  energy.csv     one row per vehicle and strategy (``STRATEGIES``)
  steps.parquet  one row per vehicle, strategy and step (``rollout.STEP_COLUMNS`` + time_s, ...)
  summary.json   settings, Q-learning convergence checks against value iteration (policy agreement,
                 value error, greedy loss) and, per vehicle, the corrected fuel of the exact
                 (value-iteration) policy of each design: how far the paper's design could get if
                 its 10 000 transitions had converged.
Every strategy faces the same engine model (:mod:`cosim.energy.engine`, ``engine_cost``): with the
default 'start' each engine start costs ``engine_start_g``, counted in ``fuel_g`` (``start_fuel_g`` is
that part) and reported as ``engine_starts`` and ``engine_starts_per_km``; 'paper' is the paper's cost.
``soc_lowest``/``soc_highest`` are the extreme SOC the strategy reached on the trace. The folder gets
the run folder's permissions.
Strategies: ``rl`` (the design that reaches the DP: :mod:`cosim.energy.mdp`), ``rl_paper`` (the
paper's state, reward and schedule), ``mpc_ems`` (:mod:`cosim.energy.mpc_ems`), ``dp`` (the optimum)
and ``rule`` (the thermostat). ``compute_s`` is each strategy's own time on this machine: learning or
tabulation (shared ones split evenly over the vehicles that use them) plus its rollout. Nothing here
imports SUMO or CasADi.
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from cosim.atomic import replace_folder
from cosim.energy.correction import corrected_fuel_g, equivalent_fuel_g, implied_efficiency
from cosim.energy.demand import Trace, read_run
from cosim.energy.dp import DPSolution, dp_score, solve_dp
from cosim.energy.engine import EngineModes
from cosim.energy.mdp import build_mdp, designs, value_iteration
from cosim.energy.mpc_ems import mpc_ems_score, tpm_tails
from cosim.energy.powertrain import Powertrain
from cosim.energy.qlearning import compare_with_vi, q_learning_paper, q_learning_sync
from cosim.energy.rollout import STEP_COLUMNS, Drives, Rollout, rollout_many
from cosim.energy.settings import EnergyConfig, check
from cosim.energy.strategies import lookahead_score, q_policy_score, rule_score
from cosim.energy.tpm import DemandGrid, estimate_tpm

STRATEGIES = ("rl", "rl_paper", "mpc_ems", "dp", "rule")
ENERGY_DIR = "energy"


@dataclass(frozen=True, eq=False)
class EnergyResult:
    table: pd.DataFrame
    steps: pd.DataFrame
    summary: dict


@dataclass(frozen=True, eq=False)
class _Learned:
    """Everything learned from one TPM (the platoon's, or one vehicle's)."""

    mdps: dict
    q: dict
    q_star: dict          # value iteration's exact Q of the same MDPs (the convergence check)
    tails: np.ndarray
    check: dict
    prep_s: dict          # strategy -> seconds of learning/tabulation


def _learn(pt: Powertrain, cfg: EnergyConfig, traces: list[Trace], seed_key: list[int],
           modes: EngineModes) -> _Learned:
    tpm = estimate_tpm(traces, DemandGrid.from_config(cfg))
    mdps, q, q_exact, chk, prep = {}, {}, {}, {}, {}
    for name, design in designs(cfg).items():
        t0 = time.perf_counter()
        mdp = build_mdp(pt, tpm, cfg, design, modes)
        t1 = time.perf_counter()
        if name == "rl":
            res = q_learning_sync(mdp, np.random.default_rng(seed_key + [2]), cfg.rl_sweeps)
        else:
            res = q_learning_paper(mdp, np.random.default_rng(seed_key + [1]), cfg.q_iterations, cfg.q_epsilon0,
                                   cfg.q_epsilon_decay, cfg.q_restart_steps)
        t2 = time.perf_counter()
        prep[name] = t2 - t0
        _, q_star, iters = value_iteration(mdp)
        occ = tpm.occupancy[mdp.cells] if design.speed_state else tpm.pooled()[1][mdp.cells]
        chk[name] = {"schedule": res.schedule, "iterations": res.iterations, "updates": res.updates,
                     "states": mdp.n_states, "actions": int(mdp.shape[2]), "learn_s": t2 - t1,
                     "vi_iterations": iters, "vi_s": time.perf_counter() - t2,
                     **compare_with_vi(res.q, q_star, occ)}
        mdps[name], q[name], q_exact[name] = mdp, res.q, q_star
    t0 = time.perf_counter()
    tails = tpm_tails(pt, cfg, designs(cfg)["rl"], mdps["rl"], modes) if cfg.mpc_ems_prediction == "tpm" else None
    prep["mpc_ems"] = time.perf_counter() - t0
    return _Learned(mdps, q, q_exact, tails, chk, prep)


def dp_optimum(pt: Powertrain, cfg: EnergyConfig, drives: Drives, modes: EngineModes) -> tuple[DPSolution, Rollout]:
    """The DP of one trace as :func:`evaluate` runs it: solve, roll out the last two passes, keep the
    better corrected fuel (its rollout carries the two rollouts' time)."""
    t0 = time.perf_counter()
    sol = solve_dp(pt, drives, cfg.soc_initial, cfg.dp_soc_points, cfg.dp_marginal_delta_soc, cfg.dp_refine_points,
                   cfg.dp_refine_half_width, cfg.dp_refine_passes, modes)
    dp_s = time.perf_counter() - t0
    outs = rollout_many(pt, drives, cfg.soc_initial,
                        {"dp": dp_score(pt, drives, sol),
                         "dp_alt": dp_score(pt, drives, DPSolution(sol.candidates[0], sol.optimum_g, sol.delta_soc,
                                                                   modes=modes))}, modes)
    lam, soc0 = sol.lambda_g_per_soc, cfg.soc_initial
    best, other = outs["dp"], outs["dp_alt"]
    if corrected_fuel_g(other.fuel_g, soc0, other.soc_final, lam) < corrected_fuel_g(best.fuel_g, soc0,
                                                                                     best.soc_final, lam):
        best, other = other, best
    return sol, dataclasses.replace(best, compute_s=dp_s + best.compute_s + other.compute_s)


def evaluate(traces: list[Trace], cfg: EnergyConfig, dt_s: float, seed: int) -> EnergyResult:
    """Every strategy on every trace (module doc); no files."""
    check(cfg)
    pt = Powertrain.from_config(cfg, dt_s)
    modes = EngineModes.from_config(cfg, dt_s)
    soc0 = cfg.soc_initial
    learned: dict[int, _Learned] = {}
    if cfg.tpm_scope == "run":
        shared = _learn(pt, cfg, traces, [seed, 0], modes)
        learned = {i: shared for i in range(len(traces))}
        share = 1.0 / max(len(traces), 1)
    else:
        learned = {i: _learn(pt, cfg, [tr], [seed, i + 1], modes) for i, tr in enumerate(traces)}
        share = 1.0
    rows, step_frames, diag = [], [], {}
    for i, tr in enumerate(traces):
        lr = learned[i]
        drives = Drives.of_trace(pt, tr)
        t0 = time.perf_counter()
        sol = solve_dp(pt, drives, soc0, cfg.dp_soc_points, cfg.dp_marginal_delta_soc, cfg.dp_refine_points,
                       cfg.dp_refine_half_width, cfg.dp_refine_passes, modes)
        dp_s = time.perf_counter() - t0
        rl_design = designs(cfg)["rl"]
        rl = (lookahead_score(pt, cfg, rl_design, lr.mdps["rl"], lr.q["rl"], tr, drives) if cfg.rl_policy == "lookahead"
              else q_policy_score(lr.mdps["rl"], lr.q["rl"], tr))
        scores = {"rl": rl,
                  "rl_paper": q_policy_score(lr.mdps["rl_paper"], lr.q["rl_paper"], tr),
                  "mpc_ems": mpc_ems_score(pt, cfg, rl_design, drives,
                                           lr.mdps["rl"].cell_of(tr.p_dem_w, tr.speed_mps), lr.mdps["rl"], lr.tails,
                                           modes),
                  "dp": dp_score(pt, drives, sol),
                  "dp_alt": dp_score(pt, drives, DPSolution(sol.candidates[0], sol.optimum_g, sol.delta_soc,
                                                            modes=modes)),
                  "rule": rule_score(pt, cfg, drives, modes),
                  # diagnostics: the exact optimum (value iteration) of each design's MDP, applied the same way
                  "rl_vi": (lookahead_score(pt, cfg, rl_design, lr.mdps["rl"], lr.q_star["rl"], tr, drives)
                            if cfg.rl_policy == "lookahead" else q_policy_score(lr.mdps["rl"], lr.q_star["rl"], tr)),
                  "rl_paper_vi": q_policy_score(lr.mdps["rl_paper"], lr.q_star["rl_paper"], tr)}
        outs = rollout_many(pt, drives, soc0, scores, modes)
        lam = sol.lambda_g_per_soc
        alt = outs.pop("dp_alt")          # the previous DP pass: keep whichever realised path is better
        if corrected_fuel_g(alt.fuel_g, soc0, alt.soc_final, lam) < corrected_fuel_g(outs["dp"].fuel_g, soc0,
                                                                                     outs["dp"].soc_final, lam):
            outs["dp"] = dataclasses.replace(alt, compute_s=alt.compute_s + outs["dp"].compute_s)
        else:
            outs["dp"] = dataclasses.replace(outs["dp"], compute_s=alt.compute_s + outs["dp"].compute_s)
        prep = {**{k: v * share for k, v in lr.prep_s.items()}, "dp": dp_s, "rule": 0.0}
        for name in STRATEGIES:
            rows.append(_row(pt, cfg, tr, name, outs[name], lam, prep[name] + outs[name].compute_s))
            step_frames.append(_steps_frame(tr, name, outs[name]))
        dp_corr = corrected_fuel_g(outs["dp"].fuel_g, soc0, outs["dp"].soc_final, lam)
        diag[tr.vehicle_id] = {
            name: {"fuel_corrected_g": corrected_fuel_g(outs[name].fuel_g, soc0, outs[name].soc_final, lam),
                   "soc_final": outs[name].soc_final,
                   "gap_to_dp_pct": 100.0 * (corrected_fuel_g(outs[name].fuel_g, soc0, outs[name].soc_final, lam)
                                             / dp_corr - 1.0)} for name in ("rl_vi", "rl_paper_vi")}
    table = pd.DataFrame(rows)
    dp_corr = table.loc[table.strategy == "dp"].set_index("vehicle_id")["fuel_corrected_g"]
    table["gap_to_dp_pct"] = 100.0 * (table["fuel_corrected_g"] / table["vehicle_id"].map(dp_corr) - 1.0)
    table["dp_bound_ok"] = table["fuel_corrected_g"] >= table["vehicle_id"].map(dp_corr) - 1e-9
    summary = {"settings": asdict(cfg), "dt_s": dt_s, "seed": seed, "strategies": list(STRATEGIES),
               "engine": {"cost": cfg.engine_cost, "start_g": modes.start_g, "min_on_steps": modes.min_on_steps,
                          "min_off_steps": modes.min_off_steps, "modes": modes.n},
               "powertrain_file": pt.comp.source,
               "learning": {str(k): v.check
                            for k, v in ({0: learned[0]} if cfg.tpm_scope == "run" else learned).items()},
               "converged_policies": diag}
    steps = pd.concat(step_frames, ignore_index=True) if step_frames else pd.DataFrame()
    return EnergyResult(table, steps, summary)


def _row(pt: Powertrain, cfg: EnergyConfig, tr: Trace, name: str, ro: Rollout, lam: float, compute_s: float) -> dict:
    s = ro.steps
    on = s["throttle"] > 0
    fuel_on = s["fuel_rate_gps"][on].sum()
    soc0 = cfg.soc_initial
    km = float(np.sum(tr.speed_mps) * tr.dt_s) / 1000.0
    return {"vehicle_id": tr.vehicle_id, "strategy": name, "fuel_g": ro.fuel_g, "soc_final": ro.soc_final,
            "fuel_corrected_g": corrected_fuel_g(ro.fuel_g, soc0, ro.soc_final, lam),
            "compute_s": compute_s,
            "fuel_corrected_fixed_g": ro.fuel_g + float(equivalent_fuel_g(pt.comp, soc0, ro.soc_final,
                                                                          cfg.equivalence_efficiency)),
            "lambda_g_per_soc": lam, "implied_efficiency": implied_efficiency(pt.comp, soc0, lam),
            "soc_lowest": float(min(s["soc"].min(), ro.soc_final)),
            "soc_highest": float(max(s["soc"].max(), ro.soc_final)),
            "infeasible_steps": ro.infeasible_steps, "steps": int(s["soc"].size),
            "engine_on_frac": float(on.mean()),
            "running_fuel_g": ro.running_fuel_g, "start_fuel_g": ro.fuel_g - ro.running_fuel_g,
            "engine_starts": ro.starts, "distance_km": km,
            "engine_starts_per_km": ro.starts / km if km > 0 else float("nan"),
            "engine_efficiency": float(s["p_en_w"][on].sum() / (fuel_on / 1000.0 * pt.comp.lhv_j_per_kg))
            if fuel_on > 0 else float("nan"),
            "battery_out_kj": float(s["p_b_w"][s["p_b_w"] > 0].sum() * ro.dt_s / 1000.0),
            "battery_in_kj": float(-s["p_b_w"][s["p_b_w"] < 0].sum() * ro.dt_s / 1000.0),
            "brake_kj": float(s["brake_w"].sum() * ro.dt_s / 1000.0)}


def _steps_frame(tr: Trace, name: str, ro: Rollout) -> pd.DataFrame:
    df = pd.DataFrame({"time_s": tr.time_s, "vehicle_id": tr.vehicle_id, "strategy": name})
    for c in STEP_COLUMNS:
        df[c] = ro.steps[c]
    df["gear"] = df["gear"].astype(np.int8)
    df["engine_on"] = df["engine_on"] > 0
    df["engine_start"] = df["engine_start"] > 0
    return df


def run_energy(run_dir: str | Path) -> pd.DataFrame:
    """Run the energy stage on a run folder and write RUN_DIR/energy/ (module doc); returns energy.csv."""
    run_dir = Path(run_dir)
    scenario, traces, _vehicles, _manifest = read_run(run_dir)
    if not traces:
        raise ValueError(f"{run_dir}: no in-segment steps to evaluate")
    res = evaluate(traces, scenario.energy, scenario.sim.step_s, scenario.seed)
    res.summary["run_dir"] = str(run_dir)
    tmp = Path(tempfile.mkdtemp(prefix=".energy-", dir=run_dir))
    try:
        os.chmod(tmp, run_dir.stat().st_mode & 0o7777)        # mkdtemp makes it 0700: use the run's mode
        res.table.to_csv(tmp / "energy.csv", index=False)
        res.steps.to_parquet(tmp / "steps.parquet", index=False)
        (tmp / "summary.json").write_text(json.dumps(res.summary, indent=1, default=_json_default))
        replace_folder(tmp, run_dir / ENERGY_DIR, old=run_dir / f".energy-old-{os.getpid()}-{time.time_ns()}")
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    return res.table


def _json_default(x):
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.floating,)):
        return float(x)
    if isinstance(x, tuple):
        return list(x)
    raise TypeError(type(x))
