"""One-way layers: the package's imports, parsed with ast, form no circle, and no module imports a
layer above its own (nor a peer at its own rank: ingest and analytics, runs and report).

Every import counts, at module level or inside a function (a lazy import still ties the two
modules together), `if TYPE_CHECKING:` blocks included (there are none; a type-only import
of a higher layer would be a design smell all the same).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "vpr_analytics"

# lowest first; a module may import modules of its own layer and of lower ranks only
LAYERS: list[tuple[int, str, tuple[str, ...]]] = [
    (0, "base", ("vpr_analytics", "errors", "faults", "paths", "slug", "limits", "progress", "display",
                 "readonly", "atomic", "settings")),
    (1, "schema", ("schema", "manifest", "sqlfiles", "verify")),
    (2, "lake", ("views", "lake", "results", "lake_recover")),
    (3, "engine", ("engine", "engine_spark", "lake_check", "sqlpipeline")),
    (4, "sources", ("datasets", "extractors")),
    (5, "ingest", ("ingest",)),
    (5, "analytics", ("analytics",)),
    (6, "runs", ("runs",)),
    (6, "report", ("report",)),
    (7, "pipeline", ("pipeline",)),
    (8, "cli", ("cli",)),
]
# circles that exist today and are removed by another change; each must still be a circle while
# its modules exist (once they are gone, the entry is moot: delete it)
KNOWN_CYCLES: list[tuple[set[str], str]] = []


def module_name(path: Path) -> str:
    rel = path.relative_to(PACKAGE.parent).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


def modules() -> dict[str, Path]:
    return {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def imported(name: str, path: Path, known: dict[str, Path]) -> set[str]:
    """The package's modules that module `name` imports (anywhere in it)."""
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        targets: list[str] = []
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                root = ".".join(base + ([node.module] if node.module else []))
            else:
                root = node.module or ""
            targets = [f"{root}.{a.name}" if f"{root}.{a.name}" in known else root for a in node.names]
        for target in targets:
            while target not in known and "." in target:
                target = target.rsplit(".", 1)[0]
            if target in known and target != name and target.startswith("vpr_analytics"):
                out.add(target)
    return out


def graph() -> dict[str, set[str]]:
    known = modules()
    return {name: imported(name, path, known) for name, path in known.items()}


def layer_of(module: str) -> tuple[int, str]:
    inner = module.split(".", 1)[1] if "." in module else module
    top = inner.split(".")[0]
    for rank, layer, members in LAYERS:
        if module == "vpr_analytics" and "vpr_analytics" in members:
            return rank, layer
        if top in members:
            return rank, layer
    raise KeyError(module)


def cycles(edges: dict[str, set[str]]) -> list[set[str]]:
    """The strongly connected components of more than one module (Tarjan's algorithm, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    found: list[set[str]] = []
    counter = 0
    for start in sorted(edges):
        if start in index:
            continue
        work = [(start, iter(sorted(edges[start])))]
        index[start] = low[start] = counter
        counter += 1
        stack.append(start)
        on.add(start)
        while work:
            v, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = counter
                    counter += 1
                    stack.append(child)
                    on.add(child)
                    work.append((child, iter(sorted(edges[child]))))
                elif child in on:
                    low[v] = min(low[v], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                component = set()
                while True:
                    w = stack.pop()
                    on.discard(w)
                    component.add(w)
                    if w == v:
                        break
                if len(component) > 1:
                    found.append(component)
    return found


def test_the_cycle_finder_finds_a_planted_cycle() -> None:
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [{"a", "b", "c"}]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_the_import_parser_sees_relative_and_lazy_imports() -> None:
    edges = graph()
    assert "vpr_analytics.errors" in edges["vpr_analytics.engine"]  # from .errors import VprError
    assert "vpr_analytics.engine_spark" in edges["vpr_analytics.cli.common"]  # inside a method
    assert "vpr_analytics.analytics.complementarity" in edges["vpr_analytics.cli.complementarity"]  # from ..analytics import x


def test_no_import_circle() -> None:
    found = cycles(graph())
    known = [c for c, _ in KNOWN_CYCLES]
    unexpected = [sorted(c) for c in found if c not in known]
    assert not unexpected, f"import circles: {unexpected}"
    present = set(graph())
    for cycle, why in KNOWN_CYCLES:
        if cycle <= present:  # its modules are still there: it must still be the circle it was
            assert cycle in found, f"the known circle {sorted(cycle)} ({why}) is gone: remove it from KNOWN_CYCLES"


def test_every_module_has_a_layer() -> None:
    missing = []
    for name in modules():
        try:
            layer_of(name)
        except KeyError:
            missing.append(name)
    assert not missing, f"modules in no layer of tests/test_layers.py LAYERS (place them): {missing}"


@pytest.mark.parametrize("rank, layer, members", LAYERS, ids=[layer for _, layer, _ in LAYERS])
def test_nothing_imports_a_layer_above_it(rank: int, layer: str, members: tuple[str, ...]) -> None:
    wrong = []
    for module, targets in graph().items():
        if layer_of(module)[1] != layer:
            continue
        for target in sorted(targets):
            target_rank, target_layer = layer_of(target)
            if target_rank > rank or (target_rank == rank and target_layer != layer):
                wrong.append(f"{module} ({layer}) imports {target} ({target_layer})")
    assert not wrong, "\n".join(wrong)


def test_the_layers_are_what_the_readme_says() -> None:
    """README's development section states the order; a change of LAYERS is a change of it."""
    readme = (PACKAGE.parent / "README.md").read_text()
    order = " < ".join(" / ".join(layer for r, layer, _ in LAYERS if r == rank)
                       for rank in sorted({r for r, _, _ in LAYERS}))
    assert order in readme, order
