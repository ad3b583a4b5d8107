"""The wake-reach table of a penetration sweep (cosim.sweep.wake_reach): by hand on written run files,
and from a real sweep through `cosim sweep-report`."""

from __future__ import annotations

import math
from pathlib import Path

import pandas as pd
import pytest

from cosim.cli import main
from cosim.sweep.plots import sweep_report
from cosim.sweep.execute import run_sweep
from cosim.sweep.spec import load_sweep
from tests.conftest import small_penetration_sweep
from cosim.sweep.wake_reach import reach, reachable


def _write(d: Path, fuel: dict[str, float], connected=(), crossings=None) -> Path:
    d.mkdir(parents=True)
    pd.DataFrame({"vehicle_id": list(fuel), "connected": [v in connected for v in fuel],
                  "fuel_sumo_g": list(fuel.values())}).to_csv(d / "vehicles.csv", index=False)
    # J1 red from 0, green [30, 45), red, green from 75; J2 green from 55
    pd.DataFrame({"time_s": [0.0, 30.0, 45.0, 75.0, 0.0, 55.0], "tls_id": ["J1"] * 4 + ["J2"] * 2,
                  "state": ["r", "G", "r", "G", "r", "G"]}).to_csv(d / "signals.csv", index=False)
    rows = crossings or []
    pd.DataFrame(rows, columns=["time_s", "vehicle_id", "tls_id"]).to_csv(d / "crossings.csv", index=False)
    return d


def test_reach_by_hand(tmp_path):
    # a (connected) crosses J1 at 31 s; b behind it in the same green (33 s): reachable; c ahead of it in
    # that green (30.5 s) and d in the next green (76 s): not. Their later crossings (J2) do not count.
    # Fuel [g] all-human 10 each, all-connected 6 each (full saving 16 g), at the share a 6, b 7, c and
    # d 10: achieved (4 + 3) / 16 = 43.75 %, ceiling (4 + 4) / 16 = 50 %, reachable 2 of 4 = 50 %.
    cr = [(31.0, "a", "J1"), (33.0, "b", "J1"), (30.5, "c", "J1"), (76.0, "d", "J1"), (56.0, "a", "J2"),
          (57.0, "d", "J2")]
    ids = ("a", "b", "c", "d")
    share = _write(tmp_path / "s", dict(zip(ids, (6.0, 7.0, 10.0, 10.0))), connected={"a"}, crossings=cr)
    zero = _write(tmp_path / "z", dict.fromkeys(ids, 10.0))
    full = _write(tmp_path / "f", dict.fromkeys(ids, 6.0), connected=set(ids))
    assert reachable(pd.read_csv(share / "vehicles.csv"), pd.read_csv(share / "crossings.csv"),
                     pd.read_csv(share / "signals.csv")) == {"a", "b"}
    r = reach(share, zero, full)
    assert r == pytest.approx({"reachable_pct": 50.0, "ceiling_pct": 50.0, "achieved_pct": 43.75})


def test_small_sweep_writes_and_prints_the_reach_table(tmp_path):
    path = small_penetration_sweep(tmp_path, ["ccc"], [0.0, 0.5, 1.0])
    spec = load_sweep(path)
    run_sweep(spec, tmp_path / "out", workers=2)
    files = sweep_report(spec, tmp_path / "out")
    assert {"wake_reach.csv", "wake_reach_vs_share.png", "wake_reach_vs_share.pdf"} <= {p.name for p in files}
    tab = pd.read_csv(tmp_path / "out" / "report" / "wake_reach.csv")
    assert list(tab["share"]) == [0.5] and tab["seeds"].iloc[0] == 2       # shares strictly inside (0, 1)
    row = tab.iloc[0]
    # at least the connected vehicles themselves are reachable, at most everyone
    runs = tmp_path / "out" / "runs"
    realised = [pd.read_csv(d / "vehicles.csv")["connected"].mean() * 100 for d in runs.iterdir()
                if 0 < pd.read_csv(d / "vehicles.csv")["connected"].mean() < 1]
    assert min(realised) - 1e-9 <= row["reachable_pct"] <= 100.0
    assert math.isfinite(row["ceiling_pct"]) and math.isfinite(row["achieved_pct"])
    assert main(["sweep-report", str(path)]) == 0
