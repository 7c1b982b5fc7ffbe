"""Exact simulation vs ``scipy.integrate.solve_ivp`` at equal accuracy, per case.

Run with ``make bench`` (or ``python bench/bench_simulation.py``). For each
case the published-gain loop is simulated over the case's full horizon:

* exact: ``pipeline.simulation.simulate.exact_response`` (block exponential per 10 ms step);
* solve_ivp with RK45, DOP853, and the stiff Radau and LSODA (given the exact
  constant Jacobian), restarted at each load event.

Equal accuracy: every method is run at the loosest rtol of ``LADDER``
(half-decades, atol = 1e-4 rtol) whose samples are within ``TARGET`` = 1e-9 of
the exact solution (``simulate.relative_error``: per signal, relative to its
peak), and timed there; the exact samples are checked against the tightest
references (their own error is printed). Where the samples come from:

* ``dense``: the integrator's dense output on the 10 ms grid (what the
  pipeline needs: samples on the grid, ``simulate.simulate_ivp``);
* ``DOP853 steps``: DOP853 without dense output, judged at its own steps
  against the exact solution at those instants (``exact_at``). Its 7th-order
  dense interpolant is less accurate than its 8th-order steps, so "DOP853
  cannot reach 1e-8" on the grid was the interpolant, not the steps. This row
  does not deliver grid samples (getting them at step accuracy would force a
  step onto every grid point), so its time is a lower bound for DOP853.

All timings come from this one run (best of ``REPEAT`` for each); ratio =
solve_ivp time / exact time. Timings are printed, never asserted.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402
import scipy.linalg as sla  # noqa: E402

from pipeline.simulation import simulate  # noqa: E402
from pipeline.paper.cases import load_case  # noqa: E402
from pipeline.model.closedloop import implemented  # noqa: E402
from pipeline.model.design import from_published  # noqa: E402
from pipeline.model.plant import build_plant  # noqa: E402

TARGET = 1e-9
LADDER = (1e-8, 3e-9, 1e-9, 3e-10, 1e-10, 3e-11, 1e-11, 3e-12, 1e-12, 3e-13, 1e-13)
METHODS = ("RK45", "DOP853", "DOP853 steps", "Radau", "LSODA")
REPEAT = 3


def _best(fn, repeat: int):
    best, out = float("inf"), None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def ivp_steps(M, Bd, schedule, t_end: float, method: str, rtol: float, atol: float):
    """solve_ivp without dense output, restarted at each event: (times, states at the steps, nfev)."""
    from scipy.integrate import solve_ivp

    edges = [0.0] + [float(x) for x in schedule.times if 0.0 < x < t_end] + [float(t_end)]
    s = np.zeros(M.shape[0])
    ts, ys, nfev = [np.array([0.0])], [s[None]], 0
    for a, b in zip(edges[:-1], edges[1:]):
        c = Bd @ schedule.at(np.array([a]))[0]
        sol = solve_ivp(lambda _t, y, c=c: M @ y + c, (a, b), s, method=method, rtol=rtol, atol=atol)
        if not sol.success:
            raise RuntimeError(f"solve_ivp {method} failed on [{a}, {b}]: {sol.message}")
        nfev += sol.nfev
        ts.append(sol.t[1:])
        ys.append(sol.y[:, 1:].T)
        s = sol.y[:, -1]
    return np.concatenate(ts), np.vstack(ys), nfev


def exact_at(M, Bd, schedule, times: np.ndarray) -> np.ndarray:
    """The exact solution at arbitrary instants: per event interval [a, b) with d constant,
    s(a + tau) = Phi(tau) s(a) + Gamma(tau) d from one augmented exponential per instant."""
    n = M.shape[0]
    edges = [0.0] + [float(x) for x in schedule.times if 0.0 < x < times[-1]] + [float(times[-1]) + 1.0]
    out = np.empty((len(times), n))
    s = np.zeros(n)
    for a, b in zip(edges[:-1], edges[1:]):
        d = schedule.at(np.array([a]))[0]
        G = np.zeros((n + 1, n + 1))
        G[:n, :n] = M
        G[:n, n] = Bd @ d
        sel = np.flatnonzero((times >= a) & (times < b))
        for k in sel:
            E = sla.expm(G * (times[k] - a))
            out[k] = E[:n, :n] @ s + E[:n, n]
        if b <= times[-1]:
            E = sla.expm(G * (b - a))
            s = E[:n, :n] @ s + E[:n, n]
    return out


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
    M, Bd, _ = implemented(plant, design)
    step_refs = {}

    def run(m, rtol):
        if m.endswith(" steps"):
            return ivp_steps(M, Bd, sched, float(t[-1]), m.split()[0], rtol, 1e-4 * rtol)
        return simulate.simulate_ivp(plant, design, case, method=m, rtol=rtol, atol=1e-4 * rtol)

    def error(m, tt, s):
        tr = simulate.outputs(plant, design, m, tt, s, sched)
        if not m.endswith(" steps"):
            return simulate.relative_error(tr, exact)
        ref = simulate.outputs(plant, design, "exact", tt, exact_at(M, Bd, sched, tt), sched)
        # scale by the grid trajectory's peaks (the same yardstick as the dense rows)
        return max(float((np.abs(a - b).max(axis=0) / np.abs(p).max(axis=0)).max())
                   for a, b, p in ((tr.x, ref.x, exact.x), (tr.xhat, ref.xhat, exact.xhat),
                                   (tr.e, ref.e, exact.x), (tr.u, ref.u, exact.u)))

    for m in methods:
        hit = None
        for rtol in LADDER:
            tt, s, nfev = run(m, rtol)
            err = error(m, tt, s)
            if err <= target:
                hit = (rtol, err, nfev)
                break
        if hit is None:
            rows.append({"case": case.name, "method": m if m.endswith("steps") else f"{m} dense", "rtol": None,
                         "error": err, "seconds": None,
                         "ratio": None, "nfev": nfev, "samples": len(tt),
                         "note": f"target {target:g} not met at rtol {LADDER[-1]:g}"})
            continue
        rtol, err, nfev = hit
        secs, out = _best(lambda: run(m, rtol), repeat)
        rows.append({"case": case.name, "method": m if m.endswith("steps") else f"{m} dense", "rtol": rtol,
                     "error": err, "seconds": secs, "ratio": secs / t_exact, "nfev": nfev, "samples": len(out[0]),
                     **({"note": "at its own steps, no grid samples"} if m.endswith("steps") else {})})
    # Accuracy of the exact samples themselves, against tight RK45 and LSODA references.
    errs = [simulate.relative_error(exact, simulate.ivp_trajectory(plant, design, case, method=m, rtol=1e-13,
                                                                   atol=1e-17)) for m in ("RK45", "LSODA")]
    rows[0]["error"] = min(errs)
    rows[0]["note"] = "error: vs RK45 / LSODA at rtol 1e-13 (bounded by the references' own error)"
    return rows


def format_rows(rows: list[dict]) -> str:
    lines = [f"{'case':6} {'method':14} {'rtol':>8} {'rel. error':>11} {'seconds':>9} {'ratio':>8} {'nfev':>9}"]
    for r in rows:
        lines.append(f"{r['case']:6} {r['method']:14} {'' if r['rtol'] is None else format(r['rtol'], '.0e'):>8} "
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
