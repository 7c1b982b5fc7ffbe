"""The pipeline's stages, run in order for every case file in ``paper_cases/``.

A stage is a thin function from files to files: it reads a case and the
artifacts of earlier stages, and writes its own artifacts atomically.
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

from . import audit
from .cases import load_case


def case_files(cases_dir: Path) -> list[Path]:
    return sorted(cases_dir.glob("case*.toml"))


def run_all(cases_dir: Path, out: Path, force: bool = False) -> int:
    # Validate every case before anything is written: a bad file leaves no half-written artifacts.
    cases = [load_case(p) for p in case_files(cases_dir)]
    for case in cases:
        t0 = time.perf_counter()
        audit.run(case, out / case.name)
        print(f"{case.name}: audit ran in {time.perf_counter() - t0:.2f} s", file=sys.stderr)
    return 0
