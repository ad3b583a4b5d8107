"""An IntersectionZoo city folder: find it, validate it, and read what its demand generator reads.

Layout (an IntersectionZoo checkout, mit-wu-lab/IntersectionZoo): ``<root>/dataset/<city>/<id>/net.net.xml``
and ``inflows.txt``; ``<root>/resources/vehicle_mix.csv`` and ``resources/idm_params/{car,bus,tru}.csv``.
:func:`find_data_root` looks for ``<root>`` in ``$COSIM_ZOO_DIR``, then ``<repo>/../shared/intersectionzoo``.

The net's naming scheme (IntersectionZoo's, ``code/sumo/utils.py``): the light is junction ``TL``; every
leg is a one-letter junction ``X`` (``A``, ``B``, ...) with ghost origins ``XA``, ``XB``, ``XC`` feeding
``X`` by edges ``XA2X``, ...; the approach is edge ``X2TL`` (split into ``X2TL`` + ``X2TL_intern`` where
a left-only bay starts), the exit ``TL2X``. A leg without ``X2TL`` is exit-only and no approach.

``inflows.txt`` holds one AADT [veh/day per lane] per *leg* (one-letter junction, exit-only legs
included), in letter order. Its generator pairs those lines with the *approaches* only (``zip``), so on
an intersection with an exit-only leg the later approaches take the line of the leg before them
(42 of Salt Lake City's 282 intersections). :func:`approach_aadt` reproduces that pairing (the code is
the benchmark); ``aligned=True`` pairs each approach with its own leg's line instead.

Lane counts follow ``get_lane_counts``: the number of child elements of the ``<edge>`` (its lanes),
plus one for a split approach (the left-only lane of ``X2TL_intern``), which gets no departures.

Bad input raises :class:`cosim.settings.config.ScenarioError` naming the path and what is wrong.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

from cosim.settings.config import ScenarioError

NET = "net.net.xml"
INFLOWS = "inflows.txt"
VEHICLE_MIX = "vehicle_mix.csv"
IDM_DIR = "idm_params"
IDM_TABLES = ("car", "bus", "tru")
ENV_ROOT = "COSIM_ZOO_DIR"
REPO_ROOT = Path(__file__).resolve().parents[2]
SHARED_ROOT = REPO_ROOT.parent / "shared" / "intersectionzoo"


@dataclass(frozen=True)
class ZooNet:
    """What the generator reads from one intersection's ``net.net.xml`` and ``inflows.txt``."""

    folder: Path
    legs: tuple[str, ...]                        # one-letter junctions, sorted (``get_directions``)
    approaches: tuple[str, ...]                  # legs with an ``X2TL`` edge, in leg order
    lanes_departing: dict[str, int]              # ``X2TL`` lanes (no left-only lane): the departure lanes
    lanes_total: dict[str, int]                  # plus the left-only lane of a split approach
    split: frozenset[str]                        # approaches whose ``X2TL`` continues as ``X2TL_intern``
    connections: dict[str, dict[int, tuple[str, ...]]]   # approach -> lane -> destination legs, one per link
    aadt: tuple[float, ...]                      # inflows.txt, one line per leg [veh/day per lane]

    def route_edges(self, approach: str, origin: str, destination: str) -> str:
        """The route of a vehicle from ghost origin ``approach + origin`` to leg ``destination``."""
        mid = f" {approach}2TL_intern" if approach in self.split else ""
        return f"{approach}{origin}2{approach} {approach}2TL{mid} TL2{destination}"


def find_data_root() -> Path | None:
    """The IntersectionZoo data root: ``$COSIM_ZOO_DIR``, else ``<repo>/../shared/intersectionzoo``;
    None when neither holds a ``dataset/`` folder."""
    env = os.environ.get(ENV_ROOT, "")
    for cand in ([Path(env)] if env else []) + [SHARED_ROOT]:
        if (cand / "dataset").is_dir():
            return cand
    return None


def missing_data_reason() -> str:
    """One line saying where the data root was looked for (for skips and CLI errors)."""
    env = os.environ.get(ENV_ROOT, "")
    where = f"${ENV_ROOT} = '{env}'" if env else f"${ENV_ROOT} (unset)"
    return (f"no IntersectionZoo data found: looked in {where} and '{SHARED_ROOT}' for a dataset/ folder "
            f"(an IntersectionZoo checkout: dataset/<city>/<id>/net.net.xml, resources/vehicle_mix.csv)")


def _is_intersection(p: Path) -> bool:
    return p.is_dir() and (p / NET).is_file()


def _id_key(name: str) -> tuple[int, int, str]:
    return (0, int(name), "") if name.isdigit() else (1, 0, name)


def check_city(city_dir: Path) -> Path:
    """``city_dir`` if it is an IntersectionZoo city folder (``<id>/net.net.xml`` inside), else raise."""
    city_dir = Path(city_dir)
    if not city_dir.is_dir():
        raise ScenarioError(f"{city_dir}: no such folder (expected an IntersectionZoo city folder, "
                            f"e.g. .../dataset/salt-lake-city)")
    if _is_intersection(city_dir):
        raise ScenarioError(f"{city_dir}: this is one intersection of an IntersectionZoo city; pass its city "
                            f"folder ({city_dir.parent}) and --intersections {city_dir.name}")
    if not any(_is_intersection(p) for p in city_dir.iterdir()):
        raise ScenarioError(f"{city_dir}: not an IntersectionZoo city folder: no <id>/{NET} inside "
                            f"(expected .../dataset/<city>/<id>/{{{NET},{INFLOWS}}})")
    return city_dir


def intersections(city_dir: Path) -> list[str]:
    """The intersection ids of a city folder (folders holding a net), sorted numerically."""
    city_dir = check_city(city_dir)
    return sorted((p.name for p in city_dir.iterdir() if _is_intersection(p)), key=_id_key)


def intersection_dir(city_dir: Path, intersection_id: str) -> Path:
    folder = check_city(city_dir) / str(intersection_id)
    if not _is_intersection(folder):
        ids = intersections(city_dir)
        shown = ", ".join(ids[:8]) + (", ..." if len(ids) > 8 else "")
        raise ScenarioError(f"{folder}: no intersection '{intersection_id}' in {city_dir} (no {NET}); "
                            f"ids there: {shown}")
    return folder


def read_aadt(path: Path) -> tuple[float, ...]:
    """``inflows.txt``: one AADT per line [veh/day per lane], each > 0."""
    if not path.is_file():
        raise ScenarioError(f"{path}: no such file (every IntersectionZoo intersection has {INFLOWS}: one "
                            f"AADT per leg and line)")
    out = []
    for k, line in enumerate(path.read_text().splitlines(), start=1):
        try:
            value = float(line)
        except ValueError:
            raise ScenarioError(f"{path}: line {k} = {line.strip()!r}: expected one AADT per line, a number "
                                f"> 0 [veh/day per lane]") from None
        if not value > 0:
            raise ScenarioError(f"{path}: line {k} = {line.strip()}: allowed AADT > 0 [veh/day per lane]")
        out.append(value)
    return tuple(out)


def read_net(folder: Path) -> ZooNet:
    """Read one intersection folder (``net.net.xml`` + ``inflows.txt``) as the generator does."""
    net_path = folder / NET
    try:
        root = ET.parse(net_path).getroot()
    except ET.ParseError as exc:
        raise ScenarioError(f"{net_path}: not valid XML: {exc}") from None
    legs = tuple(sorted(j.attrib["id"] for j in root.iter("junction")
                        if j.get("type") != "internal" and len(j.get("id", "")) == 1))
    edges = {e.attrib["id"]: e for e in root.iter("edge") if "id" in e.attrib}
    if "TL" not in {j.get("id") for j in root.iter("junction")}:
        raise ScenarioError(f"{net_path}: no junction 'TL': not an IntersectionZoo net (its light is junction TL)")
    counts = {eid: len(e) for eid, e in edges.items()}
    split = frozenset(a for a in legs if f"{a}2TL" in counts and f"{a}2TL_intern" in counts)
    lanes_total = {a: counts[f"{a}2TL"] + (1 if a in split else 0) for a in legs if f"{a}2TL" in counts}
    approaches = tuple(a for a in legs if lanes_total.get(a, 0) != 0)
    if not approaches:
        raise ScenarioError(f"{net_path}: no approach edge X2TL for any leg {', '.join(legs) or '(none)'}")
    to_node = {eid: e.get("to", "") for eid, e in edges.items()}
    links: dict[tuple[str, int], list[str]] = {}
    for c in root.iter("connection"):
        src = c.get("from", "")
        if src.startswith(":"):
            continue
        links.setdefault((src, int(c.get("fromLane", "-1"))), []).append(to_node.get(c.get("to", ""), ""))
    connections = {}
    for a in approaches:
        edge = f"{a}2TL_intern" if a in split else f"{a}2TL"
        connections[a] = {lane: tuple(links.get((edge, lane), ())) for lane in range(lanes_total[a])}
    aadt = read_aadt(folder / INFLOWS)
    if len(aadt) != len(legs):
        raise ScenarioError(f"{folder / INFLOWS}: {len(aadt)} lines but the net has {len(legs)} legs "
                            f"({', '.join(legs)}; {len(approaches)} of them approaches): allowed exactly one "
                            f"AADT line per leg")
    return ZooNet(folder, legs, approaches, {a: counts[f"{a}2TL"] for a in approaches},
                  {a: lanes_total[a] for a in approaches}, split, connections, aadt)


def approach_aadt(net: ZooNet, aligned: bool = False) -> dict[str, float]:
    """AADT of each approach [veh/day per lane]: the generator's ``zip(approaches, inflows)`` (see the
    module doc), or each approach's own leg line with ``aligned``."""
    if aligned:
        return {a: net.aadt[net.legs.index(a)] for a in net.approaches}
    return dict(zip(net.approaches, net.aadt))


def approaches(city_dir: Path, intersection_id: str) -> list[str]:
    """Approach names (leg letters) of one intersection in index order (``a0`` = the first)."""
    return list(read_net(intersection_dir(city_dir, intersection_id)).approaches)


def resources_dir_of(city_dir: Path, resources_dir: Path | None = None) -> Path:
    """``resources_dir``, else ``<city>/../../resources``; checked for the files the generator reads."""
    res = Path(resources_dir) if resources_dir is not None else Path(city_dir).resolve().parent.parent / "resources"
    need = [res / VEHICLE_MIX] + [res / IDM_DIR / f"{t}.csv" for t in IDM_TABLES]
    for p in need:
        if not p.is_file():
            raise ScenarioError(f"{p}: no such file (IntersectionZoo's resources/: {VEHICLE_MIX} and "
                                f"{IDM_DIR}/{{car,bus,tru}}.csv; give the folder with --resources DIR)")
    return res
