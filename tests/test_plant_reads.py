"""The plant's reading functions with their per-vehicle caches (issue 29 item 3) read what SUMO's getters
read, on a real run.

:class:`SumoPlant` keeps a vehicle's vType, its speedFactor, its next link's static part (the lanes'
lengths and limits) and, per label, its lane, and calls libsumo's own functions instead of its Python
wrappers. The reference below is the code before (every value read from ``libsumo.vehicle`` at every
call). The shipped arterial runs under SUMO's own driving for 200 s; at every label each vehicle's
``read``, ``route_read`` (with and without the lane's limit), ``next_link``, ``best_lanes`` and ``signals``
must equal the reference's, value by value and type by type (NaN equal to NaN), while vehicles enter,
change lanes, cross junctions and leave.
"""

from __future__ import annotations

import math

import libsumo as ls

from cosim.settings.config import load_scenario
from cosim.sim.observation import GreenWindow, LeaderView, LightSpat, Observation, SignalView, frozen_maker, \
    frozen_new
from cosim.sim.plant import LEADER_RANGE_M, SumoPlant
from cosim.sim.sumo_inputs import build_any
from tests.conftest import ROOT

ARTERIAL = ROOT / "scenarios" / "arterial.toml"


# ---- the code before (reference) --------------------------------------------------------------
def ref_read(ids):
    gp, gs, gf = ls.vehicle.getPosition, ls.vehicle.getSpeed, ls.vehicle.getFuelConsumption
    return [gp(v)[0] for v in ids], [gs(v) for v in ids], [gf(v) for v in ids]


def ref_route_read(plant, vid, speed_limit=True):
    v = ls.vehicle
    vt = v.getTypeID(vid)
    par = plant.vtype_params(vt)
    lead = v.getLeader(vid, LEADER_RANGE_M)
    if lead is not None:
        lead = (lead[0], lead[1] + par[1]) if lead[0] else None
    return (v.getDistance(vid), tuple(v.getNextTLS(vid)), lead,
            v.getAllowedSpeed(vid) if speed_limit and v.getLaneID(vid) else math.nan, par[0], vt)


def ref_next_link(vid):
    v = ls.vehicle
    lane = v.getLaneID(vid)
    if not lane:
        return "", math.nan, "", math.inf, True, math.inf, math.inf
    left_m = ls.lane.getLength(lane) - v.getLanePosition(vid)
    links = v.getNextLinks(vid)
    if not links and lane[:1] == ":":
        links = ls.lane.getLinks(lane)
        if len(links) > 1:
            route = set(v.getRoute(vid))
            links = [k for k in links if ls.lane.getEdgeID(k[0]) in route] or links
    if not links:
        return lane, left_m, "", math.inf, True, math.inf, math.inf
    to_lane, _prio, is_open, _foe, via, state = links[0][:6]
    vmax = ls.vehicletype.getMaxSpeed(v.getTypeID(vid))
    via_m = ls.lane.getLength(via) if via else math.inf
    factor = v.getSpeedFactor(vid)
    to_mps = min(ls.lane.getMaxSpeed(to_lane) * factor, vmax)
    return lane, left_m, state, min(ls.lane.getMaxSpeed(via) * factor, vmax) if via else to_mps, \
        bool(is_open), via_m, to_mps


def _same(a, b, where: str) -> None:
    assert type(a) is type(b), f"{where}: {type(a).__name__} != {type(b).__name__}"
    if isinstance(a, (tuple, list)):
        assert len(a) == len(b), f"{where}: length {len(a)} != {len(b)}"
        for k, (x, y) in enumerate(zip(a, b)):
            _same(x, y, f"{where}[{k}]")
    elif isinstance(a, float) and math.isnan(a):
        assert math.isnan(b), f"{where}: nan != {b}"
    else:
        assert a == b, f"{where}: {a!r} != {b!r}"


def test_cached_reads_equal_the_getters_on_a_real_run(tmp_path):
    sc = load_scenario(ARTERIAL, {"traffic.connected_share": 0.5})
    files, _init = build_any(sc, tmp_path / "sumo")
    links_seen, changed, arrived, reads = set(), 0, 0, 0
    with SumoPlant(files, sc.sim.step_s, tmp_path, (), write_outputs=False) as plant:
        last_link: dict[str, tuple] = {}
        for step in range(400):                       # 200 s at 0.5 s
            plant.step()
            arrived += len(plant.arrived_ids())
            ids = plant.vehicle_ids()
            t = plant.time_s
            _same(plant.read(ids), ref_read(ids), f"t={t} read")
            for k, vid in enumerate(ids):
                limit = (k + step) % 2 == 0          # both branches, each vehicle on alternate labels
                _same(plant.route_read(vid, limit), ref_route_read(plant, vid, limit), f"t={t} {vid} route_read")
                # next_link and best_lanes with and without the lane read by route_read at this label
                got = plant.next_link(vid)
                _same(got, ref_next_link(vid), f"t={t} {vid} next_link")
                _same(plant.best_lanes(vid), (ls.vehicle.getLaneID(vid), ls.vehicle.getBestLanes(vid)),
                      f"t={t} {vid} best_lanes")
                _same(plant.signals(vid), ls.vehicle.getSignals(vid), f"t={t} {vid} signals")
                key = (got[0], got[3], got[6])
                if vid in last_link and last_link[vid] != key:
                    changed += 1
                last_link[vid] = key
                links_seen.add(got[0])
                reads += 1
    assert reads > 10_000 and arrived > 20            # vehicles came and left while the caches held them
    assert changed > 300 and len(links_seen) > 30    # and their next links changed under the cache


def test_frozen_maker_is_frozen_new_and_the_dataclass_init():
    w = (GreenWindow(10.0, 25.0), GreenWindow(70.0, 85.0))
    sig = SignalView("J1", 120.0, 30.5, "r", 4.5, w)
    light = LightSpat("J1", 120.0, w, "r", 14.5, 14.5, 14.5, 1.0, 0.0, True, 0, 0.0)
    lead = LeaderView("v1", 7.5, 10.0, -0.5, True, 3.0, (1.0, 2.0), (9.0, 9.5), 0.5, 4.5, ((120.0, 0, 15.0),))
    ob = Observation(3.0, 0.5, "v2", 1, 80.0, 10.0, 0.0, 5.0, 13.9, 0.0, 2.6, 4.5, 500.0, sig, lead, (light,),
                     2.5, math.nan)
    for obj in (sig, light, lead, ob):
        values = [getattr(obj, f) for f in obj.__dataclass_fields__]
        made = frozen_maker(type(obj))(*values)
        assert frozen_maker(type(obj)) is frozen_maker(type(obj))
        assert made == obj == frozen_new(type(obj), *values)
        assert hash(made) == hash(obj) and repr(made) == repr(obj) and vars(made) == vars(obj)
        assert list(vars(made)) == list(obj.__dataclass_fields__)       # the fields in order
