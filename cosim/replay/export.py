"""A finished run as a self-contained SUMO folder (`cosim export RUN_DIR DEST`), and its headless replay.

Works on every run `cosim run` makes: the generated corridor, the shipped arterial and a user's own
``.sumocfg``. What the run's ``sumo/run.sumocfg`` loads (net, route and additional files, inside the
run folder or the user's own by absolute path) is copied into the export under its own name (a
``k_`` prefix only where two names clash), beside SUMO's trajectory record of the run (``fcd.xml``), and
two configurations name those copies:

``run.sumocfg``
    the run's own configuration on the copies, with no output. For the ``sumo`` and ``glosa``
    controllers this *is* the run (glosa's device on the run's connected vehicles included); for
    ``ccc``/``mpc`` the speeds came from cosim, so plain SUMO drives its own car-following model
    instead. Use ``replay.sumocfg`` to see what cosim did.
``replay.sumocfg``
    the recorded trajectories through SUMO's fcd-replay device (``device.fcd-replay.files``), every
    vType of the inputs as one additional file (``replay.vtypes.add.xml``), ``insertion-checks none``,
    and no routes. ``route-steps`` covers the whole run so that the device builds each vehicle's route
    from the whole file at once (with the default 200 s it extends routes late and SUMO warns "no
    connection to the next edge"). The lights run the net's own programs (an actuated light answers
    the replayed vehicles).

Time labels: the device moves each vehicle to its recorded fcd position at the start of a step, so
after a ``simulationStep()`` that moved SUMO's clock to T the positions are the recorded ones at fcd
label T - step — exactly the label convention of :mod:`cosim.sim.plant` (steps.parquet ``time_s``).
Expected noise: SUMO warns about emergency braking in the departure step (the device resets the
speed), and the fcd file carries positions to 0.01 m.

SUMO runs here through ``traci`` and the ``sumo``/``sumo-gui`` binaries (:mod:`cosim.replay.traci_link`),
since libsumo cannot drive a GUI. Nothing here prints: the commands are in :mod:`cosim.replay.command`.
"""

from __future__ import annotations

import copy
import json
import os
import re
import shutil
import xml.etree.ElementTree as ET
from dataclasses import dataclass, replace
from pathlib import Path

from cosim.replay.view import gui_only_options, gui_settings_xml
from sumo_net.detectors import SENSORS_FILE

REPLAY_CFG = "replay.sumocfg"
PLAIN_CFG = "run.sumocfg"
GUI_SETTINGS = "gui-settings.xml"
REPLAY_VTYPES = "replay.vtypes.add.xml"
FCD = "fcd.xml"
README = "README.txt"
RESERVED = (FCD, PLAIN_CFG, REPLAY_CFG, GUI_SETTINGS, REPLAY_VTYPES, README, "snapshots")
INPUT_LISTS = ("route-files", "additional-files")
CORRIDOR_NET_WIDTH_M = 5800.0       # the corridor's default zoom reference (cosim.replay.view._zoom_for)


class ExportError(ValueError):
    """A run folder that cannot be exported; the message says what is missing and how to get it."""


@dataclass(frozen=True)
class RunInputs:
    """What a run's ``sumo/run.sumocfg`` loads (absolute paths) and the run's clock [s]."""

    net: Path
    routes: tuple[Path, ...]
    additionals: tuple[Path, ...]
    begin_s: float
    end_s: float
    step_s: float


# ---- reading a run folder -----------------------------------------------------------------------
def _manifest(run_dir: Path) -> dict:
    try:
        m = json.loads((run_dir / "manifest.json").read_text())
    except (OSError, ValueError):
        raise ExportError(f"{run_dir}: not a complete run folder (no readable manifest.json)") from None
    if not m.get("complete"):
        raise ExportError(f"{run_dir}: run folder is not complete")
    if not (run_dir / FCD).is_file():
        raise ExportError(f"{run_dir}: missing {FCD}, SUMO's record of the trajectories that the export replays: "
                          f"the run was made through the Python API with run_once(..., keep_sumo_outputs=False); "
                          f"make it again with `cosim run ... --force`")
    return m


def _resolve(value: str, cfg: Path, run_dir: Path) -> Path:
    """A path of the run's config as SUMO reads it (relative to the config). Runs made before the
    config named its own files relatively hold the temporary folder's name (``.<run>.tmp-<pid>``):
    such a path is taken inside the run folder."""
    p = Path(value.strip())
    p = p if p.is_absolute() else cfg.parent / p
    if not p.exists():
        parts = p.parts
        for i, part in enumerate(parts):
            if re.fullmatch(rf"\.{re.escape(run_dir.name)}\.tmp-\d+", part):
                return run_dir.joinpath(*parts[i + 1:])
    return p


def _time_s(text: str) -> float:
    from sumo_net.routes_xml import parse_time_s

    return parse_time_s(text)


def run_inputs(run_dir: Path) -> tuple[RunInputs, ET.Element]:
    """The inputs and clock of ``run_dir``'s ``sumo/run.sumocfg`` (and its parsed XML); an input that no
    longer exists (a user's file moved since the run) is an :class:`ExportError` naming it."""
    cfg = Path(run_dir) / "sumo" / PLAIN_CFG
    try:
        root = ET.parse(cfg).getroot()
    except (OSError, ET.ParseError) as exc:
        raise ExportError(f"{run_dir}: no readable sumo/{PLAIN_CFG} ({exc})") from None
    opts = {o.tag: o.get("value", "") for sec in root for o in sec}
    if not opts.get("net-file"):
        raise ExportError(f"{cfg}: names no net-file")
    lists = {k: tuple(_resolve(v, cfg, Path(run_dir)) for v in opts.get(k, "").split(",") if v.strip())
             for k in INPUT_LISTS}
    net = _resolve(opts["net-file"], cfg, Path(run_dir))
    for kind, paths in (("net-file", (net,)), *lists.items()):
        for p in paths:
            if not p.is_file():
                raise ExportError(f"{cfg}: {kind} '{p}' no longer exists (the run read it; put it back to export)")
    begin = _time_s(opts.get("begin", "0"))
    return RunInputs(net, lists["route-files"], lists["additional-files"], begin,
                     _time_s(opts["end"]) if "end" in opts else begin, _time_s(opts.get("step-length", "1"))), root


def _export_names(inputs: RunInputs) -> dict[Path, str]:
    """Each input's name in the export: its own, with a ``k_`` prefix where it clashes."""
    names: dict[Path, str] = {}
    taken = set(RESERVED)
    for k, p in enumerate((inputs.net, *inputs.routes, *inputs.additionals)):
        if p in names:
            continue
        name = p.name if p.name not in taken else f"{k}_{p.name}"
        names[p] = name
        taken.add(name)
    return names


# ---- writing the export -------------------------------------------------------------------------
def write_replay_cfg(dest: Path, step_s: float, end_s: float, begin_s: float = 0.0, net: str = "net.net.xml",
                     vtypes: str = REPLAY_VTYPES) -> Path:
    """The fcd-replay configuration (see module docstring) [step_s, begin_s, end_s in s]."""
    route_steps = max(200.0, float(int(end_s - begin_s) + 1))
    path = dest / REPLAY_CFG
    path.write_text(f"""<configuration>
  <!-- Replays the recorded trajectories of fcd.xml (SUMO fcd-replay device); no routes needed. -->
  <input>
    <net-file value="{net}"/>
    <additional-files value="{vtypes}"/>
    <device.fcd-replay.files value="{FCD}"/>
  </input>
  <time>
    <begin value="{begin_s:g}"/>
    <end value="{end_s:g}"/>
    <step-length value="{step_s:g}"/>
  </time>
  <processing>
    <insertion-checks value="none"/>
    <time-to-teleport value="-1"/>
    <route-steps value="{route_steps:g}"/>
  </processing>
  <report>
    <no-step-log value="true"/>
    <duration-log.disable value="true"/>
  </report>
</configuration>
""")
    return path


def _open_xml(path: Path):
    from sumo_net.routes_xml import open_xml

    return open_xml(path)


def write_vtypes(paths: tuple[Path, ...], dest: Path) -> Path:
    """Every ``vType`` the files define (those inside a ``vTypeDistribution`` too; the first of an id
    wins) as one additional file: what the fcd-replay device needs to insert the recorded vehicles."""
    out = ET.Element("additional")
    seen: set[str] = set()
    for p in paths:
        with _open_xml(p) as f:
            for vt in ET.parse(f).getroot().iter("vType"):
                if vt.get("id") and vt.get("id") not in seen:
                    seen.add(vt.get("id"))
                    out.append(copy.deepcopy(vt))
    ET.indent(out)
    ET.ElementTree(out).write(dest, encoding="utf-8", xml_declaration=True)
    return dest


def _set_section(root: ET.Element, section: str, options: dict[str, str]) -> None:
    if not options:
        return
    node = root.find(section)
    if node is None:
        node = ET.SubElement(root, section)
    for k, v in options.items():
        for old in node.findall(k):
            node.remove(old)
        ET.SubElement(node, k, value=v)


def write_plain_cfg(run_cfg: ET.Element, inputs: RunInputs, names: dict[Path, str], dest: Path,
                    controller_options: dict[str, str]) -> Path:
    """The run's own configuration on the export's copies, without outputs (see module docstring)."""
    root = copy.deepcopy(run_cfg)
    for sec in ("output", "gui_only"):
        for node in root.findall(sec):
            root.remove(node)
    inp = root.find("input")
    for node in list(inp):
        if node.tag in ("net-file", *INPUT_LISTS):
            inp.remove(node)
    ET.SubElement(inp, "net-file", value=names[inputs.net])
    for key, paths in (("route-files", inputs.routes), ("additional-files", inputs.additionals)):
        if paths:
            ET.SubElement(inp, key, value=",".join(names[p] for p in paths))
    _set_section(root, "controller", controller_options)
    ET.indent(root)
    path = dest / PLAIN_CFG
    ET.ElementTree(root).write(path, encoding="utf-8", xml_declaration=True)
    return path


def _add_gui_only(cfg: Path) -> None:
    root = ET.parse(cfg).getroot()
    _set_section(root, "gui_only", gui_only_options(GUI_SETTINGS))
    ET.indent(root)
    ET.ElementTree(root).write(cfg, encoding="utf-8", xml_declaration=True)


def _sumo_drives(m: dict) -> bool:
    """Whether SUMO itself drove the run (plain ``sumo``, or one of SUMO's GLOSA rows): then the plain
    config of an export is the run."""
    from cosim import controllers

    row = controllers.find(m["controller"])
    return row is not None and row.fleet is None          # no fleet: SUMO drives its vehicles


def _glosa_options(m: dict, sc: dict) -> dict[str, str]:
    """SUMO's GLOSA device as the run had it: on the run's connected vehicles, its range and model, and
    for ``glosa_queue`` its queue input (the run's E2 sensors are then among the export's files)."""
    from cosim import controllers

    row = controllers.find(m["controller"])
    if row is None or row.section != "glosa":               # the rows of SUMO's GLOSA device
        return {}
    opts = {"device.glosa.range": f"{m['controller_options']['range_m']:g}"}
    if m["controller_options"].get("use_queue"):
        opts["device.glosa.use-queue"] = "true"
    if m.get("connected"):
        opts["device.glosa.explicit"] = ",".join(sorted(m["connected"]))
    if (sc.get("glosa") or {}).get("ignore_cfmodel"):
        opts["device.glosa.ignore-cfmodel"] = "true"
    return opts


def _view(sc: dict, net: Path) -> str:
    """``gui-settings.xml`` for the run: the corridor opens on light 1's approach; a user's network at
    its centre, zoomed to its width, speed colours up to its fastest lane."""
    if not (sc.get("network") or {}).get("sumocfg"):
        c = sc["corridor"]
        return gui_settings_xml(c["speed_limit_mps"], c["signal_spacing_m"] / 2)
    with _open_xml(net) as f:
        root = ET.parse(f).getroot()
    x0, y0, x1, y1 = (float(v) for v in root.find("location").get("convBoundary").split(","))
    v_max = max((float(lane.get("speed", 0)) for lane in root.iter("lane")), default=13.89)
    return gui_settings_xml(v_max, (x0 + x1) / 2, center_y_m=(y0 + y1) / 2, net_width_m=max(x1 - x0, 1.0))


def export_run(run_dir: Path, dest: Path) -> Path:
    """Write the self-contained SUMO folder of ``run_dir`` into ``dest`` (created); return ``dest``.
    Everything is checked before the first file is written."""
    from cosim.outdir import allow_names, check_output_folder, make_dirs    # never write over a user's files

    run_dir, dest = Path(run_dir), Path(dest)
    m = _manifest(run_dir)
    sc = m["scenario"]
    inputs, run_cfg = run_inputs(run_dir)
    if m.get("controller_options", {}).get("use_queue"):     # glosa_queue: its sensors, as the plant added them
        sensors = run_dir / "sumo" / SENSORS_FILE
        if not sensors.is_file():
            raise ExportError(f"{run_dir}: a glosa_queue run without its queue sensors (sumo/{SENSORS_FILE})")
        inputs = replace(inputs, additionals=(*inputs.additionals, sensors))
    names = _export_names(inputs)
    check_output_folder(dest, allow_names({*RESERVED, *names.values()}), "a cosim export")
    make_dirs(dest)
    for src, name in names.items():
        shutil.copyfile(src, dest / name)
    shutil.copyfile(run_dir / FCD, dest / FCD)
    plain = write_plain_cfg(run_cfg, inputs, names, dest, _glosa_options(m, sc))
    write_vtypes((*inputs.routes, *inputs.additionals), dest / REPLAY_VTYPES)
    write_replay_cfg(dest, inputs.step_s, inputs.end_s, inputs.begin_s, names[inputs.net])
    (dest / GUI_SETTINGS).write_text(_view(sc, inputs.net))
    for cfg in (plain, dest / REPLAY_CFG):        # the same view for both (sumo ignores gui_only)
        _add_gui_only(cfg)
    same = _sumo_drives(m)
    (dest / README).write_text(
        f"Run {run_dir.name}: scenario {sc.get('name', '?')}, controller {m['controller']}, seed {m['seed']}.\n"
        f"  sumo-gui -c {REPLAY_CFG}   replay what cosim recorded (view: {GUI_SETTINGS}, vehicles coloured by speed)\n"
        f"  sumo-gui -c {PLAIN_CFG}      plain SUMO on the same inputs"
        + (" (= this run)\n" if same else " (SUMO's own driver model, not the cosim controller)\n")
        + f"  cosim replay {run_dir}   the replay with light heads and the view following the front vehicle\n")
    return dest


def exported_files(dest: Path) -> list[str]:
    """Every file of an export, relative to it, sorted (what `cosim export` says it wrote)."""
    return sorted(p.relative_to(dest).as_posix() for p in Path(dest).rglob("*") if p.is_file())


# ---- running it ---------------------------------------------------------------------------------
def replay_positions(export_dir: Path, binary: str = "sumo", extra: tuple[str, ...] = ()):
    """Run ``replay.sumocfg`` headless through traci and return a DataFrame of every vehicle's
    front-bumper position per step: time_s (label, as steps.parquet), vehicle_id, x_m, y_m [m]."""
    import pandas as pd

    from cosim.replay.traci_link import connect
    from sumo_net.build import sumo_binary

    cfg = Path(export_dir) / REPLAY_CFG
    end_s = _time_s(ET.parse(cfg).getroot().find("time/end").get("value"))
    cmd = [sumo_binary(binary), "-c", str(cfg), "--no-warnings", "true", *extra]
    conn = connect(cmd, f"replay-{os.getpid()}-{id(cmd)}")
    rows: list[tuple[float, str, float, float]] = []
    try:
        dt = conn.simulation.getDeltaT()
        t = -float("inf")
        # a run cut at its end leaves vehicles whose record stops mid-network: SUMO (under traci) keeps them
        while conn.simulation.getMinExpectedNumber() > 0 and t < end_s - 1e-9:
            conn.simulationStep()
            t = conn.simulation.getTime() - dt
            for vid in conn.vehicle.getIDList():
                x, y = conn.vehicle.getPosition(vid)
                rows.append((t, vid, x, y))
    finally:
        conn.close()
    return pd.DataFrame(rows, columns=["time_s", "vehicle_id", "x_m", "y_m"])


def replay_deviation(run_dir: Path, export_dir: Path) -> dict:
    """Compare a headless replay with the run's steps.parquet: max |dx| [m] and how many recorded
    (time, vehicle) rows the replay reproduced."""
    import pandas as pd

    rec = pd.read_parquet(Path(run_dir) / "steps.parquet", columns=["time_s", "vehicle_id", "x_m"])
    rep = replay_positions(export_dir)
    rec["t"] = (rec.time_s * 1000).round().astype("int64")
    rep["t"] = (rep.time_s * 1000).round().astype("int64")
    merged = rec.merge(rep, on=["t", "vehicle_id"], how="left", suffixes=("_rec", "_rep"))
    err = (merged.x_m_rep - merged.x_m_rec).abs()
    return {"recorded_rows": int(len(rec)), "replayed_rows": int(merged.x_m_rep.notna().sum()),
            "max_abs_dx_m": float(err.max()) if err.notna().any() else float("nan")}


def open_gui(export_dir: Path, delay_ms: float = 50.0, quit_on_end: bool = False, track: str | None = None) -> None:
    """Open the replay in sumo-gui (light heads, view on the front or ``track`` vehicle, see
    :class:`cosim.replay.view.Camera`) and step it to the end; returns when the user closes the window
    (or at the end with ``quit_on_end``)."""
    import traci

    from cosim.replay.view import Camera

    try:
        with Camera(export_dir, track=track, delay_ms=delay_ms, quit_on_end=quit_on_end) as cam:
            while not cam.finished:
                cam.step()
    except traci.exceptions.FatalTraCIError:
        return                       # the user closed the window
