"""Whole-pipeline timing: a cold run (every stage forced) and a warm run (all skipped).

Run with ``make bench``. Timings are measured here, never asserted in tests.
"""
import tempfile
import time
from pathlib import Path

from pipeline.stages import ROOT, run_all


def main() -> None:
    with tempfile.TemporaryDirectory(prefix="lfc-bench-") as tmp:
        out = Path(tmp) / "artifacts"
        lines = []
        t0 = time.perf_counter()
        run_all(ROOT / "paper_cases", out, force=True, log=lines.append)
        cold = time.perf_counter() - t0
        t0 = time.perf_counter()
        run_all(ROOT / "paper_cases", out, force=False, log=lines.append)
        warm = time.perf_counter() - t0
    print("\n".join(lines))
    print(f"reproduce, cold (all stages run):     {cold:7.2f} s")
    print(f"reproduce, warm (all stages skipped): {warm:7.2f} s")


if __name__ == "__main__":
    main()
