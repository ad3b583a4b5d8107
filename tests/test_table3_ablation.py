"""Table III shows systems; the paper's own lower level (RL-paper) is an ablation table of its own that
says what it is charged and why it fails (issue 30: on corridor8 its Table III rows read as broken,
467.6 g corrected, savings of -358 % and 58.9 engine starts per km)."""

from __future__ import annotations

import json

import pandas as pd
import pytest

from cosim.energy.names import LABELS
from cosim.energy.stage import run_energy
from cosim.energy.tables import write_tables
from cosim.results.report_md import energy_tables
from tests.test_energy_synth import synthetic_steps, write_run


@pytest.fixture(scope="module")
def tables(tmp_path_factory):
    root = tmp_path_factory.mktemp("abl")
    run = write_run(root / "run", synthetic_steps(2))
    energy = run_energy(run)
    paths = write_tables(run, run, root / "tables")
    return run, energy, paths


def _rows(md: str) -> list[str]:
    return [line for line in md.splitlines() if line.startswith("|")]


def test_table_iii_has_no_rl_paper_row_but_its_csv_keeps_every_pair(tables):
    _, _, paths = tables
    md = paths["table3_md"].read_text()
    assert "mpc + RL (proposed)" in md and "Baseline: ccc + MPC-EMS" in md
    assert not [r for r in _rows(md) if LABELS["rl_paper"] in r]          # neither a system row nor a mean row
    assert "ablation" in md                                               # ... and it says where it went
    t3 = pd.read_csv(paths["table3_csv"])
    assert {"rl_paper", "rl", "dp"} <= set(t3.lower)                       # the data stay complete


def test_the_ablation_table_exists_with_its_explanation_and_the_runs_numbers(tables):
    run, energy, paths = tables
    md = paths["ablation_md"].read_text()
    assert md.startswith("# Ablation: the paper's lower-level formulation (RL-paper)")
    for needle in ("Section III.C", "1000 (SOC - SOC0)^2", "10 000 sampled transitions", "per engine start",
                   "marginal cost", "no engine mode", "do not converge", "value iteration", "above the DP"):
        assert needle in md, needle
    ab = pd.read_csv(paths["ablation_csv"])
    assert list(ab.design) == ["rl_paper", "rl_paper", "rl", "rl", "dp"]
    paper = energy[energy.strategy == "rl_paper"]
    learned = ab.iloc[0]
    assert learned.fuel_corrected_g == pytest.approx(paper.fuel_corrected_g.mean())
    assert learned.start_fuel_g == pytest.approx(paper.start_fuel_g.mean())
    assert learned.engine_starts_per_km == pytest.approx(paper.engine_starts_per_km.mean())
    assert f"{learned.engine_starts_per_km:.1f} starts per km" in md
    exact = json.loads((run / "energy" / "summary.json").read_text())["converged_policies"]
    assert ab.iloc[1].fuel_corrected_g == pytest.approx(
        sum(v["rl_paper_vi"]["fuel_corrected_g"] for v in exact.values()) / len(exact))
    assert ab.set_index("design").loc["dp", "gap_to_dp_pct"] == pytest.approx(0.0, abs=1e-9)
    assert (ab.gap_to_dp_pct >= -1e-9).all()                               # the DP is the optimum of them all
    assert len(_rows(md)) == 2 + len(ab)


def test_the_report_puts_the_ablation_between_tables_iii_and_iv(tables, tmp_path):
    run, _, _ = tables
    notes: list[str] = []
    md = energy_tables({("mpc", 1): run, ("ccc", 1): run}, [1], {run}, tmp_path, notes, ("mpc", "ccc"),
                       write_tables)
    titles = [t for t, _ in md]
    assert not notes and len(titles) == 3
    assert titles[0].startswith("Table III") and titles[1].startswith("Ablation") and titles[2].startswith("Table IV")
