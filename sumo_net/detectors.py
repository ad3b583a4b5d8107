"""Queue sensors for SUMO's queue-aware GLOSA (``device.glosa.use-queue``): plain data in, XML out.

How SUMO 1.28 finds the queue (MSDevice_GLOSA::notifyMove): the device asks the light's *logic*,
``getTLQueueLength(lane before the link)``. Only ``MSDelayBasedTrafficLightLogic`` answers it, with the
``getEstimateQueueLength()`` of its E2 lane-area detector on that lane (metres from the detector's end
to the back of the last halting vehicle); every other logic (static, actuated, NEMA) returns 0. So a
static light needs two things, both written here into one additional file of the run:

1. one ``laneAreaDetector`` per incoming lane of every light, ending at the stop line (``endPos`` = the
   lane's length) and covering the whole lane: the queue estimate is measured from the detector's end,
   and a queue longer than the detector is cut at its start, so the detector must reach back at least
   as far as the longest queue GLOSA can face (at most the device's range, and the lane);
2. a ``delay_based`` copy of the light's static program (same phases, same offset, ``minDur`` =
   ``maxDur`` = ``duration``: a delay-based phase is never prolonged past ``maxDur``, so the timing is
   the static one) that names those detectors by lane (``<param key="LANE_ID" value="DETECTOR_ID"/>``,
   MSDelayBasedTrafficLightLogic::init). Loaded last, the copy is the light's active program.

Lights whose program is not static (actuated, NEMA, ...) keep it: converting them would change when
they switch. They are listed in :attr:`QueueSensors.kept`, and use-queue reads 0 there. Nothing is
written into the user's files: the caller gives the output path (in the run's ``sumo/`` folder).

A crash to steer around: with use-queue, a device approaching a green link asks
``MSDevice_GLOSA::timeGreen``, which walks back through ``phases[(cur - i) % n]``; in C++ that index is
negative once the walk passes phase 0 while every phase down to 0 is green for the link, and SUMO 1.28
dies of a segmentation fault (the arterial: exit 139 within 5 s, with or without these sensors). The
walk stops at a phase that is not green for the link, so a program whose phase 0 is green for no link
is safe. The delay_based copies are rotated to start at such a phase (offset moved by the durations
skipped: the same state at every time). A light that keeps its own program, or has no such phase, and
is green in phase 0 is listed in :attr:`QueueSensors.unsafe`; the caller refuses to run use-queue there.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import quoteattr

from sumo_net.routes_xml import open_xml
from sumo_net.spec import InputError

PROGRAM_ID = "cosim_queue"          # programID of the delay_based copies
DETECTOR_PREFIX = "cosimq_"         # laneAreaDetector ids: DETECTOR_PREFIX + lane id
SENSORS_FILE = "glosa_queue.add.xml"   # beside the run's own config, in its sumo folder


@dataclass(frozen=True)
class LaneDetector:
    """One E2 detector ending at a light's stop line."""

    detector_id: str
    lane_id: str
    length_m: float
    """the lane's length = the detector's length [m]"""


@dataclass(frozen=True)
class QueueProgram:
    """A static program copied as ``delay_based`` with fixed phases."""

    tls_id: str
    offset_s: str
    phases: tuple[tuple[str, str], ...]
    """(state, duration [s] as written in the net) of each phase, in order"""
    lane_ids: tuple[str, ...]
    """incoming lanes of the light, each named to its detector"""


@dataclass(frozen=True)
class QueueSensors:
    """What :func:`plan` found in a network: detectors, converted programs and the lights kept as they are."""

    detectors: tuple[LaneDetector, ...]
    programs: tuple[QueueProgram, ...]
    kept: tuple[tuple[str, str], ...]
    """(tls id, program type) of each light left as it is (use-queue reads 0 there)"""
    unsafe: tuple[str, ...] = ()
    """lights whose active program is green for a link in phase 0: SUMO 1.28's use-queue crashes (module doc)"""
    rotated: tuple[str, ...] = ()
    """``tlLogic`` XML of kept (non-static) programs that were green in phase 0, rotated as they are"""


def _active_programs(net_file: Path, additional_files) -> dict[str, ET.Element]:
    """The program each light runs: the last ``tlLogic`` loaded for it (net first, then additionals)."""
    out: dict[str, ET.Element] = {}
    for path in (net_file, *additional_files):
        try:
            with open_xml(Path(path)) as fh:             # SUMO reads .xml.gz nets and additionals alike
                root = ET.parse(fh).getroot()
        except (ET.ParseError, OSError, EOFError):
            continue                     # not ours to check: SUMO reports a broken additional file itself
        for tl in root.iter("tlLogic"):
            out[tl.get("id")] = tl
    return out


def plan(net_file: Path, additional_files=()) -> QueueSensors:
    """The queue sensors of ``net_file`` (and the ``tlLogic`` programs of ``additional_files``, which
    SUMO loads after the net, so the last one per light is the active one)."""
    with open_xml(Path(net_file)) as fh:                 # a user's net may be gzipped (.net.xml.gz)
        net = ET.parse(fh).getroot()
    lane_len = {ln.get("id"): float(ln.get("length")) for e in net.iter("edge") if e.get("function") != "internal"
                for ln in e.iter("lane")}
    incoming: dict[str, list[str]] = {}
    for c in net.iter("connection"):
        tl = c.get("tl")
        lane = f"{c.get('from')}_{c.get('fromLane')}"
        if tl and lane in lane_len and lane not in incoming.setdefault(tl, []):
            incoming[tl].append(lane)
    detectors, programs, kept, unsafe, rotated = [], [], [], [], []
    for tls_id, logic in sorted(_active_programs(net_file, additional_files).items()):
        lanes = tuple(incoming.get(tls_id, ()))
        kind = logic.get("type", "static")
        phases = tuple((p.get("state"), p.get("duration")) for p in logic.iter("phase"))
        if kind != "static" or not lanes:
            if phases and _has_green(phases[0][0]):
                copy = rotated_copy(logic)
                if copy is None:
                    unsafe.append(tls_id)
                else:
                    rotated.append(copy)
            kept.append((tls_id, kind))
            continue
        phases, offset = rotate_to_no_green(phases, logic.get("offset", "0"))
        if _has_green(phases[0][0]):
            unsafe.append(tls_id)
        programs.append(QueueProgram(tls_id, offset, phases, lanes))
        detectors += [LaneDetector(DETECTOR_PREFIX + ln, ln, lane_len[ln]) for ln in lanes]
    return QueueSensors(tuple(detectors), tuple(programs), tuple(kept), tuple(unsafe), tuple(rotated))


def rotated_copy(logic: ET.Element) -> str | None:
    """A kept program (actuated, ...) with its phases rotated by :func:`rotate_to_no_green`, the same type,
    parameters and phase attributes, programID :data:`PROGRAM_ID`; None when it cannot be rotated (a phase
    names its ``next`` phases by index, or no phase is green for no link)."""
    phases = list(logic.iter("phase"))
    if any(p.get("next") is not None for p in phases):
        return None
    k = next((i for i, p in enumerate(phases) if not _has_green(p.get("state"))), 0)
    if k == 0:
        return None
    shift_s = sum(float(p.get("duration")) for p in phases[:k])
    offset = f"{float(logic.get('offset', '0')) + shift_s:g}"
    el = ET.Element("tlLogic", dict(logic.attrib, programID=PROGRAM_ID, offset=offset))
    for child in logic:
        if child.tag != "phase":
            el.append(child)
    for ph in phases[k:] + phases[:k]:
        el.append(ph)
    ET.indent(el, space="    ", level=1)
    return "    " + ET.tostring(el, encoding="unicode").strip()


def _has_green(state: str) -> bool:
    return "G" in state or "g" in state


def rotate_to_no_green(phases: tuple[tuple[str, str], ...], offset_s: str) -> tuple[tuple, str]:
    """``phases`` started at the first phase that is green for no link, and the offset that keeps every
    state at the same time: phase k of the old program starts at offset + the durations before it [s].
    Unchanged when phase 0 already is such a phase, or when there is none."""
    k = next((i for i, (state, _) in enumerate(phases) if not _has_green(state)), 0)
    if k == 0:
        return phases, offset_s
    shift_s = sum(float(d) for _, d in phases[:k])
    return phases[k:] + phases[:k], f"{float(offset_s) + shift_s:g}"


def to_xml(sensors: QueueSensors) -> str:
    """The additional file: detectors first (the delay_based logics look them up when they load)."""
    q = quoteattr
    lines = ["<additional>"]
    for d in sensors.detectors:
        lines.append(f"    <laneAreaDetector id={q(d.detector_id)} lane={q(d.lane_id)} pos=\"0\" "
                     f"endPos=\"{d.length_m:.2f}\" period=\"86400\" file=\"NUL\"/>")
    lines += list(sensors.rotated)
    for p in sensors.programs:
        lines.append(f"    <tlLogic id={q(p.tls_id)} type=\"delay_based\" programID=\"{PROGRAM_ID}\" "
                     f"offset={q(p.offset_s)}>")
        lines += [f"        <param key={q(ln)} value={q(DETECTOR_PREFIX + ln)}/>" for ln in p.lane_ids]
        lines += [f"        <phase duration={q(dur)} minDur={q(dur)} maxDur={q(dur)} state={q(state)}/>"
                  for state, dur in p.phases]
        lines.append("    </tlLogic>")
    lines.append("</additional>")
    return "\n".join(lines) + "\n"


def write(sensors: QueueSensors, path: Path) -> Path:
    """Write :func:`to_xml` to ``path`` (inside the run's own folder) atomically and return it."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(to_xml(sensors))
    tmp.replace(path)
    return path


def config_additionals(sumocfg: Path) -> tuple[Path, ...]:
    """The ``additional-files`` a ``.sumocfg`` loads, as absolute paths (relative ones are relative to it)."""
    root = ET.parse(sumocfg).getroot()
    out: list[Path] = []
    for el in root.iter("additional-files"):
        for part in (el.get("value") or "").replace(";", ",").split(","):
            if part.strip():
                p = Path(part.strip())
                out.append(p if p.is_absolute() else (Path(sumocfg).parent / p).resolve())
    return tuple(out)


def sensor_options(sumocfg: Path, net_file: Path) -> tuple[QueueSensors, list[str]]:
    """Plan the sensors of the run config ``sumocfg`` (its net and additional files), write them as
    :data:`SENSORS_FILE` beside it, and return them with the SUMO option that loads them after the
    config's own additional files. :class:`InputError` (one line: the net and the lights) where use-queue
    would crash SUMO 1.28 (:attr:`QueueSensors.unsafe`); nothing is written then."""
    own = config_additionals(sumocfg)
    sensors = plan(net_file, own)
    if sensors.unsafe:
        kinds = dict(sensors.kept)
        lights = ", ".join(f"{t} ({kinds.get(t, 'static')})" for t in sensors.unsafe)
        raise InputError(f"{net_file}: device.glosa.use-queue (controller glosa_queue) needs every light's "
                         f"phase 0 to be green for no link (SUMO 1.28 crashes in MSDevice_GLOSA::timeGreen "
                         f"otherwise, sumo_net.detectors); not so at {lights}")
    path = write(sensors, Path(sumocfg).parent / SENSORS_FILE)
    return sensors, ["--additional-files", ",".join(str(p) for p in (*own, path))]
