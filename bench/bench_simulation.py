"""Exact simulation vs ``scipy.integrate.solve_ivp`` at equal accuracy, per case.

Run with ``make bench`` (or ``python bench/bench_simulation.py``). For each
case the published-gain loop is simulated over the case's full horizon:

* exact: ``pipeline.simulate.simulate`` (block exponential per 10 ms step);
* solve_ivp with RK45, DOP853, and the stiff Radau and LSODA (given the
  exact constant Jacobian), restarted at each load event, dense output on
  the same grid. For each method the loosest rtol on a ladder (1e-6 ...
  1e-13, atol = 1e-4 rtol) whose result is within ``TARGET`` of the exact
  samples (``simulate.relative_error``: per signal, relative to its peak)
  is found, and the time at that rtol is reported. "Equal accuracy" thus
  means: every method meets the same error target; the exact method is
  also far more accurate than the target (rounding level), so the ratio
  flatters solve_ivp if anything.

All timings come from this one run (best of ``REPEAT`` for each), and the
ratio is solve_ivp time / exact time. Timings are printed, never asserted.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pipeline import simulate  # noqa: E402
from pipeline.cases import load_case  # noqa: E402
from pipeline.closedloop import implemented  # noqa: E402
from pipeline.design import from_published  # noqa: E402
from pipeline.model import build_plant  # noqa: E402

TARGET = 1e-8
LADDER = (1e-6, 1e-7, 1e-8, 1e-9, 1e-10, 1e-11, 1e-12, 1e-13)
METHODS = ("RK45", "DOP853", "Radau", "LSODA")
REPEAT = 3


def _best(fn, repeat: int):
    best, out = float("inf"), None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def bench_case(path: Path, methods=METHODS, repeat: int = REPEAT, target: float = TARGET) -> list[dict]:
    case = load_case(path)
    plant = build_plant(case.system)
    design = from_published(case.published, plant)
    sched = simulate.load_schedule(case.disturbances, plant.n_areas)
    t = simulate.grid(case)

    def exact_samples():
        # Same work as simulate_ivp does: build the loop, return the (x, z) samples on the grid.
        M, Bd, _ = implemented(plant, design)
        return simulate.exact_response(M, Bd, case.dt, len(t) - 1, sched)

    t_exact, s_exact = _best(exact_samples, repeat)
    exact = simulate.outputs(plant, design, "exact", t, s_exact, sched)
    rows = [{"case": case.name, "method": "exact (block expm)", "rtol": None, "error": 0.0,
             "seconds": t_exact, "ratio": 1.0, "nfev": None, "samples": len(exact.t)}]
    for m in methods:
        hit = None
        for rtol in LADDER:
            t, s, nfev = simulate.simulate_ivp(plant, design, case, method=m, rtol=rtol, atol=1e-4 * rtol)
            tr = simulate.outputs(plant, design, m, t, s, sched)
            err = simulate.relative_error(tr, exact)
            if err <= target:
                hit = (rtol, err, nfev)
                break
        if hit is None:
            rows.append({"case": case.name, "method": m, "rtol": None, "error": err, "seconds": None,
                         "ratio": None, "nfev": nfev, "samples": len(exact.t),
                         "note": f"target {target:g} not met at rtol {LADDER[-1]:g}"})
            continue
        rtol, err, nfev = hit
        secs, _ = _best(lambda: simulate.simulate_ivp(plant, design, case, method=m, rtol=rtol,
                                                      atol=1e-4 * rtol), repeat)
        rows.append({"case": case.name, "method": m, "rtol": rtol, "error": err, "seconds": secs,
                     "ratio": secs / t_exact, "nfev": nfev, "samples": len(exact.t)})
    # Accuracy of the exact samples themselves, against tight RK45 and LSODA references.
    errs = [simulate.relative_error(exact, simulate.ivp_trajectory(plant, design, case, method=m, rtol=1e-12,
                                                                   atol=1e-16)) for m in ("RK45", "LSODA")]
    rows[0]["error"] = min(errs)
    rows[0]["note"] = "error: vs RK45 / LSODA at rtol 1e-12 (bounded by the references' own error)"
    return rows


def format_rows(rows: list[dict]) -> str:
    lines = [f"{'case':6} {'method':20} {'rtol':>8} {'rel. error':>11} {'seconds':>9} {'ratio':>8} {'nfev':>9}"]
    for r in rows:
        lines.append(f"{r['case']:6} {r['method']:20} {'' if r['rtol'] is None else format(r['rtol'], '.0e'):>8} "
                     f"{r['error']:11.2e} {'' if r['seconds'] is None else format(r['seconds'], '9.3f'):>9} "
                     f"{'' if r['ratio'] is None else format(r['ratio'], '8.1f'):>8} "
                     f"{'' if r['nfev'] is None else r['nfev']:>9}" + (f"  {r['note']}" if r.get("note") else ""))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("cases", nargs="*", default=[str(p) for p in sorted((ROOT / "paper_cases").glob("case*.toml"))])
    ap.add_argument("--methods", nargs="*", default=list(METHODS))
    ap.add_argument("--repeat", type=int, default=REPEAT)
    ap.add_argument("--json", type=Path, help="also write the rows as JSON here")
    args = ap.parse_args(argv)
    rows = []
    for c in args.cases:
        rows += bench_case(Path(c), args.methods, args.repeat)
    print(f"simulation benchmark: exact vs solve_ivp at equal accuracy (relative error <= {TARGET:g})")
    print(format_rows(rows))
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2, allow_nan=False) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
