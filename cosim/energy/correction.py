"""SOC-corrected fuel: one rule applied to every strategy of a vehicle.

Rule (``fuel_corrected_g``): the final-SOC difference is priced at the optimal marginal fuel cost of
SOC on that vehicle's trace,
    fuel_corrected = fuel + lambda_v (SOC0 - SOC_N),
    lambda_v = (J*(SOC0 + d) - J*(SOC0 - d)) / (2 d)                                   [g per unit SOC]
where J*(x) is the DP's minimum fuel to end the trace at SOC x (d = ``dp_marginal_delta_soc``,
:mod:`cosim.energy.dp`). J* is convex in x (measured: the slope rises from ~430 to ~530 g per unit SOC
between x = 0.5 and 0.7 on corridor traces), so J*(x) >= J*(SOC0) + lambda_v (x - SOC0) and the rule
keeps the DP a true lower bound for strategies ending at any SOC (with an engine start cost J* is convex
only up to about one start's fuel, starts being discrete: the stage checks the bound on every vehicle,
``dp_bound_ok``) -- a fixed efficiency cannot: a
strategy that ends low is under-charged whenever the fixed price is below lambda_v. The implied
fuel-to-battery efficiency, eta_v = E_per_SOC / (lambda_v LHV), is reported.

Secondary column (``fuel_corrected_fixed_g``): the net open-circuit battery energy
E_b = Q_b * integral_{SOC_N}^{SOC0} Voc(s) ds [J] converted at a stated mean fuel-to-battery efficiency
``equivalence_efficiency`` (default 0.26: engine ~0.35 x generator ~0.85 x charging ~0.87, i.e. the
coulombic 0.9 and the ohmic loss): fuel + E_b / (eta LHV). With the packaged battery (6 Ah, Voc 250 V
at 0.6), 0.01 SOC is 54 kJ, i.e. 4.9 g at eta = 0.26. The DP's implied efficiency is 0.25 on
corridor8 mpc traces, 0.26-0.29 on ccc traces and ~0.30 on stop-and-go traces. The same pricing is
the equivalent-fuel term of the rl/MPC-EMS cost.
"""

from __future__ import annotations

import numpy as np

from cosim.energy.components import Components


def battery_energy_j(comp: Components, soc0, soc_final):
    """Net open-circuit energy drawn from the battery between SOC0 and SOC_N [J] (vectorised)."""
    return comp.open_circuit_energy_j(soc_final, soc0)


def equivalent_fuel_g(comp: Components, soc_from, soc_to, efficiency: float):
    """Fuel equivalent of the open-circuit energy drawn from SOC ``soc_from`` to ``soc_to`` [g] (vectorised;
    negative when the battery gained energy)."""
    return 1000.0 * battery_energy_j(comp, soc_from, soc_to) / (efficiency * comp.lhv_j_per_kg)


def step_equivalent_fuel_g(comp: Components, soc_from, soc_to, efficiency: float):
    """:func:`equivalent_fuel_g` for one step by the midpoint rule, Q_b (SOC - SOC') Voc((SOC + SOC') / 2):
    exact while both ends lie in one linear segment of the Voc table (a step moves SOC by < 0.003) and
    one interpolation call instead of two antiderivatives (it runs inside every rollout step)."""
    mid = np.interp(0.5 * (np.asarray(soc_from) + soc_to), comp.bat_soc, comp.bat_voc_v)
    return (1000.0 * comp.capacity_c / (efficiency * comp.lhv_j_per_kg)) * (soc_from - soc_to) * mid


def corrected_fuel_g(fuel_g: float, soc0: float, soc_final: float, lambda_g_per_soc: float) -> float:
    """The rule: raw fuel plus lambda_v (SOC0 - SOC_N) [g]."""
    return float(fuel_g + lambda_g_per_soc * (soc0 - soc_final))


def implied_efficiency(comp: Components, soc0: float, lambda_g_per_soc: float) -> float:
    """Fuel-to-battery efficiency at which lambda_v grams buy one unit of SOC of open-circuit energy [-]."""
    e_per_soc = comp.capacity_c * float(comp.battery_voc_v(soc0))
    return e_per_soc / (lambda_g_per_soc / 1000.0 * comp.lhv_j_per_kg) if lambda_g_per_soc > 0 else float("nan")
