"""SPaT forecasts (cosim.sim.spat) on hand-made data: risk windows from quantiles, J2735 fields of a signal
group, the online learner's conditional estimate (cosim.sim.spat_learn), the error table, and the information layer's rules for unknown lights.
No SUMO here (tests/test_actuated.py runs the provider on real actuated lights)."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

from cosim.sim.spat import TlsForecast
from cosim.sim.spat_files import forecast_errors
from cosim.sim.spat_learn import MODEL_VERSION, Learner, merge_models

STATES = ("GGrr", "yyrr", "rrGG", "rryy")           # cross green, cross yellow, corridor green, yellow
LOGIC = (("GGrr", 27.0, 27.0, 27.0), ("yyrr", 3.0, 3.0, 3.0), ("rrGG", 17.0, 5.0, 40.0), ("rryy", 3.0, 3.0, 3.0))


def _forecast() -> TlsForecast:
    """The corridor green (phase 2) began at 100 s; its end has quantiles (0, a, 0.5, 1 - a, 1)."""
    later = []
    for k in range(1, 13):
        _s, dur, lo, hi = LOGIC[(2 + k) % 4]
        later.append((lo, dur, dur, dur, hi) if hi > lo else (dur,) * 5)
    return TlsForecast("J1", 101.0, 2, STATES, 100.0, (105.0, 110.0, 115.0, 120.0, 140.0), tuple(later),
                       105.0, 140.0, 115.0, 0.8, None, LOGIC)


def test_risk_windows_by_hand():
    wins = _forecast().windows(3, 101.0, 100.0)
    # running green: from its start to the alpha quantile of its end
    assert (wins[0].start_s, wins[0].end_s) == (100.0, 110.0)
    # next green: onset at the (1 - alpha) quantile 120 + 3 + 27 + 3 = 153; end at the alpha quantile of
    # onset + duration = (110 + 33) + 17 = 160
    assert (wins[1].start_s, wins[1].end_s) == (153.0, 160.0)
    # a cross-street link is red now: its first window is the cross green after the corridor's yellow
    cross = _forecast().windows(0, 101.0, 100.0)
    assert cross[0].start_s == pytest.approx(123.0) and cross[0].end_s == pytest.approx(110.0 + 3 + 27)


def test_a_window_whose_alpha_end_passed_is_dropped():
    wins = _forecast().windows(3, 111.0, 100.0)
    assert wins[0].start_s == 153.0     # the running green may still be on, but not with P >= 1 - alpha


def test_signal_group_ends_follow_same_state_phases():
    f = _forecast()
    assert f.link_ends(3) == ("g", 105.0, 140.0, 115.0)
    # the cross street's red lasts through the corridor's yellow (3 s)
    assert f.link_ends(0) == ("r", 108.0, 143.0, 118.0)


def test_learner_gives_the_conditional_median_of_the_finest_situation_with_enough_errors():
    lr = Learner(alpha=0.1)
    assert lr.estimate(12.0, 6.0, 4, 0.95) is None                  # nothing learned yet
    # ten forecasts 12 s ahead, 6 s into the green, 4 radar targets, the farthest at 95 % of the range
    lr.add_errors((12.0, 6.0, 4, 0.95, float(e)) for e in range(10))
    q, conf = lr.estimate(14.0, 8.0, 5, 0.99)                        # same bins: 10-20 s, 5-10 s, 3-5, > 0.92
    assert q[2] == pytest.approx(4.5) and q[1] == pytest.approx(0.9) and (q[0], q[4]) == (0.0, 9.0)
    assert conf == pytest.approx(0.4)                                # |e - 4.5| <= 2 s: e = 3, 4, 5, 6
    # ten more with an empty radar, each 3 s early
    lr.add_errors((12.0, 6.0, 0, 0.0, -3.0) for _ in range(10))
    assert lr.estimate(12.0, 6.0, 0, 0.0) == (pytest.approx([-3.0] * 5), 1.0)
    # radar count 3-5 but its edge empty: no errors under the finest key, ten under (left, spent, count)
    assert lr.estimate(12.0, 6.0, 4, 0.7)[0][2] == pytest.approx(4.5)
    # one radar target: only (left, spent) has errors, all twenty: median of ten -3 and 0..9
    assert lr.estimate(12.0, 6.0, 1, 0.5)[0][2] == pytest.approx(-1.5)
    assert lr.estimate(3.0, 6.0, 4, 0.95) is None                    # another time left
    again = Learner(0.1)
    again.load(json.loads(json.dumps(lr.to_json())))
    assert np.allclose(again.estimate(14.0, 8.0, 5, 0.99)[0], q)
    both = merge_models([{"lights": {"J1": lr.to_json()}}, {"lights": {"J1": lr.to_json()}}])
    twice = Learner(0.1)
    twice.load(both["lights"]["J1"])
    assert len(twice.errors["3.1.2.3"]) == 20 and twice.estimate(12.0, 6.0, 1, 0.5)[0][2] == pytest.approx(-1.5)
    assert both["version"] == MODEL_VERSION


def test_a_model_of_an_older_version_is_refused(tmp_path):
    from cosim.settings.config import ScenarioError
    from cosim.sim.spat_files import load_model

    p = tmp_path / "spat_model.json"
    p.write_text(json.dumps({"forecast": "statistical", "lights": {"J1": {"errors": {"23": [1.0]}}}}))
    with pytest.raises(ScenarioError, match=r"model version None, allowed 2") as err:
        load_model(str(p))
    assert "\n" not in str(err.value)


def test_forecast_errors_by_horizon():
    df = pd.DataFrame({"time_s": [2.0, 5.0, 25.0, 28.0], "likely_end_s": [32.0, 31.0, 29.0, math.nan],
                       "next_switch_s": [10.0, 10.0, 29.0, 30.0], "actual_end_s": [30.0, 30.0, 30.0, math.nan]})
    out = forecast_errors(df).set_index("bin")
    assert out.loc["10-30", "rows"] == 2
    assert out.loc["10-30", "mae_likely_s"] == pytest.approx(1.5)       # |32-30|, |31-30|
    assert out.loc["10-30", "mae_next_switch_s"] == pytest.approx(20.0)
    assert out.loc["0-10", "mae_likely_s"] == pytest.approx(1.0)
    assert forecast_errors(df, 10.0)["rows"].sum() == 2


def test_unknown_light_is_a_green_out_of_reach_so_planners_can_stop():
    from cosim.sim.observation import GreenWindow
    from cosim.planner.window import speed_window
    from cosim.sim.v2x_info import UNKNOWN_ONSET_S

    # what v2x_info gives an unknown light: one window UNKNOWN_ONSET_S ahead, re-issued every step
    t = 50.0
    win = [(t + UNKNOWN_ONSET_S, t + UNKNOWN_ONSET_S + 30.0)]
    sw = speed_window(t, 40.0, 15.0, win, 20.0, 0.0, 2.6)
    assert sw.must_wait and sw.target_mps == pytest.approx(40.0 / UNKNOWN_ONSET_S)
    assert isinstance(GreenWindow(*win[0]), GreenWindow)


@pytest.mark.parametrize("value", [-0.1, 0.6, 1.5])
def test_spat_risk_outside_its_range_is_one_line(value):
    from cosim.settings.config import Scenario, ScenarioError, from_dict

    data = Scenario().to_dict()
    data["mpc"]["spat_risk"] = value
    with pytest.raises(ScenarioError, match=r"mpc.spat_risk = .* allowed a float in \[0.0, 0.5\]") as err:
        from_dict(data, "x.toml")
    assert "\n" not in str(err.value)
