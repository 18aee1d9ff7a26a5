"""The shape of the package (docs/architecture.md): no import cycles, data flows down the
stage table, no stage imports the CLI or the benchmarks, no private name crosses a module.

The import graph is grimp's (the library behind import-linter): every import statement of
every module, those inside functions included.
"""

from __future__ import annotations

import ast
from pathlib import Path

import grimp
import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "keyclone"

# The stages, top to bottom: a stage imports only stages above it (and keyclone.errors).
STAGES = ("source", "kinematics", "keypose", "codebook", "library", "link", "robot", "report")
# Deliberate exceptions, each with its reason (docs/architecture.md).
ALLOWED_UPWARD = {
    # the built-in demonstrator scripts its arms in joint space with the forward model
    ("keyclone.source.demonstrator", "keyclone.kinematics"),
}


@pytest.fixture(scope="module")
def graph():
    return grimp.build_graph("keyclone")


def _stage(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[1] in STAGES else None


def _cycles(graph) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found = []
    for root in sorted(graph.modules):
        if root in index:
            continue
        work = [(root, iter(sorted(graph.find_modules_directly_imported_by(root))))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(graph.find_modules_directly_imported_by(w)))))
                elif w in on_stack:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on_stack.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    found.append(sorted(comp))
    return found


def test_no_import_cycles(graph):
    assert _cycles(graph) == []


def test_cycle_finder_finds_a_cycle():
    g = grimp.ImportGraph()
    for m in ("p", "p.a", "p.b", "p.c"):
        g.add_module(m)
    g.add_import(importer="p.a", imported="p.b")
    g.add_import(importer="p.b", imported="p.a")
    g.add_import(importer="p.c", imported="p.a")
    assert _cycles(g) == [["p.a", "p.b"]]


def test_stages_never_import_the_cli_or_the_benchmarks(graph):
    bad = [
        (m, i)
        for m in sorted(graph.modules)
        if _stage(m)
        for i in graph.find_modules_directly_imported_by(m)
        if i.startswith(("keyclone.cli", "keyclone.bench", "keyclone.orchestrate"))
    ]
    assert bad == []


def test_data_flows_down_the_stage_table(graph):
    bad = []
    for m in sorted(graph.modules):
        s = _stage(m)
        if s is None:
            continue
        for i in graph.find_modules_directly_imported_by(m):
            t = _stage(i)
            if t is None or STAGES.index(t) <= STAGES.index(s):
                continue
            if not any(m == a and (i == b or i.startswith(b + ".")) for a, b in ALLOWED_UPWARD):
                bad.append((m, i))
    assert bad == []


def _private_imports(path: Path, root: Path = SRC) -> list[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and (node.level or (node.module or "").startswith("keyclone")):
            for alias in node.names:
                if alias.name.startswith("_") and not alias.name.startswith("__"):
                    out.append(f"{path.relative_to(root)}:{node.lineno}: {node.module or '.'}.{alias.name}")
    return out


def test_no_private_name_is_imported_from_another_module():
    assert [p for f in sorted(SRC.rglob("*.py")) for p in _private_imports(f)] == []


def test_private_import_finder_finds_one(tmp_path):
    f = tmp_path / "m.py"
    f.write_text("from .store import _rows, Library\nfrom keyclone.x import __version__\n")
    assert [line.split(": ", 1)[1] for line in _private_imports(f, tmp_path)] == ["store._rows"]
