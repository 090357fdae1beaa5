"""The layering of the code, read from the source with ``ast`` (nothing is imported).

Every ``import`` and ``from ... import`` in common/, objects/, robots/, controllers/ and pedictl/
counts, wherever it is written (inside a function, under ``if TYPE_CHECKING:``): a lazy import
is still a dependency. Importing ``a.b.c`` runs ``a/__init__.py`` and ``a/b/__init__.py``
too; those implicit edges are not counted (the packages' ``__init__`` files import nothing).

The rules:

1. No import cycle among modules.
2. Layers, from the bottom: a module imports only modules of its own unit or of a lower layer;
   two units of one layer do not import each other::

       pedictl/__main__.py
       pedictl/cli/                        the commands
       pedictl/tuning/                     parameter search (runs, reads and reports trials)
       pedictl/analysis/  pedictl/bench/   reading trials back; benchmarks
       pedictl/store/  pedictl/execution/  the trial database; running trials
       pedictl/records.py                  the run and trial records
       controllers/                        behaviors, templates, guards, the anchor
       robots/                             backends, the Minitaur model
       objects/                            the manipulated objects
       common/                             helpers any layer may use

   So controllers/, robots/ and objects/ import nothing from pedictl/, robots/ and objects/
   nothing from controllers/, and objects/ nothing from robots/.
3. In controllers/, the templates are composed by the behaviors: nothing else (the anchor, the
   guards, the hybrid system) imports controllers/templates/.
"""

from __future__ import annotations

import ast
import functools
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TOP_PACKAGES = ("common", "objects", "robots", "controllers", "pedictl")

#: Units per layer, bottom first.
LAYERS: tuple[tuple[str, ...], ...] = (
    ("common",),
    ("objects",),
    ("robots",),
    ("controllers",),
    ("pedictl.records",),
    ("pedictl.store", "pedictl.execution"),
    ("pedictl.analysis", "pedictl.bench"),
    ("pedictl.tuning",),
    ("pedictl.cli",),
    ("pedictl.__main__", "pedictl"),
)
RANK = {unit: i for i, layer in enumerate(LAYERS) for unit in layer}

Edge = tuple[str, str, Path, int]  # importer, imported, importer's file, line


def _module_files() -> dict[str, Path]:
    out: dict[str, Path] = {}
    for top in TOP_PACKAGES:
        for path in sorted((ROOT / top).rglob("*.py")):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            out[".".join(parts)] = path
    return out


def _resolve(name: str, modules: dict[str, Path]) -> str | None:
    """The module of ours that ``name`` (a module or a name in one) is, or None."""
    while name and name not in modules:
        name = name.rpartition(".")[0]
    return name or None


def module_imports(name: str, path: Path, modules: dict[str, Path]) -> list[tuple[str, int]]:
    """(imported module of ours, line) for every import statement in ``path``."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: list[tuple[str, int]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                source = ".".join(base + ([node.module] if node.module else []))
            else:
                source = node.module or ""
            # from a.b import c: c is the module a.b.c if there is one, else a name in a.b
            targets = [f"{source}.{alias.name}" if f"{source}.{alias.name}" in modules else source
                       for alias in node.names]
        else:
            continue
        for target in targets:
            resolved = _resolve(target, modules)
            if resolved is not None and resolved != name and (resolved, node.lineno) not in found:
                found.append((resolved, node.lineno))
    return found


@functools.lru_cache(maxsize=1)
def import_edges() -> tuple[Edge, ...]:
    modules = _module_files()
    return tuple((name, target, path, line) for name, path in modules.items()
                 for target, line in module_imports(name, path, modules))


def find_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """One cycle (``[a, b, ..., a]``) per strongly connected component that has one (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    components: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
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
            if len(comp) > 1 or v in graph.get(v, ()):
                components.append(comp)

    for v in sorted(graph):
        if v not in index:
            visit(v)
    cycles = []
    for comp in components:
        members = set(comp)
        start = min(comp)
        # a shortest path back to start inside the component (breadth first)
        prev: dict[str, str] = {}
        frontier, seen, end = [start], {start}, None
        while frontier and end is None:
            nxt = []
            for v in frontier:
                for w in sorted(graph.get(v, ())):
                    if w == start:
                        end = v
                        break
                    if w in members and w not in seen:
                        seen.add(w)
                        prev[w] = v
                        nxt.append(w)
                if end is not None:
                    break
            frontier = nxt
        path = [end]
        while path[-1] != start:
            path.append(prev[path[-1]])
        cycles.append(list(reversed(path)) + [start])
    return cycles


def unit_of(module: str) -> str:
    """The layering unit of ``module``: the longest unit name it is in."""
    best = max((u for u in RANK if module == u or module.startswith(u + ".")), key=len, default=None)
    assert best is not None, f"{module} is in no layer of LAYERS"
    return best


def layer_violations(edges: tuple[Edge, ...]) -> list[str]:
    out = []
    for src, dst, path, line in edges:
        us, ud = unit_of(src), unit_of(dst)
        if us == ud or RANK[ud] < RANK[us]:
            continue
        allowed = ", ".join(u for layer in LAYERS[: RANK[us]] for u in layer) or "nothing of ours"
        out.append(f"{path.relative_to(ROOT)}:{line}: {src} imports {dst} "
                   f"({us} may import only its own modules and {allowed})")
    return out


def _where(edges: tuple[Edge, ...], src: str, dst: str) -> str:
    return next(f"{p.relative_to(ROOT)}:{line}" for s, d, p, line in edges if s == src and d == dst)


# --------------------------------------------------------------------------- the rules


def test_the_graph_is_read() -> None:
    # A parser that found nothing would pass every rule below.
    edges = {(s, d) for s, d, _, _ in import_edges()}
    assert ("pedictl.cli.main", "pedictl.execution.campaign") in edges  # a lazy import
    assert ("controllers.anchor", "controllers.allocation") in edges
    assert ("objects.urdf", "common.tempfiles") in edges
    assert len(edges) > 200


def test_no_module_imports_itself_back() -> None:
    edges = import_edges()
    graph: dict[str, set[str]] = {}
    for src, dst, _, _ in edges:
        graph.setdefault(src, set()).add(dst)
    cycles = find_cycles(graph)
    described = [" -> ".join(c) + "  (" + ", ".join(_where(edges, a, b) for a, b in zip(c, c[1:])) + ")"
                 for c in cycles]
    assert not described, "import cycles:\n  " + "\n  ".join(described)


def test_each_layer_imports_only_the_layers_below() -> None:
    bad = layer_violations(import_edges())
    assert not bad, "imports against the layering:\n  " + "\n  ".join(bad)


def test_only_behaviors_and_templates_import_the_templates() -> None:
    bad = [f"{p.relative_to(ROOT)}:{line}: {s} imports {d}" for s, d, p, line in import_edges()
           if d.startswith("controllers.templates.")
           and not s.startswith(("controllers.templates.", "controllers.behaviors."))]
    assert not bad, "the templates are composed by the behaviors only:\n  " + "\n  ".join(bad)


# --------------------------------------------------------------------------- the checker itself


def test_the_checker_names_a_cycle_and_an_upward_import() -> None:
    assert find_cycles({"a": {"b"}, "b": {"c"}, "c": {"a", "d"}, "d": set()}) == [["a", "b", "c", "a"]]
    assert find_cycles({"a": {"a"}}) == [["a", "a"]]
    assert find_cycles({"a": {"b"}, "b": set()}) == []
    up = layer_violations((("objects.urdf", "robots.backend", ROOT / "objects" / "urdf.py", 3),
                           ("pedictl.store.writer", "pedictl.execution.runner", ROOT / "x.py", 9),
                           ("pedictl.cli.main", "pedictl.store.writer", ROOT / "y.py", 1)))
    assert len(up) == 2
    assert up[0].startswith("objects/urdf.py:3: objects.urdf imports robots.backend (objects may import only")
    assert "pedictl.store.writer imports pedictl.execution.runner" in up[1]
