"""The loop's fused per-vehicle paths (issue 29 item 3) are pure speed-ups: on short real runs of the
shipped arterial under ``mpc`` the loop with ``CoSimLoop.fast_observe`` (and the other fast flags of the
loop's files) hands the controller the same observations at every step and logs the same rows,
crossings, hand-overs and channel counters as the reference paths (compared value by value, NaN equal
to NaN, types included: tests.test_glue_same._same)."""

from __future__ import annotations

import pytest

from cosim.settings.config import load_scenario
from cosim.sim.loop import LOG_COLUMNS, CoSimLoop
from cosim.sim.plant import SumoPlant
from tests.test_glue_same import ARTERIAL, _run, _same


class ReferenceLoop(CoSimLoop):
    """Every fast path of the loop's files off."""

    fast_observe = False
    fast_glue = False


class ReferencePlant(SumoPlant):
    """``getBestLanes`` at every call."""

    best_lanes_once = False


@pytest.mark.parametrize("sets", [
    {"traffic.connected_share": 0.5, "sim.end_s": 60.0},
    # lossy, late channel with queues in the SPaT message: InfoLayer.lights' general path
    {"traffic.connected_share": 0.5, "sim.end_s": 40.0, "v2x.loss": 0.2, "v2x.latency_s": 0.3,
     "spat.queue": "window"},
], ids=["ideal", "lossy-queue"])
def test_fast_loop_gives_the_observations_and_log_of_the_reference(tmp_path, sets):
    sc = load_scenario(ARTERIAL, sets)
    new_obs, new = _run(sc, tmp_path / "new", CoSimLoop, SumoPlant)
    ref_obs, ref = _run(sc, tmp_path / "ref", ReferenceLoop, ReferencePlant)
    assert sum(len(o) for o in new_obs) > 500            # the comparison is not vacuous
    assert any(ob.leader is not None and ob.leader.plan_position_m for o in new_obs for ob in o.values())
    assert any(ob.leader is not None and not ob.leader.connected for o in new_obs for ob in o.values())
    assert any(ob.index >= 2 for o in new_obs for ob in o.values())      # chains of connected vehicles
    assert sum(ob.signal is not None for o in new_obs for ob in o.values()) > 500
    assert len(new_obs) == len(ref_obs)
    for k, (a, b) in enumerate(zip(new_obs, ref_obs)):
        _same(a, b, f"step {k}")
    ms = LOG_COLUMNS.index("solve_ms")                  # wall clock: the one column that may differ
    _same([r[:ms] + r[ms + 1:] for r in new.rows], [r[:ms] + r[ms + 1:] for r in ref.rows], "rows")
    for name in ("crossings", "signals", "spat", "stop_link_handovers", "lane_change_handovers",
                 "yield_handovers", "cooperation_handovers"):
        _same(getattr(new, name), getattr(ref, name), name)
    assert new.channel == ref.channel
    # the hand-over paths ran (SUMO took vehicles over in these runs)
    assert len(new.lane_change_handovers) + len(new.yield_handovers) + len(new.stop_link_handovers) > 0


def test_plant_reads_are_read_and_route_read(tmp_path):
    """SumoPlant.reads (the fast loop's one pass over the vehicles) gives per vehicle what ``read`` and
    ``route_read`` give, with the lane's limit for the planned vehicles only, on 200 s of the arterial
    under SUMO's own driving while vehicles enter, cross junctions and leave."""
    from cosim.sim.sumo_inputs import build_any
    from tests.test_plant_reads import _same as same_values

    sc = load_scenario(ARTERIAL, {"traffic.connected_share": 0.5})
    files, _init = build_any(sc, tmp_path / "sumo")
    reads = limited = 0
    with SumoPlant(files, sc.sim.step_s, tmp_path, (), write_outputs=False) as plant:
        for step in range(400):
            plant.step()
            plant.arrived_ids()
            ids = plant.vehicle_ids()
            planned = {v for k, v in enumerate(ids) if (k + step) % 2 == 0}
            got = plant.reads(ids, planned)
            xs, vs, fuels = plant.read(ids)
            want = [(xs[k], vs[k], fuels[k], *plant.route_read(v, v in planned)) for k, v in enumerate(ids)]
            same_values(got, want, f"t={plant.time_s}")
            reads += len(ids)
            limited += sum(r[6] == r[6] for r in got)
    assert reads > 10_000 and 0 < limited < reads      # both branches of the lane's limit


def test_cooperation_over_the_blinking_vehicles_is_the_rule_over_all(tmp_path):
    """handover_coop.cooperating_blinking given SumoPlant.blinking (the fast loop's cooperation rule) gives
    at every label what handover_coop.cooperating gives over every vehicle, on 300 s of the arterial at
    50 % connected under SUMO's own driving (vehicles signal before their turns and lane changes); the
    holding set is the previous label's result. ``best_lanes`` is read once per vehicle and label: the
    second call returns the first call's object and equals a fresh ``getBestLanes``."""
    from cosim.sim.handover_coop import cooperating, cooperating_blinking
    from cosim.sim.sumo_inputs import build_any

    sc = load_scenario(ARTERIAL, {"traffic.connected_share": 0.5})
    files, init = build_any(sc, tmp_path / "sumo")
    connected = set(init.connected)
    blinks = rule_hits = best = 0
    holding: set = set()
    with SumoPlant(files, sc.sim.step_s, tmp_path, (), write_outputs=False) as plant:
        for _step in range(600):
            plant.step()
            plant.arrived_ids()
            ids = plant.vehicle_ids()
            speeds = dict(zip(ids, plant.read(ids)[1]))
            blinking = plant.blinking(ids)
            assert blinking == [(v, plant.signals(v)) for v in ids if plant.signals(v) & 3]
            got = cooperating_blinking(plant, blinking, connected, speeds, holding)
            want = cooperating(plant, ids, connected, speeds, holding)
            assert list(got.items()) == list(want.items())
            assert cooperating_blinking(plant, blinking, set(), speeds, holding) == {}
            for vid, _bits in blinking[:3]:
                first = plant.best_lanes(vid)
                assert plant.best_lanes(vid) is first
                del plant._best_now[vid]
                assert plant.best_lanes(vid) == first        # a fresh read at the same label
                best += 1
            blinks += len(blinking)
            rule_hits += len(got)
            holding = set(got)
    assert blinks > 1000 and rule_hits > 0 and best > 100   # not vacuous (seen: 3,266 / 24 / 1,627)
