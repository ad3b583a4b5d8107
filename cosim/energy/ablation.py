"""The paper's lower-level formulation as an ablation beside Table III (``table3_ablation.csv/.md``).

``rl_paper`` is Section III.C as printed: state (SOC, power demand), cost fuel rate + chi (SOC - SOC0)^2
with chi = ``energy.charge_weight`` (1000 g/s), discount 0.96, 10 000 sampled transitions
(:mod:`cosim.energy.mdp`, :func:`cosim.energy.qlearning.q_learning_paper`). It is charged as every
strategy is (:mod:`cosim.energy.stage`): the rollout's fuel, ``energy.engine_start_g`` per engine
start, and the final SOC priced at the DP's marginal cost (:mod:`cosim.energy.correction`).

Why it fails, each part measured on the run and printed with the table:
  * its state has no engine mode and its cost charges nothing for a start, so the policy switches the
    engine on and off from one 0.5 s step to the next: most of its fuel is start fuel;
  * 10 000 sampled transitions do not converge the Q table: the learned greedy policy agrees with the
    exact (value-iteration) policy of the same MDP on a small share of states;
  * converged, the same MDP is still far above the DP: it does not see the starts either, and chi =
    1000 g/s forbids the SOC swings of the optimum (the ``rl`` design adds the engine mode, the speed
    bin and the equivalent fuel of the battery energy, and reaches the DP within ~1.5 %).
Rows are platoon means of the ``mpc`` run's vehicles (the converged policies: energy/summary.json's
``converged_policies``; the policy agreement: its ``learning`` checks).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pandas as pd

from cosim.energy.names import LABELS

ABLATION_ONLY = ("rl_paper",)          # lower levels shown in the ablation table, not as Table III systems

COLUMNS = ("design", "policy", "fuel_corrected_g", "start_fuel_g", "fuel_corrected_without_starts_g",
           "engine_starts_per_km", "soc_final", "gap_to_dp_pct", "policy_agreement")


def _summary(run: Path) -> dict:
    path = Path(run) / "energy" / "summary.json"
    return json.loads(path.read_text()) if path.is_file() else {}


def _agreement(summary: dict, design: str) -> float:
    """Share of states where the learned greedy policy equals value iteration's, mean over the tables [-]."""
    vals = [v[design]["policy_agreement"] for v in summary.get("learning", {}).values()
            if isinstance(v.get(design), dict) and "policy_agreement" in v[design]]
    return float(sum(vals) / len(vals)) if vals else math.nan


def ablation_table(energy: pd.DataFrame, run: Path) -> pd.DataFrame:
    """Platoon means of the paper's design (learned and converged), the ``rl`` design and the DP on one
    run; ``energy`` is that run's energy.csv (module doc). Fuel in g per vehicle, starts per km."""
    summary = _summary(run)
    nan = math.nan

    def learned(strategy: str, design: str, policy: str) -> dict:
        e = energy[energy.strategy == strategy]
        starts = e["start_fuel_g"] if "start_fuel_g" in e else pd.Series(nan, index=e.index)
        return {"design": design, "policy": policy, "fuel_corrected_g": e.fuel_corrected_g.mean(),
                "start_fuel_g": starts.mean(), "fuel_corrected_without_starts_g": (e.fuel_corrected_g - starts).mean(),
                "engine_starts_per_km": e["engine_starts_per_km"].mean() if "engine_starts_per_km" in e else nan,
                "soc_final": e.soc_final.mean(), "gap_to_dp_pct": e.gap_to_dp_pct.mean(),
                "policy_agreement": _agreement(summary, strategy) if strategy in ("rl", "rl_paper") else nan}

    def converged(name: str, design: str) -> dict | None:
        per = [v[name] for v in summary.get("converged_policies", {}).values() if name in v]
        if not per:
            return None
        mean = {k: sum(p[k] for p in per) / len(per) for k in ("fuel_corrected_g", "soc_final", "gap_to_dp_pct")}
        return {"design": design, "policy": "exact (value iteration of the same MDP)", **mean, "start_fuel_g": nan,
                "fuel_corrected_without_starts_g": nan, "engine_starts_per_km": nan, "policy_agreement": 1.0}

    rows = [learned("rl_paper", "rl_paper", "learned: 10 000 sampled transitions (the paper's schedule)"),
            converged("rl_paper_vi", "rl_paper"),
            learned("rl", "rl", "learned: synchronous sweeps"), converged("rl_vi", "rl"),
            learned("dp", "dp", "optimum of the known trace")]
    return pd.DataFrame([r for r in rows if r is not None], columns=list(COLUMNS))


def _f(x, nd: int = 1) -> str:
    return "—" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{nd}f}"


def markdown(ab: pd.DataFrame, engine_start_g: float | None) -> str:
    """The ablation table with what it charges and why the paper's formulation fails (numbers from ``ab``)."""
    names = {"rl_paper": f"{LABELS['rl_paper']} (the paper's formulation)", "rl": f"{LABELS['rl']} (this project)",
             "dp": f"{LABELS['dp']} (optimum)"}
    start = f"{engine_start_g:g} g" if engine_start_g is not None else "energy.engine_start_g"
    out = [f"# Ablation: the paper's lower-level formulation ({LABELS['rl_paper']}), mpc run", "",
           f"{LABELS['rl_paper']} is the lower level of Section III.C as printed: state (SOC, power demand), cost "
           "fuel rate + 1000 (SOC - SOC0)^2 per second, discount 0.96, 10 000 sampled transitions. It is charged "
           f"as every strategy of Table III is: the fuel of its rollout, {start} per engine start "
           "(energy.engine_start_g) and the final SOC priced at the DP's marginal cost. It is not a system row of "
           "Table III because it fails, for three reasons this table measures:", ""]
    paper = ab[(ab.design == "rl_paper") & ab.policy.str.startswith("learned")]
    exact = ab[(ab.design == "rl_paper") & ab.policy.str.startswith("exact")]
    dp = ab[ab.design == "dp"]
    if not paper.empty and not dp.empty:
        p, d = paper.iloc[0], dp.iloc[0]
        out.append(f"1. Its state has no engine mode and its cost charges nothing for a start, so it switches the "
                   f"engine on and off from step to step: {_f(p.engine_starts_per_km, 1)} starts per km against "
                   f"the DP's {_f(d.engine_starts_per_km, 2)}; {_f(p.start_fuel_g)} g of its "
                   f"{_f(p.fuel_corrected_g)} g are start fuel ({_f(p.fuel_corrected_without_starts_g)} g without "
                   f"them; the DP: {_f(d.fuel_corrected_without_starts_g)} g without its starts).")
        out.append(f"2. 10 000 sampled transitions do not converge its table: the learned policy agrees with the "
                   f"exact policy of the same MDP on {_f(100.0 * p.policy_agreement, 0)} % of the states.")
    if not exact.empty:
        e = exact.iloc[0]
        out.append(f"3. Converged (value iteration), the same MDP is still {_f(e.gap_to_dp_pct, 0)} % above the "
                   "DP: it does not see the starts either, and chi = 1000 g/s forbids the SOC swings of the "
                   "optimum. The rl design adds the engine mode, the speed bin and the equivalent fuel of the "
                   "battery energy to the state and cost (cosim/energy/mdp.py).")
    out += ["", "Means over the run's vehicles; fuel SOC-corrected [g per vehicle]; gap = corrected fuel above the "
            "DP of the same vehicle [%]; agreement = share of states where the learned greedy policy equals the exact one.", "",
            "| Design | Policy | Fuel (g) | of which starts (g) | Without starts (g) | Engine starts/km | "
            "Final SOC | Gap to DP (%) | Agreement (%) |", "|---|---|---|---|---|---|---|---|---|"]
    for r in ab.itertuples():
        out.append(f"| {names.get(r.design, r.design)} | {r.policy} | {_f(r.fuel_corrected_g)} | {_f(r.start_fuel_g)} "
                   f"| {_f(r.fuel_corrected_without_starts_g)} | {_f(r.engine_starts_per_km, 2)} | "
                   f"{_f(r.soc_final, 3)} | {_f(r.gap_to_dp_pct, 1)} | {_f(100.0 * r.policy_agreement, 0)} |")
    return "\n".join(out) + "\n"
