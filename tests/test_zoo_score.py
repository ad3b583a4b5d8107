"""IntersectionZoo's score (cosim.zoo.score): the throughput rule on a table, and on real SUMO runs of an
IntersectionZoo-shaped net built here with netconvert (approaches ``A2TL`` / ``B2TL`` into light ``TL``,
exits ``TL2C`` / ``TL2D``, vehicle ids carrying their vehicle-mix entry), scored against a hand
calculation made from ``tripinfo.xml`` with this file's own parser."""
from __future__ import annotations

import math
import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from cosim.zoo.emissions import hbefa4_class, mix_name_of, moves_model_key, parse_mix_name
from cosim.zoo.score import (ZooCounting, apply_throughput_rule, benchmark_table, is_main_lane, paper_table,
                             run_score, summarize, vehicle_scores)

WARMUP_END_S = ZooCounting().warmup_end_s          # 25.5 s


# ---- the rule on tables -------------------------------------------------------------------------

def _approach_table(co2, thr):
    return pd.DataFrame({"intersection": ["1", "1", "2"], "approach": [0, 1, 0],
                         "co2_per_vehicle_g": co2, "throughput_veh": thr})


def test_throughput_drop_scores_zero():
    base = _approach_table([100.0, 80.0, 50.0], [200, 150, 90])
    method = _approach_table([70.0, 40.0, 60.0], [200, 149, 95])    # a tie, a drop of one vehicle, a gain
    rule = apply_throughput_rule(base, method)
    assert rule["held"].tolist() == [True, False, True]
    dropped = rule.iloc[1]
    assert dropped["benefit"] == 0.0 and dropped["method_co2_g"] == 80.0 and dropped["method_throughput"] == 150
    assert rule.iloc[0]["benefit"] == pytest.approx(0.3)
    assert rule.iloc[2]["benefit"] == pytest.approx(-0.2)          # held, emits more: counts against
    s = summarize(rule)
    # ratio of sums (the notebook's cell 10), not the mean of per-approach percentages (0.0333)
    assert s["emission_benefit"] == pytest.approx((230 - (70 + 80 + 60)) / 230)
    assert s["throughput_held"] == pytest.approx(2 / 3)
    assert s["throughput_change"] == pytest.approx((200 + 150 + 95 - 440) / 440)
    assert s["emits_more"] == pytest.approx(1 / 3)


def test_rule_applies_to_the_means_over_seeds():
    """Cell 6 averages the evaluations first: a drop in one seed that the other seed more than makes up
    for holds; a method whose mean throughput is lower falls even if one seed gained."""
    rows = []
    for seed, (b, m1, m2) in {1: (100, 99, 90), 2: (100, 103, 101)}.items():
        rows += [{"intersection": "1", "approach": 0, "penetration": 0.5, "seed": seed, "controller": "sumo",
                  "co2_per_vehicle_g": 50.0, "throughput_veh": b, "red_light_violations": 0, "collisions": 0},
                 {"intersection": "1", "approach": 0, "penetration": 0.5, "seed": seed, "controller": "glosa",
                  "co2_per_vehicle_g": 40.0, "throughput_veh": m1, "red_light_violations": 0, "collisions": 0},
                 {"intersection": "1", "approach": 0, "penetration": 0.5, "seed": seed, "controller": "mpc",
                  "co2_per_vehicle_g": 30.0, "throughput_veh": m2, "red_light_violations": 0, "collisions": 0}]
    # a baseline run whose unit no method finished is left out (pairs only): with it, mpc would hold
    rows.append({"intersection": "1", "approach": 0, "penetration": 0.5, "seed": 3, "controller": "sumo",
                 "co2_per_vehicle_g": 50.0, "throughput_veh": 10, "red_light_violations": 0, "collisions": 0})
    table = benchmark_table(pd.DataFrame(rows)).set_index("controller")
    assert bool(table.loc["glosa", "held"]) and table.loc["glosa", "benefit"] == pytest.approx(0.2)   # mean 101 >= 100
    assert not bool(table.loc["mpc", "held"]) and table.loc["mpc", "benefit"] == 0.0                 # mean 95.5 < 100
    paper = paper_table(pd.DataFrame(rows)).set_index("controller")
    assert paper.loc["glosa", "seeds"] == 2 and paper.loc["glosa", "throughput_held"] == 1.0
    # per seed alone glosa holds once of twice: the interval over seeds is not zero
    assert paper.loc["glosa", "throughput_held_ci"] > 0


def test_counting_helpers():
    assert is_main_lane("A2TL_0") and is_main_lane("A2TL_intern_1") and is_main_lane("TL2C_0")
    assert is_main_lane(":TL_3_0") and not is_main_lane("AB2A_0")
    assert mix_name_of("human_21.gas.3_AB_C_0_7") == "21.gas.3" and mix_name_of("flow.3") == ""
    assert moves_model_key("31.diesel.25") == ("diesel", 2009, 31)       # ages over 10: the 10-year-old model
    assert hbefa4_class("21.gas.0") == "HBEFA4/PC_petrol_Euro-6c"
    assert hbefa4_class("21.gas.30") == "HBEFA4/PC_petrol_PreEuro_3WCat_1987-90"
    assert hbefa4_class("42.diesel.5") == "HBEFA4/UBus_Std_gt15-18t_Euro-VI_A-C"
    assert hbefa4_class("32.diesel.12") == "HBEFA4/RT_le7.5t_Euro-IV_SCR"   # model year 2007
    assert hbefa4_class("32.diesel.9") == "HBEFA4/RT_le7.5t_Euro-V_SCR"     # 2010
    with pytest.raises(ValueError, match="'21.lpg.3'"):
        parse_mix_name("21.lpg.3")
    with pytest.raises(ValueError, match="source type 99"):
        hbefa4_class("99.gas.1")


# ---- real runs on an IntersectionZoo-shaped net -------------------------------------------------

def _sumo_bin(name: str) -> str:
    import sumo

    return str(Path(sumo.SUMO_HOME) / "bin" / name)


def _build_net(folder: Path) -> Path:
    nodes = {"TL": (0, 0, "traffic_light"), "A": (-250, 0, "priority"), "B": (0, -250, "priority"),
             "C": (60, 0, "priority"), "D": (0, 60, "priority")}
    edges = [("A2TL", "A", "TL"), ("B2TL", "B", "TL"), ("TL2C", "TL", "C"), ("TL2D", "TL", "D")]
    (folder / "n.nod.xml").write_text("<nodes>" + "".join(
        f'<node id="{n}" x="{x}" y="{y}" type="{t}"/>' for n, (x, y, t) in nodes.items()) + "</nodes>")
    (folder / "e.edg.xml").write_text("<edges>" + "".join(
        f'<edge id="{e}" from="{a}" to="{b}" numLanes="1" speed="13.89"/>' for e, a, b in edges) + "</edges>")
    net = folder / "net.net.xml"
    subprocess.run([_sumo_bin("netconvert"), "-n", str(folder / "n.nod.xml"), "-e", str(folder / "e.edg.xml"),
                    "--no-turnarounds", "true", "--tls.green.time", "20", "--tls.yellow.time", "3", "-o", str(net)],
                   check=True, capture_output=True)
    return net


MIXES = ("21.gas.3", "31.gas.5", "21.diesel.1", "32.gas.2")


def _scenario(folder: Path, net: Path, approach: str, *, seed: int, rl_max_speed_mps: float | None = None,
              rate_vph: float = 700.0, end_s: float = 240.0) -> Path:
    """One approach's demand (IntersectionZoo-style ids, one vType per human, half of them ``rl``), its
    sumocfg and a cosim scenario TOML; vehicles depart on the approach itself, from t = 2 s."""
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    dest = {"A": "C", "B": "D"}[approach]
    slow = f' maxSpeed="{rl_max_speed_mps}"' if rl_max_speed_mps else ""
    lines = ['<routes>', '<vType id="rl" carFollowModel="IDM" accel="2.6" decel="4.5" tau="1.0" minGap="2.0" '
             f'length="5" speedFactor="1" emissionClass="{hbefa4_class("21.gas.3")}"{slow}/>']
    t, i = 2.0, 0
    while t < end_s - 40:
        mix = MIXES[int(rng.integers(len(MIXES)))]
        driver = "rl" if rng.random() < 0.5 else "human"
        vid = f"{driver}_{mix}_{approach}B_{dest}_0_{i}"
        vt = "rl" if driver == "rl" else f"vType_{vid}"
        if driver == "human":
            lines.append(f'<vType id="{vt}" carFollowModel="IDM" accel="{rng.uniform(1.2, 2.4):.2f}" decel="3" '
                         f'tau="1.1" minGap="2" length="5" speedFactor="1" emissionClass="{hbefa4_class(mix)}"/>')
        lines.append(f'<vehicle id="{vid}" type="{vt}" depart="{t:.2f}" departLane="0" departSpeed="5">'
                     f'<route edges="{approach}2TL TL2{dest}"/></vehicle>')
        t += float(rng.exponential(3600.0 / rate_vph))
        i += 1
    (folder / "routes.rou.xml").write_text("\n".join(lines + ["</routes>"]) + "\n")
    (folder / "run.sumocfg").write_text(
        f'<configuration><input><net-file value="{net}"/><route-files value="routes.rou.xml"/></input>'
        f'<time><begin value="0"/><end value="{end_s:g}"/><step-length value="0.5"/></time></configuration>\n')
    toml = folder / "scenario.toml"
    toml.write_text(f'name = "zoo-test-{approach}"\nseed = {seed}\n\n[network]\nsumocfg = "run.sumocfg"\n\n'
                    f'[traffic]\nconnected_vtypes = ["rl"]\nconnected_share = 1.0\n\n[sim]\nstep_s = 0.5\n'
                    f'end_s = {end_s:g}\n')
    return toml


def _run(toml: Path, controller: str, out: Path) -> Path:
    from cosim.settings.config import load_scenario
    from cosim.runner import run_once

    run_once(load_scenario(toml), controller, out, keep_sumo_outputs=True)
    return out


def _hand_trips(path: Path) -> pd.DataFrame:
    """This test's own reading of tripinfo: id, depart [s], CO2 [g]."""
    rows = [(t.get("id"), float(t.get("depart")), float(t.find("emissions").get("CO2_abs")) / 1000.0)
            for t in ET.parse(path).getroot().iter("tripinfo")]
    return pd.DataFrame(rows, columns=["id", "depart_s", "co2_g"])


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("zoo_score")
    net = _build_net(root)
    out = {}
    for approach in ("A", "B"):
        toml = _scenario(root / f"s_{approach}", net, approach, seed=3)
        for ctrl in ("sumo", "glosa"):
            out[(approach, ctrl)] = _run(toml, ctrl, root / f"run_{approach}_{ctrl}")
    slow = _scenario(root / "s_A_slow", net, "A", seed=3, rl_max_speed_mps=5.0)   # same vehicles, rl held at 5 m/s
    out[("A", "slow")] = _run(slow, "sumo", root / "run_A_slow")
    return out


def test_step_log_fuel_matches_tripinfo(runs):
    """The approach CO2 is the step log's fuel x the trip's CO2/fuel ratio: the log's fuel per vehicle
    adds up to SUMO's own trip total but for the arrival step, and the approach is part of the trip."""
    run = runs[("A", "sumo")]
    steps = pd.read_parquet(run / "steps.parquet")
    trips = ET.parse(run / "tripinfo.xml").getroot()
    logged = steps.groupby("vehicle_id")["fuel_sumo_mg"].sum()
    for t in trips.iter("tripinfo"):
        # SUMO's total also has the arrival step, which no output shows (on the exit edge, after the approach)
        trip_mg = float(t.find("emissions").get("fuel_abs"))
        assert 0.95 * trip_mg < logged[t.get("id")] <= trip_mg * (1 + 1e-6)
    veh = vehicle_scores(run)
    done = veh[veh["completed"]]
    assert (done["approach_co2_g"] > 0).all() and (done["approach_co2_g"] < done["trip_co2_g"]).all()


def test_two_approach_score_matches_hand_calculation(runs):
    """The benchmark's score of a two-approach run (each approach its own single-approach run, as the
    evaluation does), computed by hand from tripinfo: counted = finished and departed after warm-up
    (every vehicle departs on a main lane here), per-vehicle CO2, the rule, the ratio of sums."""
    rows, hand = [], {}
    for approach in ("A", "B"):
        for ctrl in ("sumo", "glosa"):
            run = runs[(approach, ctrl)]
            score = run_score(run)
            rows.append({"intersection": "t", "approach": approach, "penetration": 0.5, "seed": 3,
                         "controller": ctrl, **score})
            trips = _hand_trips(run / "tripinfo.xml")
            counted = trips[trips["depart_s"] >= WARMUP_END_S]
            assert score["throughput_veh"] == len(counted) > 10
            assert score["warmup_vehicles"] == int((trips["depart_s"] < WARMUP_END_S).sum()) > 0
            assert score["trip_co2_per_vehicle_g"] == pytest.approx(counted["co2_g"].mean(), rel=1e-9)
            hand[(approach, ctrl)] = (counted["co2_g"].mean(), len(counted))
    num = den = thr_b = thr_m = 0.0
    held = 0
    for approach in ("A", "B"):
        (eb, nb), (em, nm) = hand[(approach, "sumo")], hand[(approach, "glosa")]
        ok = nb <= nm
        held += ok
        den += eb
        num += eb - (em if ok else eb)
        thr_b += nb
        thr_m += nm if ok else nb
    paper = paper_table(pd.DataFrame(rows), co2="trip_co2_per_vehicle_g").set_index("controller").loc["glosa"]
    assert paper["approaches"] == 2
    assert paper["emission_benefit"] == pytest.approx(num / den, rel=1e-9)
    assert paper["throughput_held"] == pytest.approx(held / 2)
    assert paper["throughput_change"] == pytest.approx((thr_m - thr_b) / thr_b, abs=1e-12)
    assert paper["red_light_violations"] == 0 and paper["collisions"] == 0


def test_real_throughput_drop_scores_zero(runs):
    """The same vehicles with the ``rl`` ones held at 5 m/s (their depart speed): fewer finish, the approach falls and
    scores 0 although its CO2 per counted vehicle differs from the baseline's."""
    base, slow = run_score(runs[("A", "sumo")]), run_score(runs[("A", "slow")])
    assert slow["throughput_veh"] < base["throughput_veh"]
    rows = [{"intersection": "t", "approach": "A", "penetration": 0.5, "seed": 3, "controller": c, **s}
            for c, s in (("sumo", base), ("slow", slow))]
    table = benchmark_table(pd.DataFrame(rows)).iloc[0]
    assert not table["held"] and table["benefit"] == 0.0
    assert table["raw_co2_g"] != pytest.approx(base["co2_per_vehicle_g"])
    assert table["method_co2_g"] == base["co2_per_vehicle_g"]


def test_moves_surrogate_on_the_same_steps(runs):
    from cosim.zoo.moves import load_moves, missing_reason

    if missing_reason():
        pytest.skip(missing_reason())
    score = run_score(runs[("A", "sumo")], moves=load_moves())
    # a car's approach CO2 per vehicle from MOVES and from HBEFA4 agree in magnitude (same trajectories)
    assert 0.5 < score["co2_moves_per_vehicle_g"] / score["co2_per_vehicle_g"] < 2.0


def test_every_hbefa4_class_of_the_mix_loads_in_sumo(tmp_path):
    """Each class the mapping can give (4 source types x 2 fuels x ages 0-30, and 5x/6x) is a class SUMO
    1.28 knows (an unknown one is an error there) and emits CO2."""
    names = [f"{s}.{f}.{a}" for s in (21, 31, 32, 42, 52, 61) for f in ("gas", "diesel") for a in range(31)]
    classes = sorted({hbefa4_class(n) for n in names})
    net = _build_net(tmp_path)
    body = "".join(f'<vType id="t{i}" emissionClass="{c}"/>' for i, c in enumerate(classes))
    body += "".join(f'<vehicle id="v{i}" type="t{i}" depart="{i}"><route edges="A2TL TL2C"/></vehicle>'
                    for i in range(len(classes)))
    (tmp_path / "r.rou.xml").write_text(f"<routes>{body}</routes>")
    proc = subprocess.run([_sumo_bin("sumo"), "-n", str(net), "-r", str(tmp_path / "r.rou.xml"), "--tripinfo-output",
                           str(tmp_path / "ti.xml"), "--device.emissions.probability", "1", "--no-step-log", "true"],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    co2 = [float(t.find("emissions").get("CO2_abs")) for t in ET.parse(tmp_path / "ti.xml").getroot().iter("tripinfo")]
    assert len(co2) == len(classes) >= 60 and min(co2) > 0 and not any(math.isnan(c) for c in co2)


def test_hbefa4_classes_go_into_the_imported_route_file(tmp_path):
    from cosim.zoo.emissions import RL_HBEFA4_CLASS, apply_hbefa4_classes

    f = tmp_path / "routes.rou.xml"
    f.write_text('<routes><vType id="rl" accel="2.6"/><vType id="vType_human_42.diesel.5_AB_C_0_1" accel="1"/>'
                 '<vType id="vType_human_21.gas.0_AB_C_0_2" emissionClass="HBEFA4/PC_BEV"/></routes>')
    assert apply_hbefa4_classes(f) == 2 and apply_hbefa4_classes(f) == 0        # a class already set is kept
    got = {v.get("id"): v.get("emissionClass") for v in ET.parse(f).getroot().iter("vType")}
    assert got == {"rl": RL_HBEFA4_CLASS, "vType_human_42.diesel.5_AB_C_0_1": "HBEFA4/UBus_Std_gt15-18t_Euro-VI_A-C",
                   "vType_human_21.gas.0_AB_C_0_2": "HBEFA4/PC_BEV"}


def test_published_score_from_stats_csv(tmp_path):
    """The notebook's path from two stats.csv files (made-up rows in its column format): the evaluations
    of an approach are averaged before the rule, unlike a per-evaluation comparison would do."""
    from cosim.zoo.score import STATS_PREFIX, published_score

    def write(name, rows):
        cols = [f"{STATS_PREFIX}{c}" for c in ("regular_approach_vehicle_emission_68_46_mean", "num_vehicle_mean",
                                               "intersection_id_mean", "single_approach_mean")]
        pd.DataFrame(rows, columns=cols).assign(other=1).to_csv(tmp_path / name, index=False)
        return tmp_path / name

    idm = write("idm.csv", [(100, 50, 0.0, 0.0), (100, 50, 0.0, 0.0), (100, 50, 0.0, 0.0),
                            (80, 40, 0.0, 1.0), (80, 40, 0.0, 1.0), (80, 40, 0.0, 1.0)])
    method = write("m.csv", [(90, 49, 0.0, 0.0), (90, 52, 0.0, 0.0), (90, 50, 0.0, 0.0),    # mean 50.33: holds
                             (60, 41, 0.0, 1.0), (60, 41, 0.0, 1.0), (60, 37, 0.0, 1.0)])   # mean 39.67: falls
    s = published_score(idm, method)
    assert s["approaches"] == 2 and s["throughput_held"] == 0.5
    assert s["emission_benefit"] == pytest.approx((180 - (90 + 80)) / 180)
    assert s["throughput_change"] == pytest.approx((50 + 1 / 3 + 40 - 90) / 90)


def test_bench_bad_input_is_one_line_and_writes_nothing(tmp_path, capsys):
    from cosim.cli import main

    out = tmp_path / "bench"
    assert main(["zoo", "bench", str(tmp_path), "--out", str(out)]) == 2          # not a city folder
    assert main(["zoo", "score", str(out)]) == 2                                   # no bench folder
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and "not an IntersectionZoo city folder" in err[0] and "no such bench folder" in err[1]
    assert not out.exists()
