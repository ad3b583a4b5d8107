"""SPaT's files: the statistical forecast's saved model (``spat_model.json``, :func:`load_model`), the
forecasts of a run beside the real switches (``spat.parquet``) with the V2X channel's counters
(``channel.json``, :func:`write_spat`), and the forecast error by horizon (:func:`forecast_errors`).
The provider that makes them is :mod:`cosim.sim.spat`. Times [s].
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from cosim.sim.spat import SPAT_COLUMNS
from cosim.sim.spat_learn import MODEL_VERSION

HORIZON_BINS_S = (0.0, 10.0, 30.0, 60.0, math.inf)   # error bins by time to the real switch [s]


def load_model(path: str) -> dict:
    """A saved statistical model (``spat.model_file``)."""
    from cosim.settings.config import ScenarioError

    p = Path(path)
    if not p.is_file():
        raise ScenarioError(f"spat.model_file = {path!r}: no such file")
    try:
        model = json.loads(p.read_text())
    except json.JSONDecodeError as exc:
        raise ScenarioError(f"spat.model_file = {path!r}: not a spat_model.json ({exc})") from None
    if not isinstance(model, dict) or not isinstance(model.get("lights"), dict):
        raise ScenarioError(f"spat.model_file = {path!r}: not a spat_model.json (no 'lights' table)")
    if model.get("version") != MODEL_VERSION:
        raise ScenarioError(f"spat.model_file = {path!r}: model version {model.get('version')!r}, allowed "
                            f"{MODEL_VERSION} (saved by an older cosim: run the scenario again to save a new one)")
    model["_path"] = path
    return model


def forecast_errors(spat_df, min_horizon_s: float = 0.0):
    """MAE of likely_end and of getNextSwitch against the real end, by horizon bin (0-10, 10-30, 30-60 s,
    60+): a DataFrame with the bin, rows, mae_likely_s, mae_next_switch_s."""
    import pandas as pd

    df = spat_df[np.isfinite(spat_df["actual_end_s"])]
    h = df["actual_end_s"] - df["time_s"]
    df = df[h >= min_horizon_s].assign(h=h[h >= min_horizon_s])
    labels = ["0-10", "10-30", "30-60", "60+"]
    df = df.assign(bin=pd.cut(df["h"], list(HORIZON_BINS_S), right=False, labels=labels))
    out = df.groupby("bin", observed=False).apply(
        lambda g: pd.Series({"rows": len(g),
                             "mae_likely_s": float(np.mean(np.abs(g["likely_end_s"] - g["actual_end_s"])))
                             if len(g) else math.nan,
                             "mae_next_switch_s": float(np.mean(np.abs(g["next_switch_s"] - g["actual_end_s"])))
                             if len(g) else math.nan}), include_groups=False)
    return out.reset_index()


def write_spat(res, sc, folder: Path) -> None:
    """``spat.parquet`` (every forecast of an actuated phase with the real switch; only when the run
    has actuated lights and ``spat.log``), ``spat_model.json`` (the statistical forecast's model) and
    ``channel.json`` (messages sent and delivered, unknown-light observations, dropped V2V plans; with
    ``spat.queue = window`` also the light-observations whose window a queue moved)."""
    import pandas as pd

    if res.spat and sc.spat.log:
        pd.DataFrame(res.spat, columns=list(SPAT_COLUMNS)).to_parquet(folder / "spat.parquet", index=False)
    if res.spat_model:
        (folder / "spat_model.json").write_text(json.dumps(res.spat_model))
    if res.channel and (res.channel.get("messages_sent") or "queue_shifted_windows" in res.channel):
        (folder / "channel.json").write_text(json.dumps(res.channel, indent=1))
