"""`cosim export RUN_DIR DEST` and `cosim replay RUN_DIR ...`: the commands over :mod:`cosim.replay.export`,
:mod:`cosim.replay.view` and :mod:`cosim.replay.media`. Only this module of the replay prints."""

from __future__ import annotations

import json
import os
from pathlib import Path

from cosim.replay import media as replay_media
from cosim.replay.export import (
    PLAIN_CFG, REPLAY_CFG, ExportError, export_run, exported_files, open_gui, replay_deviation
)
from cosim.replay.view import NoDisplay


def _cmd_export(args) -> int:
    try:
        dest = export_run(Path(args.run_dir), Path(args.dest))
    except ExportError as exc:
        print(f"cosim export: error: {exc}")
        return 2
    files = exported_files(dest)
    print(f"wrote {len(files)} files to {dest}: {', '.join(files)}")
    print(f"  sumo-gui -c {dest / REPLAY_CFG}   replay what cosim recorded")
    print(f"  sumo-gui -c {dest / PLAIN_CFG}      plain SUMO on the same inputs")
    return 0


def _run_label(run_dir: Path) -> str:
    m = json.loads((run_dir / "manifest.json").read_text())
    rng = (m.get("controller_options") or {}).get("range_m")
    return f"{m['controller']}{f' {rng:g} m' if rng else ''}, seed {m['seed']}"


def _cmd_media(args, run_dirs: list[Path], dests: list[Path]) -> int:
    """``--snapshot`` / ``--movie``: images through sumo-gui (into a virtual X server without a display)."""
    try:
        return _media(args, run_dirs, dests)
    except NoDisplay as exc:
        print(f"cosim replay: {exc}")
        return 2


def _media(args, run_dirs: list[Path], dests: list[Path]) -> int:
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
