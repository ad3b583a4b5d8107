"""The statistical SPaT forecast's learner: one light's history, learned online (issue 12).

The provider (:mod:`cosim.sim.spat`) predicts the end of a running actuated green from SUMO's gap-out rule
run on measured data (the *raw* forecast). This learner keeps, per light, the error of every earlier
raw forecast (real end - raw end [s]) with what the roadside unit knew when it made it:

- ``left_s``: the raw forecast's time left [s];
- ``spent_s``: time already spent in the phase [s];
- ``radar_n``: vehicles its radar saw between the loops and the radar's edge on the green lanes;
- ``radar_far``: distance of the farthest of them to the stop line, as a share of the radar range
  (1 = at the edge: the stream goes on beyond what the radar sees; 0 = none seen).

The correction of a new forecast is the conditional median of the errors of the forecasts made in the
same situation, the minimiser of the mean absolute error: the finest key with at least
:data:`MIN_SAMPLES` errors among (left, spent, radar count, radar edge), (left, spent, radar count) and
(left, spent); the quantiles (0, alpha, 0.5, 1 - alpha, 1) of the same errors spread the forecast, and
the confidence is the share of those errors within :data:`CONFIDENT_S` of that median (how often the
corrected forecast was within 2 s). Completed green durations per phase and the loops' detection rate
are learned too. Models round-trip through ``spat_model.json`` (:meth:`Learner.to_json`) and models
of several runs of the same lights add up (:func:`merge_models`).
"""

from __future__ import annotations

import math

import numpy as np

MODEL_VERSION = 2
LEFT_BINS_S = (0.0, 2.0, 5.0, 10.0, 20.0, math.inf)    # raw forecast's time left [s]
SPENT_BINS_S = (0.0, 5.0, 10.0, 20.0, math.inf)        # time already spent in the phase [s]
RADAR_N_BINS = (0, 1, 3, 6, 9, math.inf)                # vehicles seen by the radar beyond the loops [-]
RADAR_FAR_BINS = (0.0, 0.6, 0.8, 0.92, math.inf)        # farthest of them / radar range [-]
CONFIDENT_S = 2.0          # confidence = share of past corrected errors within this [s]
MIN_SAMPLES = 10           # errors needed under a key before it corrects or spreads
LEVELS = 3                 # keys from the finest (all four features) to the coarsest (left, spent)


def _at(bins, x: float) -> int:
    return int(np.searchsorted(bins, x, side="right") - 1)


def keys(left_s: float, spent_s: float, radar_n: int, radar_far: float) -> tuple[str, ...]:
    """The learner keys of one forecast, finest first."""
    i, j = _at(LEFT_BINS_S, max(left_s, 0.0)), _at(SPENT_BINS_S, max(spent_s, 0.0))
    n, f = _at(RADAR_N_BINS, max(radar_n, 0)), _at(RADAR_FAR_BINS, max(radar_far, 0.0))
    return f"{i}.{j}.{n}.{f}", f"{i}.{j}.{n}", f"{i}.{j}"


class Learner:
    """One light's errors of past raw forecasts of its actuated phases, keyed by situation (see the
    module docstring), plus every completed duration per phase and the loops' detection rate."""

    def __init__(self, alpha: float):
        self.alpha = alpha
        self.errors: dict[str, list[float]] = {}
        self.durations: dict[int, list[float]] = {}
        self.detections = 0
        self.loop_time_s = 0.0
        self._stats: dict[str, tuple[np.ndarray, float]] = {}

    def rate_vps(self) -> float:
        """Detections per second per loop, all phases (0 before any data)."""
        return self.detections / self.loop_time_s if self.loop_time_s > 0 else 0.0

    def add_errors(self, samples) -> None:
        """Learn from closed forecasts: (left_s, spent_s, radar_n, radar_far, error_s) each."""
        for left, spent, n, far, e in samples:
            for k in keys(left, spent, n, far):
                self.errors.setdefault(k, []).append(float(e))
                self._stats.pop(k, None)

    def estimate(self, left_s: float, spent_s: float, radar_n: int = 0,
                 radar_far: float = 0.0) -> tuple[np.ndarray, float] | None:
        """Error quantiles at (0, alpha, 0.5, 1 - alpha, 1) [s] and the confidence [0-1] for a raw
        forecast in this situation, from the finest key with enough errors; None if none has."""
        for k in keys(left_s, spent_s, radar_n, radar_far):
            got = self._stats.get(k)
            if got is None:
                errs = self.errors.get(k, ())
                if len(errs) < MIN_SAMPLES:
                    continue
                arr = np.asarray(errs)
                a = self.alpha
                q = np.quantile(arr, [0.0, a, 0.5, 1.0 - a, 1.0])
                got = self._stats[k] = (q, float(np.mean(np.abs(arr - q[2]) <= CONFIDENT_S)))
            return got
        return None

    def to_json(self) -> dict:
        return {"errors": self.errors, "durations": {str(k): v for k, v in self.durations.items()},
                "detections": self.detections, "loop_time_s": self.loop_time_s}

    def load(self, d: dict) -> None:
        self.errors = {str(k): [float(e) for e in v] for k, v in d.get("errors", {}).items()}
        self.durations = {int(k): list(v) for k, v in d.get("durations", {}).items()}
        self.detections, self.loop_time_s = int(d.get("detections", 0)), float(d.get("loop_time_s", 0.0))
        self._stats = {}


def merge_models(models) -> dict:
    """One model from the ``spat_model.json`` contents of several runs of the same lights: their
    errors, durations and detections added up (e.g. a model of seeds 2-5 to forecast seed 1)."""
    out: dict = {"version": MODEL_VERSION, "forecast": "statistical", "lights": {}}
    for m in models:
        for tid, d in m["lights"].items():
            acc = out["lights"].setdefault(tid, {"errors": {}, "durations": {}, "detections": 0,
                                                 "loop_time_s": 0.0})
            for field in ("errors", "durations"):
                for k, v in d.get(field, {}).items():
                    acc[field].setdefault(str(k), []).extend(v)
            acc["detections"] += int(d.get("detections", 0))
            acc["loop_time_s"] += float(d.get("loop_time_s", 0.0))
    return out
