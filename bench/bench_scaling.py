"""N-area scaling: integrated synthesis, verification and simulation for N = 2, 3, 5, 10, 20, 50.

Run with ``make bench`` (or ``python bench/bench_scaling.py [--quick] [--case case1]``).

Systems: the areas of Table 1 repeated (area k of the N-area system is Table 1's area
k mod 3), tie-lines on a chain (1-2, 2-3, ..., (N-1)-N) or a ring (the chain plus N-1), the
coefficient of the k-th line Table 1's T_12, T_13, T_23 cycled (0.1986, 0.2148, 0.1830 pu/rad).
For N = 2 the ring is the chain (one line; a second 1-2 line would only double T_12), so only
the chain is run. The case file (default Case 1, Theorem 2, its formulation
``interactions_as_uncertainty``, C_x = C_e = I, gamma = 7.5) gives every other choice; its load
steps are kept, area indices taken mod N.

Parts timed for each system (wall time, single BLAS thread, one task at a time through
``pipeline.studies.runner.map_tasks`` in-process by default so the parts are not timed
against each other; ``--workers 2`` uses the pool):

* synthesis: ``pipeline.integrated.integrated`` (the stage's procedure: decoupled pilot hint,
  pilots, design, t*), with the number of LMI solves;
* verification: the H-inf norm d -> z_c of Eq. (14) with the conserved mode removed
  (``checks.hinf_of``, no python-control cross-check) and the eigenvalues of Eq. (14)'s
  composite matrix and of the implemented loop;
* hinf_ab13dd: the same norm by SLICOT's AB13DD through slycot, timed alone (the fast path
  issue 9 item 1 puts into ``pipeline.hinf``; once it is there, "verification" is this plus
  the eigenvalues), checked against the bisection to 1e-5;
* simulation: ``pipeline.simulate.simulate`` over the case's horizon.

Writes ``bench/results/scaling.csv`` (one row per system and part), ``scaling.txt`` (the
printed tables) and
``bench/results/scaling.png`` (log-log, with the least-squares slope of log t against log N of
each part and topology over N >= 3, printed too, for CPU and wall time; the plot shows CPU time). Goals (issue 9): N = 50 synthesis < 60 s,
verification growing no faster than N^3.

Clarabel 0.11.1 panics (clique_graph.rs, index out of bounds) with its default clique merge
on the chain of 4 and the rings of 4, 6, 7, 8, 9, 10, 15, 20 areas; ``conic.merge_method`` decides the merge
from the problem (no merging for an LMI that couples the areas, Clarabel's default for the
decoupled one), so no solve of this benchmark panics, and the panic retry of
``sdp.run_with_fallback`` stays as a safety net. (Forcing ``parent_child`` for every system, as an
earlier version did, made the design rule's solve end ``optimal_inaccurate`` on the 3-, 5- and
10-area systems: measured; see ``conic.MERGE_COUPLED``.)
"""
from __future__ import annotations

import argparse
import contextlib
import dataclasses
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
# every timed solve is a real Clarabel call (sdp._MEMO would answer repeats in no time)
os.environ["LFC_SOLVE_MEMO"] = "0"

from pipeline.studies import runner  # noqa: E402  (pins BLAS before numpy loads)

runner.configure()

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from pipeline import checks, integrated, simulate  # noqa: E402
from pipeline.cases import Case, Disturbance, System, load_case  # noqa: E402
from pipeline.closedloop import composite, implemented  # noqa: E402
from pipeline.errors import SynthesisError  # noqa: E402
from pipeline.model import build_plant  # noqa: E402
from pipeline.outputs import output_matrix  # noqa: E402

SIZES = (2, 3, 5, 10, 20, 50)
QUICK_SIZES = (2, 3, 5, 10)
TABLE1_T = (0.1986, 0.2148, 0.1830)
MERGE = "conic.merge_method (none for the coupled LMI, clique_graph for the decoupled one)"
RESULTS = ROOT / "bench" / "results"
PARTS = ("synthesis", "verification", "hinf_ab13dd", "simulation")


def n_area_system(base: System, n: int, topology: str) -> System:
    """Table 1's areas repeated; chain or ring tie-lines with Table 1's T_ij cycled."""
    areas = tuple(dataclasses.replace(base.areas[k % len(base.areas)], name=f"area{k + 1}") for k in range(n))
    edges = [(k, k + 1) for k in range(n - 1)]
    if topology == "ring" and n >= 3:
        edges.append((n - 1, 0))
    T = np.zeros((n, n))
    for e, (i, j) in enumerate(edges):
        T[i, j] = T[j, i] = TABLE1_T[e % len(TABLE1_T)]
    return System(name=f"{topology}{n}", areas=areas, T=T)


def n_area_case(base: Case, n: int, topology: str) -> Case:
    dist = tuple(Disturbance(d.time, d.area % n, d.step) for d in base.disturbances)
    return dataclasses.replace(base, name=f"{base.name}_{topology}{n}", system=n_area_system(base.system, n, topology),
                               disturbances=dist, published=None)


class Clock:
    """Wall and CPU seconds of a block. On this shared machine CPU time is the steadier measure
    (Clarabel is single-threaded and BLAS is pinned to one thread, so CPU time ~ work)."""

    def __enter__(self):
        self.w0, self.c0 = time.perf_counter(), time.process_time()
        return self

    def __exit__(self, *exc):
        self.wall, self.cpu = time.perf_counter() - self.w0, time.process_time() - self.c0
        return False


@contextlib.contextmanager
def _clarabel_calls():
    """Every Clarabel call made inside the block (``sdp._solve_conic`` results, the decoupled
    pilot's included: the certificate records only the design's own attempts)."""
    from pipeline import sdp

    calls, real = [], sdp._solve_conic

    def counted(*a, **k):
        r = real(*a, **k)
        calls.append(r)
        return r

    sdp._solve_conic = counted
    try:
        yield calls
    finally:
        sdp._solve_conic = real


def run_system(task: tuple[str, str, int]) -> list[dict]:
    """One system: the parts timed; rows for scaling.csv."""
    case_name, topology, n = task
    case = n_area_case(load_case(ROOT / "paper_cases" / f"{case_name}.toml"), n, topology)
    plant = build_plant(case.system)
    base = {"case": case_name, "topology": topology, "N": n, "states": plant.A.shape[0], "merge_method": MERGE,
            "load_avg_1min": round(os.getloadavg()[0], 2)}  # the machine is shared: read the times with this
    rows = []

    def row(part, clk, ok, detail):
        rows.append(dict(base, part=part, seconds=clk.wall, cpu_seconds=clk.cpu, ok=ok, detail=detail))

    with Clock() as c_syn, _clarabel_calls() as calls:
        try:
            design, cert = integrated.integrated(plant, case)
            ok, note = True, ""
        except SynthesisError as err:
            design, cert, ok, note = None, None, False, str(err)[:200]
    if cert:
        clarabel_s = sum(r.solve_time for r in calls if r.solve_time == r.solve_time)
        note = f"{len(calls)} LMI solves, Clarabel solve time {clarabel_s:.2f} s, t* = {cert['t_star']:.4g}"
    row("synthesis", c_syn, ok, note)
    if design is None:
        return rows
    f = integrated.formulation(case)
    Cx, Ce = output_matrix(f["Cx"], n), output_matrix(f["Ce"], n)
    with Clock() as c_ver:
        with Clock() as c_h:
            h = checks.hinf_of(plant, design, Cx, Ce, crosscheck=False)
        eig_cl = np.linalg.eigvals(composite(plant, design)[0])
        eig_impl = np.linalg.eigvals(implemented(plant, design)[0])
    stable = bool(np.sort(eig_impl.real)[-2] < 0)   # the conserved tie-line mode sits at 0
    row("verification", c_ver, bool(h["stable"]) and h["norm"] < case.gamma,
        f"hinf {h['norm']:.6g} ({c_h.wall:.3f} s), eig {len(eig_cl)}+{len(eig_impl)} ({c_ver.wall - c_h.wall:.3f} s), "
        f"max Re excl. conserved {np.sort(eig_cl.real)[-2]:.3g}")
    ab = ab13dd_time(plant, design, Cx, Ce)
    if ab is not None:
        g, c_ab, t_red = ab
        row("hinf_ab13dd", c_ab, abs(g - h["norm"]) <= 1e-5 * h["norm"],
            f"AB13DD {g:.6g} vs bisection {h['norm']:.6g} (+{t_red:.3f} s to build and reduce)")
    with Clock() as c_sim:
        tr = simulate.simulate(plant, design, case)
    row("simulation", c_sim, stable and bool(np.all(np.isfinite(tr.x))),
        f"{len(tr.t)} samples x {tr.x.shape[1] + tr.z.shape[1]} states")
    return rows


def ab13dd_time(plant, design, Cx, Ce):
    """SLICOT AB13DD (slycot) on the loop ``hinf_of`` measures, timed alone: the fast path the
    solver work puts into ``pipeline.hinf``; None without slycot. (norm, Clock, reduce s)."""
    try:
        from slycot import ab13dd
    except ImportError:
        return None
    from pipeline import hinf
    from pipeline.model import conserved_tie_mode

    t0 = time.perf_counter()
    A, B, C = composite(plant, design, Cx, Ce)
    W = conserved_tie_mode(plant)
    red = hinf.remove_conserved(A, B, C, np.vstack([W, np.zeros_like(W)]))
    t_red = time.perf_counter() - t0
    n, m, p = red.A.shape[0], red.B.shape[1], red.C.shape[0]
    with Clock() as clk:
        g, _ = ab13dd("C", "I", "N", "Z", n, m, p, red.A, np.eye(n), red.B, red.C, np.zeros((p, m)), tol=1e-10)
    return float(g), clk, t_red


def exponents(df: pd.DataFrame, n_min: int = 3) -> pd.DataFrame:
    """Per part and topology, of wall and of CPU time: the least-squares slope of log(t) on
    log(N) over N >= n_min, and the slope between the two largest N (``*_last``: the growth
    where fixed overheads matter least). Every part that ran is kept: ``ok`` is a verdict (the
    verification's H-inf below gamma, the synthesis certified), not a failed timing; leaving the
    N >= 10 verifications out (their H-inf is above gamma) fitted that slope on N = 3-5 alone."""
    out = []
    for (topo, part), g in df.groupby(["topology", "part"], sort=False):
        g = g[g["N"] >= n_min].sort_values("N")
        if len(g) < 2:
            continue
        x = np.log(g["N"].to_numpy(float))
        rec = {"topology": topo, "part": part, "N_range": f"{g['N'].min()}-{g['N'].max()}"}
        for col, name in (("seconds", "wall"), ("cpu_seconds", "cpu")):
            y = np.log(np.maximum(g[col].to_numpy(float), 1e-6))
            rec[f"exp_{name}"] = np.polyfit(x, y, 1)[0]
            rec[f"exp_{name}_last"] = (y[-1] - y[-2]) / (x[-1] - x[-2])
        out.append(rec)
    return pd.DataFrame(out, columns=["topology", "part", "N_range", "exp_wall", "exp_wall_last",
                                      "exp_cpu", "exp_cpu_last"])


def plot(df: pd.DataFrame, ex: pd.DataFrame, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    styles = {"chain": "-", "ring": "--"}
    colors = {"synthesis": "C0", "verification": "C1", "hinf_ab13dd": "C3", "simulation": "C2"}
    for (topo, part), g in df.groupby(["topology", "part"], sort=False):
        e = ex[(ex["topology"] == topo) & (ex["part"] == part)]
        lab = f"{part}, {topo}" + (f" (slope {e['exp_cpu'].iloc[0]:.2f})" if len(e) else "")
        ax.loglog(g["N"], g["cpu_seconds"], styles[topo], marker="o", color=colors[part], label=lab)
    ax.axhline(60.0, color="0.6", lw=0.8, ls=":")
    ax.text(df["N"].min(), 66, "60 s goal (synthesis, N = 50)", fontsize=7, color="0.4")
    ax.set_ylim(top=200.0)
    ns = sorted(set(df["N"]))
    ax.set_xticks(ns, [str(n) for n in ns])
    ax.minorticks_off()
    ax.set_xlabel("number of areas N")
    ax.set_ylabel("CPU time (s)")
    ax.set_title(f"N-area scaling ({df['case'].iloc[0]} formulation; Clarabel merge {MERGE})", fontsize=9)
    ax.legend(fontsize=7, ncol=2, loc="lower right")
    ax.grid(True, which="both", lw=0.3)
    fig.tight_layout()
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=120, metadata={"Software": None})
    os.replace(tmp, path)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help=f"N <= 10 only ({QUICK_SIZES})")
    ap.add_argument("--case", default="case1", help="case file whose formulation is scaled (default case1)")
    ap.add_argument("--sizes", type=int, nargs="*", help="override the N list")
    ap.add_argument("--workers", type=int, default=1, help="runner workers (default 1: timings not contended)")
    ap.add_argument("--out", default=str(RESULTS))
    ap.add_argument("--plot-only", action="store_true", help="redraw scaling.png from the existing scaling.csv")
    args = ap.parse_args()
    if args.plot_only:
        df = pd.read_csv(Path(args.out) / "scaling.csv")
        plot(df, exponents(df), Path(args.out) / "scaling.png")
        return
    runner.configure(workers=args.workers)
    sizes = args.sizes or (QUICK_SIZES if args.quick else SIZES)
    tasks = [(args.case, topo, n) for n in sizes for topo in ("chain", "ring") if not (topo == "ring" and n < 3)]
    header = (f"N-area scaling, {args.case}, N = {list(sizes)}, chain and ring; Clarabel "
              f"chordal decomposition merge: {MERGE} (the pipeline's own settings)")
    print(header, flush=True)
    t0 = time.perf_counter()
    rows = [r for rs in runner.map_tasks(run_system, tasks, desc="scaling", cost_s=0.0 if args.workers == 1 else None)
            for r in rs]
    total = time.perf_counter() - t0
    df = pd.DataFrame(rows)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    tmp = out / "scaling.csv.tmp"
    df.to_csv(tmp, index=False, float_format="%.6g")
    os.replace(tmp, out / "scaling.csv")
    ex = exponents(df)
    plot(df, ex, out / "scaling.png")
    text = [header]

    def say(line: str) -> None:
        print(line)
        text.append(line)

    for col, what in (("seconds", "wall"), ("cpu_seconds", "CPU")):
        wide = df.pivot_table(index=["topology", "N"], columns="part", values=col, sort=False)[
            [p for p in PARTS if p in set(df["part"])]]
        say(f"{what} time (s):")
        say(wide.to_string(float_format=lambda x: f"{x:8.3f}"))
    bad = df[~df["ok"]]
    if len(bad):
        say("not ok:")
        say(bad[["topology", "N", "part", "detail"]].to_string(index=False))
    say("growth exponents, slope of log t on log N (least squares over N >= 3; _last: between the two largest N):")
    say(ex.to_string(index=False, float_format=lambda x: f"{x:.2f}"))
    syn50 = df[(df["part"] == "synthesis") & (df["N"] == 50)]
    for _, r in syn50.iterrows():
        say(f"N = 50 {r['topology']}: synthesis {r['seconds']:.1f} s wall, {r['cpu_seconds']:.1f} s CPU "
            f"(goal < 60 s), {r['detail']}")
    say(f"wrote {out / 'scaling.csv'}, {out / 'scaling.png'}, {out / 'scaling.txt'}; total {total:.1f} s; load average "
        f"{df['load_avg_1min'].min():.1f}-{df['load_avg_1min'].max():.1f} on {os.cpu_count()} CPUs during the run")
    # the printed tables beside the csv they come from, so the two cannot drift apart
    tmp = out / "scaling.txt.tmp"
    tmp.write_text("\n".join(text) + "\n")
    os.replace(tmp, out / "scaling.txt")


if __name__ == "__main__":
    main()
