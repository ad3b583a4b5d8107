"""One IntersectionZoo intersection -> a normal external-network cosim scenario (``cosim run`` ready).

:func:`import_scenario` writes into ``out_dir``:

- ``net.net.xml``: a byte copy of the intersection's net (the user's dataset is only read);
- ``routes.rou.xml``: :mod:`cosim.zoo.demand` for one approach (index 0..n-1, IntersectionZoo's
  ``single_approach``: how its evaluation runs each approach) or all approaches (None);
- ``run.sumocfg``: the net and routes, 0..1000 s at 0.5 s, and the SUMO options of its ``start_sumo``
  (``time-to-teleport -1``, ``collision.action none``, ``collision.check-junctions true``);
- ``scenario.toml``: ``[network] sumocfg``, ``sim.step_s = 0.5``, ``sim.end_s = 1000``, and
  ``traffic.connected_vtypes = ["rl"]`` with ``connected_share = 1``: exactly the vehicles of vType
  ``rl`` are connected, cosim draws no second share over them (``connected_share = 0`` and no vType
  filter when the file holds no ``rl`` vehicle before 1000 s, so that such a run is all human);
- ``zoo.json``: what the benchmark's scoring needs and the TOML cannot hold (see :data:`META`):
  ``warmup_end_s`` = 25.5 s (its ``reset`` runs 1 + 50 warm-up steps of 0.5 s; vehicles present in
  any of those steps are not scored), the ids, approach, seed, penetration, AADT and vehicle counts.
  A vehicle's vehicle-mix type (MOVES source type, fuel, age) is the second ``_`` field of its id.

The folder is written next to ``out_dir`` and renamed into place (atomic); an existing ``out_dir`` is
replaced only when ``cosim zoo import`` wrote it (its ``zoo.json``), else it is refused
(:mod:`cosim.outdir`).
"""

from __future__ import annotations

import json
import os
import shutil
import xml.etree.ElementTree as ET
from pathlib import Path

from cosim.settings.config import ScenarioError
from cosim.outdir import check_output_folder, make_dirs
from cosim.zoo import dataset as ds
from cosim.zoo.demand import DURATION_S, RL_VTYPE, STEP_S, WARMUP_STEPS, Demand, generate, route_flows, write_routes
from cosim.zoo.resources import Resources, read_resources
from cosim.zoo.dataset import find_data_root

__all__ = ["import_scenario", "approaches", "intersections", "find_data_root", "read_meta", "META",
           "WARMUP_END_S", "approach_label", "is_import_dir"]

FILES = ("net.net.xml", "routes.rou.xml", "run.sumocfg", "scenario.toml", "zoo.json")
META = "zoo.json"
WRITER = "cosim zoo import"
WARMUP_END_S = (WARMUP_STEPS + 1) * STEP_S     # the last warm-up step ends here [s] (25.5)
SUMO_PROCESSING = (("time-to-teleport", "-1"), ("collision.action", "none"), ("collision.check-junctions", "true"))

approaches = ds.approaches
intersections = ds.intersections


def approach_label(approach: int | None) -> str:
    """Folder name of an approach: ``a<k>``, or ``all``."""
    return "all" if approach is None else f"a{approach}"


def read_meta(folder: Path) -> dict | None:
    """The ``zoo.json`` of a scenario folder written by :func:`import_scenario`, or None."""
    try:
        meta = json.loads((Path(folder) / META).read_text())
    except (OSError, ValueError):
        return None
    return meta if isinstance(meta, dict) and meta.get("written_by") == WRITER else None


def is_import_dir(p: Path) -> bool:
    """True for a scenario folder written by :func:`import_scenario`."""
    return p.is_dir() and read_meta(p) is not None


def _sibling(target: Path, kind: str) -> Path:
    """``.<name>.tmp-<pid>`` / ``.old-<pid>`` beside ``target`` (the names cosim.outdir cleans up)."""
    return target.parent / f".{target.name}.{kind}-{os.getpid()}"


def check_out_dir(out_dir: Path) -> None:
    """Raise unless ``out_dir`` is absent, empty or a scenario folder this importer wrote."""
    out_dir = Path(out_dir)
    if out_dir.is_dir() and any(out_dir.iterdir()) and read_meta(out_dir) is None:
        check_output_folder(out_dir, lambda p: False, f"written by {WRITER} (no {META})")
    check_output_folder(out_dir, lambda p: p.name in FILES, f"a scenario written by {WRITER}")


def _sumocfg(seed: int) -> ET.Element:
    root = ET.Element("configuration")
    inp = ET.SubElement(root, "input")
    ET.SubElement(inp, "net-file", value=FILES[0])
    ET.SubElement(inp, "route-files", value=FILES[1])
    time = ET.SubElement(root, "time")
    for k, v in (("begin", "0"), ("end", f"{DURATION_S:g}"), ("step-length", f"{STEP_S:g}")):
        ET.SubElement(time, k, value=v)
    proc = ET.SubElement(root, "processing")
    for k, v in SUMO_PROCESSING:
        ET.SubElement(proc, k, value=v)
    ET.SubElement(ET.SubElement(root, "random_number"), "seed", value=str(seed))
    ET.indent(root)
    return root


def _toml(name: str, description: str, seed: int, connected: bool) -> str:
    traffic = ('connected_vtypes = ["rl"]\nconnected_share = 1.0' if connected else
               "connected_vtypes = []\nconnected_share = 0.0")
    return (f"# Written by {WRITER} (IntersectionZoo's demand rule, cosim/zoo/demand.py); zoo.json holds the\n"
            f"# warm-up end and what the benchmark's scoring needs.\n"
            f"name = {json.dumps(name)}\ndescription = {json.dumps(description)}\nseed = {seed}\n\n"
            f"[network]\nsumocfg = \"run.sumocfg\"\n\n[traffic]\n{traffic}\n\n"
            f"[sim]\nstep_s = {STEP_S}\nend_s = {DURATION_S}\n")


def _counts(demand: Demand) -> dict[str, int]:
    inside = [v for v in demand.vehicles if float(v.depart) < DURATION_S]
    return {"vehicles": len(demand.vehicles), "vehicles_before_end": len(inside),
            "connected_before_end": sum(v.vtype == RL_VTYPE for v in inside)}


def plan(city_dir: Path, intersection_id: str, approach: int | None, *, seed: int, penetration: float,
         resources_dir: Path | None = None, aligned: bool = False, net: ds.ZooNet | None = None,
         resources: Resources | None = None) -> tuple[ds.ZooNet, Demand, dict]:
    """Validate the inputs and draw the demand of one scenario (nothing written): (net, demand, meta).
    ``net`` and ``resources`` may be given already read (a city's import reads them once)."""
    check_draw(seed, penetration)
    city_dir = Path(city_dir)
    if net is None:
        net = ds.read_net(ds.intersection_dir(city_dir, intersection_id))
    folder = net.folder
    if approach is not None and not 0 <= approach < len(net.approaches):
        raise ScenarioError(f"{folder}: --approach {approach}: allowed 0..{len(net.approaches) - 1} or all "
                            f"(approaches {', '.join(net.approaches)})")
    res = resources or read_resources(ds.resources_dir_of(city_dir, resources_dir))
    name = None if approach is None else net.approaches[approach]
    demand = generate(route_flows(net, name, aligned), res, seed, penetration)
    meta = {"written_by": WRITER, "city": city_dir.resolve().name, "intersection": str(intersection_id),
            "approach_index": approach, "approach": name, "approaches": list(net.approaches),
            "seed": seed, "penetration": penetration, "aligned_inflows": aligned,
            "aadt": ds.approach_aadt(net, aligned), "step_s": STEP_S, "end_s": DURATION_S,
            "warmup_steps": WARMUP_STEPS, "warmup_end_s": WARMUP_END_S, "source_net": str(folder / ds.NET),
            **_counts(demand)}
    return net, demand, meta


def check_draw(seed: int, penetration: float) -> None:
    """The seed and penetration a demand can be drawn with, else one line naming the allowed range."""
    if not 0.0 <= penetration <= 1.0:
        raise ScenarioError(f"--penetration {penetration:g}: allowed 0 <= P <= 1 (share of connected vehicles)")
    if not 0 <= seed <= 2**31 - 1:
        raise ScenarioError(f"--seed {seed}: allowed 0..{2**31 - 1}")


def write_scenario(net: ds.ZooNet, demand: Demand, meta: dict, out_dir: Path) -> Path:
    """Write a planned scenario into ``out_dir`` atomically; return its TOML path."""
    out_dir = Path(out_dir)
    check_out_dir(out_dir)
    make_dirs(out_dir.parent, out_dir)
    tmp = _sibling(out_dir, "tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    try:
        shutil.copyfile(net.folder / ds.NET, tmp / FILES[0])
        write_routes(demand, tmp / FILES[1])
        ET.ElementTree(_sumocfg(meta["seed"])).write(tmp / FILES[2], encoding="utf-8", xml_declaration=True)
        label = approach_label(meta["approach_index"])
        which = "all approaches" if meta["approach"] is None else f"approach {meta['approach']} ({label})"
        name = f"zoo-{meta['city']}-{meta['intersection']}-{label}"
        desc = (f"IntersectionZoo {meta['city']} {meta['intersection']}, {which}: seed {meta['seed']}, "
                f"penetration {meta['penetration']:g}, {meta['vehicles_before_end']} vehicles before "
                f"{DURATION_S:g} s; warm-up ends at {WARMUP_END_S:g} s (vehicles present then are not scored)")
        (tmp / FILES[3]).write_text(_toml(name, desc, meta["seed"], meta["connected_before_end"] > 0))
        (tmp / META).write_text(json.dumps(meta, indent=1) + "\n")
        old = _sibling(out_dir, "old")
        if out_dir.exists():
            out_dir.rename(old)
        tmp.rename(out_dir)
        shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out_dir / FILES[3]


def import_scenario(city_dir: Path, intersection_id: str, approach: int | None, *, seed: int,
                    penetration: float, out_dir: Path, resources_dir: Path | None = None) -> Path:
    """Write one cosim scenario (net copy, routes.rou.xml, run.sumocfg, scenario.toml) into out_dir
    for one approach (approach index 0..n-1) or all approaches (None); return the TOML's path."""
    net, demand, meta = plan(city_dir, intersection_id, approach, seed=seed, penetration=penetration,
                             resources_dir=resources_dir)
    return write_scenario(net, demand, meta, out_dir)
