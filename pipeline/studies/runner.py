"""The one parallel runner for every study (stub: in-process; the real engine lands with issue 9).

Studies call ``map_tasks(fn, tasks, desc=...)``: ``fn`` is a module-level function (picklable),
``tasks`` a list of arguments (one per call, each carrying its own seed when it draws random
numbers: seeds are per task, never per worker), and the results come back in task order, so a
study's rows are identical whatever executor ran them.
"""
from __future__ import annotations

from concurrent.futures import Executor
from typing import Callable, Iterable


def get_executor(n_tasks: int | None = None) -> Executor | None:
    """The executor for ``n_tasks`` tasks, or None for in-process execution."""
    return None


def map_tasks(fn: Callable, tasks: Iterable, *, desc: str = "", executor: Executor | None = None) -> list:
    """``[fn(t) for t in tasks]``, in order, on ``executor`` (default: ``get_executor``)."""
    tasks = list(tasks)
    ex = executor if executor is not None else get_executor(len(tasks))
    if ex is None:
        return [fn(t) for t in tasks]
    return list(ex.map(fn, tasks))
