"""Rule 3 at a priority link SUMO reports open but holds the vehicle at (cosim.sim.handover,
``held_at_priority_link``): no room past the junction behind a standing vehicle (SUMO's
MSVehicle::checkRewindLinkLanes), or a vehicle standing inside the junction on a way it may not pass.

Before: the MPC asked for accel dt (1.3 m/s) at the line step after step while SUMO held the vehicle at
0 (TAVF Hamburg: the largest group of overrides left, "standing at a line that shows green").
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from cosim.runner import run_once
from cosim.settings.config import from_dict
from cosim.sim.handover import held_at_priority_link, room_past_link_m, standing_foe
from sumo_net.build import sumo_binary

CAR = 7.5   # SUMO's default passenger car: length 5 m + minGap 2.5 m


def test_room_past_the_junction_ends_at_the_first_standing_vehicle():
    # one car inside the junction, one moving on the exit lane, one standing with its back at 40 m
    assert room_past_link_m(((0.0, 3.0, CAR),), ((20.0, 5.0, CAR), (40.0, 0.0, CAR))) == (25.0, True)
    assert room_past_link_m((), ((3.0, 0.05, CAR),)) == (3.0, True)         # 0.05 m/s: halting
    assert room_past_link_m(((0.0, 0.0, CAR),), ((20.0, 5.0, CAR),)) == (float("inf"), False)  # all moving


def test_sumo_holds_at_a_priority_link_only_when_it_cannot_go():
    no_room = ((), ((3.0, 0.0, CAR),))
    room = ((), ((30.0, 0.0, CAR),))
    args = dict(left_m=1.0, via_m=12.0, reach=10.0, length_m=5.0, min_gap_m=2.5, leader=None,
                leader_mps=float("inf"), foes=(), holding=False)
    assert held_at_priority_link("G", past=no_room, **args)
    assert not held_at_priority_link("G", past=room, **args)
    assert not held_at_priority_link("g", past=no_room, **args)              # minor: yield_link's case
    assert not held_at_priority_link("r", past=no_room, **args)              # a red is rule 3's no more
    assert not held_at_priority_link("G", past=no_room, **{**args, "left_m": 11.0})   # out of reach
    # a leader standing past the line, its back 18 m ahead (bumper to bumper): 1 m to the line, 12 m of
    # junction, 5 m behind it past the exit, less than the 7.5 m the vehicle needs
    lead = {**args, "leader": ("x", 18.0), "leader_mps": 0.0}
    assert held_at_priority_link("M", **lead)
    assert not held_at_priority_link("M", **{**lead, "leader_mps": 5.0})    # it drives on
    assert held_at_priority_link("M", **{**lead, "leader_mps": 5.0, "holding": True})
    assert not held_at_priority_link("M", **{**lead, "leader": ("x", 21.0)})   # 8 m: room enough


def test_a_foe_inside_the_junction_counts_unless_it_yields():
    assert standing_foe((":J_2_0", ":J_2_0", 0.0, False, False))              # same source, standing
    assert not standing_foe((":J_2_0", "in_0", 0.0, False, False))           # still before the junction
    assert not standing_foe((":J_2_0", ":J_2_0", 4.0, False, False))         # crossing
    assert standing_foe((":J_2_0", ":J_2_0", 4.0, False, False), holding=True)
    assert not standing_foe((":J_2_0", ":J_2_0", 0.0, False, True))          # it must yield to us


@pytest.fixture(scope="module")
def blocked_exit(tmp_path_factory):
    """A priority junction c: the main road w -> c -> e (connected vehicles every 8 s from 0 to 60 s) and a
    side road n -> c -> e (a human every 20 s); a human stands 40 s on ce with its back 3 m past the
    junction, so SUMO lets no vehicle onto c until it drives off."""
    d = tmp_path_factory.mktemp("blocked")
    (d / "n.nod.xml").write_text(
        '<nodes><node id="c" x="0" y="0" type="priority"/><node id="w" x="-400" y="0"/>'
        '<node id="e" x="300" y="0"/><node id="n" x="0" y="300"/></nodes>')
    (d / "n.edg.xml").write_text(
        '<edges><edge id="wc" from="w" to="c" numLanes="1" speed="13.89" priority="2"/>'
        '<edge id="ce" from="c" to="e" numLanes="1" speed="13.89" priority="2"/>'
        '<edge id="nc" from="n" to="c" numLanes="1" speed="13.89" priority="1"/></edges>')
    subprocess.run([sumo_binary("netconvert"), "-n", str(d / "n.nod.xml"), "-e", str(d / "n.edg.xml"),
                    "-o", str(d / "n.net.xml"), "--no-turnarounds"], check=True, capture_output=True)
    (d / "n.rou.xml").write_text(
        '<routes><vType id="cav"/><vType id="car"/>'
        '<vehicle id="blocker" type="car" depart="0" departPos="8" departSpeed="0">'
        '<route edges="ce"/><stop lane="ce_0" endPos="8" duration="40"/></vehicle>'
        '<flow id="main" type="cav" from="wc" to="ce" begin="0" end="60" period="8"/>'
        '<flow id="side" type="car" from="nc" to="ce" begin="5" end="60" period="20"/></routes>')
    (d / "run.sumocfg").write_text('<configuration><input><net-file value="n.net.xml"/>'
                                   '<route-files value="n.rou.xml"/></input></configuration>')
    return d


def test_a_connected_vehicle_sumo_holds_at_a_blocked_junction_is_sumos(blocked_exit, tmp_path):
    sc = from_dict({"name": "blocked", "seed": 1, "network": {"sumocfg": str(blocked_exit / "run.sumocfg")},
                    "traffic": {"connected_vtypes": ["cav"], "connected_share": 1.0},
                    "sim": {"step_s": 0.5, "end_s": 150.0}}, "blocked.toml")
    res = run_once(sc, "mpc", tmp_path / "mpc")
    v = res.vehicles
    con = v[v["connected"].astype(bool)]
    assert len(con) >= 5 and con["travel_time_s"].notna().all()
    assert res.summary["yield_handovers"] >= 1
    # before: the first connected vehicle stood ~30 s at the line with the MPC asking for 1.3 m/s
    assert con["overrides"].sum() <= len(con), con[["vehicle_id", "overrides"]].to_dict("records")
    assert v["collisions"].sum() == 0 and v["red_light_violations"].sum() == 0
