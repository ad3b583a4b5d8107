"""Bad scenario input a newcomer types (issue 30, defect 6): a typo gets a "did you mean", a missing
sumocfg names the TOML it came from; always one line, exit 2, nothing written."""

from __future__ import annotations

import pytest

from cosim.cli import main
from cosim.settings.config import ScenarioError, load_scenario
from tests.conftest import CORRIDOR8


def test_a_typo_in_a_file_key_gets_did_you_mean(tmp_path):
    path = tmp_path / "typo.toml"
    path.write_text('[sim]\nstep_s = 0.5\nduraton_s = 100.0\n')
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    msg = str(err.value)
    assert msg.startswith(str(path)) and "unknown key 'sim.duraton_s'" in msg
    assert "did you mean 'sim.duration_s'?" in msg and "\n" not in msg


def test_a_typo_in_a_section_gets_did_you_mean(tmp_path):
    path = tmp_path / "typo.toml"
    path.write_text('[signal]\nred_s = 30.0\n')
    with pytest.raises(ScenarioError, match=r"did you mean 'signals'\?"):
        load_scenario(path)


def test_a_typo_in_set_gets_did_you_mean():
    with pytest.raises(ScenarioError, match=r"--set sim\.duraton_s: .*did you mean 'sim\.duration_s'\?"):
        load_scenario(CORRIDOR8, {"sim.duraton_s": 3.0})
    with pytest.raises(ScenarioError, match=r"did you mean 'signals\.green_s'\?"):
        load_scenario(CORRIDOR8, {"signals.gren_s": 3.0})


def test_no_guess_when_nothing_is_close(tmp_path):
    path = tmp_path / "typo.toml"
    path.write_text('[sim]\nqqqq = 1\n')
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    assert "did you mean" not in str(err.value) and "allowed in sim" in str(err.value)


def test_a_missing_sumocfg_names_the_toml_it_came_from(tmp_path, capsys):
    path = tmp_path / "mine.toml"
    path.write_text('name = "mine"\n[network]\nsumocfg = "net/run.sumocfg"\n')
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    msg = str(err.value)
    assert msg.startswith(f"{path}: network.sumocfg = 'net/run.sumocfg'") and "no such file" in msg
    assert str(tmp_path / "net" / "run.sumocfg") in msg and "\n" not in msg
    out = tmp_path / "run"
    assert main(["run", str(path), "-c", "sumo", "--out", str(out)]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and str(path) in lines[0] and "network.sumocfg" in lines[0]
    assert not out.exists()
