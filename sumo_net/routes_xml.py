"""Read a user's SUMO route and network files: the vehicles they define and the lights of the net.

Used by :mod:`sumo_net.external` to list, before SUMO starts, the vehicles a scenario will insert, so
that :func:`cosim.sim.equipment.choose_connected` can pick the connected ones by id and vType.

- ``<vehicle>`` and ``<trip>``: one vehicle each, its ``id``, ``type`` (a vType or vTypeDistribution
  id, ``DEFAULT_VEHTYPE`` when absent) and ``depart`` [s].
- ``<flow>``: SUMO names its vehicles ``flowid.0``, ``flowid.1``, ... in depart order. Their number and
  departures are determinable for ``number`` with ``begin``/``end`` (evenly spaced), ``period`` and
  ``vehsPerHour``; a flow with ``probability`` or a random period (``exp(...)``) draws them during
  the run, so its vehicles cannot be listed and are reported instead (never connected).
- Routes: a vehicle's edges from its inline ``<route>``, or a ``route=`` reference to a ``<route>``;
  trips (``from``/``to``), route distributions and references not found stay unknown (``None``).

Times accept SUMO's formats: seconds, or ``[[D:]H:]M:S``. Gzipped files (``.gz``) are read as they are.
"""

from __future__ import annotations

import gzip
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

DEFAULT_VTYPE = "DEFAULT_VEHTYPE"
FLOW_DEFAULT_END_S = 86400.0           # SUMO's flow end when none is given (24 h) [s]


class ExternalVehicle(NamedTuple):
    """One vehicle a user's route files define: ``(vehicle_id, vtype, depart_s)``."""

    vehicle_id: str
    vtype: str
    depart_s: float


@dataclass
class RouteFileContent:
    """Everything read from the route (and additional) files of one scenario."""

    vehicles: list[ExternalVehicle] = field(default_factory=list)
    routes: dict[str, tuple[str, ...]] = field(default_factory=dict)       # route id -> edges
    vehicle_route: dict[str, tuple[str, ...] | str | None] = field(default_factory=dict)
    random_flows: list[str] = field(default_factory=list)                  # flow ids not determinable

    def edges_of(self, vehicle_id: str) -> tuple[str, ...] | None:
        """The vehicle's route edges, or None when they are only known to SUMO (trips, distributions)."""
        r = self.vehicle_route.get(vehicle_id)
        if isinstance(r, str):
            return self.routes.get(r)
        return r


@dataclass(frozen=True)
class NetSummary:
    """What the external builder needs from a ``.net.xml``."""

    edge_count: int                    # normal (non-internal) edges
    tls_ids: tuple[str, ...]           # traffic lights
    tls_edges: frozenset[str]          # edges whose connections a traffic light controls


def open_xml(path: Path):
    return gzip.open(path, "rb") if path.name.endswith(".gz") else open(path, "rb")


def parse_time_s(text: str) -> float:
    """SUMO time value: seconds, or ``[[D:]H:]M:S`` [s]; raises ValueError otherwise."""
    text = text.strip()
    if ":" not in text:
        return float(text)
    parts = [float(p) for p in text.split(":")]
    scale = (1.0, 60.0, 3600.0, 86400.0)
    return sum(v * scale[i] for i, v in enumerate(reversed(parts)))


def _depart_s(text: str | None, begin_s: float) -> float:
    if text is None:
        return begin_s
    try:
        return parse_time_s(text)
    except ValueError:          # "triggered", "containerTriggered", "begin", "now", "split"
        return begin_s


def flow_departures_s(attrs: dict[str, str]) -> list[float] | None:
    """Departure times of a ``<flow>``'s vehicles in order, or None when SUMO draws them at random [s]."""
    if "probability" in attrs:
        return None
    begin = parse_time_s(attrs.get("begin", "0"))
    end = parse_time_s(attrs["end"]) if "end" in attrs else None
    number = int(attrs["number"]) if "number" in attrs else None
    if "period" in attrs:
        period_text = attrs["period"].strip()
        if period_text.startswith("exp("):
            return None
        period = parse_time_s(period_text)
    elif "vehsPerHour" in attrs:
        vph = float(attrs["vehsPerHour"])
        period = 3600.0 / vph if vph > 0 else math.inf
    elif number is not None:
        span = (end if end is not None else FLOW_DEFAULT_END_S) - begin
        period = span / number if number > 0 else math.inf
    else:
        return []
    stop = end if end is not None else (math.inf if number is not None else FLOW_DEFAULT_END_S)
    out: list[float] = []
    t, i = begin, 0
    while (number is None or i < number) and t < stop - 1e-9 and math.isfinite(t):
        out.append(t)
        i += 1
        t = begin + i * period
    return out


def read_route_files(paths: list[Path], begin_s: float, end_s: float, into: RouteFileContent | None = None
                     ) -> RouteFileContent:
    """Vehicles departing in [begin_s, end_s) and routes of ``paths`` (raises ET.ParseError, OSError)."""
    out = into or RouteFileContent()
    for path in paths:
        with open_xml(path) as fh:
            depth = 0
            for event, elem in ET.iterparse(fh, events=("start", "end")):
                if event == "start":
                    depth += 1
                    continue
                depth -= 1
                if depth != 1:
                    continue
                _element(elem, out, begin_s, end_s)
                elem.clear()
    out.vehicles.sort(key=lambda v: v.depart_s)
    return out


def _inline_edges(elem: ET.Element) -> tuple[str, ...] | None:
    child = elem.find("route")
    if child is not None and "edges" in child.attrib:
        return tuple(child.attrib["edges"].split())
    return None


def _element(elem: ET.Element, out: RouteFileContent, begin_s: float, end_s: float) -> None:
    tag, a = elem.tag, elem.attrib
    if tag == "route" and "id" in a and "edges" in a:
        out.routes[a["id"]] = tuple(a["edges"].split())
    elif tag in ("vehicle", "trip"):
        dep = _depart_s(a.get("depart"), begin_s)
        if begin_s - 1e-9 <= dep < end_s:
            vid = a["id"]
            out.vehicles.append(ExternalVehicle(vid, a.get("type", DEFAULT_VTYPE), dep))
            out.vehicle_route[vid] = (_inline_edges(elem) or a.get("route")) if tag == "vehicle" else None
    elif tag == "flow":
        deps = flow_departures_s(dict(a))
        if deps is None:
            out.random_flows.append(a["id"])
            return
        route: tuple[str, ...] | str | None = _inline_edges(elem) or a.get("route")
        if "from" in a or "to" in a:
            route = None
        for i, dep in enumerate(deps):
            if begin_s - 1e-9 <= dep < end_s:
                vid = f"{a['id']}.{i}"
                out.vehicles.append(ExternalVehicle(vid, a.get("type", DEFAULT_VTYPE), dep))
                out.vehicle_route[vid] = route


def read_net(path: Path) -> NetSummary:
    """Edges, traffic lights and light-controlled edges of a ``.net.xml`` (raises ET.ParseError, OSError)."""
    edges, tls, tls_edges = 0, [], set()
    with open_xml(path) as fh:
        for _, elem in ET.iterparse(fh, events=("end",)):
            tag = elem.tag
            if tag == "edge":
                if elem.attrib.get("function", "normal") == "normal":
                    edges += 1
                elem.clear()
            elif tag == "tlLogic":
                if elem.attrib["id"] not in tls:
                    tls.append(elem.attrib["id"])
                elem.clear()
            elif tag == "connection":
                if "tl" in elem.attrib:
                    tls_edges.add(elem.attrib["from"])
                elem.clear()
    return NetSummary(edges, tuple(tls), frozenset(tls_edges))
