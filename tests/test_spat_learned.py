"""The ``learned`` SPaT forecast of actuated lights (issue 28, cosim.sim.spat_coming): hand-checked
chains, durations and windows, then on a real netconvert-built actuated corridor with SUMO's own
actuated logic the onset of a coming green against the switch that really happened, and a closed MPC
loop on it (no red crossed, no collision)."""

from __future__ import annotations

import numpy as np
import pytest

from cosim.sim import spat_coming as coming
from cosim.sim.plant import SumoPlant
from cosim.sim.spat import SpatProvider
from cosim.sim.sumo_inputs import build
from cosim.sim.v2x import WINDOW_HORIZON_S
from tests.test_actuated import BASE as ACTUATED_BASE, scenario_from

# test_actuated's corridor at 300 veh/h on the main road
BASE = {**ACTUATED_BASE, "demand": {**ACTUATED_BASE["demand"], "flow_vph": 300.0}}
CROSS_LINK = 0      # green in phase 0 (fixed, 27 s); its onset follows the corridor's actuated green


def _scenario(**over):
    return scenario_from(BASE, **over)


def test_chain_follows_next_and_skips_phases_the_light_never_runs():
    # TAVF's pattern: phase 3 goes back to 0 (next="0"), phases 4-7 are switching phases
    nxt = (1, 2, 3, 0, 5, 6, 7, 0)
    durs = (10.0, 3.0, 10.0, 3.0, 4.0, 2.0, 4.0, 2.0)
    chain = coming.chain_of(nxt, 2, 30.0, durs)
    assert chain[:6] == (3, 0, 1, 2, 3, 0)
    assert 4 not in chain and 5 not in chain
    # enough phases for two cycles (26 s each) plus the horizon
    assert sum(durs[p] for p in chain) >= 2 * 26.0 + 30.0


def test_durations_are_the_learned_median_within_the_bounds():
    assert coming.coming_duration_s(None, 82.0, 5.0, 50.0) == 50.0             # program clipped to maxDur
    assert coming.coming_duration_s([7.0, 9.0], 82.0, 5.0, 50.0) == 50.0       # too few learned
    assert coming.coming_duration_s([7.0, 9.0, 30.0], 82.0, 5.0, 50.0) == 9.0  # the median
    assert coming.coming_duration_s([1.0, 2.0, 3.0], 20.0, 5.0, 50.0) == 5.0   # never below minDur
    assert coming.coming_duration_s([9.0, 9.0, 9.0], 3.0, 3.0, 3.0) == 3.0     # fixed phase: its duration


def test_windows_by_hand():
    states = ("Gr", "yr", "rG", "ry")
    chain = (1, 2, 3, 0, 1, 2, 3, 0)
    later = tuple((d,) * 5 for d in (3.0, 10.0, 3.0, 20.0, 3.0, 10.0, 3.0, 20.0))
    # link 1, red while phase 0 runs (started at 90, likely end 105, min end 100)
    w = coming.green_windows(states, 1, 0, 90.0, 100.0, 105.0, chain, later, 100.0, 200.0, 10.0)
    assert [(x.start_s, x.end_s) for x in w][:2] == [(108.0, 118.0), (144.0, 154.0)]
    # link 0, green now: the running green ends at minEndTime (firm), the next one follows the likely end
    w = coming.green_windows(states, 0, 0, 90.0, 100.0, 105.0, chain, later, 99.0, 200.0, 10.0)
    assert [(x.start_s, x.end_s) for x in w][:2] == [(90.0, 100.0), (121.0, 141.0)]
    # learned (index 2) for the other approach's phase, the program's (index 3) for the link's own green
    q0, q2 = (5.0, 8.0, 8.0, 30.0, 40.0), (5.0, 6.0, 6.0, 20.0, 40.0)
    later = ((3.0,) * 5, q2, (3.0,) * 5, q0) * 2
    w = coming.green_windows(states, 1, 0, 90.0, 100.0, 105.0, chain, later, 100.0, 200.0, 30.0)
    assert [(x.start_s, x.end_s) for x in w][:2] == [(108.0, 128.0), (142.0, 162.0)]
    w = coming.green_windows(states, 0, 0, 90.0, 100.0, 105.0, chain, later, 99.0, 200.0, 30.0)
    assert [(x.start_s, x.end_s) for x in w][:2] == [(70.0, 100.0), (117.0, 147.0)]


def _onset_errors(sc, folder, until_s: float):
    """Per forecast: |predicted - real| onset of the cross link's next green, for every step at which
    that link is red and its green is >= 5 s away [s]; and the number of completed durations used."""
    files, _init = build(sc, folder)
    with SumoPlant(files, sc.sim.step_s, folder, write_outputs=False) as plant:
        plant.step()
        provs = {f: SpatProvider(plant, f, 0.1, sc.spat.radar_range_m, sc.sim.step_s, WINDOW_HORIZON_S, log=False)
                 for f in ("program", "learned")}
        pred = {f: [] for f in provs}
        times, states = [], []
        while plant.time_s < until_s:
            t = plant.time_s
            for f, prov in provs.items():
                snap = prov.snapshot(t)["J1"]
                wins = snap.windows(CROSS_LINK, t, WINDOW_HORIZON_S + 100.0)
                pred[f].append(next((w.start_s for w in wins if w.start_s > t), np.nan))
            times.append(t)
            states.append(snap.link_state(CROSS_LINK))
            plant.step()
        learned = sum(len(v) for v in provs["learned"].learners["J1"].durations.values())
    times, green = np.asarray(times), np.asarray([s == "g" for s in states])
    onsets = times[1:][green[1:] & ~green[:-1]]
    real = np.array([onsets[onsets > t][0] if (onsets > t).any() else np.nan for t in times])
    use = ~green & np.isfinite(real) & (real - times >= 5.0)
    return {f: np.abs(np.asarray(p)[use] - real[use]) for f, p in pred.items()}, learned


def test_learned_onset_of_a_coming_green_beats_the_program(tmp_path):
    err, learned = _onset_errors(_scenario(), tmp_path / "net", 600.0)
    assert learned > 20 and len(err["program"]) > 150
    mae_p, mae_l = float(np.mean(err["program"])), float(np.mean(err["learned"]))
    # the corridor's actuated green (program 20 s, 5-40 s) gaps out early at 300 veh/h: the program
    # forecast plans the cross street's green too late
    # measured 4.04 s against 5.62 s (250 steps, seed 3); at 600 veh/h no better (8.7 s against 8.5 s):
    # there the running green's extension (minEndTime, moving) dominates the error
    assert mae_l < 0.8 * mae_p and mae_l < mae_p - 1.0, (mae_l, mae_p)


def test_mpc_on_the_learned_forecast_crosses_no_red_and_collides_with_nobody(tmp_path):
    from cosim.planner.context import ControllerContext
    from cosim.planner.registry import make_fleet
    from cosim.runner import controller_spec
    from cosim.sim.loop import run_loop

    sc = _scenario(demand__duration_s=200.0, sim__duration_s=300.0, spat__forecast="learned",
                   demand__flow_vph=600.0)
    files, init = build(sc, tmp_path / "net")
    order = {v[0]: i for i, v in enumerate(init.vehicles)}
    ctx = ControllerContext.from_scenario(sc)
    with SumoPlant(files, sc.sim.step_s, tmp_path / "net", write_outputs=False) as plant:
        res = run_loop(plant, sc, controller_spec("mpc", ctx, None), make_fleet("mpc", ctx), order,
                       set(init.connected))
    assert len(res.crossings) > 50
    assert all(c[4] not in ("r", "u") for c in res.crossings)
    assert res.collisions == []


if __name__ == "__main__":
    pytest.main([__file__, "-q"])
