"""The code key of cached run folders (issue 30): every file a run executes is in it.

A fresh interpreter runs each controller (sumo, glosa, ccc, mpc) on a tiny corridor through the runner
API, as `cosim run --set ...` does, then mpc on the actuated corridor and on a user's own ``.sumocfg``,
and reports every ``cosim``/``sumo_net`` module then in ``sys.modules``. Each of their files, and every
``.c`` file of the package, must be keyed (:func:`cosim.runner.keyed_files`); editing a keyed file
changes the key, editing an excluded one does not.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from fnmatch import fnmatch
from pathlib import Path

import pytest

from cosim import runner
from tests.conftest import ROOT

TINY = {"corridor.signal_count": 2, "platoon.vehicles": 2, "sim.duration_s": 300.0}

_CHILD = """
import json, sys
from pathlib import Path
sys.path.insert(0, {root!r})
from cosim.settings.config import load_scenario
from cosim.runner import run_once
from tests.user_net import write_user_scenario
out = Path(sys.argv[1])
tiny = json.loads(sys.argv[2])
corridor = load_scenario({root!r} + "/scenarios/corridor8.toml", tiny)
for c in ("sumo", "glosa", "ccc", "mpc"):
    run_once(corridor, c, out / c)
actuated = load_scenario({root!r} + "/scenarios/corridor_actuated.toml", tiny)
run_once(actuated, "mpc", out / "actuated-mpc")
run_once(load_scenario(write_user_scenario(out / "user")), "mpc", out / "user-mpc")
mods = {{n: getattr(m, "__file__", None) for n, m in list(sys.modules.items())
         if n.split(".")[0] in ("cosim", "sumo_net")}}
print(json.dumps(mods))
"""


@pytest.fixture(scope="module")
def run_modules(tmp_path_factory) -> dict[str, str]:
    out = tmp_path_factory.mktemp("cache-key")
    proc = subprocess.run([sys.executable, "-c", _CHILD.format(root=str(ROOT)), str(out), json.dumps(TINY)],
                          capture_output=True, text=True, cwd=out, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _keyed(root: Path = ROOT) -> set[str]:
    return {Path(p).resolve().relative_to(root.resolve()).as_posix() for p in runner.keyed_files(root)}


def test_every_module_a_run_imports_is_in_the_key(run_modules):
    files = {n: Path(f).resolve().relative_to(ROOT).as_posix() for n, f in run_modules.items() if f}
    assert "cosim.planner.mpc_batch" in files and "cosim.sim.spat" in files and "sumo_net.external" in files
    missing = sorted(f"{n} ({f})" for n, f in files.items() if f not in _keyed())
    assert missing == [], f"run-path modules missing from the cache key: {missing}"


def test_every_c_file_of_the_package_is_in_the_key():
    c_files = {p.relative_to(ROOT).as_posix() for pkg in ("cosim", "sumo_net") for p in (ROOT / pkg).rglob("*.c")}
    assert "cosim/planner/mpc_batch.c" in c_files
    assert c_files <= _keyed()


def test_only_listed_modules_are_left_out_and_each_entry_still_matches_a_file():
    every = {p.relative_to(ROOT).as_posix() for pkg in ("cosim", "sumo_net") for p in (ROOT / pkg).rglob("*")
             if p.suffix in (".py", ".c") and "__pycache__" not in p.parts}
    left_out = every - _keyed()
    patterns = [p.lstrip("!") for p in runner.NOT_RUN_SOURCES]
    assert all(any(fnmatch(f, pat) for pat in patterns) for f in left_out)
    assert "cosim/figures/energy.py" in left_out and "cosim/cli.py" in left_out      # not on the run path
    stale = [pat for pat in patterns if not any(fnmatch(f, pat) for f in every)]
    assert stale == [], f"runner.NOT_RUN_SOURCES names files that no longer exist: {stale}"


def _copy_package(dest: Path) -> Path:
    for pkg in ("cosim", "sumo_net"):
        shutil.copytree(ROOT / pkg, dest / pkg, ignore=shutil.ignore_patterns("__pycache__", "*.so"))
    return dest


@pytest.mark.parametrize("rel", ["cosim/planner/mpc_batch.c", "cosim/sim/spat.py", "cosim/settings/v2x.py",
                                 "sumo_net/external.py"])
def test_editing_a_keyed_file_changes_the_key(tmp_path, rel):
    root = _copy_package(tmp_path)
    before = runner.code_hash_of(root)
    assert before == runner.code_hash()                 # the copy keys as the package itself
    with open(root / rel, "a") as f:
        f.write("\n/* edited */\n" if rel.endswith(".c") else "\n# edited\n")
    assert runner.code_hash_of(root) != before


def test_editing_a_figure_or_the_cli_keeps_the_key(tmp_path):
    root = _copy_package(tmp_path)
    before = runner.code_hash_of(root)
    for rel in ("cosim/figures/energy.py", "cosim/cli.py"):
        with open(root / rel, "a") as f:
            f.write("\n# edited\n")
    assert runner.code_hash_of(root) == before
    (root / "cosim" / "new_module.py").write_text("X = 1\n")      # a new module fails safe: it keys runs
    assert runner.code_hash_of(root) != before


def test_a_run_without_sumo_outputs_is_not_reused_when_they_are_asked_for(tmp_path, corridor8):
    sc = corridor8.with_overrides(TINY)
    first = runner.run_once(sc, "sumo", tmp_path / "run", keep_sumo_outputs=False)
    assert not (first.out_dir / "fcd.xml").exists()
    assert runner.run_once(sc, "sumo", tmp_path / "run", keep_sumo_outputs=False).reused
    again = runner.run_once(sc, "sumo", tmp_path / "run")           # `cosim run`, then `cosim export`
    assert not again.reused and (again.out_dir / "fcd.xml").is_file()
