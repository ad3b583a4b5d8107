"""Right turn on red (SUMO link state ``s``): SUMO drives a connected vehicle while its next link
shows ``s`` (cosim.sim.handover), on a real netconvert junction of type
``traffic_light_right_on_red`` and real SUMO, under the MPC.

Before: the MPC saw ``s`` as closed and held its right-turners at the line through the whole phase
(IntersectionZoo SLC 10 a0 at 100 %: they crossed 11.9 s later than plain SUMO's drivers at that light).
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import pandas as pd
import pytest

from cosim.runner import run_once
from cosim.settings.config import from_dict
from cosim.sim.handover import lane_offset, stop_link_ahead
from cosim.sim.handover_coop import BLINKER_LEFT, BLINKER_RIGHT, wanted_side
from sumo_net.build import sumo_binary

END_S = 200.0


def test_only_a_link_showing_s_is_sumos():
    assert stop_link_ahead((("J", 3, 80.0, "s"), ("K", 0, 400.0, "r"))) == "J"
    assert stop_link_ahead((("J", 3, 1.2, "r"),)) is None                      # a red is a red
    assert stop_link_ahead((("J", 3, 1.2, "G"), ("K", 0, 400.0, "s"))) is None  # only the next light counts
    assert stop_link_ahead(()) is None


def _netconvert(d: Path) -> None:
    """netconvert n.nod / n.edg / n.con.xml in ``d`` into n.net.xml (no turnarounds)."""
    subprocess.run([sumo_binary("netconvert"), "-n", str(d / "n.nod.xml"), "-e", str(d / "n.edg.xml"),
                    "-x", str(d / "n.con.xml"), "-o", str(d / "n.net.xml"), "--no-turnarounds"],
                   check=True, capture_output=True)


def _sumocfg(d: Path) -> Path:
    """run.sumocfg in ``d`` over its n.net.xml and n.rou.xml; returns ``d``."""
    (d / "run.sumocfg").write_text('<configuration><input><net-file value="n.net.xml"/>'
                                   '<route-files value="n.rou.xml"/></input></configuration>')
    return d


def ror_junction(d: Path, end_s: float) -> Path:
    """A four-leg junction with SUMO's right-on-red lights in ``d``, 400 m legs: connected right-turners
    west -> south every 3 s merge into the north -> south stream (every 6 s), which has green while the
    west approach shows them 's'; both flows until ``end_s``. Returns ``d``."""
    (d / "n.nod.xml").write_text(
        '<nodes><node id="c" x="0" y="0" type="traffic_light_right_on_red"/><node id="w" x="-400" y="0"/>'
        '<node id="e" x="400" y="0"/><node id="n" x="0" y="400"/><node id="s" x="0" y="-400"/></nodes>')
    (d / "n.edg.xml").write_text(
        '<edges>' + "".join(f'<edge id="{a}{b}" from="{a}" to="{b}" numLanes="1" speed="13.89"/>'
                            for a, b in (("w", "c"), ("c", "e"), ("n", "c"), ("c", "s"), ("e", "c"), ("c", "w"),
                                         ("s", "c"), ("c", "n"))) + '</edges>')
    subprocess.run([sumo_binary("netconvert"), "-n", str(d / "n.nod.xml"), "-e", str(d / "n.edg.xml"),
                    "-o", str(d / "n.net.xml"), "--no-turnarounds"], check=True, capture_output=True)
    (d / "n.rou.xml").write_text(
        '<routes><vType id="cav"/><vType id="car"/>'
        f'<flow id="right" type="cav" from="wc" to="cs" begin="0" end="{end_s:g}" period="3"/>'
        f'<flow id="thru" type="car" from="nc" to="cs" begin="0" end="{end_s:g}" period="6"/></routes>')
    return _sumocfg(d)


@pytest.fixture(scope="module")
def junction(tmp_path_factory):
    """:func:`ror_junction` with flows for 120 s."""
    return ror_junction(tmp_path_factory.mktemp("ror"), 120.0)


def _run(junction, controller, out, end_s=END_S):
    sc = from_dict({"name": "ror", "seed": 1, "network": {"sumocfg": str(junction / "run.sumocfg")},
                    "traffic": {"connected_vtypes": ["cav"], "connected_share": 1.0},
                    "sim": {"step_s": 0.5, "end_s": end_s}}, "ror.toml")
    return run_once(sc, controller, out)


def test_connected_right_turners_go_on_s_as_sumos_drivers_do(junction, tmp_path):
    mpc, sumo = _run(junction, "mpc", tmp_path / "mpc"), _run(junction, "sumo", tmp_path / "sumo")
    x = pd.read_csv(mpc.out_dir / "crossings.csv")
    on_s = x[x["connected"] & x["state"].str.startswith("s")]
    assert len(on_s) > 0, x["state"].value_counts().to_dict()               # before: none (they waited)
    assert mpc.summary["stop_link_handovers"] >= len(on_s)
    for res in (mpc, sumo):
        v = res.vehicles
        assert v["collisions"].sum() == 0 and v["red_light_violations"].sum() == 0
    # the right-turners lose no time against SUMO's own drivers on the same vehicles (measured: -0.9 s,
    # 36 vehicles; without the hand-over +5.8 s, and not one connected crossing on 's')
    a, b = (r.vehicles.set_index("vehicle_id") for r in (mpc, sumo))
    both = a.index[a["connected"] & a["travel_time_s"].notna()].intersection(b.index[b["travel_time_s"].notna()])
    assert len(both) >= 8
    assert a.loc[both, "travel_time_s"].mean() <= b.loc[both, "travel_time_s"].mean() + 2.0


def test_a_lane_leads_on_unless_sumo_gives_it_an_offset():
    best = (("a_0", 301.0, 0.0, 1, False, ()), ("a_1", 441.0, 0.0, 0, True, ("b_1",)))
    assert lane_offset("a_0", best) == 1 and lane_offset("a_1", best) == 0
    assert lane_offset(":J_3_0", best) == 0                     # inside a junction: not listed


@pytest.fixture(scope="module")
def wrong_lanes(tmp_path_factory):
    """A two-lane approach whose right lane alone turns right and whose left lane alone goes straight;
    every vehicle is connected and turns right, a third of them inserted on the left lane."""
    d = tmp_path_factory.mktemp("lanes")
    (d / "n.nod.xml").write_text(
        '<nodes><node id="c" x="0" y="0" type="traffic_light"/><node id="w" x="-500" y="0"/>'
        '<node id="e" x="300" y="0"/><node id="n" x="0" y="300"/><node id="s" x="0" y="-300"/></nodes>')
    (d / "n.edg.xml").write_text(
        '<edges><edge id="wc" from="w" to="c" numLanes="2" speed="13.89"/>'
        + "".join(f'<edge id="{a}{b}" from="{a}" to="{b}" numLanes="1" speed="13.89"/>'
                  for a, b in (("c", "e"), ("n", "c"), ("c", "s"))) + '</edges>')
    (d / "n.con.xml").write_text('<connections><connection from="wc" to="cs" fromLane="0" toLane="0"/>'
                                 '<connection from="wc" to="ce" fromLane="1" toLane="0"/>'
                                 '<connection from="nc" to="cs" fromLane="0" toLane="0"/></connections>')
    _netconvert(d)
    (d / "n.rou.xml").write_text(
        '<routes><vType id="cav"/><vType id="car"/>'
        '<flow id="ok" type="cav" from="wc" to="cs" begin="0" end="150" period="3" departLane="0"/>'
        '<flow id="wrong" type="cav" from="wc" to="cs" begin="1" end="150" period="6" departLane="1"/>'
        '<flow id="cross" type="car" from="nc" to="cs" begin="0" end="150" period="8"/></routes>')
    return _sumocfg(d)


def test_a_vehicle_on_a_lane_that_does_not_lead_on_is_sumos_until_it_has_changed(wrong_lanes, tmp_path):
    """SUMO takes every connected vehicle inserted on the wrong lane, changes it over safely, and the
    connected fleet finishes as SUMO's own drivers do. This junction is too light to lock without the
    rule (36 finished before, 34 after, 35 under sumo): the lock needs IntersectionZoo 10 a1's demand
    at 100 % connected (148 of 386 unfinished before, 70 after, plain SUMO 49; docs/real_networks.md)."""
    mpc, sumo = _run(wrong_lanes, "mpc", tmp_path / "mpc"), _run(wrong_lanes, "sumo", tmp_path / "sumo")
    assert mpc.summary["lane_change_handovers"] > 0
    for res in (mpc, sumo):
        v = res.vehicles
        assert v["collisions"].sum() == 0 and v["red_light_violations"].sum() == 0
    done = {k: int(r.vehicles["travel_time_s"].notna().sum()) for k, r in (("mpc", mpc), ("sumo", sumo))}
    assert done["mpc"] >= done["sumo"] - 1, done


@pytest.fixture(scope="module")
def lane_drop(tmp_path_factory):
    """A two-lane road whose right lane ends at a priority node (netconvert: only the left lane connects
    on); every vehicle is connected: a dense stream on the left lane (one every 2 s) and one vehicle in
    15 s inserted on the right lane, which has to merge into it."""
    d = tmp_path_factory.mktemp("merge")
    (d / "n.nod.xml").write_text('<nodes><node id="w" x="-600" y="0"/><node id="m" x="0" y="0" type="priority"/>'
                                 '<node id="e" x="400" y="0"/></nodes>')
    (d / "n.edg.xml").write_text('<edges><edge id="wm" from="w" to="m" numLanes="2" speed="13.89"/>'
                                 '<edge id="me" from="m" to="e" numLanes="1" speed="13.89"/></edges>')
    (d / "n.con.xml").write_text('<connections><connection from="wm" to="me" fromLane="1" toLane="0"/></connections>')
    _netconvert(d)
    (d / "n.rou.xml").write_text(
        '<routes><vType id="cav"/><vType id="car"/>'
        '<flow id="main" type="cav" from="wm" to="me" begin="0" end="150" period="2.0" departLane="1" departSpeed="max"/>'
        '<flow id="merge" type="cav" from="wm" to="me" begin="5" end="150" period="15" departLane="0" '
        'departSpeed="max"/></routes>')
    return _sumocfg(d)


def test_connected_followers_make_room_for_a_merging_vehicle(lane_drop, tmp_path):
    """SUMO drives the connected vehicle that blocks a vehicle signalling into its lane because its own
    lane ends (cosim.sim.handover_coop), so the merging vehicles get in as plain SUMO's do. Before (rule 2
    alone, ea48f5b): the connected stream kept its commanded speed, the merging vehicles stood at the end
    of their lane 14.8 s each and took 110.0 s (plain SUMO: 0.0 s and 92.8 s); after: 0.0 s and 88.7 s."""
    mpc, sumo = _run(lane_drop, "mpc", tmp_path / "mpc", 250.0), _run(lane_drop, "sumo", tmp_path / "sumo", 250.0)
    assert mpc.summary["cooperation_handovers"] > 0 and sumo.summary["cooperation_handovers"] == 0
    for res in (mpc, sumo):
        v = res.vehicles
        assert v["collisions"].sum() == 0 and v["red_light_violations"].sum() == 0
        assert v["travel_time_s"].notna().all()
    a, b = (r.vehicles[r.vehicles["vehicle_id"].str.startswith("merge")] for r in (mpc, sumo))
    assert len(a) >= 8 and len(a) == len(b)
    assert a["stopped_time_s"].mean() <= b["stopped_time_s"].mean() + 2.0, a["stopped_time_s"].tolist()
    assert a["travel_time_s"].mean() <= b["travel_time_s"].mean() + 3.0
    # the stream pays no more than plain SUMO's drivers do for letting them in
    assert mpc.vehicles["travel_time_s"].mean() <= sumo.vehicles["travel_time_s"].mean() + 1.0


def test_only_a_signal_towards_the_lane_the_route_needs_counts():
    assert wanted_side(BLINKER_LEFT, 1) == 1 and wanted_side(BLINKER_RIGHT, -2) == -1
    assert wanted_side(BLINKER_LEFT, 0) == 0                     # a turn signal on a lane that leads on
    assert wanted_side(BLINKER_RIGHT, 1) == 0 and wanted_side(0, 1) == 0
    assert wanted_side(BLINKER_LEFT | BLINKER_RIGHT, 1) == 0     # hazard lights
