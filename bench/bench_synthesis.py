"""Benchmark: per-solve overhead of the LMI backends against Clarabel's own time (not a test).

Side by side, in one run, for each case file's formulation and both objectives
(feasibility, min t), one row per way of getting the problem to Clarabel:

* ``cvxpy CPP`` / ``cvxpy SCIPY`` / ``cvxpy COO``: a fresh cvxpy problem solved with that
  ``canon_backend`` (CPP is cvxpy 1.9's default: what the pipeline used before);
* ``cvxpy re-solve``: the same compiled cvxpy problem solved a second time; cvxpy
  caches its canonicalisation, so this is a lower bound of what DPP parameters could
  reach (a DPP re-solve also has to apply the new parameter values);
* ``direct, cold``: ``pipeline.lmi.sdp`` assembly with the coefficient cache empty (the
  first solve of a formulation);
* ``direct``: the same with the cache filled by an earlier solve of the formulation at
  another scaling, as in ``lmi.synthesize`` (pilots, design and t* share one evaluation).

``clarabel s`` is the wall time of Clarabel's own setup (``DefaultSolver(...)``) and
``solve()`` within the same solve (for the cvxpy rows through a timing stand-in for
``clarabel.DefaultSolver``, ``_TimedClarabel``). ``overhead`` = (wall - clarabel) / wall, the
issue-9 target being <= 25 %. Then the full driver per variant (with the sum of
Clarabel times over its solves), the two synthesis stages end to end under each backend, and the H-inf
norm (SLICOT AB13DD against our bisection) on the reduced Case 1 and Case 2 loops.
Best of ``REPEAT`` for every timing.

    .venv/bin/python bench/bench_synthesis.py [paper_cases/case1.toml ...]
"""
from __future__ import annotations

import os
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import cvxpy as cp  # noqa: E402

# every timed solve is a real Clarabel call (clarabel_call._MEMO would answer repeats in no time)
os.environ["LFC_SOLVE_MEMO"] = "0"

from pipeline.lmi import solve as lmi
from pipeline.synthesis import stage as synthesis
from pipeline.synthesis import integrated
from pipeline.model import closedloop
from pipeline.lmi import conic
from pipeline.verify import hinf  # noqa: E402
from pipeline.paper.cases import load_case  # noqa: E402
from pipeline.model.design import from_published  # noqa: E402
from pipeline.model.plant import build_plant, conserved_tie_mode  # noqa: E402
from pipeline.lmi.scaling import SCALING_LADDER, Scaling  # noqa: E402
from pipeline.lmi.variants import VARIANTS  # noqa: E402

REPEAT = 3
#: The separated baseline's area problems take 3-30 ms: best of 3 of those moved the overhead share
#: by +-6 points between runs (22-29 % for the same row), so they are timed best of 15.
AREA_REPEAT = 15
CANON_BACKENDS = ("CPP", "SCIPY", "COO")


class _TimedClarabel:
    """Stands in for ``clarabel.DefaultSolver`` inside cvxpy's interface (which looks it up on
    the module at each call) and adds the wall time of its setup and solve to ``total``, so the
    cvxpy rows split one and the same solve into Clarabel's part and the rest."""

    real = None
    total = 0.0

    def __init__(self, *args):
        t0 = time.perf_counter()
        self._s = _TimedClarabel.real(*args)
        _TimedClarabel.total += time.perf_counter() - t0

    def solve(self):
        t0 = time.perf_counter()
        r = self._s.solve()
        _TimedClarabel.total += time.perf_counter() - t0
        return r

    def __getattr__(self, k):
        return getattr(self._s, k)


def _timed_cvxpy_solve(problem, **kw) -> float:
    """problem.solve through cvxpy; returns Clarabel's own share of the wall time (s)."""
    import clarabel

    _TimedClarabel.real, _TimedClarabel.total = clarabel.DefaultSolver, 0.0
    clarabel.DefaultSolver = _TimedClarabel
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            problem.solve(solver=cp.CLARABEL, **kw, **conic.CLARABEL_SETTINGS)
    finally:
        clarabel.DefaultSolver = _TimedClarabel.real
    return _TimedClarabel.total


def _best(fn, repeat=REPEAT):
    best = None
    for _ in range(repeat):
        r = fn()
        if best is None or r[0] < best[0]:
            best = r
    return best


def overhead_rows(case, spec, vname) -> list[tuple]:
    rows = []
    other = Scaling.uniform(*SCALING_LADDER[1], spec.n)
    for objective in ("feasibility", "min_t"):
        for cb in CANON_BACKENDS:
            def run_cvxpy():
                t0 = time.perf_counter()
                b = conic.build(spec, vname, objective, backend="cvxpy")
                clar = _timed_cvxpy_solve(b.problem, canon_backend=cb)
                return time.perf_counter() - t0, clar, b.problem.status, b
            try:
                wall, clar, status, b = _best(run_cvxpy)
            except Exception as err:      # a backend cvxpy cannot use here: say so, keep going
                rows.append((case.name, vname, objective, f"cvxpy {cb}", float("nan"), float("nan"),
                             f"error: {str(err).splitlines()[0][:40]}"))
                continue
            rows.append((case.name, vname, objective, f"cvxpy {cb}", wall, clar, status))
            if cb == CANON_BACKENDS[0]:
                def resolve():
                    t0 = time.perf_counter()
                    clar = _timed_cvxpy_solve(b.problem)
                    return time.perf_counter() - t0, clar, b.problem.status
                rows.append((case.name, vname, objective, "cvxpy re-solve (DPP bound)", *_best(resolve)))

        def direct(cold):
            if cold:
                conic._COEF_CACHE.clear()
            else:
                conic.build(spec, vname, objective, other)     # fills the cache at another scaling
            t0 = time.perf_counter()
            sol = conic.solve(conic.build(spec, vname, objective))
            return time.perf_counter() - t0, sol.clarabel_time, sol.status
        for cold in (True, False):
            wall, clar, status = _best(lambda: direct(cold))
            rows.append((case.name, vname, objective, "direct, cold" if cold else "direct", wall, clar, status))
    return rows


def driver_rows(case, spec) -> list[tuple]:
    rows = []
    for vname in VARIANTS:
        conic._COEF_CACHE.clear()
        t0 = time.perf_counter()
        out = lmi.synthesize(spec, vname, integrated.formulation(case)["objective"])
        wall = time.perf_counter() - t0
        rows.append((case.name, vname, len(out.attempts), wall, "certified" if out.certified else "not certified"))
    return rows


def hinf_rows(path: Path) -> list[tuple]:
    case = load_case(path)
    plant = build_plant(case.system)
    d = from_published(case.published, plant)
    Acl, Bcl, Ccl = closedloop.composite(plant, d)
    W = conserved_tie_mode(plant)
    red = hinf.remove_conserved(Acl, Bcl, Ccl, np.vstack([W, np.zeros_like(W)]))
    out = []
    for name, fn, reps in (("slicot AB13DD", hinf.hinf_norm, 50), ("bisection", hinf.hinf_bisection, 5)):
        best = float("inf")
        for _ in range(reps):
            t0 = time.perf_counter()
            g, w = fn(red.A, red.B, red.C)
            best = min(best, time.perf_counter() - t0)
        out.append((case.name, red.A.shape[0], name, best * 1e3, g, w))
    return out


def separated_rows(case, spec) -> list[tuple]:
    """Every area problem of the separated baseline (pipeline.synthesis.separated), the rule's min_gain and
    the pilot's min_t at d = 1, through cvxpy and through sdp.Program: (case, problem, objective,
    path, wall s, clarabel s, status)."""
    import clarabel

    from pipeline.synthesis import separated
    rows = []
    d = np.ones(5)
    for i in range(spec.N):
        for part in separated.PARTS:
            for objective in ("min_gain", "min_t"):
                for backend in ("cvxpy", "clarabel"):
                    def run():
                        _TimedClarabel.real, _TimedClarabel.total = clarabel.DefaultSolver, 0.0
                        if backend == "cvxpy":
                            clarabel.DefaultSolver = _TimedClarabel
                        try:
                            t0 = time.perf_counter()
                            rec, _, _ = separated._solve_once(spec, i, part, objective, d, backend=backend)
                            wall = time.perf_counter() - t0
                        finally:
                            clarabel.DefaultSolver = _TimedClarabel.real
                        # the direct path records Clarabel's own setup + solve wall time itself
                        clar = _TimedClarabel.total if backend == "cvxpy" else rec["clarabel_time"]
                        return wall, clar, rec["status"]
                    wall, clar, status = _best(run, AREA_REPEAT)
                    rows.append((case.name, f"{part} area {i + 1}", objective,
                                 "cvxpy" if backend == "cvxpy" else "direct (sdp.Program)", wall, clar, status))
    return rows


def main(argv: list[str]) -> int:
    paths = [Path(p) for p in argv] or sorted((ROOT / "paper_cases").glob("case*.toml"))
    print("per-solve overhead: everything but Clarabel's own setup + solve, as a share of the solve's wall time")
    print(f"{'case':6s} {'variant':28s} {'objective':12s} {'path':28s} {'wall s':>8s} {'clarabel s':>10s} "
          f"{'overhead':>9s}  status")
    for p in paths:
        case = load_case(p)
        plant = build_plant(case.system)
        spec = integrated.case_spec(plant, case)
        for r in overhead_rows(case, spec, integrated.formulation(case)["variant"]):
            ov = (r[4] - r[5]) / r[4] if r[4] == r[4] else float("nan")
            print(f"{r[0]:6s} {r[1]:28s} {r[2]:12s} {r[3]:28s} {r[4]:8.3f} {r[5]:10.3f} {100 * ov:8.1f}%  {r[6]}")
    print()
    print("separated baseline's area problems (pipeline.synthesis.separated, d = 1): the same overhead, per backend")
    print(f"{'case':6s} {'problem':18s} {'objective':10s} {'path':22s} {'wall s':>8s} {'clarabel s':>10s} "
          f"{'overhead':>9s}  status")
    for p in paths:
        case = load_case(p)
        spec = integrated.case_spec(build_plant(case.system), case)
        for r in separated_rows(case, spec):
            ov = (r[4] - r[5]) / r[4]
            print(f"{r[0]:6s} {r[1]:18s} {r[2]:10s} {r[3]:22s} {r[4]:8.4f} {r[5]:10.4f} {100 * ov:8.1f}%  {r[6]}")
    print()
    print(f"{'case':6s} {'variant':28s} {'solves':>6s} {'driver s':>9s}  verdict")
    for p in paths:
        case = load_case(p)
        spec = integrated.case_spec(build_plant(case.system), case)
        for r in driver_rows(case, spec):
            print(f"{r[0]:6s} {r[1]:28s} {r[2]:6d} {r[3]:9.2f}  {r[4]}")
    print()
    print("synthesis stages end to end, LMI backends cvxpy (before) and direct (after), paired "
          "(in-process sweep, workers=1, so that both arms use the backends set here: the integrated "
          "LMIs' conic.BACKEND and the separated baseline's separated.BACKEND)")
    print(f"{'case':6s} {'stage':10s} {'cvxpy s':>8s} {'direct s':>9s}")
    from pipeline.infra import parallel
    from pipeline.studies import sweep
    from pipeline.synthesis import separated
    parallel.configure(workers=1)   # in-process: a pool's workers would use their own default backends
    default = (conic.BACKEND, separated.BACKEND)
    for p in paths:
        case = load_case(p)
        for name, fn in (("run", synthesis.run), ("sweep", sweep.run)):
            walls = []
            for backend in ("cvxpy", "clarabel"):
                conic.BACKEND = separated.BACKEND = backend
                conic._COEF_CACHE.clear()
                with tempfile.TemporaryDirectory() as d:
                    t0 = time.perf_counter()
                    fn(case, Path(d))
                    walls.append(time.perf_counter() - t0)
            conic.BACKEND, separated.BACKEND = default
            print(f"{case.name:6s} {name:10s} {walls[0]:8.2f} {walls[1]:9.2f}")
    print()
    print("H-inf norm of Eq. (14), conserved mode removed, printed gains, C_x = C_e = I (best time)")
    print(f"{'case':6s} {'states':>6s} {'method':14s} {'ms/norm':>8s} {'norm':>12s} {'peak rad/s':>11s}")
    for p in paths:
        rows = hinf_rows(p)
        for r in rows:
            print(f"{r[0]:6s} {r[1]:6d} {r[2]:14s} {r[3]:8.2f} {r[4]:12.7f} {r[5]:11.5f}")
        print(f"{'':6s} {'':6s} {'|difference|/norm':>23s} {abs(rows[0][4] - rows[1][4]) / rows[1][4]:.1e}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
