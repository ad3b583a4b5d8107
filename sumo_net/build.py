"""Corridor -> SUMO input files: plain node/edge/tlLogic XML, real netconvert, routes, vTypes, sumocfg.

The corridor (a :class:`sumo_net.spec.CorridorSpec`, plain data) is one straight lane along +x from
``-lead_in_m`` to the last stop line plus ``runout_m``; light k (k = 1..N) is a traffic-light junction
``J{k}`` at its stop line ``light_positions_m[k - 1]``.
Each light runs a static program: red ``red_s``, then green ``green_s - yellow_s``, then yellow
``yellow_s`` (omitted when 0, as in the paper). ``offset`` = the time at which phase 0 (red) starts,
so the state follows mod(t - offset, cycle); see ../shared/NOTES.md.

All files are standard SUMO inputs and open in ``sumo-gui`` as they are.
"""

from __future__ import annotations

import hashlib
import subprocess
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from sumo_net.demand import (
    CONNECTED_VTYPE, HUMAN_VTYPE, RouteVehicle, arrival_times_s, demand_ids, vehicle_xml, vtypes_xml
)
from sumo_net.spec import ChooseConnected, CorridorSpec

VTYPE_ID = "hev"
CROSS_VTYPE = "cross"          # SUMO's default passenger car: the cross streets' drivers
CROSS_LENGTH_M = 200.0         # each arm of a cross street [m]
CROSS_SPEED_MPS = 13.89        # 50 km/h
CROSS_PREFIX = "xs"            # cross-street vehicles are xs{k}.{n}: not corridor traffic
CORRIDOR_LINK = 3              # the corridor's straight link at a junction with a cross street


class NetBuildError(RuntimeError):
    """netconvert failed; the message keeps its command line and stderr."""


@dataclass(frozen=True)
class SumoFiles:
    """Paths of the generated inputs (all inside one folder)."""

    folder: Path
    net: Path
    routes: Path
    vtypes: Path
    config: Path


@dataclass(frozen=True)
class InitialState:
    """The platoon at t = 0: front-bumper x [m] and speed [m/s], front vehicle first.

    ``vehicles`` lists every vehicle written to the route file, platoon then demand, in depart order;
    ``connected`` are those the caller's rule chose (what the runner uses); ``warnings`` are one-line
    warnings for the CLI (the caller adds them: :func:`cosim.sim.sumo_inputs.capacity_warnings`).
    """

    position_m: tuple[float, ...]
    speed_mps: tuple[float, ...]
    vehicles: tuple[RouteVehicle, ...] = ()
    connected: frozenset[str] = frozenset()
    warnings: tuple[str, ...] = ()


def sumo_home() -> Path:
    import sumo  # the eclipse-sumo wheel; no SUMO_HOME needed

    return Path(sumo.SUMO_HOME)


def sumo_binary(name: str) -> str:
    return str(sumo_home() / "bin" / name)


def initial_state(c: CorridorSpec) -> InitialState:
    """Draw gaps ~ U(platoon_gap_m) and speeds ~ U(platoon_speed_mps) with the seed; front at x = 0."""
    rng = np.random.default_rng([c.seed, 0x5EED])
    n = c.platoon_vehicles
    gaps = rng.uniform(*c.platoon_gap_m, size=max(n - 1, 0))
    speeds = rng.uniform(*c.platoon_speed_mps, size=n)
    pos = [0.0] if n else []
    for g in gaps:
        pos.append(pos[-1] - g - c.chassis.length_m)
    return InitialState(tuple(float(p) for p in pos), tuple(float(v) for v in speeds))


def phases(c: CorridorSpec) -> list[tuple[float, str]]:
    """The (duration_s, state) list of one light: red, green, optional yellow."""
    s = c.signals
    out = [(s.red_s, "r"), (s.green_s - s.yellow_s, "G")]
    if s.yellow_s > 0:
        out.append((s.yellow_s, "y"))
    return out


def has_cross_streets(c: CorridorSpec) -> bool:
    """Cross streets at every light: an actuated light needs conflicting demand (issue 12)."""
    return c.signals.type == "actuated" or c.demand.cross_flow_vph > 0


def cross_phases(c: CorridorSpec) -> list[tuple[float, str, float, float]]:
    """(duration_s, state, minDur, maxDur) of a light with a cross street; state = corridor link then
    cross link (netconvert's link order at these junctions). The cross street is green while the
    corridor is red (its yellow taken from the corridor's red); the corridor's green is fixed
    (static) or runs min_green_s..max_green_s (actuated), then its yellow. NaN min/max = fixed.

    netconvert numbers the links of these junctions cross straight, cross left, corridor right,
    corridor straight (:data:`CORRIDOR_LINK` = 3); a turn shares its approach's state."""
    s, nan = c.signals, float("nan")
    y = s.yellow_s

    def st(corridor: str, cross: str) -> str:
        return 2 * cross + 2 * corridor

    out = [(s.red_s - y, st("r", "G"), nan, nan)] + ([(y, st("r", "y"), nan, nan)] if y > 0 else [])
    if s.type == "actuated":
        out.append((s.green_s - y, st("G", "r"), s.min_green_s, s.max_green_s))
    else:
        out.append((s.green_s - y, st("G", "r"), nan, nan))
    if y > 0:
        out.append((y, st("y", "r"), nan, nan))
    return out


def _tl_phase_xml(dur: float, state: str, lo: float, hi: float) -> str:
    if lo == lo:      # actuated phase
        dur = min(max(dur, lo), hi)
        return f'    <phase duration="{dur:.3f}" state="{state}" minDur="{lo:.3f}" maxDur="{hi:.3f}"/>'
    return f'    <phase duration="{dur:.3f}" state="{state}"/>'


def _write(path: Path, text: str) -> None:
    path.write_text(text, encoding="utf-8")


def write_plain_xml(c: CorridorSpec, folder: Path) -> tuple[Path, Path, Path]:
    """Node, edge and tlLogic files for netconvert."""
    xs = [-c.lead_in_m] + list(c.light_positions_m) + [c.segment_end_m + c.runout_m]
    nodes = ['<nodes>']
    for i, x in enumerate(xs):
        if i == 0:
            nodes.append(f'  <node id="start" x="{x:.2f}" y="0.00" type="priority"/>')
        elif i == len(xs) - 1:
            nodes.append(f'  <node id="end" x="{x:.2f}" y="0.00" type="priority"/>')
        else:
            nodes.append(f'  <node id="J{i}" x="{x:.2f}" y="0.00" type="traffic_light" tl="J{i}"/>')
    cross = has_cross_streets(c)
    for k, x in enumerate(c.light_positions_m, start=1):
        if cross:
            nodes.append(f'  <node id="N{k}" x="{x:.2f}" y="{CROSS_LENGTH_M:.2f}" type="priority"/>')
            nodes.append(f'  <node id="S{k}" x="{x:.2f}" y="{-CROSS_LENGTH_M:.2f}" type="priority"/>')
    nodes.append('</nodes>\n')
    names = ["start"] + [f"J{k}" for k in range(1, c.signal_count + 1)] + ["end"]
    edges = ['<edges>']
    for i in range(len(names) - 1):
        edges.append(f'  <edge id="E{i}" from="{names[i]}" to="{names[i + 1]}" numLanes="1" '
                     f'speed="{c.speed_limit_mps:.3f}" priority="1"/>')
    for k in range(1, c.signal_count + 1):
        if cross:
            for eid, a, b in ((f"C{k}n", f"N{k}", f"J{k}"), (f"C{k}s", f"J{k}", f"S{k}")):
                edges.append(f'  <edge id="{eid}" from="{a}" to="{b}" numLanes="1" '
                             f'speed="{CROSS_SPEED_MPS:.3f}" priority="1"/>')
    edges.append('</edges>\n')
    tll = ['<tlLogics>']
    for k, off in enumerate(c.light_offsets_s, start=1):
        # SUMO's offset shifts the program so that phase 0 starts at t = offset (mod cycle).
        kind = c.signals.type if cross else "static"
        tll.append(f'  <tlLogic id="J{k}" type="{kind}" programID="cosim" offset="{off:.3f}">')
        if cross:
            tll += [_tl_phase_xml(*ph) for ph in cross_phases(c)]
        else:
            for dur, state in phases(c):
                tll.append(f'    <phase duration="{dur:.3f}" state="{state}"/>')
        tll.append('  </tlLogic>')
    tll.append('</tlLogics>\n')
    paths = folder / "corridor.nod.xml", folder / "corridor.edg.xml", folder / "corridor.tll.xml"
    for p, lines in zip(paths, (nodes, edges, tll)):
        _write(p, "\n".join(lines))
    return paths


# netconvert's output per input: a sweep or a test session builds the same corridor for every seed and
# controller, and one netconvert call (~0.17 s) costs a quarter of a plain-SUMO corridor run
_NETS: dict[str, bytes] = {}
_NETS_KEPT = 32


def run_netconvert(nod: Path, edg: Path, tll: Path, out: Path) -> None:
    """netconvert the plain XML files ``nod``, ``edg``, ``tll`` into ``out`` (all in one folder, which
    the net's header names relatively). The same inputs give the same net: this process runs
    netconvert once per input and writes its bytes again after that."""
    binary = sumo_binary("netconvert")
    key = hashlib.sha256("\0".join([binary, *(p.read_text() for p in (nod, edg, tll))]).encode()).hexdigest()
    if key in _NETS:
        out.write_bytes(_NETS[key])
        return
    folder = out.parent
    cmd = [binary, "--node-files", _rel(nod, folder), "--edge-files", _rel(edg, folder),
           "--tllogic-files", _rel(tll, folder), "--no-turnarounds", "true", "--junctions.corner-detail", "0",
           "--offset.disable-normalization", "true", "--no-warnings", "true", "-o", out.name]
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=folder)
    if proc.returncode != 0 or not out.is_file():
        raise NetBuildError(f"netconvert failed (exit {proc.returncode}) in {folder}: {' '.join(cmd)}\n"
                            f"{proc.stderr.strip()}")
    if len(_NETS) >= _NETS_KEPT:
        _NETS.pop(next(iter(_NETS)))
    _NETS[key] = out.read_bytes()


def _rel(path: Path, folder: Path) -> str:
    return path.name if path.parent.resolve() == folder.resolve() else str(path.resolve())


def write_vtypes(c: CorridorSpec, path: Path) -> None:
    v = c.chassis
    demand = vtypes_xml(v, c.drivers) if c.demand.flow_vph > 0 else ""
    cross = (f'  <vType id="{CROSS_VTYPE}" length="{v.length_m:.3f}" minGap="{v.min_gap_m:.3f}"/>\n'
             if has_cross_streets(c) else "")
    _write(path, f"""<additional>
  <!-- Table II chassis; kinematics shared by every controller. sigma=0: deterministic Krauss. -->
  <vType id="{VTYPE_ID}" length="{v.length_m:.3f}" minGap="{v.min_gap_m:.3f}" accel="{v.max_accel_mps2:.3f}"
         decel="{v.max_decel_mps2:.3f}" emergencyDecel="{v.emergency_decel_mps2:.3f}" sigma="0" tau="{v.tau_s:.3f}"
         maxSpeed="{c.speed_limit_mps:.3f}" speedFactor="1" speedDev="0" mass="{v.mass_kg:.1f}"/>
{demand}{cross}</additional>
""")


def write_routes(c: CorridorSpec, path: Path, choose_connected: ChooseConnected) -> InitialState:
    """The platoon (as in the paper, placed with ``insertionChecks="none"``) then the demand vehicles
    (:mod:`sumo_net.demand`, SUMO's insertion), with the connected ones chosen by
    ``choose_connected(vehicles, platoon_ids)`` (the caller's rule)."""
    init = initial_state(c)
    lead_in = c.lead_in_m
    route = " ".join(f"E{i}" for i in range(c.signal_count + 1))
    lines = ['<routes>', f'  <route id="corridor" edges="{route}"/>']
    for i, (x, v) in enumerate(zip(init.position_m, init.speed_mps)):
        lines.append(f'  <vehicle id="v{i}" type="{VTYPE_ID}" route="corridor" depart="0.00" '
                     f'departPos="{x + lead_in:.3f}" departSpeed="{v:.3f}" departLane="0" '
                     f'insertionChecks="none"/>')
    platoon = [RouteVehicle(f"v{i}", VTYPE_ID, 0.0) for i in range(len(init.position_m))]
    departs = arrival_times_s(c.demand, c.seed)
    candidates = platoon + [RouteVehicle(vid, HUMAN_VTYPE, t) for vid, t in zip(demand_ids(len(departs)), departs)]
    connected = choose_connected(candidates, [v.vehicle_id for v in platoon])
    demand = [RouteVehicle(v.vehicle_id, CONNECTED_VTYPE if v.vehicle_id in connected else HUMAN_VTYPE, v.depart_s)
              for v in candidates[len(platoon):]]
    lines += [vehicle_xml(v) for v in demand]
    lines += cross_flows_xml(c)
    lines.append('</routes>\n')
    _write(path, "\n".join(lines))
    return InitialState(init.position_m, init.speed_mps, tuple(platoon + demand), connected)


def cross_flows_xml(c: CorridorSpec) -> list[str]:
    """Poisson flows (SUMO's ``period="exp(rate)"``, drawn from SUMO's seed) on every cross street during
    the demand (``demand.duration_s`` if the corridor has demand, else the whole run)."""
    q = c.demand.cross_flow_vph
    if not has_cross_streets(c) or q <= 0:
        return []
    end = c.demand.duration_s if c.demand.flow_vph > 0 else c.duration_s
    out = []
    for k in range(1, c.signal_count + 1):
        out.append(f'  <route id="cross{k}" edges="C{k}n C{k}s"/>')
        out.append(f'  <flow id="{CROSS_PREFIX}{k}" type="{CROSS_VTYPE}" route="cross{k}" begin="0" end="{end:g}" '
                   f'period="exp({q / 3600.0:.6f})" departLane="best" departSpeed="max"/>')
    return out


def write_sumocfg(files: SumoFiles, end_s: float, step_s: float, seed: int, fcd: str | None = None,
                  tripinfo: str | None = None) -> None:
    """A plain sumocfg that `sumo`/`sumo-gui -c` runs as it is from t = 0 to ``end_s`` with steps of
    ``step_s`` [s] and SUMO's ``seed``. It writes no output unless ``fcd``/``tripinfo`` name one (relative
    to the config): the plant passes a run's outputs on its command line, so that ``sumo -c`` on the
    config a run folder keeps never writes over what the run recorded."""
    out = ""
    if fcd:
        out += f'    <fcd-output value={quoteattr(fcd)}/>\n    <fcd-output.acceleration value="true"/>\n'
    if tripinfo:
        out += f'    <tripinfo-output value={quoteattr(tripinfo)}/>\n'
    _write(files.config, f"""<configuration>
  <input>
    <net-file value="{files.net.name}"/>
    <route-files value="{files.routes.name}"/>
    <additional-files value="{files.vtypes.name}"/>
  </input>
  <time>
    <begin value="0"/>
    <end value="{end_s:g}"/>
    <step-length value="{step_s:g}"/>
  </time>
  <output>
{out}  </output>
  <processing>
    <time-to-teleport value="-1"/>
    <collision.action value="warn"/>
    <collision.check-junctions value="true"/>
  </processing>
  <random_number>
    <seed value="{seed}"/>
  </random_number>
  <emissions>
    <device.emissions.probability value="1"/>
  </emissions>
  <report>
    <no-step-log value="true"/>
    <duration-log.disable value="true"/>
  </report>
</configuration>
""")


def build(c: CorridorSpec, folder: Path, choose_connected: ChooseConnected) -> tuple[SumoFiles, InitialState]:
    """Write every SUMO input of the corridor into ``folder`` (created) and run netconvert; the connected
    vehicles are ``choose_connected(vehicles, platoon_ids)``."""
    folder.mkdir(parents=True, exist_ok=True)
    files = SumoFiles(folder, folder / "net.net.xml", folder / "routes.rou.xml", folder / "vtypes.add.xml",
                      folder / "run.sumocfg")
    nod, edg, tll = write_plain_xml(c, folder)
    run_netconvert(nod, edg, tll, files.net)
    write_vtypes(c, files.vtypes)
    init = write_routes(c, files.routes, choose_connected)
    write_sumocfg(files, c.duration_s, c.step_s, c.seed)
    return files, init
