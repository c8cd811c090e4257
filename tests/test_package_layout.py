"""The package's layout: no import cycle between its subpackages and top-level modules.

Every import in gltf_thumbs/ counts, the ones inside functions too (a lazy
import is still a dependency). A node is a subpackage (``stages``, ``gltf``,
``renderer``, ...) or a top-level module (``pipeline``, ``types``, ...); the
package's ``__init__`` is the public facade over all of them and is left out.
"""

from __future__ import annotations

import ast
from pathlib import Path

import gltf_thumbs

ROOT = Path(gltf_thumbs.__file__).parent


def _node(module: str) -> str | None:
    """'gltf_thumbs.stages.load' -> 'stages'; None outside the package or for its __init__."""
    parts = module.split(".")
    if parts[0] != "gltf_thumbs" or len(parts) < 2:
        return None
    return parts[1]


def _imports(path: Path) -> set[str]:
    """Absolute names of the modules a file imports (``from .. import X`` names X too)."""
    package = ".".join(("gltf_thumbs", *path.relative_to(ROOT).with_suffix("").parts))
    if path.name != "__init__.py":
        package = package.rsplit(".", 1)[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = package.split(".")
            base = base[: len(base) - node.level + 1] if node.level else []
            target = ".".join([*base, *([node.module] if node.module else [])])
            out.add(target)
            out |= {f"{target}.{a.name}" for a in node.names}
    return out


def dependency_graph() -> dict[str, set[str]]:
    graph: dict[str, set[str]] = {}
    for path in sorted(ROOT.rglob("*.py")):
        source = _node(".".join(("gltf_thumbs", *path.relative_to(ROOT).with_suffix("").parts)))
        if source is None or source == "__init__":
            continue
        graph.setdefault(source, set())
        for name in _imports(path):
            target = _node(name)
            if (
                target
                and target not in (source, "__init__")
                and ((ROOT / target).is_dir() or (ROOT / f"{target}.py").exists())
            ):
                graph[source].add(target)
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """One cycle (as a closed path) per strongly connected set of two or more nodes."""
    found, seen = [], set()
    for start in sorted(graph):
        if start in seen:
            continue
        stack, path = [(start, iter(sorted(graph[start])))], [start]
        while stack:
            node, succ = stack[-1]
            nxt = next(succ, None)
            if nxt is None:
                stack.pop(), path.pop()
            elif nxt in path:
                cycle = path[path.index(nxt) :] + [nxt]
                if not seen & set(cycle):
                    found.append(cycle)
                    seen |= set(cycle)
            elif nxt in graph:
                stack.append((nxt, iter(sorted(graph[nxt])))), path.append(nxt)
    return found


def test_the_cycle_finder_finds_a_cycle():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c", "a"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_the_graph_sees_lazy_and_relative_imports():
    graph = dependency_graph()
    assert {"stages", "gltf", "renderer", "batch", "gallery", "cli", "pipeline"} <= set(graph)
    assert "stages" in graph["pipeline"] and "options" in graph["stages"]
    assert "pipeline" in graph["cli"]  # imported inside the convert command


def test_no_import_cycle_between_subpackages():
    graph = dependency_graph()
    assert cycles(graph) == [], {k: sorted(v) for k, v in graph.items()}


def test_modules_and_functions_stay_short():
    """Modules under 400 lines; functions of 60 lines at most unless a comment
    on their closing line (or the line after it) says why."""
    long = []
    for path in sorted(ROOT.rglob("*.py")):
        text = path.read_text()
        lines = text.splitlines()
        assert len(lines) < 400, f"{path.relative_to(ROOT)}: {len(lines)} lines"
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                closing = lines[node.end_lineno - 1 : node.end_lineno + 1]
                if node.end_lineno - node.lineno + 1 > 60 and not any("#" in ln for ln in closing):
                    long.append(f"{path.relative_to(ROOT)}:{node.lineno} {node.name}")
    assert long == []
