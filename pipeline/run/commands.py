"""The bodies of the CLI's commands: ``check``, ``reproduce``, ``compare``, ``reference``, ``bench``.

Each takes the parsed arguments (``cli.parser``) and returns the exit status; ``cli.main`` maps
every exception to its status and its one ``error:`` line. Heavy modules are imported inside
each command, so ``check`` and a fully cached ``reproduce`` stay fast.
"""
from __future__ import annotations

import sys
from pathlib import Path

from ..infra.paths import REPO


def check(args) -> int:
    """Validate one case, system or published-gains file; print what it is."""
    from ..paper.cases import load_any

    obj = load_any(args.file)
    kind = type(obj).__name__ if not isinstance(obj, tuple) else "published gains"
    print(f"{args.file}: valid ({kind})")
    return 0


def reproduce(args) -> int:
    """Run every stage for every case file into the output folder (cached stages are skipped)."""
    from .stages import run_all

    return run_all(Path(args.cases), Path(args.out), force=args.force, wait=args.wait, dry_run=args.dry_run)


def compare(args) -> int:
    """Regenerate every artifact into a temporary folder and compare it with the reference set;
    1 when anything is out of tolerance (the full list goes to ``--mismatches``)."""
    import tempfile

    from .compare import check_reference, compare_dirs, format_report, write_mismatch_list
    from .stages import run_all

    reference = Path(args.reference)
    check_reference(reference)              # a missing or broken reference: exit 2 now, not after the run
    stats: dict = {}
    with tempfile.TemporaryDirectory(prefix="lfc-compare-") as tmp:
        fresh = Path(tmp) / "artifacts"
        run_all(Path(args.cases), fresh, force=True)
        rows = compare_dirs(fresh, reference, stats)
    full = write_mismatch_list(Path(args.mismatches), rows)
    print(format_report(rows, stats, full))
    return 1 if rows else 0


def reference(args) -> int:
    """Refresh the reference set from a complete, verified run; print every file written."""
    from .compare import write_reference

    for p in write_reference(Path(args.out), Path(args.reference)):
        print(p)
    return 0


def bench(args) -> int:
    """Run every ``bench/bench_*.py``, each in its own process; non-zero when any failed."""
    import subprocess

    rc = 0
    for script in sorted((REPO / "bench").glob("bench_*.py")):
        print(f"== {script.name}", flush=True)
        # each benchmark is its own process: its own argv, and no warm imports from the one before
        rc |= subprocess.run([sys.executable, str(script)], cwd=REPO).returncode
    return rc
