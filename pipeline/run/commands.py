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
    1 when anything is out of tolerance (the full list goes to ``--mismatches``).

    Before anything is regenerated: the reference and its whole tolerance file are validated, and
    the mismatch path is checked (``check_mismatch_path``: never into the reference set, a cases
    folder or the source, never over a file that is not an earlier mismatch list); then what a
    killed compare left in the temp dir is removed (``remove_stale_work_folders``)."""
    from . import stages
    from .compare import (check_mismatch_path, check_reference, compare_dirs, format_report,
                          remove_stale_work_folders, work_folder, write_mismatch_list)

    reference, cases, mismatches = Path(args.reference), Path(args.cases), Path(args.mismatches)
    check_reference(reference)              # a missing or broken reference: exit 2 now, not after the run
    check_mismatch_path(mismatches, reference, cases)
    stale = remove_stale_work_folders()
    if stale:
        print(f"removed {len(stale)} temporary folder(s) left by an interrupted compare", file=sys.stderr,
              flush=True)
    stats: dict = {}
    with work_folder() as tmp:
        fresh = tmp / "artifacts"
        stages.run_all(cases, fresh, force=True)
        rows = compare_dirs(fresh, reference, stats)
    full = write_mismatch_list(mismatches, rows, reference=reference, cases=cases)
    print(format_report(rows, stats, full))
    return 1 if rows else 0


def reference(args) -> int:
    """Refresh the reference set from a complete, verified run of the committed code; print every
    file written. ``--check``: write nothing; 1 when any stage of the reference was made by other
    code than the checkout's (each such stage printed with the files that differ)."""
    from .compare import stale_stages, write_reference

    if args.check:
        stale = stale_stages(Path(args.reference))
        for name, files in stale.items():
            shown = ", ".join(files[:4]) + (f" and {len(files) - 4} more" if len(files) > 4 else "")
            print(f"stale: {name}: {shown}")
        print(f"{args.reference}: {len(stale)} stage(s) made by other code than the checkout's"
              if stale else f"{args.reference}: every stage made by the checkout's code")
        return 1 if stale else 0
    for p in write_reference(Path(args.out), Path(args.reference), allow_dirty=args.allow_dirty):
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
