"""The import graph of ``cosim`` and ``sumo_net``: no circles, no private names across modules.

The graph is read from the source with :mod:`ast`, not by importing it, so an import inside a function
(or under ``if TYPE_CHECKING:``) counts as much as one at the top of a module.

Rules of the walk (one edge = "module A imports module B"):

- ``import a.b.c`` is an edge to ``a.b.c``; ``from a.b import c`` is an edge to ``a.b.c`` when ``c`` is a
  module of the package, else an edge to ``a.b`` (``c`` is a name defined there).
- Relative imports (``from . import x``, ``from ..y import z``) are resolved against the importing
  module's package.
- Only modules of the two packages are nodes. The implicit import of a parent package (``import a.b.c``
  also runs ``a/__init__.py`` and ``a/b/__init__.py``) is not an edge: every submodule would otherwise
  form a circle with an ``__init__`` that imports it, which is how Python packages are meant to work.

A private name is one with a single leading underscore (``_x``; dunders such as ``__version__`` are
public). A module may not import one from another module (``from m import _x``), nor reach one through a
module it imported (``import m; m._x``).
"""

from __future__ import annotations

import ast
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("cosim", "sumo_net")


@dataclass(frozen=True)
class Edge:
    """One import: ``source`` imports ``target`` at ``where`` (``path:line``)."""
    source: str
    target: str
    where: str


@dataclass(frozen=True)
class PrivateUse:
    """``source`` takes the private ``name`` from module ``target`` at ``where``."""
    source: str
    target: str
    name: str
    where: str


def module_files(root: Path = ROOT, packages: tuple[str, ...] = PACKAGES) -> dict[str, Path]:
    """Dotted module name -> source file, for every ``.py`` file of the packages."""
    out: dict[str, Path] = {}
    for pkg in packages:
        for path in sorted((root / pkg).rglob("*.py")):
            parts = list(path.relative_to(root).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            out[".".join(parts)] = path
    return out


def _is_private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def _package_of(module: str, path: Path) -> list[str]:
    parts = module.split(".")
    return parts if path.name == "__init__.py" else parts[:-1]


def _resolve_from(node: ast.ImportFrom, module: str, path: Path) -> str:
    if node.level == 0:
        return node.module or ""
    base = _package_of(module, path)
    if node.level > 1:
        base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def scan_module(module: str, path: Path, modules: set[str], root: Path = ROOT) -> tuple[list[Edge], list[PrivateUse]]:
    """Every import of one module (anywhere in its body) as edges, and every private name it takes
    from another module of the packages; locations are relative to ``root``."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    rel = path.relative_to(root).as_posix()
    edges: list[Edge] = []
    private: list[PrivateUse] = []
    bound: dict[str, str] = {}  # local name -> internal module it refers to (for ``m._x``)
    for node in ast.walk(tree):
        where = f"{rel}:{getattr(node, 'lineno', 0)}"
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name in modules:
                    edges.append(Edge(module, alias.name, where))
                    # ``import a.b`` binds ``a``; ``import a.b as m`` binds ``m`` to ``a.b``
                    if alias.asname:
                        bound[alias.asname] = alias.name
                    elif alias.name.split(".")[0] in modules:
                        bound[alias.name.split(".")[0]] = alias.name.split(".")[0]
        elif isinstance(node, ast.ImportFrom):
            base = _resolve_from(node, module, path)
            if base not in modules:
                continue
            for alias in node.names:
                sub = f"{base}.{alias.name}"
                if sub in modules:
                    edges.append(Edge(module, sub, where))
                    bound[alias.asname or alias.name] = sub
                else:
                    edges.append(Edge(module, base, where))
                    if _is_private(alias.name) and base != module:
                        private.append(PrivateUse(module, base, alias.name, where))
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and _is_private(node.attr):
            target = _dotted(node.value, bound)
            if target is not None and target in modules and target != module:
                private.append(PrivateUse(module, target, node.attr,
                                          f"{rel}:{node.lineno}"))
    return edges, private


def _dotted(node: ast.expr, bound: dict[str, str]) -> str | None:
    """The internal module an expression like ``m`` or ``cosim.x`` names, if any."""
    if isinstance(node, ast.Name):
        return bound.get(node.id)
    if isinstance(node, ast.Attribute):
        head = _dotted(node.value, bound)
        return None if head is None else f"{head}.{node.attr}"
    return None


def import_graph(root: Path = ROOT, packages: tuple[str, ...] = PACKAGES
                 ) -> tuple[dict[str, Path], list[Edge], list[PrivateUse]]:
    """Modules, import edges (self-imports dropped) and cross-module private names of the packages."""
    files = module_files(root, packages)
    names = set(files)
    edges: list[Edge] = []
    private: list[PrivateUse] = []
    for module, path in files.items():
        e, p = scan_module(module, path, names, root)
        edges.extend(x for x in e if x.target != module)
        private.extend(p)
    return files, list(dict.fromkeys(edges)), list(dict.fromkeys(private))


def strongly_connected(nodes: set[str], edges: list[Edge]) -> list[list[str]]:
    """Tarjan's algorithm: every component of more than one module (each one holds a circle)."""
    succ: dict[str, list[str]] = {n: [] for n in nodes}
    for e in edges:
        succ[e.source].append(e.target)
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:  # recursion depth is bounded by the number of modules (~200)
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in succ[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for n in sorted(nodes):
        if n not in index:
            visit(n)
    return sorted(out)


def describe_cycle(component: list[str], edges: list[Edge]) -> str:
    """One circle through a component (shortest from its first module back to itself), each arrow
    with the line that makes it, then any other arrow inside the component."""
    inside = set(component)
    by_pair: dict[tuple[str, str], Edge] = {}
    for e in edges:
        if e.source in inside and e.target in inside:
            by_pair.setdefault((e.source, e.target), e)
    start = component[0]
    prev: dict[str, str] = {}
    frontier = [start]
    found = False
    while frontier and not found:
        nxt = []
        for v in frontier:
            for (a, b) in by_pair:
                if a != v:
                    continue
                if b == start:
                    prev[start] = v
                    found = True
                    break
                if b not in prev:
                    prev[b] = v
                    nxt.append(b)
            if found:
                break
        frontier = nxt
    path = [start]
    v = prev[start]
    while v != start:
        path.append(v)
        v = prev[v]
    path.append(start)
    path.reverse()
    path = path[:-1]
    arrows = [by_pair[(path[i], path[(i + 1) % len(path)])] for i in range(len(path))]
    lines = [" -> ".join(path + [path[0]])]
    lines += [f"    {e.source} -> {e.target}  ({e.where})" for e in arrows]
    rest = [e for pair, e in sorted(by_pair.items()) if e not in arrows]
    lines += [f"    also {e.source} -> {e.target}  ({e.where})" for e in rest]
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------------------
# The walk itself, on small hand-made packages (so a broken walk cannot pass the real check vacuously)


def _write(root: Path, files: dict[str, str]) -> None:
    for rel, text in files.items():
        p = root / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text, encoding="utf-8")


def _graph_of(tmp_path: Path, files: dict[str, str]):
    _write(tmp_path, files)
    mods, edges, private = import_graph(tmp_path, ("pkg",))
    return set(mods), edges, private


def test_walk_finds_a_circle_through_a_function_local_relative_import(tmp_path):
    names, edges, private = _graph_of(tmp_path, {
        "pkg/__init__.py": "",
        "pkg/a.py": "from pkg import b\n",
        "pkg/sub/__init__.py": "",
        "pkg/sub/c.py": "def f():\n    from .. import a\n",
        "pkg/b.py": "import pkg.sub.c as c\n",
        "pkg/d.py": "from pkg.a import thing\n",
    })
    comps = strongly_connected(names, edges)
    assert comps == [["pkg.a", "pkg.b", "pkg.sub.c"]]
    text = describe_cycle(comps[0], edges)
    assert text.splitlines()[0] == "pkg.a -> pkg.b -> pkg.sub.c -> pkg.a"
    assert "pkg/sub/c.py:2" in text
    assert private == []


def test_walk_finds_private_names_imported_or_reached_through_a_module(tmp_path):
    names, edges, private = _graph_of(tmp_path, {
        "pkg/__init__.py": "__version__ = '1'\n",
        "pkg/a.py": "def _helper():\n    pass\n_X = 1\n",
        "pkg/b.py": "from pkg.a import (\n    _helper,\n)\nfrom pkg import __version__\n",
        "pkg/c.py": "from pkg import a\n\ndef g():\n    return a._X\n",
        "pkg/d.py": "def _own():\n    pass\n_own()\n",
    })
    assert strongly_connected(names, edges) == []
    got = sorted((p.source, p.target, p.name, p.where) for p in private)
    assert got == [("pkg.b", "pkg.a", "_helper", "pkg/b.py:1"), ("pkg.c", "pkg.a", "_X", "pkg/c.py:4")]


# ---------------------------------------------------------------------------------------------------
# The real packages


@lru_cache(maxsize=1)
def real_graph() -> tuple[dict[str, Path], list[Edge], list[PrivateUse]]:
    """:func:`import_graph` of ``cosim`` and ``sumo_net``, read once for all the tests below (~1 s)."""
    return import_graph()


def test_walk_sees_the_real_packages():
    files, edges, _ = real_graph()
    assert {"cosim.settings.config", "cosim.runner", "sumo_net.build", "cosim.planner.mpc"} <= set(files)
    pairs = {(e.source, e.target) for e in edges}
    assert ("cosim.runner", "cosim.settings.config") in pairs   # a plain top-of-module import is seen
    assert len(edges) > 200


def test_no_import_circles():
    files, edges, _ = real_graph()
    comps = strongly_connected(set(files), edges)
    report = "\n".join(describe_cycle(c, edges) for c in comps)
    assert not comps, f"{len(comps)} import circle(s) in cosim/sumo_net:\n{report}"


def test_no_private_names_across_modules():
    _, _, private = real_graph()
    report = "\n".join(f"{p.where}: {p.source} takes {p.target}.{p.name}" for p in private)
    assert not private, f"{len(private)} private name(s) used across modules:\n{report}"


def test_no_circle_between_the_top_level_packages():
    """``sumo_net`` sits below ``cosim``: it takes plain data, so no ``sumo_net`` module imports ``cosim``
    (no module-level circle is needed for the two packages to depend on each other)."""
    _, edges, _ = real_graph()
    upward = [e for e in edges if e.source.split(".")[0] == "sumo_net" and e.target.split(".")[0] == "cosim"]
    report = "\n".join(f"{e.where}: {e.source} imports {e.target}" for e in upward)
    assert not upward, f"sumo_net imports cosim {len(upward)} time(s):\n{report}"
