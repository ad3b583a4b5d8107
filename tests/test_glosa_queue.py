"""SUMO's queue-aware GLOSA (controller ``glosa_queue``, issue 28 item 4) on real netconvert and SUMO:
the queue sensors of :mod:`sumo_net.detectors` load and see a real queue, they leave every light's
timing as it was (static lights through their delay_based copy, actuated lights kept), and use-queue
changes what GLOSA does on a queued approach with no red crossed and no collision."""

from __future__ import annotations

import gzip
import json

import pandas as pd
import pytest

from cosim.settings.config import from_dict
from cosim.sim.equipment import glosa_device_options
from cosim.sim.plant import SumoPlant
from cosim.runner import run_once
from cosim.sim.sumo_inputs import build
from sumo_net import detectors
from sumo_net.detectors import SENSORS_FILE as QUEUE_SENSORS_FILE

USE_QUEUE = ("--device.glosa.use-queue", "true")

STATIC = {
    "name": "q", "seed": 2,
    "corridor": {"signal_count": 2},
    "signals": {"red_s": 30.0, "green_s": 15.0},
    "platoon": {"vehicles": 0},
    "demand": {"flow_vph": 700.0, "duration_s": 300.0, "arrivals": "poisson"},
    "sim": {"duration_s": 520.0},
    "glosa": {"range_m": 400.0},
}
ACTUATED = {
    "name": "qa", "seed": 3,
    "corridor": {"signal_count": 2},
    "signals": {"type": "actuated", "red_s": 30.0, "green_s": 20.0, "yellow_s": 3.0, "min_green_s": 5.0,
                "max_green_s": 40.0},
    "platoon": {"vehicles": 0},
    "demand": {"flow_vph": 600.0, "duration_s": 300.0, "cross_flow_vph": 200.0},
    "sim": {"duration_s": 400.0},
}


def _scenario(data):
    return from_dict(json.loads(json.dumps(data)), f"{data['name']}.toml")


def _light_states(files, step_s, out_dir, options, steps):
    """Every light's state string after each step, and the queue readings of the sensors (if any)."""
    states, queues = [], []
    with SumoPlant(files, step_s, out_dir, options, write_outputs=False) as plant:
        for _ in range(steps):
            plant.step()
            states.append(tuple(sorted(plant.signal_strings().items())))
            queues.append(plant.queue_readings())
        sensors = plant.queue_sensors
    return states, queues, sensors


def test_the_sensor_file_has_one_whole_lane_detector_per_incoming_lane_and_a_fixed_delay_based_copy(tmp_path):
    sc = _scenario(STATIC)
    files, _ = build(sc, tmp_path / "sumo")
    s = detectors.plan(files.net, detectors.config_additionals(files.config))
    assert [p.tls_id for p in s.programs] == ["J1", "J2"] and s.kept == ()
    assert len(s.detectors) == 2 and all(d.length_m > 400.0 for d in s.detectors)     # the whole 500 m lane
    xml = detectors.to_xml(s)
    assert xml.count("<laneAreaDetector") == 2 and xml.count('type="delay_based"') == 2
    assert xml.index("<laneAreaDetector") < xml.index("<tlLogic")         # detectors before their logics
    for p in s.programs:
        assert p.phases == (("r", "30"), ("G", "15"))
    act = _scenario(ACTUATED)
    afiles, _ = build(act, tmp_path / "act")
    sa = detectors.plan(afiles.net)
    assert sa.programs == () and {k for _, k in sa.kept} == {"actuated"}     # actuated lights are kept,
    assert len(sa.rotated) == 2 and sa.unsafe == ()              # rotated off a green phase 0 (module doc)
    assert all('programID="cosim_queue"' in r and 'minDur="5"' in r for r in sa.rotated)


def test_a_gzipped_net_gets_the_same_sensors(tmp_path):
    """A user's net as SUMO also reads it, ``.net.xml.gz`` (DLR's TAVF Hamburg ships one): the plan is
    the plain net's. Before, ``glosa_queue`` on such a net died with an XML ParseError traceback."""
    sc = _scenario(STATIC)
    files, _ = build(sc, tmp_path / "sumo")
    gz = tmp_path / "net.net.xml.gz"
    gz.write_bytes(gzip.compress(files.net.read_bytes()))
    plain, zipped = detectors.plan(files.net), detectors.plan(gz)
    assert zipped == plain and len(plain.detectors) > 0


def test_a_rotation_keeps_every_state_at_the_same_time():
    phases = (("GGrr", "27"), ("yyrr", "3"), ("rrGG", "17"), ("rryy", "3"))
    rot, offset = detectors.rotate_to_no_green(phases, "10")
    assert rot == phases[1:] + phases[:1] and offset == "37"
    cycle = 50.0

    def state(ph, off, t):
        pos = (t - off) % cycle
        for st, d in ph:
            if pos < float(d):
                return st
            pos -= float(d)

    assert all(state(phases, 10.0, t / 2) == state(rot, float(offset), t / 2) for t in range(400))
    assert detectors.rotate_to_no_green((("G", "5"), ("g", "5")), "0") == ((("G", "5"), ("g", "5")), "0")


@pytest.mark.parametrize("data", [STATIC, ACTUATED], ids=["static", "actuated"])
def test_the_sensors_leave_every_light_timing_as_it_was(tmp_path, data):
    sc = _scenario(data)
    files, _ = build(sc, tmp_path / "sumo")
    steps = int(data["sim"]["duration_s"] / sc.sim.step_s)
    plain, _, none = _light_states(files, sc.sim.step_s, tmp_path, (), steps)
    with_sensors, queues, sensors = _light_states(files, sc.sim.step_s, tmp_path, USE_QUEUE, steps)
    assert none is None and sensors is not None and (tmp_path / "sumo" / QUEUE_SENSORS_FILE).is_file()
    assert len(plain) == steps and with_sensors == plain       # the same state of every light at every step
    if data is STATIC:
        # the sensors load and see the queue that forms at the first light's red
        jam_m = max(q[lane][1] for q in queues for lane in q)
        halting = max(q[lane][0] for q in queues for lane in q)
        assert halting >= 3 and jam_m >= 3 * 7.5 - 2.5


def test_use_queue_changes_what_glosa_does_on_a_queued_approach(tmp_path):
    sc = _scenario(STATIC)
    g = run_once(sc, "glosa", tmp_path / "glosa", keep_sumo_outputs=False)
    q = run_once(sc, "glosa_queue", tmp_path / "glosa_queue", keep_sumo_outputs=False)
    assert (tmp_path / "glosa_queue" / "sumo" / QUEUE_SENSORS_FILE).is_file()
    assert not (tmp_path / "glosa" / "sumo" / QUEUE_SENSORS_FILE).exists()
    assert q.summary["controller_options"] == {"range_m": 400.0, "use_queue": True}
    for r in (g, q):
        assert r.vehicles["red_light_violations"].sum() == 0 and r.vehicles["collisions"].sum() == 0
        assert r.vehicles["connected"].all() and len(r.vehicles) > 30
    both = pd.merge(g.vehicles, q.vehicles, on="vehicle_id", suffixes=("_g", "_q"))
    assert len(both) == len(g.vehicles)
    moved = (both["travel_time_s_g"] - both["travel_time_s_q"]).abs() > 0.1
    assert moved.sum() >= 3, "use-queue changed no vehicle's travel"


def test_glosa_device_options_name_every_connected_vehicle():
    assert glosa_device_options({"b", "a"}) == ("--device.glosa.explicit", "a,b")


def test_a_light_that_cannot_start_without_green_is_named_unsafe(tmp_path):
    sc = _scenario(STATIC)
    files, _ = build(sc, tmp_path / "sumo")
    extra = tmp_path / "always_green.add.xml"     # a user's program that SUMO loads after the net
    extra.write_text('<additional><tlLogic id="J2" type="static" programID="user" offset="0">'
                     '<phase duration="30" state="G"/><phase duration="15" state="g"/></tlLogic></additional>')
    s = detectors.plan(files.net, (extra,))
    assert s.unsafe == ("J2",) and [p.tls_id for p in s.programs] == ["J1", "J2"]
    # the plant refuses before SUMO starts (SUMO 1.28 would crash there), with one line naming net and light
    from dataclasses import replace

    from cosim.settings.config import ScenarioError
    cfg = files.config.with_name("user.sumocfg")
    cfg.write_text(files.config.read_text().replace('value="vtypes.add.xml"', f'value="vtypes.add.xml,{extra}"'))
    with pytest.raises(ScenarioError, match=r"net\.net\.xml: device\.glosa\.use-queue .* not so at J2 \(static\)"):
        with SumoPlant(replace(files, config=cfg), sc.sim.step_s, tmp_path, USE_QUEUE, write_outputs=False):
            pass
