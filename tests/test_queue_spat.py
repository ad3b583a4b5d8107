"""The queue in the SPaT message and in the arrival window (issue 28 items 1-2, cosim.sim.queue_discharge).

Real SUMO: a queue of n vehicles forms at a red on a one-lane approach built by netconvert; the plant
reads it (count, back of the queue) and, at the green, the discharge model derived from the vType's
tau, accel, sigma, length, minGap and the lane speed predicts when each vehicle crosses the line.
"""

from __future__ import annotations

import math
import subprocess

import pytest

from cosim.sim.observation import GreenWindow
from cosim.sim.plant import SumoPlant
from cosim.sim.queue_discharge import (DischargeModel, LaneQueue, discharged_windows, link_lanes, read_queues,
                                   vehicles_ahead)
from sumo_net.build import SumoFiles, sumo_binary

RED_S, GREEN_S, STEP_S, N = 60.0, 80.0, 0.5, 10
TOL_S = 1.0          # predicted vs measured crossing of every vehicle of the queue [s]


def light_net(folder, speed_mps: float, red_s: float = RED_S, green_s: float = GREEN_S) -> None:
    """``folder/q.net.xml``: one lane A -> J -> B (400 m, then 300 m) at ``speed_mps``, a static light at
    J showing red ``red_s``, then green ``green_s`` [s] (real netconvert)."""
    (folder / "n.nod.xml").write_text('<nodes><node id="A" x="0" y="0"/><node id="J" x="400" y="0" '
                                      'type="traffic_light"/><node id="B" x="700" y="0"/></nodes>')
    (folder / "e.edg.xml").write_text(f'<edges><edge id="a" from="A" to="J" numLanes="1" speed="{speed_mps:g}"/>'
                                      f'<edge id="b" from="J" to="B" numLanes="1" speed="{speed_mps:g}"/></edges>')
    (folder / "t.tll.xml").write_text(f'<tlLogics><tlLogic id="J" type="static" programID="p" offset="0">'
                                      f'<phase duration="{red_s:g}" state="r"/><phase duration="{green_s:g}" '
                                      f'state="G"/></tlLogic></tlLogics>')
    subprocess.run([sumo_binary("netconvert"), "--node-files", "n.nod.xml", "--edge-files", "e.edg.xml",
                    "--tllogic-files", "t.tll.xml", "--no-turnarounds", "true", "-o", "q.net.xml"],
                   cwd=folder, check=True, capture_output=True)


def queue_files(folder, vtype_attrs: str, depart_every_s: float, n: int = N, step_s: float = STEP_S) -> SumoFiles:
    """Beside :func:`light_net`'s ``q.net.xml``: vType ``h`` (``vtype_attrs``, XML attributes), ``n`` vehicles
    of it departing every ``depart_every_s`` [s] at full speed on route a -> b, and the sumocfg (step
    ``step_s`` [s])."""
    (folder / "v.add.xml").write_text(f'<additional><vType id="h" {vtype_attrs}/></additional>')
    (folder / "r.rou.xml").write_text('<routes><route id="r" edges="a b"/>' + "".join(
        f'<vehicle id="v{k}" type="h" route="r" depart="{depart_every_s * k:g}" departSpeed="max"/>'
        for k in range(n)) + "</routes>")
    (folder / "q.sumocfg").write_text('<configuration><input><net-file value="q.net.xml"/><route-files '
                                      'value="r.rou.xml"/><additional-files value="v.add.xml"/></input>'
                                      f'<time><step-length value="{step_s}"/></time></configuration>')
    return SumoFiles(folder, folder / "q.net.xml", folder / "r.rou.xml", folder / "v.add.xml", folder / "q.sumocfg")


def _net(folder, sigma: float, tau: float):
    light_net(folder, 13.89)
    return queue_files(folder, f'sigma="{sigma:g}" tau="{tau:g}" speedDev="0"', 2)


def _discharge(tmp_path, sigma: float, tau: float):
    """(queue read just before the green, model read then, crossing label times [s] per vehicle)."""
    files = _net(tmp_path, sigma, tau)
    with SumoPlant(files, STEP_S, tmp_path, write_outputs=False) as plant:
        lanes = link_lanes(plant.tls_lane_links("J"))
        queue, model, cross = None, None, {}
        while plant.expected_vehicles() > 0 and plant.time_s < RED_S + GREEN_S:
            plant.step()
            t = plant.time_s
            if queue is None and t >= RED_S - STEP_S - 1e-9:
                queue, model = read_queues(plant, lanes, STEP_S)[0]
            for vid in plant.vehicle_ids():
                if vid not in cross and not plant.route_read(vid)[1]:   # no light ahead: past the line
                    cross[vid] = t
        return queue, model, [cross[f"v{k}"] for k in range(N)]


@pytest.mark.parametrize("sigma,tau", [(0.5, 1.0), (0.0, 1.5), (0.2, 0.8)])
def test_a_real_queue_discharges_as_derived(tmp_path, sigma, tau):
    queue, model, cross = _discharge(tmp_path, sigma, tau)
    assert queue.vehicles == N
    assert N * 7.5 - 3.0 < queue.back_m < N * 7.5 + 3.0          # 10 cars of 5 m + 2.5 m minGap
    assert model.tau_s == pytest.approx(tau) and model.sigma == pytest.approx(sigma)
    assert model.jam_spacing_m == pytest.approx(7.5) and model.speed_mps == pytest.approx(13.89)
    pred = [model.crossing_s(k, RED_S) for k in range(N)]
    assert max(abs(p - c) for p, c in zip(pred, cross)) <= TOL_S, (pred, cross)
    # a vehicle arriving behind the queue may cross from the n-th one's crossing on
    assert model.clear_s(N, RED_S) == pytest.approx(pred[-1]) and abs(model.clear_s(N, RED_S) - cross[-1]) <= TOL_S


def test_discharge_by_hand():
    m = DischargeModel(tau_s=1.0, accel_mps2=2.6, sigma=0.0, jam_spacing_m=7.5, speed_mps=13.89, step_s=0.5)
    # the head, 1 m before the line, at the vType's accel: 1.3 m/s after one step (x -0.35 m), then 2.6 m/s
    assert m.crossing_s(0, 10.0) == pytest.approx(10.0 + 2 * 0.5 - 0.5)
    got = [m.crossing_s(k, 0.0) for k in range(12)]
    assert all(b > a for a, b in zip(got, got[1:]))
    assert got[-1] - got[-2] == pytest.approx(m.headway_s, abs=0.5)         # saturation: tau + s_j / v
    assert m.headway_s == pytest.approx(1.0 + 7.5 / 13.89)
    assert m.clear_s(0, 5.0) == 5.0 and m.clear_s(3, 5.0) == pytest.approx(m.crossing_s(2, 5.0))
    slow = DischargeModel(1.0, 2.6, 0.5, 7.5, 13.89, 0.5)                  # dawdling discharges later
    assert slow.crossing_s(9, 0.0) > m.crossing_s(9, 0.0) + 0.5


def test_vehicles_ahead_and_shifted_windows():
    q = LaneQueue(4, 30.0)
    assert vehicles_ahead(q, 200.0, 7.5) == 4          # behind the queue: all of it
    assert vehicles_ahead(q, 16.0, 7.5) == 2           # third in the line
    assert vehicles_ahead(q, 1.0, 7.5) == 0            # at its head
    assert vehicles_ahead(LaneQueue(), 100.0, 7.5) == 0
    m = DischargeModel(1.0, 2.6, 0.5, 7.5, 13.89)
    wins = (GreenWindow(20.0, 50.0), GreenWindow(80.0, 110.0))
    assert discharged_windows(wins, 0, m, 0.0) == wins
    got = discharged_windows(wins, 4, m, 0.0)
    assert got[0].start_s == pytest.approx(m.clear_s(4, 20.0)) and got[0].end_s == 50.0 and got[1] == wins[1]
    assert 20.0 + 3 * 1.0 < got[0].start_s < 20.0 + 4 * 2.5
    assert discharged_windows(wins, 40, m, 0.0) == wins            # a queue that fills the green: no change
    assert discharged_windows(wins, 4, m, 40.0) == wins            # open and already discharged
    assert discharged_windows(wins, 4, m, 22.0) == wins            # open, still discharging: as it is


def test_the_queue_reaches_a_vehicle_through_the_channel_with_its_latency(tmp_path):
    """InfoLayer on the real queue: a vehicle approaching from 400 m behind the queue forming at the red gets the
    queue of the message it holds (1.0 s latency: the queue measured 1.0 s ago), and with ``window`` its
    next green starts when the 10 queued vehicles will have discharged."""
    from types import SimpleNamespace

    from cosim.sim.v2x import RouteFrame
    from cosim.sim.v2x_info import InfoLayer
    from cosim.settings.v2x import SpatConfig, V2XConfig

    files = _net(tmp_path, 0.5, 1.0)
    late = '<vehicle id="w" type="h" route="r" depart="40" departSpeed="max"/></routes>'
    files.routes.write_text(files.routes.read_text().replace("</routes>", late))
    sc = {mode: SimpleNamespace(spat=SpatConfig(queue=mode), v2x=V2XConfig(latency_s=1.0), seed=1,
                                sim=SimpleNamespace(step_s=STEP_S), mpc=SimpleNamespace(spat_risk=0.1))
          for mode in ("message", "window")}
    with SumoPlant(files, STEP_S, tmp_path, write_outputs=False) as plant:
        plant.step()
        info = {m: InfoLayer(plant, s) for m, s in sc.items()}
        lanes = link_lanes(plant.tls_lane_links("J"))
        measured, seen = {}, None
        while plant.time_s < 50.0 - 1e-9:
            plant.step()
            t = plant.time_s
            measured[round(t, 1)] = read_queues(plant, lanes, STEP_S)[0][0]
            for layer in info.values():
                layer.new_step(t)
            if "w" in plant.vehicle_ids() and t >= 45.0 - 1e-9 and seen is None:
                odo, next_tls = plant.route_read("w")[:2]
                seen = {m: layer.lights("w", RouteFrame(0.0), odo, next_tls, None)[0] for m, layer in info.items()}
                dist, held = next_tls[0][2], measured[round(t - 1.0, 1)]
    msg, win = seen["message"], seen["window"]
    assert held.vehicles >= 3 and (msg.queue_vehicles, msg.queue_back_m) == (held.vehicles, held.back_m)
    assert msg.age_s == pytest.approx(1.0) and dist > held.back_m
    assert msg.green_windows[0].start_s == pytest.approx(RED_S)                 # message: windows untouched
    m = DischargeModel(1.0, 2.6, 0.5, 7.5, 13.89, STEP_S, 4.5, 2.5)
    assert win.green_windows[0].start_s == pytest.approx(m.clear_s(held.vehicles, RED_S), abs=0.05)
    assert win.green_windows[0].start_s > RED_S + (held.vehicles - 1) * 1.0 and win.green_windows[0].end_s == msg.green_windows[0].end_s
