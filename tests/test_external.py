"""A user's own SUMO scenario: [network] settings, cosim's copy of the sumocfg, real netconvert and SUMO.

The shipped sample arterial (scenarios/arterial/) is built with real netconvert and run with real SUMO
through the plant for 90 s under the sumo baseline and SUMO's GLOSA device on exactly the connected
vehicles. Bad input is checked against the one-line messages of sumo_net.external.
"""

from __future__ import annotations

import hashlib
import math
import multiprocessing
import xml.etree.ElementTree as ET
from pathlib import Path

import libsumo
import pytest

from cosim.settings.config import ScenarioError, from_dict, load_scenario
from cosim.sim.equipment import choose_connected, glosa_device_options
from cosim.sim.plant import SumoPlant, glosa_explicit_fits
from cosim.sim.sumo_inputs import build_any, build_external, input_digest
from sumo_net.build import sumo_binary
from sumo_net.routes_xml import flow_departures_s, parse_time_s
from tests.conftest import ROOT

ARTERIAL = ROOT / "scenarios" / "arterial.toml"
ARTERIAL_DIR = ROOT / "scenarios" / "arterial"
END_S = 90.0


def _tree_digest(folder: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir())}


@pytest.fixture(scope="module")
def arterial():
    return load_scenario(ARTERIAL, {"sim.end_s": END_S})


def _flows(rou: Path) -> list[dict[str, str]]:
    return [f.attrib for f in ET.parse(rou).getroot().iter("flow")]


# ---- settings --------------------------------------------------------------------------------------
def test_sumocfg_resolves_relative_to_the_toml_from_any_cwd(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    sc = load_scenario(ARTERIAL)
    assert Path(sc.network.sumocfg) == ARTERIAL_DIR / "run.sumocfg"
    assert Path(sc.network.netccfg) == ARTERIAL_DIR / "network.netccfg"
    assert sc.network.external and not from_dict({}).network.external
    # the resolved scenario round-trips (sweeps send it to workers as a dict)
    again = sc.with_overrides({"seed": 3})
    assert again.network == sc.network


# ---- the sample arterial: real netconvert, cosim's copy, the vehicles it lists -----------------------
def test_arterial_builds_lists_its_vehicles_and_leaves_the_users_files_alone(tmp_path, arterial):
    before = _tree_digest(ARTERIAL_DIR)
    files, demand = build_any(arterial, tmp_path / "sumo")
    assert _tree_digest(ARTERIAL_DIR) == before            # nothing edited, nothing written beside them
    assert files.net == tmp_path / "sumo" / "net.net.xml"  # built by netconvert into the run folder
    root = ET.parse(files.net).getroot()
    tls = root.findall("tlLogic")
    assert len(tls) == 5 and {t.get("type") for t in tls} == {"actuated"}
    lanes_of = {e.get("id"): len(e.findall("lane")) for e in root.iter("edge") if e.get("function") is None}
    assert lanes_of["J2_J3"] == 2 and lanes_of["J2_J3_bay"] == 3   # 2 lanes per direction + left-turn bay
    left = [c for c in root.iter("connection") if c.get("from") == "J2_J3_bay" and c.get("dir") == "l"]
    assert [c.get("fromLane") for c in left] == ["2"]                  # the bay lane turns left
    assert demand.net.edge_count == len(lanes_of) and len(demand.net.tls_ids) == 5
    # flows with number n over [0, 600) s depart every 600/n s: those departing before END_S, by hand
    flows = _flows(ARTERIAL_DIR / "arterial.rou.xml")
    expected = {f"{f['id']}.{i}" for f in flows for i in range(math.ceil(END_S * int(f["number"]) / 600.0))}
    assert {v.vehicle_id for v in demand.vehicles} == expected
    assert [v.depart_s for v in demand.vehicles] == sorted(v.depart_s for v in demand.vehicles)
    assert {v.vtype for v in demand.vehicles} == {"car", "truck"}
    assert demand.begin_s == 0.0 and demand.end_s == END_S and demand.warnings == ()
    assert not demand.light_free                       # every route of the arterial crosses a light
    # cosim's copy: the user's routes by absolute path, cosim's seed, step, end and outputs
    opts = {o.tag: o.get("value") for sec in ET.parse(files.config).getroot() for o in sec}
    assert opts["route-files"] == str(ARTERIAL_DIR / "arterial.rou.xml")
    assert (opts["seed"], opts["end"], opts["step-length"]) == (str(arterial.seed), "90", "0.5")
    assert opts["random-depart-offset"] == "20"        # the user's processing options are kept
    assert not {"fcd-output", "tripinfo-output", "collision-output"} & set(opts)   # on the plant's command line
    assert opts["device.emissions.probability"] == "1"
    assert input_digest(arterial) == input_digest(arterial.with_overrides({"seed": 9}))


def _run(files, demand, out: Path, options: tuple[str, ...], connected: frozenset[str]):
    """Step the plant to the end; return (departed, arrived, glosa-equipped, collisions)."""
    departed, arrived, equipped = set(), set(), set()
    with SumoPlant(files, demand.step_s, out, options) as plant:
        while libsumo.simulation.getTime() < demand.end_s - 1e-9:
            plant.step()
            for vid in libsumo.simulation.getDepartedIDList():
                departed.add(vid)
                if libsumo.vehicle.getParameter(vid, "has.glosa.device") == "true":
                    equipped.add(vid)
            arrived.update(libsumo.simulation.getArrivedIDList())
        collisions = list(plant.collisions)
    return departed, arrived, equipped, collisions


def test_arterial_runs_under_sumo_and_glosa_on_exactly_the_connected_vehicles(tmp_path, arterial):
    files, demand = build_external(arterial, tmp_path / "sumo")
    connected = choose_connected(demand.vehicles, arterial.traffic, arterial.seed)
    assert demand.connected == connected           # chosen by build_external as build() does on the corridor
    assert connected and all(vid.startswith("car_") for vid in connected)     # connected_vtypes = ["car"]
    assert demand.connected_warnings(connected) == ()
    listed = {v.vehicle_id for v in demand.vehicles}
    runs = {}
    for name, opts in (("sumo", ()), ("glosa", ("--device.glosa.range", "300", *glosa_device_options(connected)))):
        out = tmp_path / f"run_{name}"
        out.mkdir()
        if name == "glosa" and not glosa_explicit_fits(listed, connected):
            # libsumo keeps the first --device.glosa.explicit of a process (cosim.sim.plant): after another
            # test's GLOSA run in this worker, the device run needs a fresh process, as the runner does
            with multiprocessing.get_context("spawn").Pool(1) as pool:
                runs[name] = pool.apply(_run, (files, demand, out, opts, connected))
        else:
            runs[name] = _run(files, demand, out, opts, connected)
        departed, arrived, equipped, collisions = runs[name]
        assert departed <= listed and len(departed) >= 0.9 * len(listed)    # departures jitter up to 20 s
        assert arrived, "vehicles on short cross-street routes arrive within 90 s"
        assert collisions == []
        trips = ET.parse(out / "tripinfo.xml").getroot().findall("tripinfo")
        assert {t.get("id") for t in trips} == arrived
        assert all(float(t.find("emissions").get("fuel_abs")) > 0 for t in trips)
    assert runs["sumo"][2] == set()
    assert runs["glosa"][2] == connected & runs["glosa"][0]                  # exactly the connected ones


# ---- bad input -------------------------------------------------------------------------------------
def _scenario(cfg: Path, **over) -> object:
    data = {"network": {"sumocfg": str(cfg)}}
    for key, value in over.items():
        sec, name = key.split(".")
        data.setdefault(sec, {})[name] = value
    return from_dict(data)


def _write_cfg(folder: Path, net: str, routes: str = "", extra: str = "") -> Path:
    cfg = folder / "user.sumocfg"
    rou = f'<route-files value="{routes}"/>' if routes else ""
    cfg.write_text(f'<configuration><input><net-file value="{net}"/>{rou}</input>{extra}</configuration>')
    return cfg


@pytest.fixture(scope="module")
def arterial_net(tmp_path_factory):
    """The arterial net and routes copied into a folder of their own, for hand-made configurations."""
    folder = tmp_path_factory.mktemp("user")
    files, _ = build_external(load_scenario(ARTERIAL, {"sim.end_s": 30.0}), folder / "built")
    (folder / "a.net.xml").write_bytes(files.net.read_bytes())
    (folder / "a.rou.xml").write_bytes((ARTERIAL_DIR / "arterial.rou.xml").read_bytes())
    return folder


def test_missing_and_unparseable_sumocfg_fail_in_one_line_with_sumos_message(tmp_path):
    with pytest.raises(ScenarioError, match=r"network.sumocfg = '.*nope.sumocfg': no such file"):
        build_external(_scenario(tmp_path / "nope.sumocfg"), tmp_path / "out")
    bad = tmp_path / "bad.sumocfg"
    bad.write_text("<configuration><input><net-file value=</input></configuration>")
    with pytest.raises(ScenarioError) as err:
        build_external(_scenario(bad), tmp_path / "out")
    msg = str(err.value)
    assert "\n" not in msg and "SUMO cannot read it" in msg and "Could not load configuration" in msg
    unknown = tmp_path / "unknown.sumocfg"
    unknown.write_text('<configuration><input><no-such-option value="1"/></input></configuration>')
    with pytest.raises(ScenarioError, match="No option with the name 'no-such-option' exists"):
        build_external(_scenario(unknown), tmp_path / "out")


def test_missing_route_file_and_unused_vtype_and_step_length(tmp_path, arterial_net):
    cfg = _write_cfg(tmp_path, str(arterial_net / "a.net.xml"), str(arterial_net / "missing.rou.xml"))
    with pytest.raises(ScenarioError, match=r"route-files '.*missing.rou.xml': no such file"):
        build_external(_scenario(cfg), tmp_path / "out")
    cfg = _write_cfg(tmp_path, str(arterial_net / "a.net.xml"), str(arterial_net / "a.rou.xml"))
    with pytest.raises(ScenarioError, match=r"traffic.connected_vtypes contains 'PKW_special': no vehicle .* "
                                            r"uses it; vTypes used: car, truck"):
        build_external(_scenario(cfg, **{"traffic.connected_vtypes": ["car", "PKW_special"]}), tmp_path / "out")
    step = _write_cfg(tmp_path, str(arterial_net / "a.net.xml"), str(arterial_net / "a.rou.xml"),
                      '<time><step-length value="1"/></time>')
    with pytest.raises(ScenarioError, match=r"step-length = 1 s but sim.step_s = 0.5 s: set sim.step_s = 1"):
        build_external(_scenario(step), tmp_path / "out")
    files, _ = build_external(_scenario(step, **{"sim.step_s": 1.0, "sim.end_s": 10.0}), tmp_path / "out")
    assert files.config.is_file()
    tiny = _write_cfg(tmp_path, str(arterial_net / "a.net.xml"), str(arterial_net / "a.rou.xml"),
                      '<time><step-length value="0.01"/></time>')
    with pytest.raises(ScenarioError, match=r"step-length = 0.01 s: the controllers support 0.05-2 s"):
        build_external(_scenario(tiny), tmp_path / "out")


def test_network_without_lights_warns_nothing_to_plan_for(tmp_path):
    (tmp_path / "n.nod.xml").write_text('<nodes><node id="a" x="0" y="0"/><node id="b" x="500" y="0"/></nodes>')
    (tmp_path / "n.edg.xml").write_text('<edges><edge id="ab" from="a" to="b" numLanes="2" speed="13.9"/></edges>')
    (tmp_path / "n.rou.xml").write_text('<routes><flow id="f" route="r" begin="0" period="10" end="60">'
                                        '</flow><route id="r" edges="ab"/>'
                                        '<flow id="p" begin="0" end="60" probability="0.1" from="ab" to="ab"/>'
                                        '</routes>')
    import subprocess
    subprocess.run([sumo_binary("netconvert"), "-n", str(tmp_path / "n.nod.xml"), "-e", str(tmp_path / "n.edg.xml"),
                    "-o", str(tmp_path / "n.net.xml")], check=True, capture_output=True)
    cfg = _write_cfg(tmp_path, "n.net.xml", "n.rou.xml", '<time><end value="60"/></time>')
    files, demand = build_external(_scenario(cfg), tmp_path / "out")
    assert [v.vehicle_id for v in demand.vehicles] == [f"f.{i}" for i in range(6)]
    assert demand.random_flows == ("p",)
    assert any("has no traffic light: nothing to plan for" in w for w in demand.warnings)
    assert any("1 flows" in w and "never connected" in w for w in demand.warnings)
    assert demand.light_free == {f"f.{i}" for i in range(6)}


def test_connected_routes_without_a_light_warn(tmp_path, arterial):
    _, demand = build_external(arterial.with_overrides({"sim.end_s": 30.0}), tmp_path / "sumo")
    assert demand.connected_warnings(set()) != ()
    # a demand whose connected routes all avoid the lights (light_free) warns; one crossing a light not
    free = type(demand)(demand.vehicles, 0.0, 30.0, 0.5, demand.net, (), frozenset({"x", "y"}), ())
    assert "nothing to plan for" in free.connected_warnings({"x", "y"})[0]
    assert free.connected_warnings({"x", "car_W_E.0"}) == ()


# ---- flow expansion and SUMO times, by hand --------------------------------------------------------
def test_flow_departures_follow_sumos_rules():
    assert flow_departures_s({"begin": "0", "end": "600", "number": "4"}) == [0.0, 150.0, 300.0, 450.0]
    assert flow_departures_s({"begin": "10", "end": "40", "period": "10"}) == [10.0, 20.0, 30.0]
    assert flow_departures_s({"begin": "0", "end": "3600", "vehsPerHour": "2"}) == [0.0, 1800.0]
    assert flow_departures_s({"begin": "0", "period": "5", "number": "3"}) == [0.0, 5.0, 10.0]
    assert flow_departures_s({"begin": "0", "end": "60", "probability": "0.1"}) is None
    assert flow_departures_s({"begin": "0", "end": "60", "period": "exp(0.1)"}) is None
    assert parse_time_s("1:02:03") == 3723.0 and parse_time_s("90.5") == 90.5


# ---- end to end: the CLI on a user's scenario ------------------------------------------------------
def _cosim(*args, cwd: Path):
    import subprocess
    import sys
    return subprocess.run([sys.executable, "-m", "cosim.cli", *args], capture_output=True, text=True, cwd=cwd,
                          env={"COLUMNS": "200", "PATH": "/usr/bin:/bin", "PYTHONPATH": str(ROOT)})


def test_cli_runs_the_arterial_from_another_folder_and_names_a_bad_sumocfg(tmp_path):
    import json
    out = tmp_path / "run"
    proc = _cosim("run", str(ARTERIAL), "-c", "sumo", "--out", str(out), "--set", "sim.end_s=40",
                  "--set", "sim.duration_s=40", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    manifest = json.loads((out / "manifest.json").read_text())
    _, demand = build_external(load_scenario(ARTERIAL, {"sim.end_s": 40.0, "sim.duration_s": 40.0}), tmp_path / "b")
    assert set(manifest["connected"]) == demand.connected and demand.connected
    assert (out / "sumo" / "run.sumocfg").is_file() and (out / "sumo" / "net.net.xml").is_file()
    toml = tmp_path / "mine.toml"
    toml.write_text('[network]\nsumocfg = "city/missing.sumocfg"\n')
    proc = _cosim("run", str(toml), "-c", "sumo", "--out", str(tmp_path / "bad"), cwd=tmp_path)
    assert proc.returncode == 2
    assert proc.stderr.strip() == (f"cosim: error: {toml}: network.sumocfg = 'city/missing.sumocfg': no such file "
                                   f"({tmp_path / 'city' / 'missing.sumocfg'}; a relative path is read from the TOML's "
                                   f"folder)")                      # names the TOML (issue 30)


def test_users_outputs_are_dropped_and_detector_outputs_land_in_the_run_folder(tmp_path, arterial_net):
    user = tmp_path / "user"
    user.mkdir()
    (user / "det.add.xml").write_text('<additional><inductionLoop id="d0" lane="W_J1_0" pos="100" period="10" '
                                      'file="e1.xml"/></additional>')
    cfg = _write_cfg(user, str(arterial_net / "a.net.xml"), str(arterial_net / "a.rou.xml"),
                     '<output><tripinfo-output value="mine.xml"/><summary-output value="sum.xml"/></output>'
                     '<report><log value="log.txt"/><verbose value="true"/></report>'
                     '<random_number><random value="true"/></random_number>')
    cfg.write_text(cfg.read_text().replace("</input>", '<additional-files value="det.add.xml"/></input>'))
    before = _tree_digest(user)
    files, demand = build_external(_scenario(cfg, **{"sim.end_s": 30.0}), tmp_path / "run" / "sumo")
    opts = {o.tag: o.get("value") for sec in ET.parse(files.config).getroot() for o in sec}
    assert "tripinfo-output" not in opts and opts["output-prefix"] == "rerun-"   # a rerun by hand writes beside
    assert not {"summary-output", "log", "verbose", "random"} & set(opts)
    assert opts["additional-files"] == "additional/0_det.add.xml"          # relative: the folder is renamed
    assert sorted(p.name for p in files.folder.iterdir()) == ["additional", "run.sumocfg"]
    _run(files, demand, tmp_path / "run", (), frozenset())
    assert (tmp_path / "run" / "sumo" / "additional" / "e1.xml").is_file()   # the detector wrote here
    assert (tmp_path / "run" / "tripinfo.xml").is_file()
    assert _tree_digest(user) == before                                     # and nothing into the user's folder
