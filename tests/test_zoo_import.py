"""`cosim zoo import`: IntersectionZoo's demand rule, element by element and in distribution.

- Fidelity: on the synthetic city of ``tests/fixtures/zoo`` (nets built here with real netconvert), the
  route file equals the one IntersectionZoo's own generator wrote for the same seed and penetration
  (``expected/``, made once with its commit 912d102; see the fixtures' README).
- The rule, on 3 synthetic intersections and 3 real ones when the data root is found: per-lane Poisson
  rate, XA/XB split, get_turns split, depart speed, calibrated IDM rows, connected share.
- Bad input: one line, exit 2, nothing written. One real `cosim run -c sumo` on an imported scenario.
"""

from __future__ import annotations

import json
import math
import shutil
import sys
import xml.etree.ElementTree as ET
from collections import Counter
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from zoo_nets import FIXTURES, build_city  # noqa: E402

from cosim.cli import main  # noqa: E402
from cosim.zoo import dataset as ds  # noqa: E402
from cosim.zoo.demand import LANE_CAP_VPH, generate, get_turns, lane_rate_vph, route_flows, write_routes  # noqa: E402
from cosim.zoo.importer import import_scenario, plan, read_meta  # noqa: E402
from cosim.zoo.resources import MIX_CLASS, read_resources  # noqa: E402

EXPECTED = FIXTURES / "expected"
# fixture file -> (intersection, approach index or None, seed, penetration)
FIDELITY = {"four_leg_all_p033_seed7": ("1", None, 7, 1 / 3),
            "three_leg_C_p010_seed11": ("2", 1, 11, 0.1),
            "three_leg_all_p100_seed3": ("2", None, 3, 1.0)}
REAL_IDS = ("10", "40", "150")     # in the shipped subset (ids x 10): 1-2 lanes; two left-only bays; exit-only legs
Z = 4.0                            # half-width of the Poisson / binomial intervals [standard deviations]


@pytest.fixture(scope="module")
def city(tmp_path_factory) -> Path:
    return build_city(tmp_path_factory.mktemp("zoo"))


def _elements(path: Path) -> list[tuple]:
    return [(e.tag, dict(e.attrib), [(c.tag, dict(c.attrib)) for c in e]) for e in ET.parse(path).getroot()]


@pytest.mark.parametrize("name", sorted(FIDELITY))
def test_route_file_equals_intersectionzoo_output(city, tmp_path, name):
    inter, approach, seed, pen = FIDELITY[name]
    _, demand, _ = plan(city, inter, approach, seed=seed, penetration=pen)
    ours = tmp_path / "routes.rou.xml"
    write_routes(demand, ours)
    got, want = _elements(ours), _elements(EXPECTED / f"{name}.routes.xml")
    assert len(got) == len(want)
    for k, (g, w) in enumerate(zip(got, want)):
        assert g == w, f"element {k} differs"
    assert sum(t == "vehicle" for t, _, _ in want) > 50


def test_get_turns_by_hand(city):
    net = ds.read_net(city / "1")
    n = len(net.approaches)
    assert get_turns(net.connections["A"], n, "A") == {"D": 0.1, "C": 0.9}          # two, straight has 2 links
    assert get_turns(net.connections["B"], n, "B") == {"A": 0.9, "D": 0.1}          # two, one link each
    assert get_turns(net.connections["C"], n, "C") == pytest.approx({"B": 0.1, "A": 0.8, "D": 0.1})
    assert get_turns(net.connections["D"], n, "D") == {"C": 0.25, "B": 0.25, "A": 0.25, "D": 0.25}  # U-turn
    assert net.lanes_departing["C"] == 2 and net.lanes_total["C"] == 3               # the bay lane
    three = ds.read_net(city / "2")
    assert three.approaches == ("A", "C") and three.legs == ("A", "B", "C")
    assert ds.approach_aadt(three) == {"A": 2000.0, "C": 4000.0}                      # zip: C takes B's line
    assert ds.approach_aadt(three, aligned=True) == {"A": 2000.0, "C": 1200.0}


def _check_rule(net: ds.ZooNet, res_dir: Path, seed: int, pen: float) -> int:
    """The rule on every approach of ``net`` (all approaches at once); returns the vehicles checked."""
    res = read_resources(res_dir)
    demand = generate(route_flows(net, None), res, seed, pen)
    inside = [v for v in demand.vehicles if float(v.depart) < 1000.0]
    vtypes = {dict(a)["id"]: dict(a) for a in demand.vtypes}
    aadt = ds.approach_aadt(net)
    for a in net.approaches:
        mine = [v for v in inside if v.edges.split()[1] == f"{a}2TL"]
        q_vph = lane_rate_vph(aadt[a])
        assert q_vph == min(aadt[a] * 0.084, LANE_CAP_VPH)
        lanes = Counter(v.depart_lane for v in mine)
        assert set(lanes) <= set(range(net.lanes_departing[a]))                    # no left-only departures
        mu = q_vph * 1000.0 / 3600.0
        for lane in range(net.lanes_departing[a]):
            assert abs(lanes[lane] - mu) <= Z * math.sqrt(mu) + 1, (a, lane, lanes[lane], mu)
        n = len(mine)
        xa = sum(v.edges.startswith(f"{a}A2{a} ") for v in mine)
        assert sum(v.edges.startswith(f"{a}B2{a} ") for v in mine) == n - xa
        assert abs(xa - 0.1 * n) <= Z * math.sqrt(0.09 * n) + 1
        turns = get_turns(net.connections[a], len(net.approaches), a, num_legs=len(net.legs))
        dests = Counter(v.edges.split()[-1].removeprefix("TL2") for v in mine)
        assert set(dests) <= set(turns)
        for d, p in turns.items():
            assert abs(dests[d] - p * n) <= Z * math.sqrt(p * (1 - p) * n) + 1, (a, d, dests[d], p, n)
    assert all(v.vehicle_id.split("_")[1] == v.mix_type for v in demand.vehicles)
    humans = [v for v in demand.vehicles if v.vtype != "rl"]
    for v in humans:
        vt = vtypes[v.vtype]
        length, shape, table = MIX_CLASS[v.mix_type[:2]]
        assert (vt["length"], vt["guiShape"], vt["carFollowModel"]) == (length, shape, "IDM")
        row = tuple((k, vt[k]) for k in ("minGap", "tau", "accel", "decel"))
        assert row in set(res.idm_rows[table]), f"{v.vtype}: not a row of idm_params/{table}.csv"
    assert len(vtypes) == len(humans) + 1                                           # one vType per human
    n = len(demand.vehicles)
    rl = sum(v.vtype == "rl" for v in demand.vehicles)
    assert abs(rl - pen * n) <= Z * math.sqrt(pen * (1 - pen) * n) + 1
    assert all(v.depart == "35.0" for v in demand.vehicles if v.vehicle_id.startswith("rl_") and v.vtype != "rl")
    return len(inside)


@pytest.mark.parametrize("inter", ["1", "2", "3"])
def test_demand_rule_synthetic(city, inter):
    assert _check_rule(ds.read_net(city / inter), city.parent.parent / "resources", seed=5, pen=1 / 3) > 50


def test_demand_rule_real():
    root = ds.find_data_root()
    if root is None:
        pytest.skip(ds.missing_data_reason())
    city = root / "dataset" / "salt-lake-city"
    for i in REAL_IDS:
        assert _check_rule(ds.read_net(city / i), root / "resources", seed=2, pen=1 / 3) > 100


def test_depart_speed_and_scenario(city, tmp_path):
    toml = import_scenario(city, "1", 2, seed=4, penetration=0.5, out_dir=tmp_path / "c")
    vehicles = ET.parse(toml.parent / "routes.rou.xml").getroot().findall("vehicle")
    assert vehicles and {v.get("departSpeed") for v in vehicles} == {"5"}
    assert {v.find("route").get("edges").split()[1] for v in vehicles} == {"C2TL"}   # approach index 2 = C
    meta = read_meta(toml.parent)
    assert meta["warmup_end_s"] == 25.5 and meta["approach"] == "C" and meta["seed"] == 4
    text = toml.read_text()
    assert 'connected_vtypes = ["rl"]' in text and "connected_share = 1.0" in text and "step_s = 0.5" in text
    assert (toml.parent / "net.net.xml").read_bytes() == (city / "1" / "net.net.xml").read_bytes()


def _cli(capsys, *argv) -> tuple[int, str]:
    code = main(list(argv))
    return code, capsys.readouterr().err


def test_bad_input_one_line_nothing_written(city, tmp_path, capsys):
    out = tmp_path / "out"
    not_city = tmp_path / "plain"
    not_city.mkdir()
    (not_city / "notes.txt").write_text("x")
    code, err = _cli(capsys, "zoo", "import", str(not_city), "--out", str(out))
    assert code == 2 and "not an IntersectionZoo city folder" in err and len(err.strip().splitlines()) == 1
    broken = tmp_path / "broken" / "dataset" / "c"
    shutil.copytree(city, broken)
    (broken / "3" / "inflows.txt").unlink()
    code, err = _cli(capsys, "zoo", "import", str(broken), "--out", str(out), "--resources",
                     str(city.parent.parent / "resources"))
    assert code == 2 and "3/inflows.txt: no such file" in err and len(err.strip().splitlines()) == 1
    shutil.copy(city / "3" / "inflows.txt", broken / "3" / "inflows.txt")
    (broken / "2" / "inflows.txt").write_text("2000.0\n1200.0\n")                   # 2 lines, 3 legs
    code, err = _cli(capsys, "zoo", "import", str(broken), "--out", str(out), "--resources",
                     str(city.parent.parent / "resources"))
    assert code == 2 and "2 lines but the net has 3 legs" in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_refuses_a_foreign_folder_and_replaces_its_own(city, tmp_path, capsys):
    out = tmp_path / "out"
    code, _ = _cli(capsys, "zoo", "import", str(city), "--out", str(out), "--intersections", "3", "--approach", "0")
    assert code == 0 and read_meta(out / "3" / "a0") is not None
    code, _ = _cli(capsys, "zoo", "import", str(city), "--out", str(out), "--intersections", "3", "--seed", "2")
    assert code == 0 and sorted(p.name for p in (out / "3").iterdir()) == ["a0", "a1", "a2", "a3", "all"]
    assert read_meta(out / "3" / "a0")["seed"] == 2
    (out / "3" / "a1" / "mine.txt").write_text("user file")
    code, err = _cli(capsys, "zoo", "import", str(city), "--out", str(out), "--intersections", "3")
    assert code == 2 and "refusing to write there" in err
    assert (out / "3" / "a1" / "mine.txt").read_text() == "user file"


def test_cosim_run_sumo_on_an_imported_approach(city, tmp_path, capsys):
    toml = import_scenario(city, "3", 0, seed=1, penetration=1 / 3, out_dir=tmp_path / "a0")
    run = tmp_path / "run"
    code = main(["run", str(toml), "-c", "sumo", "--out", str(run)])                # the full 1000 s
    capsys.readouterr()
    assert code == 0
    summary = json.loads((run / "summary.json").read_text())
    assert summary["total_collisions"] == 0 and summary["teleports"] == 0
    assert summary["vehicles"] > 15 and summary["completed_vehicles"] >= 0.8 * summary["vehicles"]
    import pandas as pd

    veh = pd.read_csv(run / "vehicles.csv")
    vtype = {v.get("id"): v.get("type") for v in ET.parse(toml.parent / "routes.rou.xml").getroot().iter("vehicle")}
    connected = set(veh.loc[veh["connected"], "vehicle_id"])
    assert connected and connected == {i for i in veh["vehicle_id"] if vtype[i] == "rl"}
