"""The one observation path: route-based observations, V2V frames, chains and the crossing check,
on real SUMO (the generated corridor and the shipped multi-lane arterial)."""

from __future__ import annotations

import math

import pandas as pd
import pytest

from cosim.settings.config import load_scenario
from cosim.sim.loop import CROSSING_COLUMNS, LOG_COLUMNS, add_power_demand, run_loop
from cosim.results.metrics import vehicle_metrics
from cosim.sim.observation import Command, ControllerSpec
from cosim.sim.plant import SumoPlant
from cosim.sim.v2x import leader_view_route
from cosim.sim.sumo_inputs import build_any
from tests.conftest import CORRIDOR8, ROOT, small


class Recorder:
    """A fleet that drives every commanded vehicle at a fixed speed and keeps what it saw."""

    def __init__(self, speed_mps: float):
        self.speed_mps, self.seen = speed_mps, []

    def make_steps(self, observations):
        self.seen.extend(observations.values())
        return {vid: Command(speed_mps=self.speed_mps) for vid in observations}


def _run(sc, tmp_path, fleet, spec, connected=None):
    files, init = build_any(sc, tmp_path / "sumo")
    conn = set(init.connected) if connected is None else connected
    order = {v[0]: i for i, v in enumerate(init.vehicles)}
    with SumoPlant(files, sc.sim.step_s, tmp_path, write_outputs=False) as plant:
        res = run_loop(plant, sc, spec, fleet, order, conn, getattr(init, "end_s", None))
    return res, init


def test_leader_plan_is_shifted_into_the_followers_frame():
    # leader at 100 m in its own frame, follower at 40 m in its frame, gap 15 m, length 5 m:
    # the leader's front sits at 40 + 15 + 5 = 60 m for the follower, so its plan moves by -40 m.
    lv = leader_view_route("L", 15.0, 10.0, 0.0, True, (3.0, (105.0, 110.0), (10.0, 10.0)), 100.0, 40.0, 5.0)
    assert lv.plan_position_m == pytest.approx((65.0, 70.0)) and lv.plan_t0_s == 3.0
    human = leader_view_route("L", 15.0, 10.0, 0.0, False, (3.0, (105.0,), (10.0,)), 100.0, 40.0, 5.0)
    assert human.plan_position_m == () and not human.connected
    # the message's planned crossings move with it (stop line 500 m -> 460 m, window and time kept), and
    # the braking the follower must assume is the one given, with no message age until the loop sets it
    lv = leader_view_route("L", 15.0, 10.0, 0.0, True, (3.0, (105.0, 110.0), (10.0, 10.0), ((500.0, 2, 121.5),)),
                           100.0, 40.0, 5.0, 4.5)
    assert lv.plan_gates == ((pytest.approx(460.0), 2, 121.5),) and lv.max_brake_mps2 == 4.5
    assert lv.message_age_s == 0.0


def test_red_light_crossings_agree_with_the_corridor_metric(tmp_path):
    """A vehicle told to ignore red (speed mode 0) runs the lights; the route-based crossing log on its
    own link and the corridor's x-based check count the same violations, and more than zero."""
    sc = small(load_scenario(CORRIDOR8), **{"platoon.vehicles": 1, "platoon.speed_mps": [9.0, 9.0]})
    res, init = _run(sc, tmp_path, Recorder(9.0), ControllerSpec("blind", speed_mode=0), {"v0"})
    cr = pd.DataFrame(res.crossings, columns=list(CROSSING_COLUMNS))
    assert len(cr) == sc.corridor.signal_count and set(cr["tls_id"]) == {"J1", "J2", "J3"}
    df = pd.DataFrame(res.rows, columns=list(LOG_COLUMNS))
    add_power_demand(df, sc)
    veh = vehicle_metrics(df, sc, res.corridor, "blind", res.collisions, {"v0": init.position_m[0]},
                          {"v0": init.speed_mps[0]})
    red_log = int(cr["state"].isin(["r", "u"]).sum())
    assert red_log > 0 and red_log == int(veh["red_light_violations"].iloc[0])
    # each crossing's state is the program's state at that label
    for r in cr.itertuples():
        prog = res.corridor.programs[int(r.tls_id[1:]) - 1]
        assert (r.state.lower() == prog.state_at(r.time_s)) or (r.state == "G" and prog.state_at(r.time_s) == "g")


def test_chain_index_restarts_behind_a_human(tmp_path):
    """Every other demand vehicle connected: each connected vehicle's leader is human, so its chain
    index is 0 and it gets no plan; with all connected, the index counts up the chain."""
    base = load_scenario(ROOT / "scenarios" / "corridor_demand.toml",
                         {"corridor.signal_count": 2, "demand.duration_s": 120.0, "demand.flow_vph": 900.0,
                          "demand.arrivals": "uniform", "sim.duration_s": 200.0,
                          "traffic.connected_pattern": "every_k", "traffic.connected_share": 0.5})
    rec = Recorder(8.0)
    _run(base, tmp_path / "a", rec, ControllerSpec("rec"))
    with_leader = [o for o in rec.seen if o.leader is not None]
    assert with_leader and all(o.index == 0 and not o.leader.connected for o in with_leader)
    rec_all = Recorder(8.0)
    _run(base.with_overrides({"traffic.connected_share": 1.0}), tmp_path / "b", rec_all, ControllerSpec("rec"))
    assert max(o.index for o in rec_all.seen) >= 3
    assert all((o.index > 0) == (o.leader is not None and o.leader.connected) for o in rec_all.seen)


def test_arterial_observations_follow_each_route(tmp_path):
    """On the multi-lane arterial (actuated lights, turns, lane changes): a vehicle's stop lines are
    fixed in its frame, the distance to the next line matches them, the lights ahead are nearest first,
    and SUMO-driven vehicles never cross on red."""
    sc = load_scenario(ROOT / "scenarios" / "arterial.toml", {"sim.end_s": 150.0,
                                                              "traffic.connected_share": 0.3})
    rec = Recorder(None)
    rec.make_steps = lambda obs: (rec.seen.extend(obs.values()), {v: Command(speed_mps=None) for v in obs})[1]
    res, init = _run(sc, tmp_path, rec, ControllerSpec("watch"))
    assert rec.seen, "no connected vehicle was observed"
    lines: dict[tuple[str, str], float] = {}
    for o in rec.seen:
        if o.signal is None:
            continue
        assert o.signal.stop_line_m - o.position_m == pytest.approx(o.signal.distance_m, abs=1e-6)
        ahead = [l.stop_line_m for l in o.lights_ahead]
        assert ahead == sorted(ahead) and ahead[0] == o.signal.stop_line_m
        key = (o.vehicle_id, o.signal.tls_id)
        assert lines.setdefault(key, o.signal.stop_line_m) == pytest.approx(o.signal.stop_line_m, abs=1e-9)
        assert o.speed_limit_mps > 0 and math.isfinite(o.segment_end_m)
    cr = pd.DataFrame(res.crossings, columns=list(CROSSING_COLUMNS))
    assert len(cr) > 20 and not cr["state"].isin(["r", "u"]).any()
    assert not res.collisions
