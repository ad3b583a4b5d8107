"""Forecast accuracy of a sweep's runs on actuated lights (issue 12): ``OUT/report/forecast_errors.csv``.

Every run with actuated lights writes ``spat.parquet``: each forecast of an actuated phase beside the
switch that really happened (:mod:`cosim.sim.spat`). For each combination of the sweep's swept values and
controller, and each horizon bin (time to the real switch: 0-10, 10-30, 30-60 s, and ``>=10``, every
switch 10 s or more away, issue 12's acceptance figure), the table gives the mean absolute error of the
forecast's ``likely_end_s`` and of SUMO's ``getNextSwitch`` (J2735 minEndTime) on the same rows:

- ``mae_likely_s`` / ``mae_next_switch_s``: the mean over seeds of each seed's MAE, with the 95 %
  t-interval half-width over seeds (``*_ci95_s``) [s];
- ``rows``: forecasts pooled over the seeds [-], ``seeds``: runs that had rows in that bin [-].

Points without a run folder (``keep = "metrics"``) or without ``spat.parquet`` (fixed-time lights) are
left out; no such point at all writes no file.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from cosim.results.classes import mean_ci95
from cosim.sweep.results import write_report_csv

FAR_S = 10.0                                   # the ">=10" bin: switches this far away or more [s]
BINS = (("0-10", 0.0, 10.0), ("10-30", 10.0, 30.0), ("30-60", 30.0, 60.0), (">=10", FAR_S, math.inf))
COLUMNS = ("bin", "rows", "seeds", "mae_likely_s", "mae_likely_ci95_s", "mae_next_switch_s",
           "mae_next_switch_ci95_s")


def _seed_errors(spat) -> dict[str, tuple[int, float, float]]:
    """Per bin: (rows, MAE of likely_end_s, MAE of next_switch_s) of one run's ``spat.parquet`` [-, s, s]:
    the bins of :func:`cosim.sim.spat_files.forecast_errors`, and ``>=10`` pooled from its bins that start at
    ``FAR_S`` or later (each bin's MAE weighted by its rows)."""
    from cosim.sim.spat_files import HORIZON_BINS_S, forecast_errors

    by_bin = forecast_errors(spat).assign(lo_s=list(HORIZON_BINS_S[:-1]))     # its rows follow the edges
    by_bin = by_bin[by_bin["rows"] > 0].set_index("bin")
    out = {name: (int(by_bin.loc[name, "rows"]), float(by_bin.loc[name, "mae_likely_s"]),
                  float(by_bin.loc[name, "mae_next_switch_s"]))
           for name, _, _ in BINS[:-1] if name in by_bin.index}
    far = by_bin[by_bin["lo_s"] >= FAR_S]
    if len(far):
        rows = far["rows"].sum()
        out[">=10"] = (int(rows), float((far["rows"] * far["mae_likely_s"]).sum() / rows),
                       float((far["rows"] * far["mae_next_switch_s"]).sum() / rows))
    return out


def forecast_table(ok, swept_keys: tuple[str, ...], out_dir: Path):
    """The table of the module docstring from the finished points ``ok`` (a DataFrame of
    :func:`cosim.sweep.results.build_table`); None when no point has a ``spat.parquet``."""
    import pandas as pd

    per_seed = []
    for r in ok.to_dict("records"):
        path = Path(out_dir) / "runs" / r["point_id"] / "spat.parquet"
        if not path.is_file():
            continue
        for name, (rows, mae_l, mae_n) in _seed_errors(pd.read_parquet(path)).items():
            per_seed.append({**{k: r[k] for k in swept_keys}, "controller": r["controller"], "seed": r["seed"],
                             "bin": name, "rows": rows, "mae_l": mae_l, "mae_n": mae_n})
    if not per_seed:
        return None
    df = pd.DataFrame(per_seed)
    keys = [*swept_keys, "controller"]
    order = {name: i for i, (name, _, _) in enumerate(BINS)}
    out = []
    for key, g in df.groupby(keys + ["bin"], sort=False):
        m_l, h_l = mean_ci95(g["mae_l"].tolist())
        m_n, h_n = mean_ci95(g["mae_n"].tolist())
        out.append({**dict(zip(keys + ["bin"], key)), "rows": int(g["rows"].sum()), "seeds": len(g),
                    "mae_likely_s": m_l, "mae_likely_ci95_s": h_l, "mae_next_switch_s": m_n,
                    "mae_next_switch_ci95_s": h_n})
    table = pd.DataFrame(out, columns=[*keys, *COLUMNS])
    table["_b"] = table["bin"].map(order)
    return table.sort_values([*keys, "_b"], kind="stable").drop(columns="_b").reset_index(drop=True)


def write_forecast_table(ok, swept_keys: tuple[str, ...], out_dir: Path) -> list[Path]:
    """Write ``OUT/report/forecast_errors.csv`` (see module docstring); [] when there is nothing to write."""
    return write_report_csv(out_dir, "forecast_errors.csv", forecast_table(ok, swept_keys, out_dir), "%.4f")
