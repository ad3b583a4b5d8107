"""A user's own SUMO scenario (``[network] sumocfg``) -> cosim's copy of it, ready for the plant.

:func:`build_external` is the counterpart of :func:`sumo_net.build.build` for a user's ``.sumocfg``:

1. SUMO itself reads the user's configuration (``sumo -c FILE --save-configuration COPY``), so a missing
   or unparseable file fails with SUMO's own message, and every path in it comes back absolute.
2. cosim writes its **own copy**, ``run.sumocfg`` in the run's ``sumo/`` folder; the user's files are
   read, never edited or written:

   - kept: the user's net, route and additional files (absolute paths), and their processing,
     routing and other options as they are;
   - replaced: the seed (``seed``), the step length (``sim.step_s``) and the end (``sim.end_s``, else the
     sumocfg's end, else begin + ``sim.duration_s``);
   - dropped: the user's outputs, logs, ``--random`` and GUI settings (they would write into the user's
     folders); additional files that write outputs of their own (a ``file=`` attribute: detectors,
     ...) are copied into ``sumo/additional/`` so those outputs land in the run folder;
   - added: the emissions device on every vehicle (fuel per vehicle). The copy names **no output**:
     the plant passes the run's (fcd, tripinfo and :data:`RUN_OUTPUTS`) on its command line, so that
     ``sumo -c sumo/run.sumocfg`` never writes over what the run recorded. When copied additional
     files write outputs, the copy sets ``output-prefix`` = :data:`RERUN_PREFIX` (the plant clears it),
     so that a rerun writes ``sumo/additional/rerun-<name>`` beside the run's own. Files inside the
     run's ``sumo/`` folder are named relative to the copy (the folder is built under a temporary
     name and renamed into place).
3. ``[network] netccfg`` builds the net with real netconvert into ``sumo/net.net.xml`` on every run
   and uses it instead of the sumocfg's net-file (shipped hand-written networks keep only their
   plain XML in git); without it the sumocfg's net-file must exist.
4. The vehicles the route files define are listed as ``(vehicle_id, vtype, depart_s)`` in depart order
   (flows expanded into SUMO's ``flowid.N``; see :mod:`sumo_net.routes_xml`), and the connected ones
   chosen among them by the caller's rule (:func:`cosim.sim.equipment.scenario_connected`:
   ``traffic.connected_vtypes``, ``traffic.connected_share``, the seed), as :func:`sumo_net.build.build`
   does on the corridor.

The scenario comes as plain data (:class:`sumo_net.spec.ExternalSpec`). Bad input raises
:class:`sumo_net.spec.InputError` (one line; cosim reraises it as its ``ScenarioError``). What is only
suspicious (no traffic light, flows that cannot be listed, connected routes without a light) comes back
as ``warnings`` for the caller to print: library code prints nothing.
"""

from __future__ import annotations

import hashlib
import re
import shutil
import subprocess
import xml.etree.ElementTree as ET
from collections.abc import Collection
from dataclasses import dataclass, replace
from pathlib import Path
from urllib.parse import unquote

from sumo_net.build import SumoFiles, sumo_binary
from sumo_net.routes_xml import (ExternalVehicle, NetSummary, RouteFileContent, parse_time_s, read_net,
                                 read_route_files)
from sumo_net.spec import ChooseConnected, ExternalSpec, InputError

RESOLVED_CFG = "user.resolved.sumocfg"      # SUMO's own resolution of the user's file (read, then removed)
CONFIG = "run.sumocfg"                      # cosim's copy, the one the plant runs
RUN_OUTPUTS = (("collision-output", "collisions.xml"),)   # besides fcd and tripinfo (see module doc)
RERUN_PREFIX = "rerun-"                     # output-prefix of the copy when additionals write outputs
BUILT_NET = "net.net.xml"
INPUT_LISTS = ("route-files", "additional-files")
DROP = {"output": None, "gui_only": None,
        "report": {"log", "message-log", "error-log", "verbose", "duration-log.statistics", "print-options",
                   "help", "version", "xml-validation"},
        "random_number": {"random"},
        "configuration": {"save-configuration", "save-template", "save-schema", "save-commented"}}


@dataclass(frozen=True)
class ExternalFiles(SumoFiles):
    """cosim's copy of a user's scenario: ``config`` is cosim's sumocfg; ``routes``/``vtypes`` are the
    user's first route and additional file (``config`` when there is none), for tools that show them;
    ``outputs``: (SUMO option, file name in the run folder) the plant adds to its command line."""

    user_config: Path = Path()
    route_files: tuple[Path, ...] = ()
    additional_files: tuple[Path, ...] = ()
    outputs: tuple[tuple[str, str], ...] = ()


@dataclass(frozen=True)
class RouteDemand:
    """The vehicles of a user's scenario, known before SUMO starts, and the run's clock [s]."""

    vehicles: tuple[ExternalVehicle, ...]    # depart order; flows as flowid.N
    begin_s: float
    end_s: float                              # the run ends here (SUMO's --end in cosim's copy)
    step_s: float
    net: NetSummary
    random_flows: tuple[str, ...]             # flows whose vehicles SUMO draws at random (never connected)
    light_free: frozenset[str]                # vehicles whose known route passes no traffic light
    warnings: tuple[str, ...]                 # one line each, for the CLI (includes connected_warnings)
    connected: frozenset[str] = frozenset()   # the caller's choice among ``vehicles``
    # As :class:`sumo_net.build.InitialState`: no platoon placed at t = 0 (SUMO inserts every vehicle).
    position_m: tuple[float, ...] = ()
    speed_mps: tuple[float, ...] = ()

    def connected_warnings(self, connected_ids: Collection[str]) -> tuple[str, ...]:
        """Warnings about the chosen connected vehicles (nothing to plan for)."""
        ids = set(connected_ids)
        if not ids:
            return ("no vehicle is connected: every vehicle drives as in the user's scenario",)
        if self.net.tls_ids and ids <= self.light_free:
            return (f"none of the {len(ids)} connected vehicles' routes passes a traffic light: nothing to "
                    f"plan for",)
        return ()


def _sumo_error(stderr: str) -> str:
    lines = [ln.removeprefix("Error:").strip() for ln in stderr.splitlines() if ln.startswith("Error:")]
    return "; ".join(ln for ln in lines if ln) or stderr.strip().replace("\n", "; ") or "no message"


def resolve_sumocfg(cfg: Path, dest: Path) -> dict[str, dict[str, str]]:
    """Let SUMO read ``cfg`` and save it with absolute paths to ``dest`` (removed once read); return
    {section: {option: value}}."""
    _run_tool(f"network.sumocfg = '{cfg}'", cfg, ["sumo", "-c", str(cfg), "--save-configuration", str(dest)],
              dest, "SUMO cannot read it")
    sections: dict[str, dict[str, str]] = {}
    for sec in ET.parse(dest).getroot():
        sections[sec.tag] = {opt.tag: opt.attrib.get("value", "") for opt in sec}
    dest.unlink()   # it still names the user's outputs: running it would write into their folders
    return sections


def _paths(value: str) -> list[Path]:
    """A saved list option's files: SUMO writes ``dir/%20name`` for a list item written `` name``."""
    out = []
    for item in value.split(","):
        p = Path(unquote(item.strip()))
        if item.strip():
            out.append(p.parent / p.name.strip())
    return out


def _check_files(kind: str, paths: list[Path], cfg: Path) -> None:
    for p in paths:
        if not p.is_file():
            raise InputError(f"network.sumocfg = '{cfg}': {kind} '{p}': no such file")


def build_net(netccfg: Path, out: Path) -> None:
    """Real netconvert on the user's netconvert configuration into ``out`` (relative paths inside it are
    relative to the .netccfg, as netconvert resolves them)."""
    _run_tool(f"network.netccfg = '{netccfg}'", netccfg, ["netconvert", "-c", str(netccfg), "-o", str(out)],
              out, "netconvert failed")


def _run_tool(key: str, src: Path, cmd: list[str], out: Path, failure: str) -> None:
    """Run one of SUMO's tools (``cmd[0]``) on the user's ``src`` to write ``out``; a missing input or a
    failure is one line naming ``key`` with the tool's own message."""
    if not src.is_file():
        raise InputError(f"{key}: no such file")
    proc = subprocess.run([sumo_binary(cmd[0]), *cmd[1:]], capture_output=True, text=True)
    if proc.returncode != 0 or not out.is_file():
        raise InputError(f"{key}: {failure}: {_sumo_error(proc.stderr)}")


def _step_check(sc: ExternalSpec, opts: dict[str, dict[str, str]], cfg: Path) -> None:
    time = opts.get("time", {})
    step = sc.step_s
    lo_s, hi_s = sc.step_range_s
    if "step-length" in time:
        own = parse_time_s(time["step-length"])
        if not lo_s <= own <= hi_s:
            raise InputError(f"network.sumocfg = '{cfg}': step-length = {own:g} s: the controllers "
                                f"support {lo_s:g}-{hi_s:g} s (sim.step_s)")
        if abs(own - step) > 1e-9:
            raise InputError(f"network.sumocfg = '{cfg}': step-length = {own:g} s but sim.step_s = {step:g} s: "
                                f"set sim.step_s = {own:g} so the scenario runs at its own step (allowed "
                                f"{lo_s:g}-{hi_s:g} s)")
    for sec in opts.values():
        if "default.action-step-length" in sec:
            act = parse_time_s(sec["default.action-step-length"])
            if act > 0 and abs(act - step) > 1e-9:
                raise InputError(f"network.sumocfg = '{cfg}': default.action-step-length = {act:g} s: the "
                                    f"controllers command every step, allowed only sim.step_s = {step:g} s")


def run_end_s(sc: ExternalSpec, opts: dict[str, dict[str, str]], cfg: Path) -> tuple[float, float]:
    """(begin, end) of the run in SUMO time: ``sim.end_s``, else the sumocfg's end, else begin +
    ``sim.duration_s`` [s]."""
    time = opts.get("time", {})
    begin = parse_time_s(time.get("begin", "0"))
    own_end = parse_time_s(time["end"]) if "end" in time else -1.0
    end = sc.end_s if sc.end_s > 0 else (own_end if own_end > begin else begin + sc.duration_s)
    if end <= begin:
        raise InputError(f"sim.end_s = {end:g}: allowed > the sumocfg's begin ({begin:g} s) of '{cfg}'")
    return begin, end


_WRITES_OUTPUT = re.compile(rb"""\sfile\s*=\s*["']""")


def _own_additionals(paths: list[Path], folder: Path) -> list[Path]:
    """The additional files as the copy loads them: those that write outputs are copied (see module doc)."""
    out = []
    for i, p in enumerate(paths):
        if _WRITES_OUTPUT.search(p.read_bytes()):
            dest = folder / "additional" / f"{i}_{p.name}"
            dest.parent.mkdir(exist_ok=True)
            shutil.copyfile(p, dest)
            out.append(dest)
        else:
            out.append(p)
    return out


def write_own_config(sc: ExternalSpec, opts: dict[str, dict[str, str]], files: dict[str, list[Path]],
                     begin_s: float, end_s: float, dest: Path) -> None:
    """cosim's sumocfg from the user's resolved options (see module doc for what is kept and changed)."""
    sections: dict[str, dict[str, str]] = {}
    for sec, values in opts.items():
        drop = DROP.get(sec, set())
        if drop is None:
            continue
        sections[sec] = {k: v for k, v in values.items() if k not in drop}
    inp = sections.setdefault("input", {})

    def named(p: Path) -> str:         # inside the run's sumo/ folder: relative to the copy (see module doc)
        return p.relative_to(dest.parent).as_posix() if p.is_relative_to(dest.parent) else str(p)

    inp["net-file"] = named(files["net-file"][0])
    for key in INPUT_LISTS:
        if files[key]:
            inp[key] = ",".join(named(p) for p in files[key])
    sections.setdefault("time", {}).update({"begin": f"{begin_s:g}", "end": f"{end_s:g}",
                                            "step-length": f"{sc.step_s:g}"})
    if any(p.is_relative_to(dest.parent) for p in files["additional-files"]):    # copied: they write outputs
        sections["output"] = {"output-prefix": RERUN_PREFIX}
    sections.setdefault("emissions", {})["device.emissions.probability"] = "1"
    sections.setdefault("report", {}).update({"no-step-log": "true", "duration-log.disable": "true"})
    sections.setdefault("random_number", {})["seed"] = str(sc.seed)
    root = ET.Element("configuration")
    for sec, values in sections.items():
        node = ET.SubElement(root, sec)
        for k, v in values.items():
            ET.SubElement(node, k, value=v)
    ET.indent(root)
    ET.ElementTree(root).write(dest, encoding="utf-8", xml_declaration=True)


def _read_demand(sc: ExternalSpec, cfg: Path, files: dict[str, list[Path]], begin_s: float, end_s: float
                 ) -> RouteFileContent:
    content = RouteFileContent()
    for kind in INPUT_LISTS:
        for p in files[kind]:
            try:
                read_route_files([p], begin_s, end_s, into=content)
            except ET.ParseError as exc:
                raise InputError(f"network.sumocfg = '{cfg}': {kind} '{p}' is not valid XML: {exc}") from None
    content.vehicles.sort(key=lambda v: v.depart_s)
    used = {v.vtype for v in content.vehicles}
    for vtype in sc.connected_vtypes:
        if vtype not in used:
            shown = ", ".join(sorted(used)[:12]) + (", ..." if len(used) > 12 else "")
            raise InputError(f"traffic.connected_vtypes contains {vtype!r}: no vehicle of '{cfg}' in "
                                f"[{begin_s:g}, {end_s:g}) s uses it; vTypes used: {shown or 'none'}")
    return content


def build_external(sc: ExternalSpec, folder: Path, choose_connected: ChooseConnected
                   ) -> tuple[ExternalFiles, RouteDemand]:
    """cosim's copy of the user's scenario in ``folder`` (created) and the vehicles it will insert; the
    connected ones are ``choose_connected(vehicles, ())``."""
    cfg = Path(sc.sumocfg)
    folder.mkdir(parents=True, exist_ok=True)
    opts = resolve_sumocfg(cfg, folder / RESOLVED_CFG)
    _step_check(sc, opts, cfg)
    begin_s, end_s = run_end_s(sc, opts, cfg)
    inp = opts.get("input", {})
    files = {key: _paths(inp.get(key, "")) for key in ("net-file",) + INPUT_LISTS}
    for key in INPUT_LISTS:
        _check_files(key, files[key], cfg)
    if sc.netccfg:
        files["net-file"] = [folder / BUILT_NET]
        build_net(Path(sc.netccfg), files["net-file"][0])
    elif not files["net-file"]:
        raise InputError(f"network.sumocfg = '{cfg}': no net-file (or set network.netccfg to build one)")
    else:
        _check_files("net-file", files["net-file"], cfg)
    try:
        net = read_net(files["net-file"][0])
    except ET.ParseError as exc:
        raise InputError(f"network.sumocfg = '{cfg}': net-file '{files['net-file'][0]}' is not valid XML: "
                            f"{exc}") from None
    content = _read_demand(sc, cfg, files, begin_s, end_s)
    own = dict(files, **{"additional-files": _own_additionals(files["additional-files"], folder)})
    config = folder / CONFIG
    write_own_config(sc, opts, own, begin_s, end_s, config)
    warnings = []
    if not net.tls_ids:
        warnings.append(f"the network of '{cfg}' has no traffic light: nothing to plan for")
    if content.random_flows:
        shown = ", ".join(content.random_flows[:5]) + (", ..." if len(content.random_flows) > 5 else "")
        warnings.append(f"{len(content.random_flows)} flows of '{cfg}' draw their vehicles at random "
                        f"(probability or exp period): those vehicles cannot be listed and are never "
                        f"connected ({shown})")
    light_free = frozenset(v.vehicle_id for v in content.vehicles
                           if (e := content.edges_of(v.vehicle_id)) is not None and not net.tls_edges.intersection(e))
    demand = RouteDemand(tuple(content.vehicles), begin_s, end_s, sc.step_s, net,
                         tuple(content.random_flows), light_free, ())
    connected = choose_connected(demand.vehicles, ())
    demand = replace(demand, connected=connected, warnings=tuple(warnings) + demand.connected_warnings(connected))
    first = {k: (files[k][0] if files[k] else config) for k in INPUT_LISTS}
    out = ExternalFiles(folder, files["net-file"][0], first["route-files"], first["additional-files"], config,
                        user_config=cfg, route_files=tuple(files["route-files"]),
                        additional_files=tuple(files["additional-files"]), outputs=RUN_OUTPUTS)
    return out, demand


def input_digest(sumocfg: Path, netccfg: Path | None = None) -> str:
    """Hash of the user's files a run reads (sumocfg, netccfg and what they reference) [hex, 16 chars]:
    a cached run is stale when any of them changes, although the Scenario itself did not."""
    h = hashlib.sha256()
    cfg = Path(sumocfg)
    tmp_paths: list[Path] = [cfg]
    if netccfg:
        ncfg = Path(netccfg)
        tmp_paths.append(ncfg)
        for node in ET.parse(ncfg).getroot().iter():
            if node.tag.endswith("-files") and "value" in node.attrib:
                tmp_paths += [ncfg.parent / p.strip() for p in node.attrib["value"].split(",") if p.strip()]
    for node in ET.parse(cfg).getroot().iter():
        if node.tag in ("net-file",) + INPUT_LISTS and "value" in node.attrib:
            tmp_paths += [cfg.parent / p.strip() for p in node.attrib["value"].split(",") if p.strip()]
    for p in tmp_paths:
        h.update(str(p).encode())
        h.update(p.read_bytes() if p.is_file() else b"<missing>")
    return h.hexdigest()[:16]
