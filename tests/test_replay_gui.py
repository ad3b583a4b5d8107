"""The replay in a real sumo-gui (in a virtual X server, Xvfb, without a display): the image it renders shows every
vehicle where fcd.xml puts it, coloured by its recorded speed, and the light heads in the light's state;
`cosim replay --snapshot/--movie` write the files; without any display it says how to get one."""

from __future__ import annotations

import argparse
import os
import shutil

import numpy as np
import pytest

from cosim.replay.export import export_run
from cosim.replay.command import register
from cosim.replay.view import LIGHT_RGBA, SPEED_COLOURS, VEHICLE_EXAGGERATION, Camera, display
from cosim.runner import run_once
from tests.conftest import small

HAVE_DISPLAY = bool(os.environ.get("DISPLAY") or shutil.which("Xvfb"))
needs_gui = pytest.mark.skipif(not HAVE_DISPLAY, reason="no DISPLAY and no Xvfb: sumo-gui cannot render "
                               "here (install Debian's xvfb and xauth; .ci/run does)")
NAMED_RGB = {"red": (255, 0, 0), "orange": (255, 165, 0), "yellow": (255, 255, 0), "green": (0, 255, 0),
             "blue": (0, 0, 255)}


@pytest.fixture(scope="module")
def run(corridor8, tmp_path_factory):
    sc = small(corridor8, **{"platoon.vehicles": 3})
    return run_once(sc, "sumo", tmp_path_factory.mktemp("gui") / "sumo").out_dir


@pytest.fixture(scope="module")
def export(run, tmp_path_factory):
    return export_run(run, tmp_path_factory.mktemp("gui-export") / "exp")


def _fcd(export_dir, label_s):
    import xml.etree.ElementTree as ET

    for ts in ET.parse(export_dir / "fcd.xml").getroot().iter("timestep"):
        if abs(float(ts.get("time")) - label_s) < 1e-6:
            return {v.get("id"): (float(v.get("x")), float(v.get("speed"))) for v in ts.iter("vehicle")}
    raise AssertionError(f"no fcd label {label_s}")


def _speed_rgb(speed_mps, v_max_mps=20.0):
    """SPEED_COLOURS interpolated as sumo-gui does (stops at 0, 1/4, ... 1 x v_max)."""
    u = min(max(speed_mps / v_max_mps, 0.0), 1.0) * (len(SPEED_COLOURS) - 1)
    k = min(int(u), len(SPEED_COLOURS) - 2)
    a, b = np.array(NAMED_RGB[SPEED_COLOURS[k]]), np.array(NAMED_RGB[SPEED_COLOURS[k + 1]])
    return a + (b - a) * (u - k)


def _cli(argv):
    p = argparse.ArgumentParser()
    register(p.add_subparsers(dest="command", required=True))
    args = p.parse_args(argv)
    return args.func(args)


@needs_gui
def test_snapshot_shows_each_vehicle_where_the_fcd_says_in_its_speed_colour(export, tmp_path):
    from PIL import Image

    label_s = 26.0                          # light 1 red until 30 s: the front vehicles queue at it
    with display() as x_display, Camera(export, track="v1", x_display=x_display) as cam:
        cam.run_to(label_s)
        frame = cam.step(tmp_path / "shot.png")
        cam.step()
    assert frame is not None and frame.time_s == label_s and frame.vehicle_id == "v1"
    img = np.asarray(Image.open(frame.path).convert("RGB")).astype(int)
    h, w, _ = img.shape
    assert w > 1000 and h > 150
    assert img.std() > 10 and len(np.unique(img.reshape(-1, 3), axis=0)) > 20      # not blank

    grey = (np.abs(img - 110).max(axis=2) <= 8)
    road_rows = np.where(grey[:, w // 2:].mean(axis=1) > 0.3)[0]                # the road band
    assert len(road_rows) >= 4
    band = img[road_rows.min() - 3:road_rows.max() + 4, 150:]                   # right of the legend
    vivid = (band.max(axis=2) - band.min(axis=2)) > 120
    cols = np.where(vivid.sum(axis=0) >= 3)[0] + 150

    m_per_px = (frame.x_right_m - frame.x_left_m) / w
    length_px = 5.0 * VEHICLE_EXAGGERATION / m_per_px
    recorded = _fcd(export, label_s)
    assert set(recorded) == {"v0", "v1", "v2"}
    expected = {vid: (x - frame.x_left_m) / m_per_px for vid, (x, _) in recorded.items()}
    assert abs(expected["v1"] - 0.65 * w) <= 2                                    # the tracked vehicle
    drawn = np.zeros(w, bool)
    for vid, px in expected.items():
        assert 150 < px - length_px and px < w, (vid, px)
        inside = cols[(cols >= px - length_px) & (cols <= px + 2)]
        assert len(inside) >= 0.7 * length_px, (vid, px, len(inside))           # drawn behind its front bumper
        drawn[max(0, int(px - length_px) - 5):int(px) + 3] = True          # + brake lights
        # its colour: the speed colour of its recorded speed (median over the box's middle columns)
        mid = slice(int(px - 0.7 * length_px) - 150, int(px - 0.3 * length_px) - 150)
        pix = band[:, mid][vivid[:, mid]]
        assert np.abs(np.median(pix, axis=0) - _speed_rgb(recorded[vid][1])).max() <= 45, (vid, recorded[vid][1])
    for x_line_m in (500.0, 1000.0, 1500.0):                                    # SUMO's 1-px link rules
        c = int((x_line_m - frame.x_left_m) / m_per_px)
        drawn[max(c - 3, 0):max(c + 4, 0)] = True
    stray = [int(c) for c in cols if not drawn[c]]
    assert not stray, f"vehicle colours where no vehicle is recorded: columns {stray[:10]}"

    # light 1 (x = 500 m) is red: its head is a red square above the stop line
    px = int((500.0 - frame.x_left_m) / m_per_px)
    above = img[:road_rows.min() - 2, max(px - 40, 0):px + 2].reshape(-1, 3)
    red = np.array(LIGHT_RGBA["r"][:3])
    assert (np.abs(above - red).max(axis=1) <= 20).sum() > 200


@needs_gui
def test_cli_writes_snapshots_and_a_gif_of_two_runs(run, tmp_path, capsys):
    from PIL import Image

    gif = tmp_path / "m.gif"
    code = _cli(["replay", str(run), str(run), "--snapshot", "10", "40", "--out", str(tmp_path / "s"),
                 "--movie", str(gif), "--start", "10", "--end", "30", "--every", "5", "--fps", "4", "--scale", "0.5"])
    assert code == 0, capsys.readouterr().out
    pngs = sorted((tmp_path / "s").glob("*.png"))
    assert [p.name for p in pngs] == ["replay_t10s.png", "replay_t40s.png"]
    with Image.open(pngs[0]) as one, Image.open(gif) as anim:
        assert one.height > 2 * 150                                             # two rows, one per run
        assert anim.n_frames == 5                                               # 10, 15, ..., 30 s
        assert anim.info["duration"] == 250                                     # 4 frames per second
        assert abs(anim.width - one.width / 2) <= 1


def test_media_without_any_display_say_how_to_get_one(run, tmp_path, monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setenv("PATH", str(tmp_path))                                  # no Xvfb on it
    code = _cli(["replay", str(run), "--dest", str(tmp_path / "e"), "--snapshot", "10"])
    out = capsys.readouterr().out.strip()
    assert code == 2
    assert len(out.splitlines()) == 1 and "xvfb" in out and "DISPLAY" in out


def test_both_configurations_open_on_the_same_view(export):
    import xml.etree.ElementTree as ET

    for cfg in ("replay.sumocfg", "run.sumocfg"):
        gui = ET.parse(export / cfg).getroot().find("gui_only")
        assert gui.find("gui-settings-file").get("value") == "gui-settings.xml", cfg
        assert gui.find("window-size").get("value") == "1280,380", cfg
    view = ET.parse(export / "gui-settings.xml").getroot()
    vehicles = view.find("scheme/vehicles")
    assert vehicles.get("vehicleMode") == "8"                                   # sumo-gui's "by speed"
    stops = [float(e.get("threshold")) for e in vehicles.find("colorScheme")]
    assert stops == [0.0, 5.0, 10.0, 15.0, 20.0]                                # up to v_max = 20 m/s


@needs_gui
def test_mp4_has_one_frame_per_step_of_the_chosen_interval(run, tmp_path):
    imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg", reason="MP4 needs the optional imageio-ffmpeg "
                                         "(pip install imageio-ffmpeg); GIFs are tested without it")
    from cosim.replay.media import movie

    path = movie([export_run(run, tmp_path / "e")], ["sumo"], tmp_path / "m.mp4", fps=5, every_s=4.0,
                 start_s=0.0, end_s=20.0, scale=0.5)
    frames, secs = imageio_ffmpeg.count_frames_and_secs(str(path))
    assert frames == 6 and abs(secs - 6 / 5) < 0.25
