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
SETS = ["--set", "corridor.signal_count=5", "--set", "platoon.vehicles=4", "--set", "sim.duration_s=600"]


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
