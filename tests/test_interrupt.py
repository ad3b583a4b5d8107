"""Ctrl-C always stops a run (cosim/interrupts.py): a real `cosim run -c mpc` in a subprocess, SIGINT at
several moments (while SUMO's inputs are built, early and late in the loop, where most of the time is
spent inside CasADi's solver, which used to swallow the signal). Each time: exit 130 within 2 s and
neither the run folder nor a temporary folder left behind."""

from __future__ import annotations

import signal
import subprocess
import time
from pathlib import Path

import pytest

from tests.conftest import CORRIDOR8, ROOT

COSIM = ROOT / ".venv" / "bin" / "cosim"
SETS = ["--set", "corridor.signal_count=10", "--set", "platoon.vehicles=6", "--set", "sim.duration_s=900"]


def _wait_for(pred, timeout_s: float) -> bool:
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        if pred():
            return True
        time.sleep(0.02)
    return False


@pytest.mark.parametrize("moment", ["build", "loop+0.3s", "loop+1.2s"])
def test_sigint_stops_an_mpc_run_at_once(tmp_path, moment):
    if not COSIM.is_file():
        pytest.skip("needs the .venv's cosim entry point")
    out = tmp_path / "run"
    proc = subprocess.Popen([str(COSIM), "run", str(CORRIDOR8), "-c", "mpc", *SETS, "--out", str(out)],
                            cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        tmp = lambda: [p for p in tmp_path.iterdir() if p.name.startswith(".run.tmp-")]     # noqa: E731
        assert _wait_for(lambda: bool(tmp()), 60.0), "the run never started"
        if moment != "build":
            # the loop runs once SUMO has the net and SUMO's own outputs are open
            assert _wait_for(lambda: any((p / "fcd.xml").exists() for p in tmp()), 60.0)
            time.sleep(float(moment.split("+")[1].rstrip("s")))
        assert proc.poll() is None, "the run ended before the signal: make SETS longer"
        t0 = time.monotonic()
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=10)
        elapsed = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert elapsed < 2.0, elapsed
    assert "interrupted" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == [], "partial output left behind"


def test_interrupt_check_raises_after_a_swallowed_signal():
    # What CasADi does: the handler's KeyboardInterrupt is caught inside C code; check() raises it again.
    from cosim import interrupts

    old = signal.getsignal(signal.SIGINT)
    try:
        interrupts.install()
        interrupts.reset()
        try:
            signal.raise_signal(signal.SIGINT)
        except KeyboardInterrupt:
            pass                                    # swallowed
        assert interrupts.requested()
        with pytest.raises(KeyboardInterrupt):
            interrupts.check()
    finally:
        interrupts.reset()
        signal.signal(signal.SIGINT, old)
        interrupts._installed = False


def _interrupt(cmd: list[str], cwd: Path, ready, timeout_s: float = 120.0) -> tuple[int, float, str]:
    """Start ``cmd``, wait until ``ready()``, send SIGINT; return exit code, seconds to exit, stderr."""
    proc = subprocess.Popen(cmd, cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        assert _wait_for(lambda: ready() or proc.poll() is not None, timeout_s)
        assert proc.poll() is None, "the command ended before the signal"
        t0 = time.monotonic()
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=15)
        return proc.returncode, time.monotonic() - t0, err
    finally:
        if proc.poll() is None:
            proc.kill()


def _hidden(folder: Path) -> list[str]:
    """Temporary (dot) entries anywhere below ``folder``: what an interrupted writer would leave."""
    return sorted(str(p.relative_to(folder)) for p in folder.rglob(".*") if p.name != ".lock")


def test_sigint_stops_a_scenario_in_its_pool(tmp_path):
    if not COSIM.is_file():
        pytest.skip("needs the .venv's cosim entry point")
    out = tmp_path / "scen"
    cmd = [str(COSIM), "scenario", str(CORRIDOR8), "--set", "corridor.signal_count=3", "--set", "platoon.vehicles=4",
           "--set", 'run.controllers=["mpc","ccc"]', "--seeds", "1", "2", "--workers", "2", "--out", str(out)]
    # once the first run is in place, the pool is busy with the other runs and the energy stage
    rc, elapsed, err = _interrupt(cmd, tmp_path, lambda: any(out.glob("*-seed*/manifest.json")))
    assert rc == 130 and elapsed < 2.0, (rc, elapsed, err)
    assert _hidden(out) == [] and not (out / "report.md").exists()
    for run in out.glob("*-seed*"):                          # what is there is complete
        assert (run / "manifest.json").is_file() and (run / "vehicles.csv").is_file()


def test_sigint_stops_a_sweep(tmp_path):
    if not COSIM.is_file():
        pytest.skip("needs the .venv's cosim entry point")
    sweep = tmp_path / "s.toml"
    # 8 points: 6.6 s uninterrupted on 2 workers here. The workers are stopped too: under a loaded
    # machine (the suite's own 2 workers) one was still importing when the signal came and took 2.4 s
    # to exit, so the test asks for 5 s and for the sweep not to have finished its points
    sweep.write_text(f'base = "{CORRIDOR8}"\ncontrollers = ["mpc"]\nseeds = [1, 2, 3, 4, 5, 6, 7, 8]\n[grid]\n'
                     '"corridor.signal_count" = [6]\n"platoon.vehicles" = [4]\n')
    out = tmp_path / "sw"
    rc, elapsed, err = _interrupt([str(COSIM), "sweep", str(sweep), "--workers", "2", "--out", str(out)], tmp_path,
                                  lambda: any((out / "runs").glob(".*.tmp-*")))
    assert rc == 130 and elapsed < 5.0, (rc, elapsed, err)
    assert len(list(out.glob("runs/*/manifest.json"))) < 8
    assert _hidden(out) == []
