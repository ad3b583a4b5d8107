"""Only the plant talks to libsumo: ``cosim/sim/plant.py`` and its signal half ``cosim/sim/plant_tls.py``.

Controllers see plain observations (brief: "Only one module talks to libsumo"); the plant is one class,
:class:`cosim.sim.plant.SumoPlant`, split over two files for size. Read from the source with :mod:`ast`, so
an import inside a function counts too.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PLANT = {"cosim/sim/plant.py", "cosim/sim/plant_tls.py"}


def libsumo_importers() -> set[str]:
    out = set()
    for pkg in ("cosim", "sumo_net"):
        for path in (ROOT / pkg).rglob("*.py"):
            for node in ast.walk(ast.parse(path.read_text(), str(path))):
                names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                         else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
                if any(n == "libsumo" or n.startswith("libsumo.") for n in names):
                    out.add(path.relative_to(ROOT).as_posix())
    return out


def test_only_the_plant_imports_libsumo():
    found = libsumo_importers()
    assert found == PLANT, f"libsumo imported outside the plant: {sorted(found - PLANT)}; missing: {sorted(PLANT - found)}"


def test_the_plant_is_one_class_over_both_files():
    from cosim.sim.plant import SumoPlant
    from cosim.sim.plant_tls import TlsReads
    assert issubclass(SumoPlant, TlsReads)
    # every public read of the signal half is reachable on the plant, none is defined twice
    mine = {n for n in vars(TlsReads) if not n.startswith("__")}
    assert mine and mine.isdisjoint(vars(SumoPlant))
