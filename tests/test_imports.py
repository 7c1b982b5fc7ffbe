"""The package's import graph: no cycles among pipeline modules, and verification below synthesis.

The graph is read with ``ast`` from the source, every import statement counted wherever it
stands (a function-local import that closes a cycle only moves the failure to run time). A
planted cycle pins the rule, so the test can fail.
"""
from __future__ import annotations

import ast
from pathlib import Path

PKG = Path(__file__).resolve().parents[1] / "pipeline"


def _modules(root: Path) -> dict[str, Path]:
    """{"cases": .../cases.py, "studies.runner": ..., "studies": .../studies/__init__.py, "": __init__}."""
    out = {}
    for p in root.rglob("*.py"):
        parts = list(p.relative_to(root).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = p
    return out


def import_graph(root: Path, top: str = "pipeline") -> dict[str, set[str]]:
    """{module: modules of the package it imports}, dotted relative to ``root``."""
    mods = _modules(root)
    graph = {}
    for mod, path in mods.items():
        here = mod.split(".") if path.name == "__init__.py" else mod.split(".")[:-1]
        here = [x for x in here if x]
        deps = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    if node.level - 1 > len(here):
                        continue
                    prefix = here[:len(here) - (node.level - 1)] + (node.module.split(".") if node.module else [])
                elif node.module and node.module.split(".")[0] == top:
                    prefix = node.module.split(".")[1:]
                else:
                    continue
                deps.add(".".join(prefix))
                deps |= {".".join(prefix + [a.name]) for a in node.names}     # ``from . import x``: x a module
            elif isinstance(node, ast.Import):
                deps |= {a.name.split(".", 1)[1] for a in node.names if a.name.startswith(top + ".")}
        graph[mod] = {d for d in deps if d in mods and d != mod}
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan), each sorted."""
    index, low, stack, on, found = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def _reachable(graph: dict[str, set[str]], start: str) -> set[str]:
    seen, todo = set(), [start]
    while todo:
        m = todo.pop()
        if m not in seen:
            seen.add(m)
            todo.extend(graph[m])
    return seen - {start}


def test_pipeline_has_no_import_cycles():
    graph = import_graph(PKG)
    assert {"model.plant", "paper.cases", "lmi.solve", "lmi.conic", "infra.parallel"} <= set(graph)      # the walk saw the package
    assert not cycles(graph), f"import cycles among pipeline modules: {cycles(graph)}"


def test_a_planted_cycle_is_found(tmp_path):
    """a -> b at the top, b -> a inside a function: still a cycle; c -> a alone is not."""
    pkg = tmp_path / "pipeline"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "sub" / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from . import b\n")
    (pkg / "b.py").write_text("def f():\n    from .a import x\n    return x\n")
    (pkg / "sub" / "c.py").write_text("from ..a import y\nfrom pipeline.sub import d\n")
    (pkg / "sub" / "d.py").write_text("import pipeline.sub.c\n")
    graph = import_graph(pkg)
    # ``from . import b`` runs the package's __init__ too: the edge to "" is real
    assert graph["a"] == {"", "b"} and graph["b"] == {"a"} and graph["sub.c"] == {"a", "sub", "sub.d"}
    assert cycles(graph) == [["a", "b"], ["sub.c", "sub.d"]]


def test_verification_and_the_plant_side_do_not_climb_into_the_synthesis():
    """checks (verification), outputs and obstruction read the plant, never the LMI code above it."""
    graph = import_graph(PKG)
    synthesis_side = {m for m in graph if m.split(".")[0] in ("lmi", "synthesis")}
    for mod in ("verify.verification", "model.outputs", "model.obstruction"):
        assert not _reachable(graph, mod) & synthesis_side, (mod, sorted(_reachable(graph, mod) & synthesis_side))
