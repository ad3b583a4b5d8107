"""`cosim export RUN_DIR DEST` and `cosim replay RUN_DIR`: a run as a self-contained SUMO folder.

The export holds what SUMO ran (``net.net.xml``, ``routes.rou.xml``, ``vtypes.add.xml``), SUMO's own
trajectory record of the run (``fcd.xml``), and two configurations:

``run.sumocfg``
    plain SUMO with the run's routes. For the ``sumo`` and ``glosa`` controllers this *is* the run
    (glosa's device options are included); for ``ccc``/``mpc`` the speeds came from cosim, so plain
    SUMO drives its own Krauss model instead. Use ``replay.sumocfg`` to see what cosim did.
``replay.sumocfg``
    the recorded trajectories through SUMO's fcd-replay device (``device.fcd-replay.files``), the
    vTypes as an additional file, ``insertion-checks none``, and no routes. ``route-steps`` covers the
    whole run so that the device builds each vehicle's route from the whole file at once (with the
    default 200 s it extends routes late and SUMO warns "no connection to the next edge").

Time labels: the device moves each vehicle to its recorded fcd position at the start of a step, so
after a ``simulationStep()`` that moved SUMO's clock to T the positions are the recorded ones at fcd
label T - step — exactly the label convention of :mod:`cosim.plant` (steps.parquet ``time_s``).
Expected noise: SUMO warns about emergency braking in the departure step (the device resets the
speed), and the fcd file carries positions to 0.01 m.

Only this module (besides cosim.plant) talks to SUMO: through ``traci`` and the ``sumo``/``sumo-gui``
binaries, since libsumo cannot drive a GUI. The CLI handlers are the only code here that prints.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path
from xml.sax.saxutils import quoteattr

REPLAY_CFG = "replay.sumocfg"
PLAIN_CFG = "run.sumocfg"
GUI_SETTINGS = "gui-settings.xml"
COPIED = {"net.net.xml": "sumo/net.net.xml", "routes.rou.xml": "sumo/routes.rou.xml",
          "vtypes.add.xml": "sumo/vtypes.add.xml", "fcd.xml": "fcd.xml"}


class ExportError(ValueError):
    """A run folder that cannot be exported; the message says what is missing."""


# ---- export -------------------------------------------------------------------------------------
def _manifest(run_dir: Path) -> dict:
    try:
        m = json.loads((run_dir / "manifest.json").read_text())
    except (OSError, ValueError):
        raise ExportError(f"{run_dir}: not a complete run folder (no readable manifest.json)") from None
    if not m.get("complete"):
        raise ExportError(f"{run_dir}: run folder is not complete")
    for src in COPIED.values():
        if not (run_dir / src).is_file():
            raise ExportError(f"{run_dir}: missing {src} (was the run made with keep_sumo_outputs=False?)")
    return m


def write_replay_cfg(dest: Path, step_s: float, end_s: float) -> Path:
    """The fcd-replay configuration (see module docstring) [step_s, end_s in s]."""
    route_steps = max(200.0, float(int(end_s) + 1))
    path = dest / REPLAY_CFG
    path.write_text(f"""<configuration>
  <!-- Replays the recorded trajectories of fcd.xml (SUMO fcd-replay device); no routes needed. -->
  <input>
    <net-file value="net.net.xml"/>
    <additional-files value="vtypes.add.xml"/>
    <device.fcd-replay.files value="fcd.xml"/>
  </input>
  <time>
    <begin value="0"/>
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


def _write_gui_settings(dest: Path, sc) -> Path:
    """sumo-gui view (:func:`cosim.replay_view.gui_settings_xml`), opening on light 1's approach."""
    from cosim.replay_view import gui_settings_xml

    path = dest / GUI_SETTINGS
    path.write_text(gui_settings_xml(sc.corridor.speed_limit_mps, sc.corridor.signal_spacing_m / 2))
    return path


def _add_options(cfg: Path, options: dict[str, str], section: str = "controller") -> None:
    if not options:
        return
    lines = "".join(f"    <{k} value={quoteattr(v)}/>\n" for k, v in options.items())
    text = cfg.read_text().replace("</configuration>", f"  <{section}>\n{lines}  </{section}>\n</configuration>")
    cfg.write_text(text)


def _namespace(d):
    """The manifest's scenario as attributes (sc.sim.step_s, ...). Deliberately not re-validated: a run
    made under an older schema must still export."""
    from types import SimpleNamespace

    return SimpleNamespace(**{k: _namespace(v) if isinstance(v, dict) else v for k, v in d.items()})


def export_run(run_dir: Path, dest: Path) -> Path:
    """Write the self-contained SUMO folder of ``run_dir`` into ``dest`` (created); return ``dest``."""
    from cosim.replay_view import gui_only_options
    from sumo_net.build import SumoFiles, write_sumocfg

    run_dir, dest = Path(run_dir), Path(dest)
    m = _manifest(run_dir)
    sc = _namespace(m["scenario"])
    from cosim.outdir import allow_names, check_output_folder, make_dirs    # never write over a user's files

    check_output_folder(dest, allow_names({*COPIED, PLAIN_CFG, REPLAY_CFG, GUI_SETTINGS, "README.txt", "snapshots"}),
                        "a cosim export")
    make_dirs(dest)
    for name, src in COPIED.items():
        shutil.copyfile(run_dir / src, dest / name)
    files = SumoFiles(dest, dest / "net.net.xml", dest / "routes.rou.xml", dest / "vtypes.add.xml", dest / PLAIN_CFG)
    write_sumocfg(files, sc.sim.duration_s, sc.sim.step_s, sc.seed, fcd=None, tripinfo=None)
    if m["controller"] == "glosa":
        opts = {"device.glosa.probability": "1", "device.glosa.range": f"{m['controller_options']['range_m']:g}"}
        if getattr(getattr(sc, "glosa", None), "ignore_cfmodel", False):
            opts["device.glosa.ignore-cfmodel"] = "true"
        _add_options(files.config, opts)
    write_replay_cfg(dest, sc.sim.step_s, sc.sim.duration_s)
    _write_gui_settings(dest, sc)
    for cfg in (files.config, dest / REPLAY_CFG):        # the same view for both (sumo ignores gui_only)
        _add_options(cfg, gui_only_options(GUI_SETTINGS), "gui_only")
    (dest / "README.txt").write_text(
        f"Run {run_dir.name}: scenario {sc.name}, controller {m['controller']}, seed {m['seed']}.\n"
        f"  sumo-gui -c {REPLAY_CFG}   replay what cosim recorded (view: {GUI_SETTINGS}, vehicles coloured by speed)\n"
        f"  sumo-gui -c {PLAIN_CFG}      plain SUMO on the same inputs"
        + (" (= this run)\n" if m["controller"] in ("sumo", "glosa") else
           " (SUMO's Krauss driver, not the cosim controller)\n")
        + f"  cosim replay {run_dir}   the replay with light heads and the view following the front vehicle\n")
    return dest


# ---- running it ---------------------------------------------------------------------------------
def _launch(cmd: list[str], env: dict | None = None, stderr=None):
    """Start ``cmd`` (a sumo or sumo-gui command line) as a TraCI server on a free port: (process, port).
    ``stderr``: where its stderr goes (default: inherited)."""
    import subprocess

    from sumolib.miscutils import getFreeSocketPort

    port = getFreeSocketPort()
    return subprocess.Popen([*cmd, "--remote-port", str(port)], stdout=subprocess.DEVNULL, stderr=stderr,
                            env=env), port


def _attach(proc, port: int, label: str):
    """The traci connection to a server from :func:`_launch`, once it listens.

    traci.start would wait a fixed 1 s before its first retry; polling every 20 ms saves that. traci
    prints every failed attempt, so its chatter is swallowed here (sys.stdout is swapped: not from two
    threads at once, see cosim.replay_view.Camera)."""
    import contextlib
    import io

    import traci

    with contextlib.redirect_stdout(io.StringIO()):
        return traci.connect(port, numRetries=500, proc=proc, waitBetweenRetries=0.02, label=label)


def _connect(cmd: list[str], label: str, env: dict | None = None):
    """Start ``cmd`` on a free port and return its traci connection."""
    return _attach(*_launch(cmd, env), label)


def replay_positions(export_dir: Path, binary: str = "sumo", extra: tuple[str, ...] = ()):
    """Run ``replay.sumocfg`` headless through traci and return a DataFrame of every vehicle's
    front-bumper position per step: time_s (label, as steps.parquet), vehicle_id, x_m, y_m [m]."""
    import pandas as pd

    from sumo_net.build import sumo_binary

    cmd = [sumo_binary(binary), "-c", str(Path(export_dir) / REPLAY_CFG), "--no-warnings", "true", *extra]
    conn = _connect(cmd, f"replay-{os.getpid()}-{id(cmd)}")
    rows: list[tuple[float, str, float, float]] = []
    try:
        dt = conn.simulation.getDeltaT()
        while conn.simulation.getMinExpectedNumber() > 0:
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
    :class:`cosim.replay_view.Camera`) and step it to the end; returns when the user closes the window
    (or at the end with ``quit_on_end``)."""
    import traci

    from cosim.replay_view import Camera

    try:
        with Camera(export_dir, track=track, delay_ms=delay_ms, quit_on_end=quit_on_end) as cam:
            while not cam.finished:
                cam.step()
    except traci.exceptions.FatalTraCIError:
        return                       # the user closed the window


# ---- CLI ----------------------------------------------------------------------------------------
def _cmd_export(args) -> int:
    try:
        dest = export_run(Path(args.run_dir), Path(args.dest))
    except ExportError as exc:
        print(f"cosim export: error: {exc}")
        return 2
    print(f"wrote {dest}: sumo-gui -c {dest / REPLAY_CFG}  (replay)  |  sumo-gui -c {dest / PLAIN_CFG}  (plain)")
    return 0


def _run_label(run_dir: Path) -> str:
    m = json.loads((run_dir / "manifest.json").read_text())
    rng = (m.get("controller_options") or {}).get("range_m")
    return f"{m['controller']}{f' {rng:g} m' if rng else ''}, seed {m['seed']}"


def _cmd_media(args, run_dirs: list[Path], dests: list[Path]) -> int:
    """``--snapshot`` / ``--movie``: images through sumo-gui (into a virtual X server without a display)."""
    from cosim import replay_media
    from cosim.replay_view import NoDisplay

    try:
        return _media(args, run_dirs, dests, replay_media)
    except NoDisplay as exc:
        print(f"cosim replay: {exc}")
        return 2


def _media(args, run_dirs: list[Path], dests: list[Path], replay_media) -> int:
    labels = [_run_label(r) for r in run_dirs]
    if args.snapshot:
        out = Path(args.out) if args.out else dests[0] / "snapshots"
        for path in replay_media.snapshots(dests, labels, args.snapshot, out, args.track):
            print(f"wrote {path}")
    if args.movie:
        try:
            path = replay_media.movie(dests, labels, Path(args.movie), fps=args.fps, every_s=args.every,
                                      track=args.track, start_s=args.start, end_s=args.end, scale=args.scale)
        except replay_media.MediaError as exc:
            print(f"cosim replay: error: {exc}")
            return 2
        print(f"wrote {path} ({path.stat().st_size / 1e6:.2f} MB)")
    return 0


def _cmd_replay(args) -> int:
    run_dirs = [Path(r) for r in args.run_dir]
    if args.dest and len(run_dirs) > 1:
        print("cosim replay: error: --dest takes one run folder; several runs export to RUN_DIR/export each")
        return 2
    dests = [Path(args.dest)] if args.dest else [r / "export" for r in run_dirs]
    try:
        for run_dir, dest in zip(run_dirs, dests):
            export_run(run_dir, dest)
    except ExportError as exc:
        print(f"cosim replay: error: {exc}")
        return 2
    if args.headless:
        worst = 0
        for run_dir, dest in zip(run_dirs, dests):
            dev = replay_deviation(run_dir, dest)
            ok = dev["replayed_rows"] == dev["recorded_rows"] and dev["max_abs_dx_m"] <= 0.05
            print(f"headless replay of {run_dir}: {dev['replayed_rows']}/{dev['recorded_rows']} recorded positions "
                  f"reproduced, max |dx| = {dev['max_abs_dx_m']:.4f} m -> {'OK' if ok else 'MISMATCH'}")
            worst = max(worst, 0 if ok else 1)
        return worst
    if args.snapshot or args.movie:
        return _cmd_media(args, run_dirs, dests)
    if len(run_dirs) > 1:
        print("cosim replay: error: sumo-gui opens one run at a time; several runs go with --snapshot or --movie")
        return 2
    run_dir, dest = run_dirs[0], dests[0]
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        print(f"cosim replay: no display (DISPLAY is not set), so sumo-gui cannot open here.\n"
              f"  The replay folder is ready: {dest}\n"
              f"  On a machine with a display: sumo-gui -c {dest / REPLAY_CFG}\n"
              f"  Images without a display (Xvfb): cosim replay {run_dir} --snapshot 60 or --movie replay.gif\n"
              f"  To check the replay headless: cosim replay {run_dir} --headless")
        return 2
    print(f"opening sumo-gui on {dest / REPLAY_CFG} (close its window to return)")
    open_gui(dest, args.delay, args.quit_on_end, args.track)
    return 0


def register(subparsers) -> None:
    e = subparsers.add_parser("export", help="write a run as a self-contained SUMO folder (net, routes, "
                                             "vTypes, run.sumocfg, replay.sumocfg)")
    e.add_argument("run_dir", help="a run folder (runs/<scenario>/<controller>-seed<k>)")
    e.add_argument("dest", help="folder to write (created)")
    e.set_defaults(func=_cmd_export)
    r = subparsers.add_parser("replay", help="replay a run in sumo-gui (via traci and SUMO's fcd-replay device)")
    r.add_argument("run_dir", nargs="+", help="a run folder (several: one image row each, with --snapshot/--movie)")
    r.add_argument("--dest", help="where to export first (default RUN_DIR/export)")
    r.add_argument("--headless", action="store_true",
                   help="replay with `sumo` instead and check every recorded position (within 0.05 m)")
    r.add_argument("--delay", type=float, default=50.0, help="sumo-gui delay per step [ms] (default 50)")
    r.add_argument("--quit-on-end", action="store_true", help="close sumo-gui when the replay ends")
    r.add_argument("--track", metavar="VEH", help="follow this vehicle (default: the front vehicle at each moment)")
    r.add_argument("--snapshot", nargs="+", type=float, metavar="T",
                   help="write PNGs of the view at these times [s] (sumo-gui's own rendering; Xvfb without a display)")
    r.add_argument("--out", metavar="DIR", help="folder for --snapshot PNGs (default RUN_DIR/export/snapshots)")
    r.add_argument("--movie", metavar="FILE",
                   help="write an animation of the replay (.gif, or .mp4 with imageio-ffmpeg)")
    r.add_argument("--fps", type=float, default=10.0, help="movie frames per second (default 10)")
    r.add_argument("--every", type=float, default=2.0, help="simulated time between movie frames [s] (default 2)")
    r.add_argument("--start", type=float, default=0.0, help="movie start [s] (default 0)")
    r.add_argument("--end", type=float, help="movie end [s] (default: when the last vehicle has left)")
    r.add_argument("--scale", type=float, default=1.0, help="movie frame scale (default 1: ~1270 px wide)")
    r.set_defaults(func=_cmd_replay)
