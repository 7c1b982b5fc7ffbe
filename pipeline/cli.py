"""Command line: ``python -m pipeline {check,reproduce,compare,bench}``.

I/O lives here and in the stages; a bad input becomes one line on stderr and
exit status 2, never a traceback.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .errors import InputError, SynthesisError

ROOT = Path(__file__).resolve().parents[1]


def _check(args) -> int:
    from .cases import load_any

    obj = load_any(args.file)
    kind = type(obj).__name__ if not isinstance(obj, tuple) else "published gains"
    print(f"{args.file}: valid ({kind})")
    return 0


def _reproduce(args) -> int:
    from .stages import run_all

    return run_all(Path(args.cases), Path(args.out), force=args.force)


def _compare(args) -> int:
    import tempfile

    from .compare import compare_dirs, format_mismatches
    from .stages import run_all

    reference = Path(args.reference)
    with tempfile.TemporaryDirectory(prefix="lfc-compare-") as tmp:
        fresh = Path(tmp) / "artifacts"
        run_all(Path(args.cases), fresh, force=True)
        rows = compare_dirs(fresh, reference)
    print(format_mismatches(rows))
    return 1 if rows else 0


def _reference(args) -> int:
    from .compare import write_reference
    from .stages import case_files

    names = [p.stem for p in case_files(Path(args.cases))]
    for p in write_reference(Path(args.out), Path(args.reference), names):
        print(p)
    return 0


def _bench(args) -> int:
    import subprocess

    rc = 0
    for script in sorted((ROOT / "bench").glob("bench_*.py")):
        print(f"== {script.name}", flush=True)
        # each benchmark is its own process: its own argv, and no warm imports from the one before
        rc |= subprocess.run([sys.executable, str(script)], cwd=ROOT).returncode
    return rc


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m pipeline", description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    c = sub.add_parser("check", help="validate one case, system or published-gains file")
    c.add_argument("file")
    c.set_defaults(func=_check)
    r = sub.add_parser("reproduce", help="run every stage for every case file")
    r.add_argument("--cases", default=str(ROOT / "paper_cases"))
    r.add_argument("--out", default=str(ROOT / "artifacts"))
    r.add_argument("--force", action="store_true", help="rerun stages whose inputs are unchanged")
    r.set_defaults(func=_reproduce)
    cmp = sub.add_parser("compare", help="regenerate into a fresh folder and compare with the reference set")
    cmp.add_argument("--cases", default=str(ROOT / "paper_cases"))
    cmp.add_argument("--reference", default=str(ROOT / "artifacts" / "reference"))
    cmp.set_defaults(func=_compare)
    ref = sub.add_parser("reference", help="refresh artifacts/reference from artifacts/ (review the diff)")
    ref.add_argument("--cases", default=str(ROOT / "paper_cases"))
    ref.add_argument("--out", default=str(ROOT / "artifacts"))
    ref.add_argument("--reference", default=str(ROOT / "artifacts" / "reference"))
    ref.set_defaults(func=_reference)
    b = sub.add_parser("bench", help="benchmarks: synthesis, simulation, whole pipeline")
    b.set_defaults(func=_bench)
    args = ap.parse_args(argv)
    try:
        return args.func(args)
    except (InputError, SynthesisError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
