"""`cosim export` / `cosim replay`: the exported folder loads in real SUMO and the fcd replay reproduces
every recorded position (within 0.05 m at every step)."""

from __future__ import annotations

import argparse
import subprocess
import xml.etree.ElementTree as ET

import pytest

from cosim.export import PLAIN_CFG, REPLAY_CFG, export_run, register, replay_deviation
from cosim.runner import run_once
from sumo_net.build import sumo_binary
from tests.conftest import small


@pytest.fixture(scope="module")
def runs(corridor8, tmp_path_factory):
    sc = small(corridor8)
    root = tmp_path_factory.mktemp("export")
    return {c: run_once(sc, c, root / c).out_dir for c in ("sumo", "ccc")}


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


def test_exported_configs_load_without_errors_and_plain_sumo_is_the_sumo_run(runs, tmp_path):
    dest = export_run(runs["sumo"], tmp_path / "exp")
    for cfg in (REPLAY_CFG, PLAIN_CFG):
        proc = _sumo(dest / cfg)
        assert proc.returncode == 0, proc.stderr
        assert "Error" not in proc.stderr, proc.stderr
    # the plain config of a `sumo` run is that run: same trajectories as SUMO recorded them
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
