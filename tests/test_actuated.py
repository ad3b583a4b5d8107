"""Actuated corridors on real netconvert and SUMO (issue 12): SUMO's own actuated logic with cross
streets, the SPaT provider against the switches that really happened, a closed loop under a faulty
V2X channel (no red crossed, no collision, same seed = same drops), and one-line bad input."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import pandas as pd
import pytest

from cosim.settings.config import ScenarioError, from_dict, load_scenario
from cosim.sim.loop import CoSimLoop, run_loop
from cosim.planner.context import ControllerContext
from cosim.sim.plant import SumoPlant
from cosim.sim.spat import SPAT_COLUMNS, SpatProvider
from cosim.sim.spat_files import forecast_errors
from cosim.sim.v2x import WINDOW_HORIZON_S
from cosim.sim.sumo_inputs import build
from sumo_net.build import CORRIDOR_LINK

BASE = {
    "name": "act", "seed": 3,
    "corridor": {"signal_count": 2},
    "signals": {"type": "actuated", "red_s": 30.0, "green_s": 20.0, "yellow_s": 3.0, "min_green_s": 5.0,
                "max_green_s": 40.0},
    "platoon": {"vehicles": 0},
    "demand": {"flow_vph": 600.0, "duration_s": 600.0, "cross_flow_vph": 200.0},
    "sim": {"duration_s": 650.0},
}


def scenario_from(base: dict, **over):
    """The scenario ``base`` with ``section__key=value`` overrides (a deep copy: ``base`` stays as it is)."""
    data = json.loads(json.dumps(base))
    for key, value in over.items():
        sec, k = key.split("__")
        data.setdefault(sec, {})[k] = value
    return from_dict(data, "act.toml")


def _scenario(**over):
    return scenario_from(BASE, **over)


def _provider_run(sc, folder, forecast: str, until_s: float, model: dict | None = None, save=None):
    files, _init = build(sc, folder)
    with SumoPlant(files, sc.sim.step_s, folder, write_outputs=False) as plant:
        plant.step()
        prov = SpatProvider(plant, forecast, 0.1, sc.spat.radar_range_m, sc.sim.step_s, WINDOW_HORIZON_S, model)
        progs, snaps = [], []
        while plant.time_s < until_s:
            snap = prov.snapshot(plant.time_s)
            if forecast == "program" and int(plant.time_s * 2) % 7 == 0:
                progs.append((plant.time_s, plant.link_program("J1", CORRIDOR_LINK)))
                snaps.append(snap["J1"])
            plant.step()
        logic = plant.tls_logic("J1")
        kind = plant.tls_is_actuated("J1")
    if save is not None:
        prov.save(save)
    return pd.DataFrame(prov.rows, columns=list(SPAT_COLUMNS)), progs, snaps, logic, kind


def test_actuated_light_is_sumos_with_its_detectors(tmp_path):
    sc = _scenario()
    _df, _p, _s, logic, actuated = _provider_run(sc, tmp_path / "net", "min_end", 5.0)
    assert actuated
    assert [p[0] for p in logic] == ["GGrr", "yyrr", "rrGG", "rryy"]
    green = logic[2]
    assert (green[2], green[3]) == (5.0, 40.0) and logic[0][2] == logic[0][3] == 27.0
    tll = (tmp_path / "net" / "corridor.tll.xml").read_text()
    assert 'type="actuated"' in tll and 'minDur="5.000" maxDur="40.000"' in tll
    routes = (tmp_path / "net" / "routes.rou.xml").read_text()
    assert 'route="cross1"' in routes and 'period="exp(0.055556)"' in routes


def test_fixed_time_corridor_files_are_unchanged(tmp_path):
    sc = load_scenario("scenarios/corridor8.toml")
    build(sc, tmp_path)
    tll = (tmp_path / "corridor.tll.xml").read_text().splitlines()
    assert tll[1] == '  <tlLogic id="J1" type="static" programID="cosim" offset="0.000">'
    assert tll[2:4] == ['    <phase duration="30.000" state="r"/>', '    <phase duration="15.000" state="G"/>']
    assert "N1" not in (tmp_path / "corridor.nod.xml").read_text()
    assert "<flow" not in (tmp_path / "routes.rou.xml").read_text()


def test_statistical_forecast_beats_get_next_switch_and_stays_within_bounds(tmp_path):
    sc = _scenario()
    df, *_ = _provider_run(sc, tmp_path / "net", "statistical", 600.0)
    closed = df[df["actual_end_s"].notna()]
    assert len(closed) > 500
    # J2735: the real end lies in [minEndTime, maxEndTime] of every forecast
    assert (closed["actual_end_s"] >= closed["min_end_s"] - 1e-6).all()
    assert (closed["actual_end_s"] <= closed["max_end_s"] + 1e-6).all()
    # ... and so does the likely end
    assert (closed["likely_end_s"] >= closed["min_end_s"] - 1e-6).all()
    assert (closed["likely_end_s"] <= closed["max_end_s"] + 1e-6).all()
    mae, mae_ns = _far_mae(df)
    # measured 1.98 s against 13.8 s on this seed (10 minutes, learning from scratch; 2.8 s while the loops
    # counted a standing vehicle once per step)
    assert mae < 3.5 and mae < 0.25 * mae_ns


def _far_mae(df) -> tuple[float, float]:
    """MAE of likely_end and of getNextSwitch over switches >= 10 s away [s]."""
    far = forecast_errors(df, 10.0)
    far = far[far["rows"] > 0]
    return tuple(float((far[c] * far["rows"]).sum() / far["rows"].sum()) for c in ("mae_likely_s", "mae_next_switch_s"))


def test_a_model_saved_by_another_seed_sharpens_the_forecast_and_its_confidence(tmp_path):
    from cosim.sim.spat_files import load_model

    # 30 minutes of seed 1 learned and saved; seed 3 forecast from scratch, then starting from that file
    model = tmp_path / "spat_model.json"
    train = _scenario(demand__duration_s=1800.0, sim__duration_s=1850.0)
    _provider_run(replace(train, seed=1), tmp_path / "train", "statistical", 1850.0, save=model)
    sc = _scenario(sim__duration_s=650.0)
    scratch, *_ = _provider_run(sc, tmp_path / "a", "statistical", 650.0)
    df, *_ = _provider_run(sc, tmp_path / "b", "statistical", 650.0, model=load_model(str(model)))
    (mae0, mae_ns), (mae, _ns) = _far_mae(scratch), _far_mae(df)
    # measured 2.53 s from scratch, 2.16 s with the model, getNextSwitch 14.9 s (before the loops counted
    # a vehicle standing on them once, not once per step: 3.14 s and 2.27 s)
    assert mae < mae0 - 0.25 and mae < 0.2 * mae_ns
    closed = df[df["actual_end_s"].notna()]
    within = (closed["likely_end_s"] - closed["actual_end_s"]).abs() <= 2.0
    sure, unsure = within[closed["confidence"] >= 0.8], within[closed["confidence"] < 0.5]
    # confidence = the share of past forecasts in that situation within 2 s (NaN while none is learned):
    # measured 0.91 within 2 s at >= 0.8 (587 rows) against 0.43 below 0.5 (56 rows)
    assert len(sure) > 300 and len(unsure) > 20
    assert sure.mean() > 0.85 and sure.mean() > unsure.mean() + 0.25


def test_program_forecast_windows_are_the_programs_on_fixed_time(tmp_path):
    sc = _scenario(signals__type="static")
    _df, progs, snaps, _logic, actuated = _provider_run(sc, tmp_path / "net", "program", 120.0)
    assert not actuated and progs
    for (t, prog), snap in zip(progs, snaps):
        horizon = WINDOW_HORIZON_S + 2.0 * prog.cycle_s
        want = [(a, b) for a, b in prog.green_windows(t, horizon) if b > t]
        got = [(w.start_s, w.end_s) for w in snap.windows(CORRIDOR_LINK, t, horizon)]
        assert got == want


def _closed_loop(sc, folder):
    from cosim.planner.registry import make_fleet
    from cosim.runner import controller_spec

    files, init = build(sc, folder)
    order = {v[0]: i for i, v in enumerate(init.vehicles)}
    ctx = ControllerContext.from_scenario(sc)
    with SumoPlant(files, sc.sim.step_s, folder, write_outputs=False) as plant:
        res = run_loop(plant, sc, controller_spec("ccc", ctx, None), make_fleet("ccc", ctx), order,
                       set(init.connected))
    return res


def test_ccc_under_loss_bursts_and_latency_crosses_no_red_and_repeats(tmp_path):
    sc = _scenario(demand__duration_s=150.0, sim__duration_s=260.0, v2x__loss=0.7, v2x__burst_loss=True,
                   v2x__latency_s=0.3, v2x__beacon_s=0.1, spat__forecast="statistical")
    res = _closed_loop(sc, tmp_path / "a")
    assert res.crossings and all(c[4] not in ("r", "u") for c in res.crossings)
    assert res.collisions == []
    ch = res.channel
    assert 0.2 < ch["messages_delivered"] / ch["messages_sent"] < 0.4       # 70 % lost
    assert ch["unknown_light_observations"] > 0
    again = _closed_loop(sc, tmp_path / "b")
    assert again.channel == ch and again.rows == res.rows


def test_bad_signal_input_is_one_line(tmp_path):
    with pytest.raises(ScenarioError, match="signals.min_green_s = 30.0: allowed <= signals.max_green_s"):
        _scenario(signals__min_green_s=30.0, signals__max_green_s=20.0)
    sc = _scenario(signals__min_green_s=17.0, signals__max_green_s=17.0, corridor__signal_count=1)
    with pytest.raises(ScenarioError, match="actuated but no detector") as err:
        _provider_run(sc, tmp_path / "nodet", "statistical", 2.0)
    assert "\n" not in str(err.value)


def test_a_model_file_of_other_lights_is_refused(tmp_path):
    model = tmp_path / "spat_model.json"
    model.write_text(json.dumps({"version": 2, "forecast": "statistical", "lights": {"J1": {}, "J9": {}}}))
    sc = _scenario(spat__model_file=str(model))
    files, _ = build(sc, tmp_path / "net")
    with SumoPlant(files, sc.sim.step_s, tmp_path, write_outputs=False) as plant:
        plant.step()
        want = r"spat_model.json'.*lights \['J1', 'J9'\] do not match the scenario's \['J1', 'J2'\]"
        with pytest.raises(ScenarioError, match=want):
            loop = CoSimLoop(plant, sc, None, None, set())
            loop.start()
    assert math.isfinite(sc.sim.step_s)


def test_loops_count_each_vehicle_once_not_once_per_step_on_the_loop(tmp_path):
    # the statistical forecast's arrival rate: the detections of J1's loop per second of loop time. A
    # vehicle standing on the loop at red was counted every step (getLastStepVehicleNumber): 434
    # detections in 600 s at 600 veh/h demand, 2,604 veh/h; counted by entry time, 90 (540 veh/h, the
    # first vehicles need a minute to reach J1)
    model = tmp_path / "model.json"
    _provider_run(_scenario(), tmp_path / "net", "statistical", 600.0, save=model)
    light = json.loads(model.read_text())["lights"]["J1"]
    rate_vph = 3600.0 * light["detections"] / light["loop_time_s"]
    assert 0.75 * 600.0 <= rate_vph <= 1.05 * 600.0
