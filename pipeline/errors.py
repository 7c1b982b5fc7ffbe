"""The one error type that reaches the user as a single line, not a traceback."""


class InputError(Exception):
    """Bad input: names the file, the field and what is wrong.

    The CLI prints ``str(err)`` on one line of stderr and exits with status 2.
    """

    def __init__(self, file, field: str, problem: str):
        self.file = str(file)
        self.field = field
        self.problem = problem
        super().__init__(f"{self.file}: {field}: {problem}")


class SynthesisError(Exception):
    """A synthesis that produced no certified solution (infeasible, solver failure).

    Reported like an :class:`InputError` (one line, exit 2): it is a verdict on
    the case file's parameters, not a bug.
    """
