"""The package's import graph: imports run down the layers, and no cycles among pipeline modules.

The layers, top to bottom (``pipeline/README.md``)::

    cli > run > report > ledger > studies > synthesis > {lmi, verify, simulation} > model > paper > infra

A module may import its own subpackage and any subpackage below it; the three siblings
``lmi``, ``verify`` and ``simulation`` may not import each other (verification must not reach
into the LMI code it re-checks, and the simulation must not need either).

The graph is read with ``ast`` from the source, every import statement counted wherever it
stands (a function-local import that climbs only moves the failure to run time). A planted
cycle and a planted upward import pin the rules, so the tests can fail.
"""
from __future__ import annotations

import ast
from pathlib import Path

PKG = Path(__file__).resolve().parents[1] / "pipeline"


def _modules(root: Path) -> dict[str, Path]:
    """{"paper.cases": .../paper/cases.py, "infra.parallel": ..., "studies": .../studies/__init__.py, "": __init__}."""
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


#: Rank of each subpackage (higher imports lower); equal ranks across different subpackages are siblings.
LAYERS = {"__main__": 10, "cli": 9, "run": 8, "report": 7, "ledger": 6, "studies": 5, "synthesis": 4,
          "lmi": 3, "verify": 3, "simulation": 3, "model": 2, "paper": 1, "infra": 0}


def layer_violations(graph: dict[str, set[str]], layers: dict[str, int] = LAYERS) -> list[str]:
    """Every import ``a -> b`` that climbs a layer or crosses between siblings, as ``"a -> b"``;
    a module outside every layer is reported too, so a new folder cannot slip past the rule.
    Imports of the package root ``pipeline/__init__.py`` (version only) are allowed everywhere."""
    out = []
    for mod in sorted(graph):
        top = mod.split(".")[0]
        if mod and top not in layers:
            out.append(f"{mod}: in no layer")
            continue
        for dep in sorted(graph[mod]):
            dep_top = dep.split(".")[0]
            if not dep or dep_top == top or not mod:
                continue
            if dep_top not in layers or layers[dep_top] >= layers[top]:
                out.append(f"{mod} -> {dep}")
    return out


def test_pipeline_has_no_import_cycles():
    graph = import_graph(PKG)
    assert {"model.plant", "paper.cases", "lmi.solve", "lmi.conic", "infra.parallel"} <= set(graph)  # the walk saw the package
    assert not cycles(graph), f"import cycles among pipeline modules: {cycles(graph)}"


def test_imports_run_down_the_layers():
    graph = import_graph(PKG)
    assert set(LAYERS) - {"__main__"} <= {m.split(".")[0] for m in graph}     # every layer exists
    assert not layer_violations(graph), "imports that climb or cross: " + "; ".join(layer_violations(graph))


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


def test_planted_upward_and_sibling_imports_are_found(tmp_path):
    """model -> lmi climbs (inside a function too), lmi -> verify crosses siblings, lmi -> model
    and verify -> infra run down, a stray top-level module is in no layer."""
    pkg = tmp_path / "pipeline"
    for sub in ("model", "lmi", "verify", "infra"):
        (pkg / sub).mkdir(parents=True)
        (pkg / sub / "__init__.py").write_text("")
    (pkg / "__init__.py").write_text("")
    (pkg / "model" / "plant.py").write_text("def f():\n    from ..lmi import solve\n")
    (pkg / "lmi" / "solve.py").write_text("from ..model import plant\nfrom pipeline.verify import hinf\n")
    (pkg / "verify" / "hinf.py").write_text("from ..infra import errors\nfrom .. import __version__\n")
    (pkg / "infra" / "errors.py").write_text("")
    (pkg / "stray.py").write_text("")
    found = layer_violations(import_graph(pkg))
    assert found == ["lmi.solve -> verify", "lmi.solve -> verify.hinf", "model.plant -> lmi",
                     "model.plant -> lmi.solve", "stray: in no layer"]
