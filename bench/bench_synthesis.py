"""Benchmark: time to build and solve each formulation per case, cold and warm (not a test).

cold: a fresh cvxpy problem (expression building + canonicalisation + Clarabel);
warm: the same compiled problem solved again (cvxpy caches the canonicalisation;
Clarabel itself has no warm start). One row per case x variant x objective,
at the case file's C_x, C_e and the default starting scaling, plus the full
``lmi.synthesize`` driver (pilot + rescaled design + t*) as used by the stage, and
the two stages ``synthesis.run`` and ``synthesis.run_sweep`` end to end.

    .venv/bin/python bench/bench_synthesis.py [paper_cases/case1.toml ...]
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pipeline import lmi, synthesis  # noqa: E402
from pipeline.cases import load_case  # noqa: E402
from pipeline.model import build_plant  # noqa: E402


def bench_case(path: Path) -> list[tuple]:
    case = load_case(path)
    plant = build_plant(case.system)
    spec = synthesis.case_spec(plant, case)
    rows = []
    for vname in lmi.VARIANTS:
        for objective in ("feasibility", "min_t"):
            b = lmi.build(spec, vname, objective)
            cold = lmi.solve(b)
            t0 = time.perf_counter()
            warm = lmi.solve(b)
            rows.append((case.name, vname, objective, b.build_time, cold.wall_time, warm.wall_time,
                         cold.iterations, cold.status))
        t0 = time.perf_counter()
        out = lmi.synthesize(spec, vname, synthesis.formulation(case)["objective"])
        rows.append((case.name, vname, "synthesize (driver)", float("nan"), time.perf_counter() - t0, float("nan"),
                     len(out.attempts), "certified" if out.certified else "not certified"))
    return rows


def main(argv: list[str]) -> int:
    paths = [Path(p) for p in argv] or sorted((ROOT / "paper_cases").glob("case*.toml"))
    print(f"{'case':6s} {'variant':28s} {'objective':20s} {'build s':>8s} {'cold s':>8s} {'warm s':>8s} "
          f"{'iters':>6s}  status")
    for p in paths:
        for r in bench_case(p):
            print(f"{r[0]:6s} {r[1]:28s} {r[2]:20s} {r[3]:8.3f} {r[4]:8.3f} {r[5]:8.3f} {str(r[6]):>6s}  {r[7]}")
    print()
    print(f"{'case':6s} {'stage':10s} {'wall s':>8s}")
    import tempfile
    for p in paths:
        case = load_case(p)
        with tempfile.TemporaryDirectory() as d:
            for name, fn in (("run", synthesis.run), ("run_sweep", synthesis.run_sweep)):
                t0 = time.perf_counter()
                fn(case, Path(d))
                print(f"{case.name:6s} {name:10s} {time.perf_counter() - t0:8.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
