"""The synthetic IntersectionZoo-style city of ``tests/fixtures/zoo``, built with real netconvert.

``tests/fixtures/zoo/dataset/synthetic-city/<id>/`` holds hand-written plain XML in IntersectionZoo's
naming (light ``TL``; legs ``A``..``D`` 200 m out; ghost origins ``XA`` (right), ``XB`` (straight behind),
``XC`` (left) 200 m beyond; approach ``X2TL``, split as ``X2TL`` + ``X2TL_intern`` for a left-only bay;
exit ``TL2X``) and its ``inflows.txt`` (one AADT per leg). :func:`build_city` copies the fixture tree
(with ``resources/``) into a temporary root and builds each ``net.net.xml`` there, so no built net is
committed. :func:`write_plain` is how the plain XML was written (kept to document and change it).
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

FIXTURES = Path(__file__).resolve().parent / "fixtures" / "zoo"
CITY = "synthetic-city"
NETCONVERT_OPTIONS = ("--no-turnarounds", "true", "--offset.disable-normalization", "true",
                      "--tls.default-type", "static")
LEG_M = 200.0                     # TL -> leg junction, and leg junction -> ghost origin [m]
BAY_M = 40.0                      # length of X2TL_intern, the left-only bay [m]
DIRS = {"A": (0, 1), "B": (1, 0), "C": (0, -1), "D": (-1, 0)}


def build_city(root: Path) -> Path:
    """Copy the fixture dataset and resources to ``root`` and build every net; return the city folder."""
    shutil.copytree(FIXTURES / "dataset", root / "dataset")
    shutil.copytree(FIXTURES / "resources", root / "resources")
    city = root / "dataset" / CITY
    for folder in sorted(p for p in city.iterdir() if p.is_dir()):
        build_net(folder)
    return city


def build_net(folder: Path) -> Path:
    """netconvert on ``folder``'s plain.{nod,edg,con}.xml into ``folder/net.net.xml``."""
    from sumo_net.build import sumo_binary

    out = folder / "net.net.xml"
    subprocess.run([sumo_binary("netconvert"), "-n", str(folder / "plain.nod.xml"), "-e",
                    str(folder / "plain.edg.xml"), "-x", str(folder / "plain.con.xml"), *NETCONVERT_OPTIONS,
                    "-o", str(out)], check=True, capture_output=True, text=True)
    return out


def write_plain(folder: Path, legs: dict[str, int], links: list[tuple[str, int, str, int]],
                splits: set[str]) -> None:
    """Plain XML of one intersection: ``legs`` letter -> approach lanes (0 = exit-only); ``links``
    (from edge, from lane, destination leg, to lane) at TL; ``splits`` the approaches with a bay."""
    folder.mkdir(parents=True, exist_ok=True)
    nodes = ['<node id="TL" x="0" y="0" type="traffic_light"/>']
    edges = []
    for x, lanes in legs.items():
        ux, uy = DIRS[x]
        px, py = LEG_M * ux, LEG_M * uy
        rx, ry = -uy, ux                       # the right-hand side of a vehicle heading to TL
        nodes.append(f'<node id="{x}" x="{px}" y="{py}" type="priority"/>')
        ghosts = {"A": (px + LEG_M * rx, py + LEG_M * ry), "B": (px + LEG_M * ux, py + LEG_M * uy),
                  "C": (px - LEG_M * rx, py - LEG_M * ry)}
        n = max(lanes, 1)
        for g, (gx, gy) in ghosts.items():
            nodes.append(f'<node id="{x}{g}" x="{gx}" y="{gy}" type="priority"/>')
            edges.append(f'<edge id="{x}2{x}{g}" from="{x}" to="{x}{g}" numLanes="{n}" speed="13.89"/>')
            if lanes:
                edges.append(f'<edge id="{x}{g}2{x}" from="{x}{g}" to="{x}" numLanes="{n}" speed="13.89"/>')
        edges.append(f'<edge id="TL2{x}" from="TL" to="{x}" numLanes="{n}" speed="13.89"/>')
        if lanes and x in splits:
            nodes.append(f'<node id="{x}_intern" x="{BAY_M * ux:g}" y="{BAY_M * uy:g}" type="priority"/>')
            edges.append(f'<edge id="{x}2TL" from="{x}" to="{x}_intern" numLanes="{lanes}" speed="13.89"/>')
            edges.append(f'<edge id="{x}2TL_intern" from="{x}_intern" to="TL" numLanes="{lanes + 1}" speed="13.89"/>')
        elif lanes:
            edges.append(f'<edge id="{x}2TL" from="{x}" to="TL" numLanes="{lanes}" speed="13.89"/>')
    con = [f'<connection from="{f}" to="TL2{t}" fromLane="{fl}" toLane="{tl}"/>' for f, fl, t, tl in links]
    for x in sorted(splits):
        con += [f'<connection from="{x}2TL" to="{x}2TL_intern" fromLane="{k}" toLane="{k}"/>'
                for k in range(legs[x])]
        con.append(f'<connection from="{x}2TL" to="{x}2TL_intern" fromLane="{legs[x] - 1}" toLane="{legs[x]}"/>')
    for name, tag, body in (("nod", "nodes", nodes), ("edg", "edges", edges), ("con", "connections", con)):
        (folder / f"plain.{name}.xml").write_text(f"<{tag}>\n  " + "\n  ".join(body) + f"\n</{tag}>\n")


# The three intersections of the fixture (how their plain XML was written):
# 1: four legs; A 2 lanes (right+straight, straight), B 1 lane (right, straight), C 2 lanes + a
#    left-only bay (split), D 1 lane with a U-turn (four destinations).
# 2: three legs; B exit-only (inflows.txt keeps its line, as IntersectionZoo's do).
# 3: four legs, one lane each, right / straight / left from every approach.
INTERSECTIONS = {
    "1": ({"A": 2, "B": 1, "C": 2, "D": 1},
          [("A2TL", 0, "D", 0), ("A2TL", 0, "C", 0), ("A2TL", 1, "C", 1), ("B2TL", 0, "A", 0), ("B2TL", 0, "D", 0),
           ("C2TL_intern", 0, "B", 0), ("C2TL_intern", 0, "A", 0), ("C2TL_intern", 1, "A", 1),
           ("C2TL_intern", 2, "D", 0), ("D2TL", 0, "C", 0), ("D2TL", 0, "B", 0), ("D2TL", 0, "A", 1),
           ("D2TL", 0, "D", 0)], {"C"}),
    "2": ({"A": 1, "B": 0, "C": 2}, [("A2TL", 0, "C", 0), ("A2TL", 0, "B", 0), ("C2TL", 0, "B", 0),
                                      ("C2TL", 1, "A", 0)], set()),
    "3": ({"A": 1, "B": 1, "C": 1, "D": 1},
          [(f"{x}2TL", 0, "ABCD"[("ABCD".index(x) + k) % 4], 0) for x in "ABCD" for k in (3, 2, 1)], set()),
}
