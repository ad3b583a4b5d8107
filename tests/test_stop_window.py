"""The right turn on red in the arrival window (issue 28, S8's step 2, cosim.sim.stop_window).

Real SUMO: a queue of IntersectionZoo's calibrated human IDM drivers forms at a red on a one-lane
approach built by netconvert, and :class:`IdmQueue` (SUMO's IDM replayed from the vType) predicts when
each crosses at the green. The rest by hand: the ``s`` run before a green of the zoo's SLC 25 program,
the stand-to-stand turn time, the shifted windows and the column test.
"""

from __future__ import annotations

import math

import pytest

from cosim.sim.observation import GreenWindow
from cosim.sim.plant import SumoPlant
from cosim.sim.queue_discharge import DischargeModel
from cosim.sim.stop_window import (IdmQueue, column_exceeds, has_stop, low_capacity_windows, stand_gap_m, stop_before,
                                   turn_s, window_stop_s)
from tests.test_queue_spat import light_net, queue_files

RED_S, GREEN_S, STEP_S, N = 60.0, 80.0, 0.5, 10
TOL_S = 1.0          # predicted vs measured crossing of every vehicle of the queue [s]
# IntersectionZoo's human driver (SLC 25 a1's first human vType, routes.rou.xml)
HUMAN = dict(accel=0.7440256459350946, decel=1.7567660417494046, tau=0.3206162701940555, minGap=2.03515932004147,
             length=5.0)


def _net(folder):
    light_net(folder, 13.41, RED_S, GREEN_S)
    attrs = " ".join(f'{k}="{v}"' for k, v in HUMAN.items())
    return queue_files(folder, f'carFollowModel="IDM" {attrs} speedDev="0"', 3, N, STEP_S)


def test_a_real_idm_queue_discharges_as_replayed(tmp_path):
    files = _net(tmp_path)
    cross = {}
    with SumoPlant(files, STEP_S, tmp_path, write_outputs=False) as plant:
        while plant.expected_vehicles() > 0 and plant.time_s < RED_S + GREEN_S:
            plant.step()
            if plant.time_s >= RED_S - STEP_S - 1e-9 and "n" not in cross:
                cross["n"], cross["back"] = plant.lane_queue("a_0")[:2]
            for vid in plant.vehicle_ids():
                if vid not in cross and not plant.route_read(vid)[1]:   # no light ahead: past the line
                    cross[vid] = plant.time_s
    assert cross["n"] == N                      # the whole column stood at the line at the onset
    gap = stand_gap_m(N, cross["back"], HUMAN["length"])
    assert 1.0 < gap < HUMAN["minGap"]          # SUMO's IDM queue stands closer than minGap
    model = IdmQueue(HUMAN["accel"], HUMAN["decel"], HUMAN["tau"], HUMAN["length"], HUMAN["minGap"], 13.41, STEP_S,
                     gap)
    pred = [model.crossing_s(k, RED_S) for k in range(N)]
    got = [cross[f"v{k}"] for k in range(N)]
    assert max(abs(p - c) for p, c in zip(pred, got)) <= TOL_S, (pred, got)
    # standing at minGap instead, the replay lets the 10th vehicle cross seconds early
    at_min_gap = IdmQueue(HUMAN["accel"], HUMAN["decel"], HUMAN["tau"], HUMAN["length"], HUMAN["minGap"], 13.41,
                          STEP_S)
    assert got[-1] - at_min_gap.crossing_s(N - 1, RED_S) > 3.0
    # IDM's smooth start: the same vType replayed as Krauss would clear the queue seconds too early
    krauss = DischargeModel(HUMAN["tau"], HUMAN["accel"], 0.0, HUMAN["length"] + HUMAN["minGap"], 13.41, STEP_S,
                            HUMAN["decel"], HUMAN["minGap"])
    assert got[-1] - krauss.crossing_s(N - 1, RED_S) > 3.0


# SLC 25's light TL (net.net.xml): link 4 (approach B, right turn) shows 's' for 56 s, then 'G' for 20 s
TL_STATES = ("GGGrsrGGGrsr", "yyyrsryyyrsr", "rrrGsrrrrGsr", "rrrysrrrrysr", "srrrGGsrrrGG", "srrryysrrryy")
TL_DURATIONS = (35.0, 3.0, 15.0, 3.0, 20.0, 3.0)


def test_the_s_run_before_each_green():
    assert has_stop(TL_STATES, 4) and has_stop(TL_STATES, 0) and not has_stop(TL_STATES, 1)
    assert stop_before(TL_STATES, TL_DURATIONS, 4) == (0.0, 0.0, 0.0, 0.0, 56.0, 0.0)
    # link 0 (approach A's right turn): 's' through phases 4-5, green from phase 0 on
    assert stop_before(TL_STATES, TL_DURATIONS, 0) == (23.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    # link 1 (a through movement): its green follows a red, no 's' before it
    assert stop_before(TL_STATES, TL_DURATIONS, 1) == (0.0,) * 6
    starts = (0.0, 35.0, 38.0, 53.0, 56.0, 76.0)
    assert window_stop_s(56.0 + 79.0 * 3, 0.0, 79.0, starts, stop_before(TL_STATES, TL_DURATIONS, 4)) == 56.0
    assert window_stop_s(10.0, 0.0, 79.0, starts, stop_before(TL_STATES, TL_DURATIONS, 4)) == 0.0


def test_turn_time_of_the_zoo_vtypes():
    # stand to stand over length + minGap at accel then decel, plus one step: 5.69 s for the human
    # (measured on SLC 30 a0: 5.5 s), 3.41 s for the connected 'rl' IDM car
    assert turn_s(5.0, HUMAN["minGap"], HUMAN["accel"], HUMAN["decel"], 0.5) == pytest.approx(5.688, abs=1e-3)
    assert turn_s(5.0, 2.0, 2.6, 4.5, 0.5) == pytest.approx(math.sqrt(14.0 * (1 / 2.6 + 1 / 4.5)) + 0.5)


def test_windows_open_on_s_once_the_vehicles_ahead_have_turned():
    wins = (GreenWindow(156.0, 176.0), GreenWindow(235.0, 255.0))
    got = low_capacity_windows(wins, (56.0, 56.0), 2 * 5.7)
    assert got == (GreenWindow(100.0 + 11.4, 176.0), GreenWindow(179.0 + 11.4, 255.0))
    assert got[1].start_s - got[0].start_s == pytest.approx(79.0)       # the program keeps its cycle
    # a queue that the 's' run cannot serve before the onset leaves the green as it was
    assert low_capacity_windows(wins, (56.0, 56.0), 60.0) == wins
    assert low_capacity_windows(wins, (0.0, 0.0), 0.0) == wins


def test_the_column_against_the_coming_green():
    human = IdmQueue(HUMAN["accel"], HUMAN["decel"], HUMAN["tau"], HUMAN["length"], HUMAN["minGap"], 13.41, STEP_S)
    fits = max(k for k in range(40) if human.crossing_s(k, 0.0) < 20.0) + 1
    assert 5 <= fits <= 10                     # 2-3 s a vehicle after IDM's start
    assert not column_exceeds([human] * fits, 20.0)
    assert column_exceeds([human] * (fits + 1), 20.0)
