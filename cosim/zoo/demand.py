"""IntersectionZoo's demand rule, ported (our code): the same vehicles for the same seed and penetration.

The rule of ``code/sumo/generate_files.py`` (``_create_routes_from_pathtask``, ``gen_routes``,
``get_turns``) and ``code/sumo/vehicle_mix.py``, IntersectionZoo commit 912d102:

- every approach ``X`` has ``q = min(AADT x 0.084, 900)`` [veh/h per lane] (the peak-hour factor of
  ``task_context.py``), with the AADT paired as :func:`cosim.zoo.dataset.approach_aadt` says;
- one route per approach, ghost origin (``XA``: 10 %, ``XB``: 90 %) and destination leg (split of
  :func:`get_turns`), and one Poisson process per route and departure lane at ``q x split x origin``
  [veh/h]; departure lanes are the ``X2TL`` lanes (a left-only bay lane gets none), ``departLane`` is
  that index on the ghost edge, ``departSpeed`` 5 m/s;
- a process starts at one exponential gap and always yields its first vehicle (even past the end,
  1000 s); each vehicle then draws, in this order: its vehicle-mix type (Python ``random.choices`` on
  ``vehicle_mix.csv``), the gap to the next one (``numpy`` exponential), connected or not (Python
  ``random.choices``, share = penetration), and a human its own vType with one calibrated IDM row
  (``pandas.DataFrame.sample(1)``, i.e. numpy ``permutation(rows)[0]``; the rows' text as its pandas
  prints them, :mod:`cosim.zoo.resources`);
- vehicles are sorted by departure; the first one is moved to 35 s (50 warm-up steps x 0.5 s + 10 s)
  and renamed ``rl_...`` while it keeps its human vType (the vType decides who is connected in cosim).

Both generators are seeded with the one seed: numpy's legacy ``RandomState`` and Python's ``random``.
One deliberate difference: ``get_turns`` sorts destinations from a Python ``set`` by a key taken
modulo the number of *approaches*; where an exit-only leg makes two destinations tie (43 of Salt Lake
City's 1,048 approaches) IntersectionZoo's order, hence its turn split and its draws, depends on
``PYTHONHASHSEED`` (random per process). Here the tie is broken by the key modulo the number of legs,
the right-to-left order the key means (so a U-turn stays leftmost).
"""

from __future__ import annotations

import random
from dataclasses import dataclass
from pathlib import Path
from string import ascii_uppercase

import numpy as np

from cosim.settings.config import ScenarioError
from cosim.zoo.dataset import ZooNet, approach_aadt
from cosim.zoo.resources import MIX_CLASS, Resources

SECONDS_PER_HOUR = 3600.0
AADT_PEAK_FACTOR = 0.084          # PEAK_HOUR_CONVERSION_RATE [veh/h per veh/day]
LANE_CAP_VPH = 900.0              # inflow cap per lane [veh/h]
ORIGIN_SHARE = (("A", 0.1), ("B", 0.9))
TURN_RIGHT, TURN_LEFT = 0.1, 0.1
DEPART_SPEED = "5"                # [m/s], as written
DURATION_S = 1000.0               # simulation_duration [s]
WARMUP_STEPS = 50
STEP_S = 0.5
FIRST_DEPART_S = WARMUP_STEPS * STEP_S + 10   # the first vehicle's departure [s] (35.0)
RL_VTYPE = "rl"
RL_ATTRS = (("id", "rl"), ("color", "1,0,0"), ("speedFactor", "1"), ("accel", "2.6"), ("decel", "4.5"),
            ("tau", "1.0"), ("minGap", "2.0"), ("length", "5"), ("carFollowModel", "IDM"))


@dataclass(frozen=True)
class RouteFlow:
    """One route's Poisson process on each of ``lanes`` at ``rate_vph`` [veh/h per lane]."""

    route_id: str              # ``<approach><origin>_<destination>``
    edges: str
    lanes: tuple[int, ...]
    rate_vph: float


@dataclass(frozen=True)
class Vehicle:
    vehicle_id: str
    vtype: str
    route_id: str
    edges: str
    depart: str                # the generator's text: ``str(float)`` [s]
    depart_lane: int
    mix_type: str              # e.g. ``21.gas.0`` (MOVES source type, fuel, age)


@dataclass(frozen=True)
class Demand:
    vtypes: tuple[tuple[tuple[str, str], ...], ...]    # attribute lists, the ``rl`` vType first
    vehicles: tuple[Vehicle, ...]                      # departure order
    flows: tuple[RouteFlow, ...]


def get_turns(connections: dict[int, tuple[str, ...]], num_edges: int, incoming: str,
              right_ratio: float = TURN_RIGHT, left_ratio: float = TURN_LEFT,
              num_legs: int | None = None) -> dict[str, float]:
    """Destination leg -> share of an approach's vehicles, ordered right to left (``get_turns``).

    One destination: 1; three: right / straight / left = 0.1 / 0.8 / 0.1; two: 0.9 / 0.1 with the
    minority on the left, unless the leftmost has more links (then right 0.1); four or more: in
    proportion to the links (``connections``: lane -> one destination per link, U-turns included).
    The order is ``(letter - incoming) mod num_edges``, descending, with ``num_edges`` the number of
    approaches; where that ties (an exit-only leg makes the modulus too small), the tie is broken by
    the same difference mod ``num_legs`` (the true right-to-left order; see the module doc)."""
    links = [d for dests in connections.values() for d in dests]
    legs = num_legs or num_edges

    def key(x: str) -> tuple[int, int]:
        diff = ascii_uppercase.index(x) - ascii_uppercase.index(incoming)
        return diff % num_edges, diff % legs

    dests = sorted(set(links), key=key, reverse=True)
    if not dests:
        raise ValueError(f"approach {incoming} has no connection into the intersection")
    if len(dests) == 1:
        return {dests[0]: 1}
    if len(dests) == 3:
        return {dests[0]: right_ratio, dests[1]: 1 - left_ratio - right_ratio, dests[2]: left_ratio}
    counts = {d: links.count(d) for d in dests}
    if len(dests) == 2:
        straight = max(counts, key=lambda k: counts[k])
        other = min(counts, key=lambda k: counts[k])
        if counts[straight] == counts[other] or dests.index(straight) == 0:
            return {dests[0]: 1 - left_ratio, dests[1]: left_ratio}
        return {dests[0]: right_ratio, dests[1]: 1 - right_ratio}
    total = sum(counts.values())
    return {d: counts[d] / total for d in dests}


def lane_rate_vph(aadt: float) -> float:
    """Inflow of one lane from its AADT: min(AADT x 0.084, 900) [veh/h]."""
    return min(aadt * AADT_PEAK_FACTOR, LANE_CAP_VPH)


def route_flows(net: ZooNet, approach: str | None, aligned: bool = False) -> tuple[RouteFlow, ...]:
    """The routes of one approach (``single_approach = X``) or of all (None), in the generator's order."""
    if approach is not None and approach not in net.approaches:
        raise ScenarioError(f"{net.folder}: approach {approach!r}: allowed {', '.join(net.approaches)}")
    out = []
    for a, aadt in approach_aadt(net, aligned).items():
        if approach is not None and a != approach:
            continue
        q = lane_rate_vph(aadt)
        try:
            turns = get_turns(net.connections[a], len(net.approaches), a, num_legs=len(net.legs))
        except ValueError as exc:
            raise ScenarioError(f"{net.folder}: {exc}") from None
        for dest, turn in turns.items():
            for origin, share in ORIGIN_SHARE:
                out.append(RouteFlow(f"{a}{origin}_{dest}", net.route_edges(a, origin, dest),
                                     tuple(range(net.lanes_departing[a])), q * turn * share))
    return tuple(out)


def _human_vtype(res: Resources, mix_type: str, vtype_id: str, rng: np.random.RandomState) -> tuple:
    length, shape, table = MIX_CLASS[mix_type[:2]]
    rows = res.idm_rows[table]
    row = rows[int(rng.permutation(len(rows))[0])]     # DataFrame.sample(1) on the global RandomState
    return (("id", vtype_id), ("color", "1,1,0"), ("speedFactor", "1"), ("carFollowModel", "IDM"),
            ("length", length), ("guiShape", shape), ("lcStrategic", "1.0"), ("lcLookaheadLeft", "2.0"), *row)


def generate(flows: tuple[RouteFlow, ...], res: Resources, seed: int, penetration: float,
             duration_s: float = DURATION_S) -> Demand:
    """Every vehicle of ``flows`` for ``seed`` and ``penetration`` (share connected, 0..1), as the
    generator draws them (module doc)."""
    rng = np.random.RandomState(seed)
    py = random.Random(seed)
    vtypes = [RL_ATTRS]
    trips: list[tuple[float, Vehicle]] = []
    drivers, driver_w = ["rl", "human"], [penetration, 1 - penetration]
    for flow in flows:
        for lane in flow.lanes:
            t = rng.exponential(1 / flow.rate_vph) * SECONDS_PER_HOUR
            i = 0
            while t < duration_s or i < 1:
                mix_type = py.choices(res.mix_names, res.mix_weights, k=1)[0]
                gap_s = rng.exponential(1 / flow.rate_vph) * SECONDS_PER_HOUR
                driver = py.choices(drivers, driver_w, k=1)[0]
                trip_id = f"{driver}_{mix_type}_{flow.route_id}_{lane}_{i}"
                if driver == "human":
                    vtype = f"vType_{trip_id}"
                    vtypes.append(_human_vtype(res, mix_type, vtype, rng))
                else:
                    vtype = RL_VTYPE
                trips.append((t, Vehicle(trip_id, vtype, trip_id, flow.edges, str(t), lane, mix_type)))
                t += gap_s
                i += 1
    trips.sort(key=lambda tv: tv[0])
    if trips:
        t0, v0 = trips[0]
        first = Vehicle(v0.vehicle_id.replace("human", "rl"), v0.vtype, v0.route_id, v0.edges,
                        str(FIRST_DEPART_S), v0.depart_lane, v0.mix_type)
        trips[0] = (FIRST_DEPART_S, first)
        trips.sort(key=lambda tv: tv[0])
    return Demand(tuple(vtypes), tuple(v for _, v in trips), flows)


def write_routes(demand: Demand, path: Path) -> None:
    """The route file (vTypes, then vehicles with their own route), as the generator writes it."""
    import xml.etree.ElementTree as ET

    root = ET.Element("routes")
    for attrs in demand.vtypes:
        ET.SubElement(root, "vType", attrib=dict(attrs))
    for v in demand.vehicles:
        veh = ET.SubElement(root, "vehicle", attrib={"id": v.vehicle_id, "type": v.vtype, "depart": v.depart,
                                                      "departLane": str(v.depart_lane),
                                                      "departSpeed": DEPART_SPEED})
        ET.SubElement(veh, "route", attrib={"id": v.route_id, "edges": v.edges})
    ET.indent(root)
    ET.ElementTree(root).write(path, encoding="utf-8", xml_declaration=True)
