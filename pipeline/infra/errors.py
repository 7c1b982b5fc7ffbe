"""The errors that reach the user as one line on stderr, and their exit statuses.

``pipeline.cli`` has the one handler that maps them (see its docstring):
:class:`InputError` -> 2, :class:`SynthesisError` -> 3, ``OSError`` (and
:class:`LockBusy`, a kind of it) and ``MemoryError`` -> 4; anything else is a
bug and keeps its traceback, exit 1.
"""

EXIT_OK = 0
EXIT_BUG = 1
EXIT_INPUT = 2
EXIT_INFEASIBLE = 3
EXIT_ENVIRONMENT = 4


class InputError(Exception):
    """Bad input: names the file, the field and what is wrong (exit 2)."""

    def __init__(self, file, field: str, problem: str):
        self.file = str(file)
        self.field = field
        self.problem = problem
        super().__init__(f"{self.file}: {field}: {problem}")

    def __reduce__(self):
        # a stage that fails in a pool worker sends its error back pickled (stages._run_graph)
        return InputError, (self.file, self.field, self.problem)


class SynthesisError(Exception):
    """A synthesis that produced no certified solution: infeasible, uncertifiable,
    or a solver failure (exit 3). A verdict on the case's parameters, not a bug."""


class ConfinementError(InputError):
    """A write aimed outside the output folder, or into the committed reference set (exit 2).

    Case names and referenced paths are validated before anything runs, so
    reaching this means a path was built from unchecked input: refuse, never write.
    """

    def __init__(self, path, root, why: str):
        super().__init__(path, "<write>", f"refused: {why} (output folder {root})")
        self._args = (path, root, why)

    def __reduce__(self):
        return ConfinementError, self._args


class LockBusy(OSError):
    """Another run holds the output folder's lock (exit 4, environment)."""
