"""The one table of output columns (issue 30): real runs write exactly the columns it lists, the doc
is generated from it, and the tables read their names and headings from it.

Runs: a 3-light, 4-vehicle corridor under ``sumo`` and ``mpc``, and the shipped arterial (actuated
lights, a user's network) cut at 120 s under ``mpc``; real netconvert, real SUMO, real CasADi; the
energy stage on the synthetic run of tests/test_energy_synth.py.
"""

from __future__ import annotations

import json

import pandas as pd
import pytest

from cosim.results.class_table import METRICS
from cosim.results.columns import (
    CLASS_FIGURES, SUMMARY, SUMMARY_NETWORK, VEHICLES, VEHICLES_NETWORK, check, flat_keys, undocumented
)
from cosim.results.columns_doc import DOC, OUTPUTS, blocks, render, stale
from cosim.results.columns_logs import CROSSINGS, ENERGY, ENERGY_STEPS, SIGNALS, SPAT, STEPS, TIMING
from cosim.results.class_table import aggregate, read_class_rows
from cosim.results.columns_tables import CI95, CLASS_PATTERN, CLASS_TABLE, COMPARE, SWEEP, SWEEP_CLASS_COLUMNS
from cosim.settings.config import load_scenario
from cosim.commands.console import COMPARE_COLUMNS, compare_table
from tests.conftest import ROOT, small


@pytest.fixture(scope="module")
def runs(shared_run, corridor8):
    corridor = [shared_run(small(corridor8), c).out_dir for c in ("sumo", "mpc")]
    arterial = load_scenario(ROOT / "scenarios" / "arterial.toml", {"sim.end_s": 60.0})
    return {"corridor": corridor, "network": [shared_run(arterial, "mpc").out_dir]}


def _summaries(dirs):
    return [json.loads((d / "summary.json").read_text()) for d in dirs]


def _produced(runs) -> dict[str, set[str]]:
    """Every column and key the runs wrote, per output of the table."""
    out: dict[str, set[str]] = {o.key: set() for o in OUTPUTS}
    for kind, dirs in runs.items():
        net = kind == "network"
        for d in dirs:
            out["vehicles_network" if net else "vehicles"] |= set(pd.read_csv(d / "vehicles.csv").columns)
            summ = json.loads((d / "summary.json").read_text())
            out["summary_network" if net else "summary"] |= set(flat_keys(summ))
            for fig in [summ["network"], *summ["classes"].values()]:
                out["class_figures"] |= set(fig)
            out["steps"] |= set(pd.read_parquet(d / "steps.parquet").columns)
            out["crossings"] |= set(pd.read_csv(d / "crossings.csv").columns)
            out["signals"] |= set(pd.read_csv(d / "signals.csv").columns)
            out["timing"] |= set(json.loads((d / "timing.json").read_text()))
            if (d / "spat.parquet").is_file():
                out["spat"] |= set(pd.read_parquet(d / "spat.parquet").columns)
    return out


def test_every_column_a_run_writes_is_in_the_table_and_every_row_is_written(runs):
    produced = _produced(runs)
    assert produced["spat"], "the arterial's actuated lights log their forecasts"
    for output in (VEHICLES, VEHICLES_NETWORK, SUMMARY, SUMMARY_NETWORK, CLASS_FIGURES, STEPS, CROSSINGS, SIGNALS,
                   SPAT, TIMING):
        got = produced[output.key]
        assert undocumented(output, sorted(got)) == [], output.title
        assert sorted(set(output.names()) - got) == [], f"{output.title}: listed but never written"


def test_the_energy_stage_writes_the_columns_of_its_tables(tmp_path):
    from cosim.energy.stage import run_energy
    from tests.test_energy_synth import synthetic_steps, write_run

    folder = write_run(tmp_path / "run", synthetic_steps(2))
    run_energy(folder)
    for output, got in ((ENERGY, pd.read_csv(folder / "energy" / "energy.csv").columns),
                        (ENERGY_STEPS, pd.read_parquet(folder / "energy" / "steps.parquet").columns)):
        assert list(got) == list(output.names()), output.title


def test_renamed_decelerations_say_what_they_are(runs):
    for d, summ in zip(runs["corridor"], _summaries(runs["corridor"])):
        veh = pd.read_csv(d / "vehicles.csv")
        assert "mean_max_decel_mps2" not in summ and "max_decel_mps2" not in summ
        assert summ["mean_vehicle_max_decel_mps2"] == pytest.approx(float(veh["max_decel_mps2"].mean()))
    for d, summ in zip(runs["network"], _summaries(runs["network"])):
        veh = pd.read_csv(d / "vehicles.csv")
        assert "max_decel_mps2" not in summ
        assert summ["fleet_max_decel_mps2"] == pytest.approx(float(veh["max_decel_mps2"].max()))
        assert summ["fleet_max_decel_mps2"] > float(veh["max_decel_mps2"].mean())


def test_compare_writes_the_columns_of_its_table_with_its_headings(runs):
    table = compare_table(runs["corridor"] + runs["network"])
    extra_runs_csv = {"travel_lb_s", "travel_over_lb", "run_wall_s", "fuel_hev_g", "seeds"}
    assert undocumented(COMPARE, table.columns) == []
    assert set(COMPARE.names()) - set(table.columns) == extra_runs_csv
    assert [h for _, h, _ in COMPARE_COLUMNS] == [COMPARE.column(c).label for c, _, _ in COMPARE_COLUMNS]
    assert [h for _, h, _ in METRICS] == [CLASS_FIGURES.column(k).label for k, _, _ in METRICS]


def test_the_class_tables_write_the_columns_of_their_table(runs):
    rows = read_class_rows(runs["corridor"] + runs["network"])
    agg = aggregate(rows)
    figures = [c for c, _, _ in METRICS]
    written = set(rows.columns) | {c for c in agg.columns if not c.endswith("_ci95")}
    assert {c for c in agg.columns if c.endswith("_ci95")} == {f"{m}_ci95" for m in figures}
    assert written == set(CLASS_TABLE.names()) - {CI95}


def test_the_sweep_lists_exactly_its_columns():
    from cosim.sweep.results import ID_COLUMNS, METRIC_COLUMNS, TAIL_COLUMNS

    written = set(ID_COLUMNS) | set(METRIC_COLUMNS) | set(TAIL_COLUMNS)
    listed = set(SWEEP.names()) - {"<swept key>", CLASS_PATTERN}
    assert written - set(SWEEP_CLASS_COLUMNS) == listed
    assert set(SWEEP_CLASS_COLUMNS) <= written


def test_the_doc_is_generated_from_the_table():
    text = DOC.read_text()
    assert stale(text) == [], "run `python -m cosim.results.columns_doc`"
    assert sorted(blocks(text)) == sorted(o.key for o in OUTPUTS)
    assert render(text) == text
    for o in OUTPUTS:
        for name in o.names():
            assert f"| `{name}` |" in text, name
    assert "fuel_per_100km_g" not in text and "mean_max_decel_mps2" not in text


def test_a_stale_doc_is_caught():
    text = DOC.read_text().replace("| `fuel_trip_g` | g |", "| `fuel_trip_g` | kg |")
    assert stale(text) == ["vehicles"]


def test_a_producer_refuses_an_undocumented_column():
    with pytest.raises(ValueError, match=r"vehicles.csv.*speed_kph not in the table of output columns"):
        check(VEHICLES, ["vehicle_id", "speed_kph"])
    with pytest.raises(ValueError, match=r"lower_bound\.platoon\.spare_s"):
        check(SUMMARY, {"scenario": "x", "lower_bound": {"platoon": {"spare_s": 1.0}}})
    check(SUMMARY, {"scenario": "x", "lower_bound": {"per_vehicle": [{"vehicle_id": "v0"}]}})


def test_no_output_lists_a_name_twice_and_every_row_has_a_unit_and_a_meaning():
    for o in OUTPUTS:
        assert len(o.names()) == len(set(o.names())), o.title
        for c in o.columns:
            assert c.meaning and (c.unit or c.name in (CLASS_PATTERN, CI95)), (o.key, c.name)
            assert "|" not in c.meaning, (o.key, c.name)
