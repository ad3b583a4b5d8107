"""Demand generation (sumo_net.demand) on real netconvert and real SUMO: insertion, rate, pairing
across controllers and seeds, GLOSA equipment, human car-following models, bad input."""

from __future__ import annotations

import dataclasses

import statistics
import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from cosim.settings.config import ScenarioError, load_scenario
from cosim.sim.equipment import glosa_device_options, scenario_connected
from cosim.sweep.spec import load_sweep
from cosim.sim.sumo_inputs import build, capacity_warnings
from sumo_net.build import sumo_binary

ROOT = Path(__file__).resolve().parents[1]
DEMAND = ROOT / "scenarios" / "corridor_demand.toml"
CORRIDOR8 = ROOT / "scenarios" / "corridor8.toml"
# Small and fast: 3 lights, 600 s of 600 veh/h (about 100 vehicles), half of them connected.
SMALL = {"corridor.signal_count": 3, "demand.duration_s": 600.0, "sim.duration_s": 1500.0,
         "traffic.connected_share": 0.5}


def small(**kw):
    return load_scenario(DEMAND, {**SMALL, **kw})


def run_sumo(files, out: Path, options: tuple[str, ...] = ()) -> tuple[ET.Element, ET.Element]:
    """Plain SUMO on the built config; returns (tripinfo root, fcd root)."""
    out.mkdir(parents=True, exist_ok=True)
    cmd = [sumo_binary("sumo"), "-c", str(files.config), "--no-warnings", "true",
           "--fcd-output", str(out / "fcd.xml"), "--fcd-output.acceleration", "true",
           "--tripinfo-output", str(out / "trip.xml"), *options]
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    return ET.parse(out / "trip.xml").getroot(), ET.parse(out / "fcd.xml").getroot()


def trips(root: ET.Element) -> dict[str, ET.Element]:
    return {t.get("id"): t for t in root.iter("tripinfo")}


@pytest.fixture(scope="module")
def paired(tmp_path_factory):
    """One build of the small scenario, run under `sumo` (nothing equipped) and `glosa` (connected ids)."""
    tmp = tmp_path_factory.mktemp("demand")
    sc = small()
    files, init = build(sc, tmp / "sumo")
    sumo_trip, _ = run_sumo(files, tmp / "sumo_run")
    glosa_trip, _ = run_sumo(files, tmp / "glosa_run",
                             ("--device.glosa.range", "300", *glosa_device_options(init.connected)))
    return sc, files, init, trips(sumo_trip), trips(glosa_trip)


def test_generated_vehicles_and_rate(paired):
    sc, files, init, _, _ = paired
    departs = [v.depart_s for v in init.vehicles]
    assert departs == sorted(departs) and 0 <= departs[0] and departs[-1] < sc.demand.duration_s
    # Poisson count of 600 veh/h x 600 s: mean 100, sd 10; 3.5 sd either side.
    assert abs(len(departs) - 100) < 35
    assert {v.vtype for v in init.vehicles} == {"human", "connected"}
    assert {v.vehicle_id for v in init.vehicles if v.vtype == "connected"} == init.connected
    assert init.connected == scenario_connected(sc, init.vehicles)     # what the runner may recompute
    assert 0.3 < len(init.connected) / len(departs) < 0.7
    text = files.routes.read_text()
    assert text.count("<vehicle ") == len(departs) and 'insertionChecks' not in text
    assert init.warnings == ()                     # 600 veh/h at 15/45 s is at, not above, capacity


def test_uniform_arrivals_exact_headway():
    sc = small(**{"demand.arrivals": "uniform"})
    from cosim.sim.sumo_inputs import arrival_times_s
    t = arrival_times_s(sc)
    assert len(t) == 100 and t[0] == 0.0 and all(abs(b - a - 6.0) < 0.011 for a, b in zip(t, t[1:]))


def test_sumo_inserts_every_vehicle_at_the_flow(paired):
    sc, _, init, sumo_trips, _ = paired
    assert set(sumo_trips) == {v.vehicle_id for v in init.vehicles}     # inserted and arrived, none lost
    delays = [float(t.get("departDelay")) for t in sumo_trips.values()]
    assert statistics.mean(delays) < 1.0 and max(delays) < 10.0         # SUMO's checks rarely hold one back
    # Inserted flow = vehicles over the span of actual insertions: within 5 % of what was written.
    depart = sorted(float(t.get("depart")) for t in sumo_trips.values())
    written = sorted(v.depart_s for v in init.vehicles)
    rate_sumo = (len(depart) - 1) / (depart[-1] - depart[0])
    rate_written = (len(written) - 1) / (written[-1] - written[0])
    assert rate_sumo == pytest.approx(rate_written, rel=0.05)
    assert 3600 * rate_written == pytest.approx(sc.demand.flow_vph, rel=0.35)   # Poisson, ~100 arrivals


def test_controllers_see_the_same_vehicles(paired):
    _, _, init, sumo_trips, glosa_trips = paired
    assert set(sumo_trips) == set(glosa_trips)
    for vid, t in sumo_trips.items():
        g = glosa_trips[vid]
        assert t.get("vType") == g.get("vType")
        # SUMO draws speedFactor from the vType's distribution with its parsing RNG: GLOSA must not shift it.
        assert t.get("speedFactor") == g.get("speedFactor")
    # GLOSA equips exactly the connected ids; `sumo` equips no one.
    assert {v for v, t in glosa_trips.items() if "glosa_" in t.get("devices")} == init.connected
    assert not any("glosa_" in t.get("devices") for t in sumo_trips.values())
    # SUMO's default human: speedFactor ~ normc(1, 0.1, 0.2, 2).
    sf = [float(t.get("speedFactor")) for t in sumo_trips.values()]
    assert statistics.mean(sf) == pytest.approx(1.0, abs=0.04) and 0.06 < statistics.stdev(sf) < 0.14


def test_same_seed_same_files_other_seed_differs(tmp_path, paired):
    sc, files, init, _, _ = paired
    files2, init2 = build(sc, tmp_path / "again")
    assert files2.routes.read_bytes() == files.routes.read_bytes()
    assert files2.vtypes.read_bytes() == files.vtypes.read_bytes()
    assert init2.connected == init.connected
    files3, init3 = build(sc.with_overrides({"seed": 2}), tmp_path / "seed2")
    assert files3.routes.read_bytes() != files.routes.read_bytes()
    assert init3.connected != init.connected


def test_corridor8_is_unchanged_and_platoon_mixes_with_demand(tmp_path):
    sc = load_scenario(CORRIDOR8)
    files, init = build(sc, tmp_path / "c8")
    assert init.connected == {f"v{i}" for i in range(8)} and len(init.vehicles) == 8
    text = files.routes.read_text()
    assert text.count("<vehicle ") == 8 and text.count('type="hev"') == 8
    assert files.vtypes.read_text().count("<vType ") == 1 and 'sigma="0"' in files.vtypes.read_text()
    both = sc.with_overrides({"demand.flow_vph": 300.0, "demand.duration_s": 90.0, "corridor.signal_count": 2})
    files2, init2 = build(both, tmp_path / "both")
    ids = [v.vehicle_id for v in init2.vehicles]
    assert ids[:8] == [f"v{i}" for i in range(8)] and all(i.startswith("d") for i in ids[8:])
    trip, _ = run_sumo(files2, tmp_path / "both_run")
    assert set(trips(trip)) == set(ids)
    assert {t.get("vType") for t in trips(trip).values() if t.get("id").startswith("v")} == {"hev"}


def _max_accel_mps2(fcd: ET.Element, lo_mps: float, hi_mps: float) -> float:
    """Largest acceleration SUMO logged while a vehicle drove between lo and hi [m/s^2]."""
    return max(float(v.get("acceleration")) for v in fcd.iter("vehicle")
               if lo_mps <= float(v.get("speed")) <= hi_mps)


@pytest.mark.parametrize("model, attr", [("krauss", 'carFollowModel="Krauss"'), ("idm", 'carFollowModel="IDM"'),
                                         ("eidm", 'carFollowModel="EIDM"')])
def test_humans_drive_the_requested_model(tmp_path, model, attr):
    """Noise-free drivers, one lone vehicle a minute: the launch from a red light shows the model.

    Krauss accelerates at `accel` (2.6 m/s^2) up to the limit. IDM's free-road term a (1 - (v / v0)^4)
    fades near v0 = 20 m/s: a step ending at 17.5-18.5 m/s started at >= 16.2 m/s (2.6 m/s^2 x 0.5 s),
    so it gives at most 2.6 (1 - 0.81^4) = 1.46 m/s^2 (measured 1.17); EIDM builds on the same term
    (measured 1.43)."""
    sc = load_scenario(DEMAND, {"corridor.signal_count": 2, "demand.flow_vph": 60.0, "demand.duration_s": 300.0,
                                "demand.arrivals": "uniform", "traffic.human_model": model, "traffic.sigma": 0.0,
                                "traffic.speed_factor_dev": 0.0, "sim.duration_s": 900.0})
    files, init = build(sc, tmp_path / "sumo")
    xml = files.vtypes.read_text()
    assert xml.count(attr) == 2 and 'sigma="0"' in xml and "normc(1,0,0.2,2)" in xml
    assert ('treaction="0.5" sigmagap="0.1" sigmaleader="0.02"' in xml) == (model == "eidm")
    trip, fcd = run_sumo(files, tmp_path / "run")
    assert len(trips(trip)) == len(init.vehicles) == 5
    assert all(float(t.get("speedFactor")) == 1.0 for t in trips(trip).values())
    assert any(float(t.get("waitingTime")) > 0 for t in trips(trip).values())    # someone launched from red
    a18 = _max_accel_mps2(fcd, 17.5, 18.5)
    if model == "krauss":
        assert a18 == pytest.approx(2.6, abs=0.01)
    else:
        assert 0.5 < a18 < 1.6


BAD = [
    ({"traffic.connected_share": 1.5}, "traffic.connected_share = 1.5 (out of range): allowed a float in [0.0, 1.0]"),
    ({"traffic.human_model": "gipps"}, "traffic.human_model = 'gipps': allowed one of krauss, idm, eidm"),
    ({"demand.flow_vph": -100.0}, "demand.flow_vph = -100.0 (out of range): allowed a float in [0.0, 10000.0]"),
    ({"demand.flow_vph": 50000.0}, "demand.flow_vph = 50000.0 (out of range)"),
    ({"demand.flow_vph": 3000.0}, "demand.flow_vph = 3000.0: allowed <= 2667 veh/h, what one lane can insert"),
    ({"demand.duration_s": 30.0}, "demand.duration_s = 30.0: allowed >= one signal cycle (45 s)"),
    ({"demand.flow_vph": 0.0}, "platoon.vehicles = 0 and demand.flow_vph = 0: no vehicles"),
]


@pytest.mark.parametrize("sets, needle", BAD)
def test_bad_input_is_one_line(sets, needle):
    with pytest.raises(ScenarioError) as exc:
        load_scenario(DEMAND, sets)
    msg = str(exc.value)
    assert needle in msg and str(DEMAND) in msg and "\n" not in msg


def test_bad_input_cli_writes_nothing(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.run([str(ROOT / ".venv" / "bin" / "cosim"), "run", str(DEMAND), "--controller", "sumo",
                           "--out", str(out), "--set", "traffic.connected_share=-0.1"],
                          capture_output=True, text=True, cwd=tmp_path)
    assert proc.returncode == 2 and not out.exists() and not any(tmp_path.iterdir())
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("cosim: error:") and "traffic.connected_share" in lines[0]


def test_capacity_warning_above_what_a_light_serves():
    assert capacity_warnings(load_scenario(DEMAND)) == ()
    (warn,) = capacity_warnings(load_scenario(DEMAND, {"demand.flow_vph": 900.0}))
    assert "demand.flow_vph = 900" in warn and "about 600 veh/h" in warn and "\n" not in warn
    lane, lights = capacity_warnings(load_scenario(DEMAND, {"demand.flow_vph": 2000.0}))
    assert "saturation flow (1800 veh/h" in lane and "about 600 veh/h" in lights


def test_shipped_sweep_and_scenario_load():
    sweep = load_sweep(ROOT / "scenarios" / "sweeps" / "penetration.toml")
    assert len(sweep.points) == 6 * 3 * 3 * 5
    assert sweep.swept_keys == ("traffic.connected_share", "demand.flow_vph")
    assert [c.label for c in sweep.controllers] == ["glosa", "ccc", "mpc"] and sweep.seeds == (1, 2, 3, 4, 5)
    assert dict(sweep.fixed) == {"demand.duration_s": 900.0}          # 15 minutes of demand per point
    # the extra seeds of its 10 % points: the same points of the mpc, other seeds only
    more = load_sweep(ROOT / "scenarios" / "sweeps" / "penetration_seeds.toml")
    assert dict(more.fixed) == dict(sweep.fixed) and not set(more.seeds) & set(sweep.seeds)
    assert [c.label for c in more.controllers] == ["mpc"] and len(more.points) == 3 * 3 * 5
    same = {(p.values, p.scenario.seed): p.scenario for p in sweep.points if p.controller.label == "mpc"}
    for p in more.points:
        twin = same[(p.values, 1)]
        assert p.scenario == dataclasses.replace(twin, seed=p.scenario.seed), p.values
    sc = load_scenario(DEMAND)
    assert (sc.platoon.vehicles, sc.demand.flow_vph, sc.demand.duration_s) == (0, 600.0, 1800.0)
    c8 = load_scenario(CORRIDOR8)
    assert (sc.corridor, sc.signals, sc.vehicle) == (c8.corridor, c8.signals, c8.vehicle)
