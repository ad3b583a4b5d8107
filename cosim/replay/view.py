"""The sumo-gui view of a replay: settings file, light heads, a camera on the front vehicle, snapshots
and animations, all through sumo-gui's own rendering (driven by ``traci``; libsumo has no GUI).

The view (``gui-settings.xml``, shared by ``run.sumocfg`` and ``replay.sumocfg`` through their
``gui_only`` section, so a plain ``sumo-gui -c`` lands on it too):

- vehicles coloured by speed (red 0 -> orange -> yellow -> green -> blue at v_max, with SUMO's colour
  legend) and drawn 2.5x (length and width) as boxes, so that a 5 m car is ~25 px at the window's
  600 m of road;
- lanes 2x wide, dark grey on white, SUMO's link rules at each stop line;
- a ``WINDOW_PX`` window, 50 ms per step.

On top of that, when cosim drives the GUI (``cosim replay``, snapshots, movies) a ``HEAD_M`` square
"light head" stands just above the road at every stop line, coloured each step with the light's state
(red / yellow / green; SUMO's own link rule is a 0.5 m bar, one pixel at this scale), and the camera
follows the front vehicle (largest x at that time) or a chosen one, which sits ``FRONT_AT`` of the view
width from the left. The camera reads the recorded positions from ``fcd.xml`` so that it is placed for
the very step that sumo-gui renders.

Time labels: a screenshot requested through traci is saved after the *next* ``simulationStep``; with
the fcd-replay device the positions drawn then are the fcd's at label T = clock - step (see
:mod:`cosim.replay.export`). ``Camera.step`` aims the view for that label and returns it with the image
(a :class:`Frame`). The light heads are painted after each step with the state SUMO reports then, one
step before the image is drawn (0.5 s at most).

Without a display, sumo-gui renders into a virtual X server (``Xvfb``, Debian package ``xvfb``, the one
``xvfb-run`` starts) when it exists; otherwise :class:`NoDisplay` says how to get it.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import subprocess
import tempfile
import threading
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

WINDOW_PX = (1280, 380)           # sumo-gui window [px]; the drawing canvas is ~1270 x 160 of it
VIEW_WIDTH_M = 600.0              # road shown across the canvas [m]
FRONT_AT = 0.65                   # tracked vehicle's place across the canvas (0 left, 1 right)
VEHICLE_EXAGGERATION = 2.5        # vehicle drawn 2.5x its length and width
LANE_EXAGGERATION = 2.0
HEAD_M = 16.0                     # side of a light head [m]
LIGHT_RGBA = {"r": (220, 0, 0, 255), "y": (240, 190, 0, 255), "G": (0, 160, 0, 255),
              "g": (0, 160, 0, 255), "o": (128, 128, 128, 255)}
SPEED_COLOURS = ("red", "orange", "yellow", "green", "blue")   # at 0, 1/4, 1/2, 3/4, 1 x v_max
# sumo-gui's own RGB of those names (SUMO's RGBColor; orange is 255,128,0, green 0,255,0), measured
# on its colour legend: what the media's legend strip draws.
SUMO_RGB = {"red": (255, 0, 0), "orange": (255, 128, 0), "yellow": (255, 255, 0), "green": (0, 255, 0),
            "blue": (0, 0, 255)}
XVFB_HINT = "install Debian's xvfb (apt-get install xvfb xauth) or run where DISPLAY is set"


_ATTACH_LOCK = threading.Lock()


class NoDisplay(RuntimeError):
    """No X display and no Xvfb: the message says how to get one."""


# ---- the settings file --------------------------------------------------------------------------
def gui_settings_xml(speed_limit_mps: float, center_x_m: float, delay_ms: float = 50.0, center_y_m: float = 0.0,
                     net_width_m: float = 5800.0) -> str:
    """The ``gui-settings.xml`` text: speed colours up to ``speed_limit_mps`` [m/s], the start view
    centred at (``center_x_m``, ``center_y_m``) [m] of a net ``net_width_m`` wide [m] (zoom: about
    ``VIEW_WIDTH_M`` across the canvas)."""
    stops = "".join(f'        <entry color="{c}" threshold="{speed_limit_mps * k / 4:.2f}"/>\n'
                    for k, c in enumerate(SPEED_COLOURS))
    # sumo-gui's zoom 100 shows the whole net's boundary; the canvas is ~1270 px wide.
    return f"""<viewsettings>
  <!-- cosim: vehicles coloured by speed [m/s] (legend on the left), drawn {VEHICLE_EXAGGERATION:g}x. -->
  <scheme name="cosim">
    <opengl antialiase="1"/>
    <background backgroundColor="white" showGrid="0"/>
    <edges laneEdgeMode="0" widthExaggeration="{LANE_EXAGGERATION:g}" showLinkRules="1" laneShowBorders="0">
      <colorScheme name="uniform">
        <entry color="110,110,110" name="road"/>
      </colorScheme>
    </edges>
    <vehicles vehicleMode="8" vehicleQuality="1" vehicle_exaggeration="{VEHICLE_EXAGGERATION:g}"
              vehicle_constantSize="0">
      <colorScheme name="by speed" interpolated="1">
{stops}      </colorScheme>
    </vehicles>
    <legend showSizeLegend="0" showColorLegend="0" showVehicleColorLegend="1"/>
  </scheme>
  <viewport zoom="{_zoom_for(VIEW_WIDTH_M, net_width_m):.0f}" x="{center_x_m:g}" y="{center_y_m:g}"/>
  <delay value="{delay_ms:g}"/>
</viewsettings>
"""


def _zoom_for(width_m: float, net_width_m: float = 5800.0) -> float:
    """sumo-gui zoom that shows ``width_m`` of a net ``net_width_m`` wide (zoom 100 = whole net)."""
    return 100.0 * net_width_m / width_m


def speed_scale(export_dir: Path) -> tuple[tuple[float, str], ...]:
    """(threshold [m/s], colour name) of the view's speed colours, from an export's ``gui-settings.xml``."""
    root = ET.parse(Path(export_dir) / "gui-settings.xml").getroot()
    return tuple((float(e.get("threshold")), e.get("color")) for e in root.find("scheme/vehicles/colorScheme"))


def gui_only_options(settings_name: str) -> dict[str, str]:
    """The ``gui_only`` options both exported configurations carry (sumo ignores them)."""
    return {"gui-settings-file": settings_name, "window-size": f"{WINDOW_PX[0]},{WINDOW_PX[1]}"}


# ---- display ------------------------------------------------------------------------------------
@contextlib.contextmanager
def display():
    """Yield the X display for sumo-gui: ``$DISPLAY`` when set, else a private ``Xvfb`` server (Debian
    package ``xvfb``, the server behind ``xvfb-run``) started here and stopped on exit. One server
    serves every sumo-gui of a snapshot or movie, so several can render at once. ``Xvfb -displayfd``
    picks a free display number and reports it once it accepts clients (no polling, no race between
    concurrent ``xvfb-run -a``). Raises :class:`NoDisplay` when neither exists."""
    if os.environ.get("DISPLAY"):
        yield os.environ["DISPLAY"]
        return
    xvfb = shutil.which("Xvfb")
    if xvfb is None:
        raise NoDisplay(f"no display (DISPLAY is not set) and no Xvfb: {XVFB_HINT}")
    read_fd, write_fd = os.pipe()
    proc = subprocess.Popen([xvfb, "-displayfd", str(write_fd), "-nolisten", "tcp", "-screen", "0",
                             f"{WINDOW_PX[0] + 320}x{WINDOW_PX[1] + 400}x24"], pass_fds=(write_fd,),
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    os.close(write_fd)
    with os.fdopen(read_fd) as pipe:
        number = pipe.readline().strip()
    try:
        if not number:
            raise NoDisplay(f"Xvfb did not start: {proc.communicate(timeout=10)[1].decode(errors='replace')[-300:]}")
        yield f":{number}"
    finally:
        if proc.poll() is None:
            proc.terminate()
            proc.wait(timeout=10)


# ---- the recorded front vehicle -----------------------------------------------------------------
def fcd_front(fcd_path: Path, track: str | None = None) -> dict[int, tuple[str, float, float]]:
    """Per fcd label [ms]: (vehicle id, x, y [m]) of the tracked vehicle, or of the front vehicle (the
    largest x) when ``track`` is None or not in the network at that time."""
    out: dict[int, tuple[str, float, float]] = {}
    for ts in ET.parse(fcd_path).getroot().iter("timestep"):
        vs = [(v.get("id"), float(v.get("x")), float(v.get("y"))) for v in ts.iter("vehicle")]
        if not vs:
            continue
        chosen = [v for v in vs if v[0] == track] or [max(vs, key=lambda v: v[1])]
        out[round(float(ts.get("time")) * 1000)] = chosen[0]
    return out


# ---- driving sumo-gui ---------------------------------------------------------------------------
@dataclass
class Frame:
    """One saved image: the fcd label it shows [s], the vehicle followed, and the view's x range [m]."""
    path: Path
    time_s: float
    vehicle_id: str
    x_left_m: float
    x_right_m: float


class Camera:
    """sumo-gui on an exported folder, driven step by step through traci: light heads coloured by
    state, the view on the front (or tracked) vehicle. Use as a context manager."""

    def __init__(self, export_dir: Path, cfg: str = "replay.sumocfg", track: str | None = None,
                 delay_ms: float = 0.0, quit_on_end: bool = True, x_display: str | None = None,
                 sumo_legend: bool = True):
        self.export_dir = Path(export_dir)
        self.sumo_legend = sumo_legend       # False: sumo-gui draws no colour legend (the media draw their own)
        self.x_display = x_display           # e.g. ":5" from display(); None: the inherited environment
        self.cfg, self.track, self.delay_ms, self.quit_on_end = cfg, track, delay_ms, quit_on_end
        self.front = fcd_front(self.export_dir / "fcd.xml", track)
        self.conn = None
        self.view = "View #0"

    def __enter__(self) -> Camera:
        from cosim.replay.traci_link import attach, launch
        from sumo_net.build import sumo_binary

        cmd = [sumo_binary("sumo-gui"), "-c", str(self.export_dir / self.cfg),
               "--start", "--delay", f"{self.delay_ms:g}", "--no-warnings", "true",
               *(["--quit-on-end"] if self.quit_on_end else [])]
        self._settings = None
        if not self.sumo_legend:             # the export's view without sumo-gui's legend, in a temp file
            text = (self.export_dir / "gui-settings.xml").read_text()
            self._settings = tempfile.NamedTemporaryFile("w", suffix=".xml", delete=False)
            self._settings.write(text.replace('showVehicleColorLegend="1"', 'showVehicleColorLegend="0"'))
            self._settings.close()
            cmd += ["--gui-settings-file", self._settings.name]
        env = None if self.x_display is None else {**os.environ, "DISPLAY": self.x_display}
        # sumo-gui's stderr (font-configuration chatter from the wheel's own fontconfig) is kept and
        # shown only if it fails to start
        self._stderr = tempfile.TemporaryFile()
        proc, port = launch(cmd, env, self._stderr)    # sessions in several threads start together ...
        try:
            with _ATTACH_LOCK:                          # ... and attach one by one (traci's stdout swap)
                self.conn = attach(proc, port, f"camera-{os.getpid()}-{id(self)}")
        except Exception as exc:
            self._stderr.seek(0)
            tail = self._stderr.read().decode(errors="replace").strip().splitlines()[-3:]
            self._stderr.close()
            if self._settings is not None:
                os.unlink(self._settings.name)
            raise RuntimeError(f"sumo-gui did not start ({exc}): {' | '.join(tail)}") from None
        self._wait_for_canvas()
        self.step_s = self.conn.simulation.getDeltaT()
        self.tls = self.conn.trafficlight.getIDList()
        for tl in self.tls:
            x, y = self.conn.junction.getPosition(tl)
            y0 = y + 2.0 * LANE_EXAGGERATION
            square = [(x - HEAD_M, y0), (x, y0), (x, y0 + HEAD_M), (x - HEAD_M, y0 + HEAD_M)]
            self.conn.polygon.add(f"head {tl}", square, LIGHT_RGBA["o"], fill=True, layer=10)
        (x0, _), (x1, _) = self.conn.gui.getBoundary(self.view)
        self.conn.gui.setZoom(self.view, self.conn.gui.getZoom(self.view) * (x1 - x0) / VIEW_WIDTH_M)
        self._paint_lights()
        return self

    def _wait_for_canvas(self, timeout_s: float = 10.0) -> None:
        """Return once sumo-gui has laid out its drawing canvas (its view boundary is about as wide
        as the window, not the 1x1 px of a canvas not yet mapped: a screenshot then is 1x1 px).
        There is no event for this over traci, so it polls every 20 ms (bounded by ``timeout_s``)."""
        import time

        t_end = time.monotonic() + timeout_s
        while time.monotonic() < t_end:
            (x0, y0), (x1, y1) = self.conn.gui.getBoundary(self.view)
            if (x1 - x0) > 2.0 * (y1 - y0) > 0:
                return
            time.sleep(0.02)

    def __exit__(self, *exc) -> None:
        try:
            self.conn.close()
        except Exception:             # sumo-gui already gone (window closed)
            pass
        self._stderr.close()
        if self._settings is not None:
            os.unlink(self._settings.name)

    @property
    def time_s(self) -> float:
        """SUMO's clock [s]; the positions shown are the fcd's at label time_s - step_s."""
        return self.conn.simulation.getTime()

    @property
    def finished(self) -> bool:
        """Every vehicle has left, or the record has ended (a run cut at its end leaves vehicles in the
        network, which SUMO under traci would keep driving)."""
        if self.conn.simulation.getMinExpectedNumber() <= 0:
            return True
        return bool(self.front) and self.time_s - self.step_s > max(self.front) / 1000.0 + 1e-9

    def _paint_lights(self) -> None:
        for tl in self.tls:
            state = self.conn.trafficlight.getRedYellowGreenState(tl)[:1]
            self.conn.polygon.setColor(f"head {tl}", LIGHT_RGBA.get(state, LIGHT_RGBA["o"]))

    def _aim(self, label_ms: int) -> tuple[str, float, float] | None:
        """Centre the view for the frame that shows fcd label ``label_ms``; return the (vehicle, left,
        right) it will show, or None when no vehicle is recorded then."""
        f = self.front.get(label_ms)
        if f is None:
            return None
        vid, x, y = f
        (x0, _), (x1, _) = self.conn.gui.getBoundary(self.view)
        width = x1 - x0
        cx = x + (0.5 - FRONT_AT) * width
        self.conn.gui.setOffset(self.view, cx, y)
        return vid, cx - width / 2, cx + width / 2

    def step(self, shot: Path | None = None) -> Frame | None:
        """One simulation step with the view aimed at the vehicle of the step's label; with ``shot``,
        sumo-gui saves that step's image there (returned as a Frame)."""
        label_ms = round(self.time_s * 1000)           # after this step the fcd label is the old clock
        aim = self._aim(label_ms)
        if shot is not None and aim is not None:
            self.conn.gui.screenshot(self.view, str(shot))
        self.conn.simulationStep()
        self._paint_lights()
        if shot is None or aim is None:
            return None
        return Frame(Path(shot), label_ms / 1000.0, *aim)

    def run_to(self, label_s: float) -> None:
        """Advance (in one traci call, so sumo-gui need not draw every step) until the next step's image
        shows fcd label ``label_s`` [s]."""
        if self.time_s < label_s - 1e-9 and not self.finished:
            self.conn.simulationStep(label_s)
            self._paint_lights()
