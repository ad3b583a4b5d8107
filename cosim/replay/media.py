"""Snapshots and animations of exported replays, rendered by sumo-gui itself (:mod:`cosim.replay.view`).

Several runs (e.g. ``mpc`` and ``sumo`` on the same scenario and seed) can be shown together: each is
replayed in its own sumo-gui, captured at the same fcd labels, and the images are stacked one row per
run, each row with a caption (run label, time, the vehicle followed). sumo-gui's own colour legend
would sit on the road (it is drawn inside the canvas), so it is switched off here and one legend strip
under the rows gives the speed colours [m/s] and the light heads' states. GIFs are written with Pillow;
MP4 with ``imageio-ffmpeg`` (optional: ``pip install imageio-ffmpeg``), which ships its own ffmpeg.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

from cosim.replay.view import LIGHT_RGBA, SPEED_COLOURS, SUMO_RGB, XVFB_HINT, Camera, Frame, speed_scale

CAPTION_PX = 24
LEGEND_PX = 46                # the legend strip under the rows
BAR_PX = (150, 560)           # speed colour bar: left and right end [px]


class MediaError(ValueError):
    """A movie that cannot be written (unknown format, missing encoder); the message says what to do."""


def _capture(export_dir: Path, labels_s: list[float], folder: Path, track: str | None,
             x_display: str) -> list[Frame | None]:
    """One sumo-gui session: the images at the given fcd labels [s] (None where no vehicle is left)."""
    frames: list[Frame | None] = []
    with Camera(export_dir, track=track, x_display=x_display, sumo_legend=False) as cam:
        for k, t in enumerate(labels_s):
            cam.run_to(t)
            frames.append(None if cam.finished else cam.step(folder / f"f{k:05d}.png"))
        if not cam.finished:
            cam.step()               # sumo-gui writes a requested image during the next step
    return [f if f is not None and f.path.is_file() else None for f in frames]


def _caption(image, text: str):
    from PIL import Image, ImageDraw, ImageFont

    out = Image.new("RGB", (image.width, image.height + CAPTION_PX), "white")
    out.paste(image.convert("RGB"), (0, CAPTION_PX))
    draw = ImageDraw.Draw(out)
    draw.text((8, 3), text, fill="black", font=ImageFont.load_default(size=16))
    return out


def _row(frame: Frame | None, label: str, t_s: float, size: tuple[int, int]):
    from PIL import Image

    if frame is None:
        return _caption(Image.new("RGB", size, "white"), f"{label}   t = {t_s:6.1f} s   (every vehicle has left)")
    with Image.open(frame.path) as im:
        return _caption(im, f"{label}   t = {t_s:6.1f} s   following {frame.vehicle_id}   "
                            f"road x {frame.x_left_m:.0f}-{frame.x_right_m:.0f} m")


def _gradient_rgb(u: float) -> tuple[int, int, int]:
    """sumo-gui's interpolated speed colour at ``u`` in [0, 1] of the scale (SPEED_COLOURS, SUMO_RGB)."""
    stops = [SUMO_RGB[c] for c in SPEED_COLOURS]
    x = min(max(u, 0.0), 1.0) * (len(stops) - 1)
    i = min(int(x), len(stops) - 2)
    return tuple(round(a + (b - a) * (x - i)) for a, b in zip(stops[i], stops[i + 1]))


def _legend(width: int, scale: tuple[tuple[float, str], ...]):
    """The strip under the rows: the speed colour bar with its thresholds [m/s], and the light heads."""
    from PIL import Image, ImageDraw, ImageFont

    out = Image.new("RGB", (width, LEGEND_PX), "white")
    draw = ImageDraw.Draw(out)
    font = ImageFont.load_default(size=14)
    draw.text((8, 6), "vehicle speed [m/s]", fill="black", font=font)
    (x0, x1), y0, y1 = BAR_PX, 6, 20
    for x in range(x0, x1 + 1):
        draw.line([(x, y0), (x, y1)], fill=_gradient_rgb((x - x0) / (x1 - x0)))
    v_max = scale[-1][0] if scale and scale[-1][0] > 0 else 1.0
    for v, _ in scale:
        x = x0 + (x1 - x0) * v / v_max
        draw.line([(x, y1), (x, y1 + 4)], fill="black")
        draw.text((x, y1 + 5), f"{v:g}", fill="black", font=font, anchor="ma")
    x = x1 + 60
    draw.text((x, 6), "light head:", fill="black", font=font)
    x += 80
    for state, name in (("r", "red"), ("y", "yellow"), ("G", "green")):
        draw.rectangle([x, 6, x + 13, 19], fill=LIGHT_RGBA[state][:3])
        draw.text((x + 19, 6), name, fill="black", font=font)
        x += 19 + draw.textlength(name, font=font) + 18
    return out


def _stack(rows):
    from PIL import Image

    out = Image.new("RGB", (max(r.width for r in rows), sum(r.height for r in rows)), "white")
    y = 0
    for r in rows:
        out.paste(r, (0, y))
        y += r.height
    return out


def _composed(export_dirs: list[Path], labels: list[str], times_s: list[float], tmp: Path,
              track: str | None, scale: float = 1.0):
    """Yield one stacked image per time [s] (one captioned row per run). The runs render at the same
    time, each in its own sumo-gui on one X display (sumo-gui's start-up, ~1.4 s, dominates a snapshot)."""
    from concurrent.futures import ThreadPoolExecutor

    from cosim.replay.view import display

    folders = [tmp / f"run{k}" for k in range(len(export_dirs))]
    for f in folders:
        f.mkdir()
    with display() as x_display, ThreadPoolExecutor(max_workers=len(export_dirs)) as pool:
        per_run = list(pool.map(lambda d, f: _capture(Path(d), times_s, f, track, x_display), export_dirs, folders))
    size = max((_size(f.path) for frames in per_run for f in frames if f is not None), default=(1270, 160))
    legend = _legend(size[0], speed_scale(export_dirs[0]))
    for i, t in enumerate(times_s):
        img = _stack([_row(frames[i], lab, t, size) for frames, lab in zip(per_run, labels)] + [legend])
        if scale != 1.0:
            img = img.resize((round(img.width * scale), round(img.height * scale)))
        yield img


def _size(path: Path) -> tuple[int, int]:
    from PIL import Image

    with Image.open(path) as im:
        return im.size


def _palette(first):
    """A 64-colour palette from the first frame plus every speed colour (the gradient in 32 steps) and
    every light state, so that colours that appear only later (green heads, blue cars) stay exact."""
    from PIL import Image

    swatch = [_gradient_rgb(k / 32) for k in range(33)]
    swatch += [rgba[:3] for rgba in LIGHT_RGBA.values()]
    strip = Image.new("RGB", (len(swatch) * 8, 40))
    for k, rgb in enumerate(swatch):
        strip.paste(rgb, (k * 8, 0, k * 8 + 8, 40))
    both = Image.new("RGB", (max(first.width, strip.width), first.height + strip.height), "white")
    both.paste(first, (0, 0))
    both.paste(strip, (0, first.height))
    return both.quantize(colors=64, dither=Image.Dither.NONE)


def snapshots(export_dirs: list[Path], labels: list[str], times_s: list[float], out_dir: Path,
              track: str | None = None, stem: str = "replay") -> list[Path]:
    """PNGs of the replays at the fcd labels ``times_s`` [s]: ``out_dir/<stem>_t<T>s.png``, one per
    time, one row per run."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    times_s = sorted(float(t) for t in times_s)
    paths = []
    with tempfile.TemporaryDirectory() as tmp:
        for t, img in zip(times_s, _composed(export_dirs, labels, times_s, Path(tmp), track)):
            path = out_dir / f"{stem}_t{t:g}s.png"
            img.save(path, optimize=True)
            paths.append(path)
    return paths


def replay_end_s(export_dir: Path) -> float:
    """Last fcd label with a vehicle in it [s]."""
    from cosim.replay.view import fcd_front

    return max(fcd_front(Path(export_dir) / "fcd.xml")) / 1000.0


def movie(export_dirs: list[Path], labels: list[str], out_file: Path, fps: float = 10.0, every_s: float = 2.0,
          track: str | None = None, start_s: float = 0.0, end_s: float | None = None, scale: float = 1.0) -> Path:
    """An animation (``.gif`` with Pillow, ``.mp4`` with imageio-ffmpeg) of the replays from ``start_s``
    to ``end_s`` (default: until the last vehicle of any run has left) [s], one frame every ``every_s``
    of simulated time [s], played at ``fps`` frames per second; ``scale`` resizes the frames."""
    out_file = Path(out_file)
    fmt = out_file.suffix.lower()
    if fmt not in (".gif", ".mp4"):
        raise MediaError(f"{out_file}: movie format {fmt or '(none)'} not supported: use .gif or .mp4")
    writer = None
    if fmt == ".mp4":
        try:
            import imageio_ffmpeg
        except ImportError:
            raise MediaError(f"{out_file}: MP4 needs imageio-ffmpeg (pip install imageio-ffmpeg), "
                             "or write a .gif") from None
    if end_s is None:
        end_s = max(replay_end_s(d) for d in export_dirs)
    n = int((end_s - start_s) / every_s + 1e-9) + 1
    times_s = [start_s + k * every_s for k in range(n)]
    out_file.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        images = _composed(export_dirs, labels, times_s, Path(tmp), track, scale)
        if fmt == ".gif":
            from PIL import Image

            # one palette for every frame, no dithering: flat areas stay flat and frames differ little
            first = next(images)
            palette = _palette(first)
            frames = [im.quantize(palette=palette, dither=Image.Dither.NONE) for im in (first, *images)]
            frames[0].save(out_file, save_all=True, append_images=frames[1:], loop=0,
                           duration=round(1000.0 / fps), optimize=True)
        else:
            import numpy as np

            for im in images:
                if writer is None:
                    w, h = im.width // 2 * 2, im.height // 2 * 2      # yuv420p needs even sizes
                    writer = imageio_ffmpeg.write_frames(str(out_file), (w, h), fps=fps, quality=7,
                                                         macro_block_size=2)
                    writer.send(None)
                writer.send(np.ascontiguousarray(np.asarray(im)[:h, :w]))
            if writer is not None:
                writer.close()
    return out_file


def report_snapshot(runs: dict[str, Path], folder: Path, x_m: float) -> tuple[Path | None, str]:
    """The scenario report's replay image: one row per run (``runs``: label -> run folder, the first is
    the reference), all at the moment the reference run's front vehicle first reaches ``x_m`` [m].
    Returns (the PNG, a caption), or (None, why it was skipped) without a display or Xvfb."""
    import pandas as pd

    from cosim.replay.export import export_run
    from cosim.replay.view import NoDisplay

    if not os.environ.get("DISPLAY") and shutil.which("Xvfb") is None:
        return None, f"replay snapshot skipped: {NoDisplay.__doc__.split(':')[0].lower()} ({XVFB_HINT})"
    ref_label, ref = next(iter(runs.items()))
    steps = pd.read_parquet(Path(ref) / "steps.parquet", columns=["time_s", "x_m"])
    reached = steps[steps.x_m >= x_m]
    t_s = float(reached.time_s.min() if len(reached) else steps.time_s.min())
    with tempfile.TemporaryDirectory() as tmp:
        dirs = [export_run(r, Path(tmp) / f"e{k}") for k, r in enumerate(runs.values())]
        [path] = snapshots(dirs, list(runs), [t_s], folder, stem="replay")
    return path, (f"sumo-gui replay at t = {t_s:g} s, when the {ref_label} front vehicle reaches x = {x_m:g} m; "
                  "one row per controller, vehicles coloured by speed, light heads in the light's state")
