"""The MOVES surrogate (``neuralmoves``) on cosim's trajectories, scored as IntersectionZoo scores CO2.

Optional: needs ``torch`` and ``neuralmoves`` (``pip install torch==2.13.0`` for the CPU build, then
``pip install --no-deps neuralmoves==0.4.0``: its wheel ships its weights, ``neuralmoves/NN_3/*.pt``,
but pins ``numpy<2``, which cosim cannot take; it runs unchanged on numpy 2.4). Without them,
:func:`load_moves` returns None and :func:`missing_reason` says in one line what is missing.

What is scored, as ``code/sumo/physical_models.py`` does it:

- each vehicle's MOVES source type, fuel and age from the vehicle-mix entry in its id
  (``human_21.gas.3_...``); model year ``2019 - min(age, 10)`` (:func:`cosim.zoo.emissions.moves_model_key`);
- per step: speed and acceleration rounded to 0.1 (its cache key), grade from SUMO's slope, the
  surrogate's CO2 rate [g/s] floored at the cohort's idling rate, times the step (0.5 s) [g];
- the weather of its evaluation: 68 °F (20 °C), 46 % relative humidity (``moves_emissions_models =
  ["68_46"]`` in ``code/env/config.py``, the column ``..._emission_68_46_mean`` its
  ``slc_analysis.ipynb`` reads; ``policy_evaluation.py``'s ``--temperature_humidity`` default
  ``20_50`` only feeds the agents' observation and reward).

Difference: ``neuralmoves`` 0.4.0 is the same group's published surrogate (5 -> 64 -> 64 -> 1, tanh),
not the 5 -> 32 -> 1 networks in IntersectionZoo's ``resources/fuel_models`` that made the published
numbers; both are fitted to EPA MOVES for the same cohorts, so values agree in kind, not digit for digit.
"""
from __future__ import annotations

import math

import numpy as np
import pandas as pd

from cosim.zoo.emissions import mix_name_of, moves_model_key, parse_mix_name

TEMPERATURE_F = 68.0
"""IntersectionZoo's evaluation temperature [°F] (``68_46``)."""
HUMIDITY_PCT = 46.0
"""IntersectionZoo's evaluation relative humidity [%]."""
SOURCE_NAMES = {21: "Passenger Car", 31: "Passenger Truck", 32: "Light Commercial Truck", 42: "Transit Bus"}
FUEL_NAMES = {"gas": "Gasoline", "diesel": "Diesel"}
INSTALL_HINT = "pip install torch==2.13.0 && pip install --no-deps neuralmoves==0.4.0"


def missing_reason() -> str | None:
    """None when the MOVES surrogate can run; else one line saying what is missing and how to add it."""
    missing = []
    for mod in ("torch", "neuralmoves"):
        try:
            __import__(mod)
        except ImportError:
            missing.append(mod)
    if not missing:
        return None
    return f"MOVES CO2 not scored: {' and '.join(missing)} not installed ({INSTALL_HINT})"


class MovesScorer:
    """Approach CO2 [g] per vehicle from its fcd rows with ``neuralmoves`` (see module docstring)."""

    def __init__(self, temperature_f: float = TEMPERATURE_F, humidity_pct: float = HUMIDITY_PCT,
                 step_s: float = 0.5):
        import torch
        from neuralmoves.loaders import SubmodelKey, load_submodel, lookup_idling_gps

        self._torch, self._key, self._load, self._idle = torch, SubmodelKey, load_submodel, lookup_idling_gps
        self.temperature_c = (temperature_f - 32.0) * 5.0 / 9.0
        self.humidity_pct = humidity_pct
        self.step_s = step_s
        self._models: dict = {}

    def _model(self, mix_name: str):
        fuel, year, source = moves_model_key(mix_name)
        k = (fuel, year, source)
        if k not in self._models:
            key = self._key.from_user(year, SOURCE_NAMES[source], FUEL_NAMES[fuel])
            self._models[k] = (self._load(key), float(self._idle(key)))
        return self._models[k]

    def rates_gps(self, mix_name: str, speed_mps, accel_mps2, grade_pct) -> np.ndarray:
        """CO2 rate [g/s] of one cohort at each (speed, accel, grade), floored at its idling rate."""
        net, idle = self._model(mix_name)
        n = len(speed_mps)
        x = np.column_stack([np.full(n, self.temperature_c), np.full(n, self.humidity_pct),
                             np.round(np.asarray(speed_mps, float), 1), np.round(np.asarray(accel_mps2, float), 1),
                             np.asarray(grade_pct, float)])
        with self._torch.no_grad():
            out = net(self._torch.tensor(x, dtype=self._torch.float32)).numpy().ravel()
        return np.maximum(out, idle)

    def approach_co2_g(self, rows: pd.DataFrame) -> pd.Series:
        """Sum per vehicle of rate x step over ``rows`` (fcd rows: vehicle_id, speed_mps, accel_mps2,
        slope_deg) [g]; NaN for a vehicle whose id carries no vehicle-mix entry."""
        out = {}
        mixes = rows["vehicle_id"].map(mix_name_of)
        for mix, g in rows.groupby(mixes):
            ids = g["vehicle_id"]
            try:
                parse_mix_name(mix)
                ok = True
            except ValueError:
                ok = False
            if not ok or int(mix.split(".")[0]) not in SOURCE_NAMES:
                for vid in pd.unique(ids):
                    out[vid] = math.nan
                continue
            grade = np.tan(np.radians(g["slope_deg"].to_numpy())) * 100.0
            acc = np.nan_to_num(g["accel_mps2"].to_numpy())
            co2 = self.rates_gps(mix, g["speed_mps"].to_numpy(), acc, grade) * self.step_s
            out.update(pd.Series(co2, index=g.index).groupby(ids).sum().to_dict())
        return pd.Series(out, dtype=float)


def load_moves(step_s: float = 0.5) -> MovesScorer | None:
    """A :class:`MovesScorer` when torch and neuralmoves import, else None (see :func:`missing_reason`)."""
    if missing_reason() is not None:
        return None
    return MovesScorer(step_s=step_s)
