"""The code a stage runs: its module and every package module it imports, found from the source.

A stage's cache key hashes these files (``stages``), so an edit of any module a stage can reach
reruns it and an edit elsewhere does not. Imports are read with ``ast``, wherever they stand.
"""
from __future__ import annotations

import ast
import functools
from pathlib import Path

from ..infra.paths import PACKAGE


def _source(module: str) -> Path | None:
    """``"paper.cases"`` -> pipeline/paper/cases.py, ``"infra.parallel"`` -> pipeline/infra/parallel.py (or a package's __init__)."""
    base = PACKAGE.joinpath(*module.split("."))
    for p in (base.with_suffix(".py"), base / "__init__.py"):
        if p.is_file():
            return p
    return None


def _local_imports(module: str) -> set[str]:
    src = _source(module)
    return set(_imports_of(module, str(src), src.stat().st_mtime_ns)) if src else set()


@functools.lru_cache(maxsize=None)
def _imports_of(module: str, src: str, mtime_ns: int) -> frozenset[str]:
    """Package modules ``module`` imports (dotted, relative to ``pipeline``). Parsing is most of a
    skipped run's time (13 stages x their modules), so once per file version."""
    tree = ast.parse(Path(src).read_bytes())    # bytes: decoded as Python does (UTF-8), never by the locale
    is_pkg = src.endswith("__init__.py")
    here = module.split(".") if is_pkg else module.split(".")[:-1]     # the module's own package
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = here[: len(here) - (node.level - 1)] if node.level > 1 else list(here)
                if node.level - 1 > len(here):
                    continue
            elif node.module and node.module.split(".")[0] == "pipeline":
                base = []
                node_module = node.module.split(".", 1)[1] if "." in node.module else ""
                out.update(_candidates(base, node_module, node.names))
                continue
            else:
                continue
            out.update(_candidates(base, node.module or "", node.names))
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name.startswith("pipeline."):
                    out.add(a.name.split(".", 1)[1])
    return frozenset(m for m in out if m != module and _source(m) is not None)


def _candidates(base: list[str], mod: str, names) -> set[str]:
    prefix = ".".join(base + ([mod] if mod else []))
    found = {prefix} if prefix else set()
    # ``from . import x`` / ``from .studies import runner``: the names may be modules themselves
    found |= {f"{prefix}.{a.name}" if prefix else a.name for a in names}
    return found


def code_deps(module: str) -> list[Path]:
    """The module's source and every package module it imports, transitively."""
    seen, todo = set(), [module]
    while todo:
        m = todo.pop()
        if m in seen:
            continue
        seen.add(m)
        todo.extend(_local_imports(m) - seen)
    return sorted(p for p in map(_source, seen) if p is not None)
