"""Command line: ``python -m pipeline {check,reproduce,compare,reference,bench}``.

Exit statuses
-------------
Every expected failure ends as ONE line on stderr, ``error: <cause>``, and a
distinct exit status; only a bug shows a traceback.

====  =====================================================================
0     success (``compare``: every reference quantity within tolerance)
1     ``compare``: some quantity out of tolerance (the table is on stdout);
      any other command: an unexpected bug, printed with its traceback
2     bad input: a case, system or published-gains file (the line names
      file, field and problem), a case name or path that is refused (an
      empty path or the root; a ``--mismatches`` file in the reference set,
      a cases folder or the source, or over a file that is not an earlier
      mismatch list), a malformed ``tolerances.toml``, an option's bad value
      (``--wait nan``; a usage error is one line too), a work bound exceeded
      (the line gives the estimate and the limit)
3     infeasible or uncertifiable: a synthesis with no certified solution,
      or a solver panic
4     environment: read-only or full disk, permission denied, missing
      file system resources, out of memory, or another run holding the
      output folder's lock (``reproduce --wait SECONDS`` waits for it)
130   interrupted (Ctrl-C)
====  =====================================================================

``make reproduce`` / ``make compare`` / ``make check FILE=...`` run the same
commands. GNU make itself always exits with 2 when a recipe fails, so the
Makefile prints the command's own status as its last line
(``pipeline exit status: N``) and ``make`` reports it as ``Error N`` on
failure; scripts that branch on the status call ``.venv/bin/python -m
pipeline ...`` directly.
"""
from __future__ import annotations

import argparse
import math
import sys
import traceback
from pathlib import Path

from .infra.paths import REPO
from .run import commands
from .infra.errors import EXIT_BUG, EXIT_ENVIRONMENT, EXIT_INFEASIBLE, EXIT_INPUT, InputError, SynthesisError


class _Parser(argparse.ArgumentParser):
    """argparse in the house style: a usage error is ONE line ``error: <cause>`` on stderr, exit 2
    (argparse's own prints the usage block first). Subparsers are of this class too."""

    def error(self, message):
        self.exit(EXIT_INPUT, f"error: {_one_line(message)} (see `{self.prog} --help`)\n")


def _seconds(text: str) -> float:
    """``--wait``: a finite number of seconds >= 0 (``nan`` waited for ever on a held lock)."""
    try:
        v = float(text)
    except ValueError:
        v = math.nan
    if not (math.isfinite(v) and v >= 0):
        raise argparse.ArgumentTypeError(f"must be a finite number of seconds >= 0, got {text!r}")
    return v


def _path(flag: str):
    """A path option's type: refuses an empty (or blank) path, which pathlib reads as the current
    folder, and the filesystem root, resolved (``/``, ``//``, ``/..``, a link to ``/``): a dry run
    with ``--out /`` created ``/.lock``. Everything else is checked where it is used."""
    def check(text: str) -> str:
        if not text.strip():
            raise argparse.ArgumentTypeError(f"empty path{' (blank)' if text else ''}: name a folder or file")
        try:
            real = Path(text).resolve()
        except (OSError, RuntimeError, ValueError):
            return text                       # unresolvable (a link loop, NUL): refused where it is opened
        if real == real.parent:
            raise argparse.ArgumentTypeError(f"{text!r} is the filesystem root: refused (name a folder below it)")
        return text
    check.__name__ = flag                     # argparse names the type in "invalid <name> value"
    return check


#: Options whose value is a number: ``--wait -inf`` is glued into ``--wait=-inf`` before parsing (``_glue``).
_NUMBER_OPTIONS = ("--wait", "--workers")


def _glue(argv: list[str]) -> list[str]:
    """``--wait -inf`` -> ``--wait=-inf``. Why: argparse takes a token that starts with ``-`` for an
    option unless it matches its negative-number pattern (``-1``, ``-0.5``; not ``-inf``, ``-nan``
    or ``-1e3``), so ``--wait -inf`` failed as "expected one argument" instead of reaching the type
    function that says what is wrong. The ``=`` form is argparse's documented way to pass a value
    that starts with ``-``; only a token that parses as a number is glued, so an option that follows
    an option missing its value (``--wait --dry-run``) is still read as an option."""
    out, i = [], 0
    while i < len(argv):
        a = argv[i]
        if a == "--":                        # everything after is positional: left as it is
            out += argv[i:]
            break
        nxt = argv[i + 1] if i + 1 < len(argv) else None
        if a in _NUMBER_OPTIONS and nxt is not None and nxt.startswith("-"):
            try:
                float(nxt)
            except ValueError:
                pass
            else:
                out.append(f"{a}={nxt}")
                i += 2
                continue
        out.append(a)
        i += 1
    return out


def parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="python -m pipeline", description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    c = sub.add_parser("check", help="validate one case, system or published-gains file")
    c.add_argument("file")
    c.set_defaults(func=commands.check)
    # Where the studies' tasks run (pipeline.infra.parallel): the same options for every command that runs stages.
    engine = argparse.ArgumentParser(add_help=False)
    engine.add_argument("--dask", metavar="ADDRESS", default=None,
                        help="send the studies' tasks to this Dask scheduler (default: $DASK_SCHEDULER_ADDRESS; "
                             "unset: in-process or a local process pool)")
    engine.add_argument("--workers", type=int, default=None,
                        help="local process pool size (default: $LFC_WORKERS, else the CPU count)")
    r = sub.add_parser("reproduce", help="run every stage for every case file", parents=[engine])
    r.add_argument("--cases", type=_path("--cases"), default=str(REPO / "paper_cases"))
    r.add_argument("--out", type=_path("--out"), default=str(REPO / "artifacts"))
    r.add_argument("--force", action="store_true", help="rerun stages whose inputs are unchanged")
    r.add_argument("--wait", type=_seconds, default=0.0, metavar="SECONDS",
                   help="wait this long for another run's lock on the output folder (default: exit 4 at once)")
    r.add_argument("--dry-run", action="store_true",
                   help="validate, lock, check the manifest and list the stages that would run; write no artifact")
    r.set_defaults(func=commands.reproduce)
    cmp = sub.add_parser("compare", help="regenerate into a fresh folder and compare with the reference set",
                         parents=[engine])
    cmp.add_argument("--cases", type=_path("--cases"), default=str(REPO / "paper_cases"))
    cmp.add_argument("--reference", type=_path("--reference"), default=str(REPO / "artifacts" / "reference"))
    cmp.add_argument("--mismatches", type=_path("--mismatches"), default=str(REPO / "artifacts" / "compare_mismatches.csv"),
                     metavar="CSV",
                     help="where the full list of quantities out of tolerance is written (the printed "
                          "detail is capped); a new file, or a list an earlier compare wrote, outside the "
                          "reference set, the cases folder and the package's source")
    cmp.set_defaults(func=commands.compare)
    ref = sub.add_parser("reference", help="refresh artifacts/reference from artifacts/ (review the diff)")
    ref.add_argument("--cases", default=None, help=argparse.SUPPRESS)   # accepted for old scripts; unused
    ref.add_argument("--out", type=_path("--out"), default=str(REPO / "artifacts"))
    ref.add_argument("--reference", type=_path("--reference"), default=str(REPO / "artifacts" / "reference"))
    ref.add_argument("--allow-dirty", action="store_true",
                     help="copy a run made from uncommitted code (the manifest keeps git_dirty: true)")
    ref.add_argument("--check", action="store_true",
                     help="write nothing; exit 1 when the reference was made by other code than the checkout's")
    ref.set_defaults(func=commands.reference)
    b = sub.add_parser("bench", help="benchmarks: synthesis, simulation, whole pipeline")
    b.set_defaults(func=commands.bench)
    return ap


def _one_line(text: str) -> str:
    return " ".join(str(text).split()) or "(no message)"


#: Address space (bytes) one process of a run reaches: measured VmPeak of a cold ``reproduce``, main
#: process 0.40 GB, pool workers 0.76 and 0.90 GB; with some margin. Why checked first: under
#: ``ulimit -v`` below it, OpenBLAS's start-up in a worker retries a failed malloc forever (the run
#: hung, its heartbeat repeating), where no Python handler can see it.
RUN_ADDRESS_SPACE = 1_200_000_000


def _check_address_space(cmd: str) -> None:
    """A command that runs stages refuses at once (exit 4) a soft ``RLIMIT_AS`` below what it needs."""
    if cmd not in ("reproduce", "compare"):
        return
    try:
        import resource

        soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    except (ImportError, OSError, ValueError):
        return
    if soft != resource.RLIM_INFINITY and soft < RUN_ADDRESS_SPACE:
        raise MemoryError(f"the address-space limit (ulimit -v) is {soft / 1e6:.0f} MB; `{cmd}` needs about "
                          f"{RUN_ADDRESS_SPACE / 1e6:.0f} MB in each of its processes")


def _settle() -> None:
    """Before the last line of a failed run: stop the pool and the Dask client, release the pool's
    semaphores and stop multiprocessing's resource tracker, so that whatever it still has to say
    ("leaked semaphore objects") comes before our ``error:`` line, not after it."""
    try:
        import gc
        import multiprocessing.resource_tracker as rt

        from .infra import parallel as runner

        runner.abandon_pool()
        runner.shutdown()
        gc.collect()
        tracker = rt._resource_tracker
        if getattr(tracker, "_fd", None) is not None and hasattr(tracker, "_stop"):
            tracker._stop()
    except BaseException:         # the failure being reported matters more than this tidy-up
        pass


def _fail(status: int, message: str) -> int:
    _settle()
    sys.stderr.flush()
    print(f"error: {_one_line(message)}", file=sys.stderr, flush=True)
    return status


#: What a failed allocation says where it is not a MemoryError: mmap of a shared library under a
#: memory limit (``ulimit -v``), OpenBLAS's buffers, errno ENOMEM.
_OOM_TEXT = ("cannot allocate memory", "out of memory", "failed to map segment", "failed to allocate",
             "memoryerror", "unable to allocate", "mmap failed", "not enough memory")


def _out_of_memory(err: BaseException) -> bool:
    """``err``, or an error it was raised from, is a failed allocation."""
    import errno

    seen = set()
    while err is not None and id(err) not in seen:
        seen.add(id(err))
        text = str(err).lower()
        if isinstance(err, MemoryError) or getattr(err, "errno", None) == errno.ENOMEM \
                or any(t in text for t in _OOM_TEXT):
            return True
        err = err.__cause__ or err.__context__
    return False


def main(argv: list[str] | None = None) -> int:
    """Parse ``argv`` and run one command; the one top-level handler maps every failure to a status."""
    try:
        # a usage error is one line and exit 2 (``_Parser.error``); ``--help`` exits 0
        args = parser().parse_args(_glue(list(sys.argv[1:] if argv is None else argv)))
    except SystemExit as stop:
        return stop.code if isinstance(stop.code, int) else (0 if stop.code is None else EXIT_INPUT)
    from concurrent.futures.process import BrokenProcessPool

    try:
        _check_address_space(args.cmd)
        from .infra import parallel as runner

        try:
            # before the stages import numpy's heavy users: pins BLAS to one thread here and in every worker
            runner.configure(dask_address=getattr(args, "dask", None), workers=getattr(args, "workers", None))
        except ValueError as err:  # e.g. --workers 0, LFC_WORKERS=x
            return _fail(EXIT_INPUT, str(err))
        return args.func(args)
    except InputError as err:
        return _fail(EXIT_INPUT, str(err))
    except SynthesisError as err:
        return _fail(EXIT_INFEASIBLE, str(err))
    except BrokenProcessPool:
        # a worker that dies at once (a memory limit: spawn or import fails) leaves no error of its own
        return _fail(EXIT_ENVIRONMENT, "environment: a worker process of the run's pool died (out of memory, "
                                       "or killed); rerun with more memory or LFC_WORKERS=1")
    except OSError as err:
        if _out_of_memory(err):
            return _fail(EXIT_ENVIRONMENT, "environment: out of memory")
        where = f": {err.filename}" if err.filename and str(err.filename) not in str(err.strerror) else ""
        cause = err.strerror or str(err)
        return _fail(EXIT_ENVIRONMENT, f"environment: {_one_line(cause)}{_one_line(where) if where else ''}")
    except MemoryError as err:
        return _fail(EXIT_ENVIRONMENT, f"environment: out of memory{': ' + str(err) if str(err) else ''}")
    except ImportError as err:
        # a memory limit makes numpy's or OpenBLAS's import fail; a missing package is the environment
        # too; an import of this package's own modules that fails is a bug and keeps its traceback
        if _out_of_memory(err):
            return _fail(EXIT_ENVIRONMENT, "environment: out of memory (while importing "
                                           f"{err.name or 'a module'})")
        if not (err.name or "").startswith("pipeline"):
            return _fail(EXIT_ENVIRONMENT, f"environment: cannot import {err.name or 'a dependency'}: "
                                           f"{_one_line(err)[:200]}")
        traceback.print_exc()
        return EXIT_BUG
    except KeyboardInterrupt:
        return _fail(130, "interrupted")
    except BaseException as err:
        # Clarabel's Rust panics arrive as pyo3's PanicException, a BaseException: a solver failure
        if type(err).__name__ == "PanicException":
            return _fail(EXIT_INFEASIBLE, f"solver panic (infeasible or uncertifiable): {_one_line(err)}")
        if isinstance(err, SystemExit):
            raise
        if _out_of_memory(err) and not isinstance(err, (AssertionError, NameError, TypeError)):
            return _fail(EXIT_ENVIRONMENT, "environment: out of memory")
        traceback.print_exc()
        return EXIT_BUG
