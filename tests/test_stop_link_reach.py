"""Rule 1 (a link showing ``s``) acts where SUMO's junction model acts (cosim.sim.handover.reach_m), or
on a vehicle that reaches the line while the link still shows ``s``; upstream, a vehicle that reaches
the line only after the link's green has opened stays the planner's (issue 28, IntersectionZoo SLC 10 a0
and 30 a0: the connected right-turners were SUMO's from 400 m out through every red and the planner's
again at every green). Real netconvert junction of type ``traffic_light_right_on_red``, real SUMO, MPC.
"""

from __future__ import annotations

import pandas as pd
import pytest

from cosim.runner import run_once
from cosim.settings.config import from_dict
from cosim.sim.handover import FOE_VISIBILITY_M, reach_m, stop_link_ahead
from tests.test_handover import ror_junction


def test_reach_is_one_step_the_euler_braking_distance_and_the_foe_visibility():
    # 10 m/s, decel 4.5, dt 0.5: 5 m in the step, then 7.75 + 5.5 + 3.25 + 1.0 = 0.5 (4 x 10 - 2.25 x 10) m
    assert reach_m(10.0, 4.5, 0.5) == pytest.approx(5.0 + 8.75 + FOE_VISIBILITY_M)
    assert reach_m(0.0, 4.5, 0.5) == pytest.approx(FOE_VISIBILITY_M)
    assert reach_m(-1.0, 4.5, 0.5) == pytest.approx(FOE_VISIBILITY_M)


def test_a_link_showing_s_is_sumos_within_reach_when_held_or_when_the_vehicle_arrives_on_s():
    far = (("J", 3, 80.0, "s"),)
    assert stop_link_ahead(far, 18.25) is None                            # upstream: the planner's
    assert stop_link_ahead(far, 18.25, holding=True) == "J"               # once SUMO's, SUMO's while 's'
    assert stop_link_ahead(far, 18.25, arrives_on_s=True) == "J"          # it reaches the line on 's'
    assert stop_link_ahead((("J", 3, 18.0, "s"),), 18.25) == "J"          # within reach
    assert stop_link_ahead((("J", 3, 10.0, "r"),), 18.25, True, True) is None   # a red is a red
    assert stop_link_ahead(far) == "J"                                    # no reach given: everywhere


@pytest.fixture(scope="module")
def junction(tmp_path_factory):
    """test_handover's right-on-red junction (400 m legs, a third of the right-turners connected in
    the runs below), flows for 150 s."""
    return ror_junction(tmp_path_factory.mktemp("ror_reach"), 150.0)


def _run(junction, controller, out):
    sc = from_dict({"name": "ror_reach", "seed": 1, "network": {"sumocfg": str(junction / "run.sumocfg")},
                    "traffic": {"connected_vtypes": ["cav"], "connected_share": 1.0 / 3.0},
                    "sim": {"step_s": 0.5, "end_s": 250.0}}, "ror_reach.toml")
    return run_once(sc, controller, out)


def test_upstream_right_turners_are_planned_through_s_and_handed_over_where_sumo_acts(junction, tmp_path):
    mpc, sumo = _run(junction, "mpc", tmp_path / "mpc"), _run(junction, "sumo", tmp_path / "sumo")
    st = pd.read_parquet(mpc.out_dir / "steps.parquet")
    on_s = st[st["connected"] & (st["tls_id"] == "c") & (st["signal_state"] == "r")]   # 's' logs as 'r'
    # before: SUMO drove every connected right-turner in every step its link showed 's' (0 commanded)
    planned = on_s[on_s["command_mps"].notna()]
    assert len(planned) > 0 and planned["signal_distance_m"].max() > 100.0
    x = pd.read_csv(mpc.out_dir / "crossings.csv")
    assert len(x[x["connected"] & x["state"].str.startswith("s")]) > 0         # they still go on 's'
    for res in (mpc, sumo):
        v = res.vehicles
        assert v["collisions"].sum() == 0 and v["red_light_violations"].sum() == 0
    a, b = (r.vehicles.set_index("vehicle_id") for r in (mpc, sumo))
    both = a.index[a["travel_time_s"].notna()].intersection(b.index[b["travel_time_s"].notna()])
    assert len(both) >= 40
    # all vehicles, the humans behind the connected ones included, lose no time against plain SUMO
    assert a.loc[both, "travel_time_s"].mean() <= b.loc[both, "travel_time_s"].mean() + 1.0
