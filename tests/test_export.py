"""`cosim export` / `cosim replay`: the exported folder loads in real SUMO and the fcd replay reproduces
every recorded position (within 0.05 m at every step)."""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from cosim.replay.export import PLAIN_CFG, REPLAY_CFG, export_run, replay_deviation
from cosim.replay.command import register
from cosim.runner import run_once
from cosim.settings.config import load_scenario
from sumo_net.build import sumo_binary
from sumo_net.detectors import SENSORS_FILE
from tests.conftest import ROOT, small
from tests.user_net import write_user_scenario


@pytest.fixture(scope="module")
def runs(corridor8, shared_run):
    sc = small(corridor8)
    return {c: shared_run(sc, c).out_dir for c in ("sumo", "ccc", "glosa", "glosa_queue")}


def _cli(argv):
    p = argparse.ArgumentParser()
    register(p.add_subparsers(dest="command", required=True))
    args = p.parse_args(argv)
    return args.func(args)


def _sumo(cfg, *extra):
    return subprocess.run([sumo_binary("sumo"), "-c", str(cfg), "--no-step-log", "true", *extra],
                          capture_output=True, text=True, timeout=60)


@pytest.mark.parametrize("controller", ["sumo", "ccc"])
def test_replay_reproduces_every_recorded_position(runs, controller, tmp_path):
    dest = export_run(runs[controller], tmp_path / "exp")
    for name in ("net.net.xml", "routes.rou.xml", "vtypes.add.xml", "fcd.xml", PLAIN_CFG, REPLAY_CFG):
        assert (dest / name).is_file(), name
    dev = replay_deviation(runs[controller], dest)
    assert dev["recorded_rows"] > 100
    assert dev["replayed_rows"] == dev["recorded_rows"]      # every (time, vehicle) of steps.parquet
    assert dev["max_abs_dx_m"] <= 0.05


@pytest.mark.parametrize("controller", ["sumo", "glosa", "glosa_queue"])
def test_exported_configs_load_without_errors_and_plain_sumo_is_the_run(runs, controller, tmp_path):
    dest = export_run(runs[controller], tmp_path / "exp")
    if controller == "glosa_queue":       # SUMO's queue-aware GLOSA reads the run's E2 sensors
        assert (dest / SENSORS_FILE).is_file() and SENSORS_FILE in (dest / PLAIN_CFG).read_text()
        assert 'device.glosa.use-queue value="true"' in (dest / PLAIN_CFG).read_text()
        assert "= this run" in (dest / "README.txt").read_text()
    for cfg in (REPLAY_CFG, PLAIN_CFG):
        proc = _sumo(dest / cfg)
        assert proc.returncode == 0, proc.stderr
        assert "Error" not in proc.stderr, proc.stderr
    # the plain config of a `sumo` or `glosa` run is that run: same trajectories as SUMO recorded them
    proc = _sumo(dest / PLAIN_CFG, "--fcd-output", str(tmp_path / "again.xml"))
    assert proc.returncode == 0, proc.stderr

    def positions(path):
        return {(ts.get("time"), v.get("id")): float(v.get("x")) for ts in ET.parse(path).getroot()
                for v in ts}

    rec, again = positions(dest / "fcd.xml"), positions(tmp_path / "again.xml")
    assert rec.keys() == again.keys()
    assert max(abs(rec[k] - again[k]) for k in rec) <= 0.01


def test_replay_without_display_says_so_and_fails(runs, tmp_path, monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    code = _cli(["replay", str(runs["ccc"]), "--dest", str(tmp_path / "r")])
    out = capsys.readouterr().out
    assert code != 0
    assert "no display" in out and "DISPLAY" in out
    assert (tmp_path / "r" / REPLAY_CFG).is_file()           # the folder is still written, for elsewhere


def test_export_of_a_folder_that_is_not_a_run_fails_cleanly(tmp_path, capsys):
    (tmp_path / "half").mkdir()
    assert _cli(["export", str(tmp_path / "half"), str(tmp_path / "out")]) == 2
    assert "not a complete run folder" in capsys.readouterr().out


# ---- every run `cosim run` can make: the shipped arterial and a user's own .sumocfg (issue 30) ---------
ARTERIAL = ROOT / "scenarios" / "arterial.toml"


def _cosim(*args, cwd):
    return subprocess.run([sys.executable, "-m", "cosim.cli", *args], capture_output=True, text=True, cwd=cwd,
                          env={"COLUMNS": "200", "PATH": "/usr/bin:/bin", "PYTHONPATH": str(ROOT)})


@pytest.fixture(scope="module")
def network_runs(tmp_path_factory, shared_run):
    """mpc on the shipped arterial (10 % connected, cut at 60 s) and on a user-style sumocfg
    (tests/user_net.py: netconvert, routes, a detector, the TOML)."""
    toml = write_user_scenario(tmp_path_factory.mktemp("network-export") / "city")
    return {"arterial": shared_run(load_scenario(ARTERIAL, {"sim.end_s": 60.0}), "mpc").out_dir,
            "user": shared_run(load_scenario(toml), "mpc").out_dir}


@pytest.mark.parametrize("name", ["arterial", "user"])
def test_export_of_a_network_run_says_what_it_wrote_and_loads_in_sumo(network_runs, name, tmp_path):
    dest = tmp_path / "exp"
    proc = _cosim("export", str(network_runs[name]), str(dest), cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    written = sorted(p.relative_to(dest).as_posix() for p in dest.rglob("*") if p.is_file())
    assert {"fcd.xml", PLAIN_CFG, REPLAY_CFG, "gui-settings.xml", "README.txt"} <= set(written)
    for f in written:                                         # every file it wrote, named in its output
        assert f in proc.stdout, (f, proc.stdout)
    for cfg in (PLAIN_CFG, REPLAY_CFG):                       # self-contained: every input inside dest
        inputs = ET.parse(dest / cfg).getroot().find("input")
        for opt in inputs:
            for value in opt.get("value").split(","):
                assert not Path(value).is_absolute() and (dest / value).is_file(), (cfg, opt.tag, value)
        proc = _sumo(dest / cfg)
        assert proc.returncode == 0, proc.stderr
        assert "Error" not in proc.stderr, proc.stderr


@pytest.mark.parametrize("name", ["arterial", "user"])
def test_headless_replay_of_a_network_run_reproduces_it(network_runs, name, tmp_path):
    proc = _cosim("replay", str(network_runs[name]), "--dest", str(tmp_path / "r"), "--headless", cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "-> OK" in proc.stdout
    dev = replay_deviation(network_runs[name], tmp_path / "r")
    assert dev["recorded_rows"] > 100 and dev["replayed_rows"] == dev["recorded_rows"]
    assert dev["max_abs_dx_m"] <= 0.05


def test_export_of_a_run_without_sumos_trajectories_names_the_way_to_get_them(corridor8, tmp_path, capsys):
    run = run_once(small(corridor8), "sumo", tmp_path / "run", keep_sumo_outputs=False).out_dir
    assert _cli(["export", str(run), str(tmp_path / "out")]) == 2
    out = capsys.readouterr().out
    assert "fcd.xml" in out and "keep_sumo_outputs=False" in out and "--force" in out
    assert "scenario" not in out                              # it is an argument of run_once, not a key
    assert not (tmp_path / "out").exists()                    # nothing half-written


# ---- the images: legend outside the road (issue 30), network runs rendered ---------------------------
HAVE_DISPLAY = bool(os.environ.get("DISPLAY") or shutil.which("Xvfb"))
needs_gui = pytest.mark.skipif(not HAVE_DISPLAY, reason="no DISPLAY and no Xvfb: sumo-gui cannot render here")


def _ink(img, box):
    """Pixels of text (near black) in ``box`` = (left, top, right, bottom) of an RGB array."""
    l, t, r, b = box
    return int((img[t:b, l:r].max(axis=2) < 60).sum())


@needs_gui
def test_snapshot_legend_stays_off_the_road_and_reads_in_m_per_s(runs, tmp_path):
    import numpy as np
    from PIL import Image

    from cosim.replay.media import CAPTION_PX, snapshots

    dest = export_run(runs["ccc"], tmp_path / "exp")
    [png] = snapshots([dest, dest], ["ccc", "ccc"], [40.0], tmp_path / "s")
    img = np.asarray(Image.open(png).convert("RGB")).astype(int)
    h, w, _ = img.shape
    grey = (np.abs(img - 110).max(axis=2) <= 8)
    road_rows = np.where(grey[:, w // 2:].mean(axis=1) > 0.3)[0]
    assert len(road_rows) >= 8                                           # two rows of road
    for top in (road_rows.min(), road_rows.max()):                     # each row's view, left part
        assert _ink(img, (0, max(top - 80, 0), 160, min(top + 80, h))) == 0, "legend text over the road"
    below = img[road_rows.max() + 60:]                                   # the legend strip under the rows
    vivid = below[(below.max(axis=2) - below.min(axis=2)) > 200]
    assert any((np.abs(vivid - c).max(axis=1) <= 10).any() for c in [(0, 0, 255)])     # v_max: blue
    assert any((np.abs(vivid - c).max(axis=1) <= 10).any() for c in [(255, 0, 0)])     # 0 m/s: red
    assert _ink(img, (0, road_rows.max() + 60, w, h)) > 50              # its labels


@needs_gui
def test_snapshot_of_a_user_sumocfg_run(network_runs, tmp_path):
    import numpy as np
    from PIL import Image

    proc = _cosim("replay", str(network_runs["user"]), "--dest", str(tmp_path / "e"), "--snapshot", "30",
                  "--out", str(tmp_path / "s"), cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    img = np.asarray(Image.open(tmp_path / "s" / "replay_t30s.png").convert("RGB")).astype(int)
    assert img.std() > 10 and len(np.unique(img.reshape(-1, 3), axis=0)) > 20      # not blank
