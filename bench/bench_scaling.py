"""N-area scaling of the design the pipeline calls certified (``sound``), paired with the old joint solve.

Run with ``make bench`` (or ``python bench/bench_scaling.py [--quick] [--sizes ...] [--mc-draws M]``).

Systems: the areas of Table 1 repeated (area k of the N-area system is Table 1's area k mod 3),
tie-lines on a chain (1-2, 2-3, ..., (N-1)-N) or a ring (the chain plus N-1), the coefficient of
the k-th line Table 1's T_12, T_13, T_23 cycled (0.1986, 0.2148, 0.1830 pu/rad). Case 1's file
gives every other choice (Theorem 2, C_x = C_e = I, gamma = 7.5, its design rule); its load steps
are kept, area indices taken mod N.

Parts timed for each system, one system at a time (so the parts are not timed against each other):

* ``synthesis``: ``pipeline.synthesis.sound.design``, the integrated design that keeps Delta A (the case file's
  formulation ``keeps_delta_a``): LQR start, analysis, phase 1, the rule's steps. Its per-area steps
  go through ``pipeline.infra.parallel.map_tasks`` (``--workers``, default 2: the local pool; a Dask
  address spreads them over a cluster), one solve per DISTINCT area (``ica.distinct``: the areas of
  a repeated pattern have the same LMIs byte for byte and are solved once; the count is in the
  detail). ``ok`` = certified on the true loop.
* ``verification``: after the fact, on the true loop Eq. (14) (Delta A in both equations) less the
  conserved mode (removed exactly, ``hinf.remove_conserved``): every remaining eigenvalue and the
  H-inf norm d -> z_c (``hinf.hinf_norm``: SLICOT's AB13DD up to ``hinf.LARGE_N`` states, the two-step
  algorithm above; both cross-checked against the bisection in tests/verify/test_hinf.py). ``ok`` = norm < gamma and every non-conserved eigenvalue in the open left
  half-plane.
* ``simulation``: ``pipeline.simulation.simulate.simulate`` over the case's horizon.
* ``joint_solve``: the old design, ``integrated.integrated`` with the case file's simplified variant
  (``interactions_as_uncertainty``: one joint LMI for all areas, certified for a loop without the
  state equation's Delta A x), in the same run, with its true-loop norm in the detail: the pairing
  issue 18 asks for. ``--no-joint`` skips it.
* ``robustness_mc`` (``--mc-n``, default 50, chain only): the robustness Monte Carlo of
  ``studies.robustness`` on the sound design, ``--mc-draws`` draws (default 1000) in chunks of
  ``robustness.CHUNK`` (5 % of the work each) through the runner, H-inf on the first ``--mc-hinf``
  draws; seconds per draw in the detail.

Columns of ``bench/results/scaling.csv``: case, topology, N, states, part, seconds (wall),
cpu_seconds (this process only: the pool's workers are not counted), ok, certified (the design's
own certificate, true loop), verified (the after-the-fact check above), true_loop_hinf, gamma,
distinct_areas, workers, load_avg_1min (the machine is shared: read the times with it), detail.
``scaling.txt`` holds the printed tables, ``scaling.png`` the wall times (log-log, slope of log t on
log N over N >= 3).

Targets (issue 18, this 2-core machine): N = 50 designed and verified in <= 30 s wall, N = 100 in
<= 120 s.

The joint solve's Clarabel merge: clarabel 0.11.1 panics (clique_graph.rs, index out of bounds) with its default clique merge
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
# every timed solve is a real Clarabel call (clarabel_call._MEMO would answer repeats in no time)
os.environ["LFC_SOLVE_MEMO"] = "0"

from pipeline.infra import parallel as runner  # noqa: E402  (pins BLAS before numpy loads)

runner.configure()

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from pipeline.run import stages  # noqa: E402  (WARM_MODULES: what the pool workers import while they start)
from pipeline.synthesis import integrated
from pipeline.simulation import simulate
from pipeline.synthesis import sound  # noqa: E402
from pipeline.paper.cases import Case, Disturbance, System, load_case  # noqa: E402
from pipeline.model.closedloop import composite  # noqa: E402
from pipeline.infra.errors import SynthesisError  # noqa: E402
from pipeline.model.plant import build_plant, conserved_tie_mode  # noqa: E402

SIZES = (3, 5, 10, 20, 50, 100)
QUICK_SIZES = (3, 5, 10)
TABLE1_T = (0.1986, 0.2148, 0.1830)
RESULTS = ROOT / "bench" / "results"
PARTS = ("synthesis", "verification", "simulation", "joint_solve", "robustness_mc")
COLUMNS = ["case", "topology", "N", "states", "part", "seconds", "cpu_seconds", "ok", "certified", "verified",
           "true_loop_hinf", "gamma", "distinct_areas", "workers", "load_avg_1min", "detail"]
TARGETS = {50: 30.0, 100: 120.0}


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
    from pipeline.lmi import clarabel_call

    calls, real = [], clarabel_call._solve_conic

    def counted(*a, **k):
        r = real(*a, **k)
        calls.append(r)
        return r

    clarabel_call._solve_conic = counted
    try:
        yield calls
    finally:
        clarabel_call._solve_conic = real


def true_loop(plant, case: Case, design) -> tuple[dict, int, float]:
    """H-inf of Eq. (14) less the conserved mode, the number of eigenvalues checked, and the largest
    non-conserved Re. One reduction (``hinf.remove_conserved``: the conserved mode removed exactly),
    one eigenvalue solve on what remains, one AB13DD: what ``checks.hinf_of`` does, without repeating
    the eigenvalues (at N = 50 a second eigen-decomposition with left vectors cost ~4 s)."""
    from pipeline.verify import hinf

    Cx, Ce = sound.output_matrices(case, plant.n_areas)
    A, B, C = composite(plant, design, Cx, Ce)
    W = conserved_tie_mode(plant)
    red = hinf.remove_conserved(A, B, C, np.vstack([W, np.zeros_like(W)]))
    ev = np.linalg.eigvals(red.A)
    max_re = float(ev.real.max())
    if max_re >= 0:
        return {"norm": float("inf"), "peak_rad_s": None, "stable": False}, len(ev), max_re
    g, w = hinf.hinf_norm(red.A, red.B, red.C)
    return {"norm": g, "peak_rad_s": w, "stable": True}, len(ev), max_re


def run_system(task: tuple[str, str, int, bool]) -> list[dict]:
    """One system: the parts timed; rows for scaling.csv."""
    case_name, topology, n, joint = task
    case = n_area_case(load_case(ROOT / "paper_cases" / f"{case_name}.toml"), n, topology)
    plant = build_plant(case.system)
    base = {"case": case_name, "topology": topology, "N": n, "states": plant.A.shape[0],
            "workers": runner.n_workers(), "gamma": case.gamma}
    rows = []

    def row(part, clk, ok, detail, **kw):
        rows.append(dict(base, part=part, seconds=clk.wall, cpu_seconds=clk.cpu, ok=ok, detail=detail,
                         load_avg_1min=round(os.getloadavg()[0], 2), **kw))

    with Clock() as c_syn, _clarabel_calls() as calls:
        try:
            design, cert, _ = sound.design(plant, case)
        except SynthesisError as err:
            design, cert = None, {"certified": False, "reason": str(err)[:200], "attempts": []}
    distinct = len({a.get("area") for a in cert["attempts"] if a.get("area") is not None}) or None
    note = (f"{distinct} distinct areas, {len(calls)} LMI solves in this process (the area steps run in the pool)"
            + ("" if cert["certified"] else f"; not certified: {cert['reason'][:160]}"))
    row("synthesis", c_syn, bool(cert["certified"]), note, certified=bool(cert["certified"]), distinct_areas=distinct)
    if design is None:
        return rows, None
    with Clock() as c_ver:
        h, n_eig, max_re = true_loop(plant, case, design)
    verified = bool(h["stable"]) and h["norm"] < case.gamma and max_re < 0
    row("verification", c_ver, verified,
        f"true-loop hinf {h['norm']:.6g} at {h['peak_rad_s'] or float('nan'):.3g} rad/s, {n_eig} eigenvalues, "
        f"max Re excl. conserved {max_re:.3g}", certified=True, verified=verified, true_loop_hinf=h["norm"])
    with Clock() as c_sim:
        tr = simulate.simulate(plant, design, case)
    row("simulation", c_sim, bool(np.all(np.isfinite(tr.x))), f"{len(tr.t)} samples x {tr.x.shape[1] + tr.z.shape[1]} states")
    if joint:
        with Clock() as c_j:
            try:
                dj, _ = integrated.integrated(plant, case)
                why = ""
            except SynthesisError as err:
                dj, why = None, str(err)[:160]
        if dj is None:
            row("joint_solve", c_j, False, f"{integrated.formulation(case)['variant']}: not certified: {why}",
                certified=False)
        else:
            hj, _, mrj = true_loop(plant, case, dj)
            row("joint_solve", c_j, True,
                f"{integrated.formulation(case)['variant']} (certified for its simplified loop only); true-loop hinf "
                f"{hj['norm']:.6g}, max Re excl. conserved {mrj:.3g}", certified=False,
                verified=bool(hj["stable"]) and hj["norm"] < case.gamma and mrj < 0, true_loop_hinf=hj["norm"])
    rows[0]["verified"] = verified
    rows[0]["true_loop_hinf"] = h["norm"]
    return rows, design


def mc_row(case_name: str, n: int, design, draws: int, n_hinf: int) -> dict:
    """The robustness Monte Carlo (``studies.robustness``) on the N-area chain's sound design."""
    from pipeline.studies import robustness

    case = n_area_case(load_case(ROOT / "paper_cases" / f"{case_name}.toml"), n, "chain")
    setup = robustness.make_setup(case, [design], n_hinf=n_hinf)
    chunk = robustness.CHUNK
    with Clock() as clk:
        mc = robustness.monte_carlo(setup, n_draws=draws, chunk=chunk)
    stable = float(mc["stable"].mean())
    return {"case": case_name, "topology": "chain", "N": n, "states": 5 * n, "part": "robustness_mc",
            "seconds": clk.wall, "cpu_seconds": clk.cpu, "ok": True, "workers": runner.n_workers(),
            "load_avg_1min": round(os.getloadavg()[0], 2),
            "detail": f"{draws} draws in chunks of {chunk} ({100 * chunk / draws:.0f} % of the work each), "
                      f"H-inf on {min(n_hinf, draws)}; {clk.wall / draws:.3f} s wall per draw; stable {stable:.3f}"}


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
    colors = {"synthesis": "C0", "verification": "C1", "simulation": "C2", "joint_solve": "C4"}
    for (topo, part), g in df[df["part"].isin(list(colors))].groupby(["topology", "part"], sort=False):
        e = ex[(ex["topology"] == topo) & (ex["part"] == part)]
        lab = f"{part}, {topo}" + (f" (slope {e['exp_wall'].iloc[0]:.2f})" if len(e) else "")
        ax.loglog(g["N"], g["seconds"], styles[topo], marker="o", color=colors[part], label=lab)
    for n, goal in TARGETS.items():
        ax.plot([n], [goal], marker="_", ms=18, color="0.4")
        ax.text(n, goal * 1.1, f"{goal:g} s goal (design + verification)", fontsize=7, color="0.4", ha="center")
    ns = sorted(set(df["N"]))
    ax.set_xticks(ns, [str(n) for n in ns])
    ax.minorticks_off()
    ax.set_xlabel("number of areas N")
    ax.set_ylabel("wall time (s)")
    ax.set_title(f"N-area scaling, {df['case'].iloc[0]}: the sound design (synthesis) and the old joint solve", fontsize=9)
    ax.legend(fontsize=7, ncol=2, loc="upper left")
    ax.grid(True, which="both", lw=0.3)
    fig.tight_layout()
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=120, metadata={"Software": None})
    os.replace(tmp, path)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help=f"N <= 10 only ({QUICK_SIZES}), no Monte Carlo")
    ap.add_argument("--case", default="case1", help="case file whose design is scaled (default case1)")
    ap.add_argument("--sizes", type=int, nargs="*", help="override the N list")
    ap.add_argument("--workers", type=int, default=2, help="runner workers for the per-area steps (default 2)")
    ap.add_argument("--no-joint", action="store_true", help="skip the old joint solve")
    ap.add_argument("--mc-n", type=int, default=50, help="N of the Monte Carlo's chain (0: none)")
    ap.add_argument("--mc-draws", type=int, default=1000)
    ap.add_argument("--mc-hinf", type=int, default=10, help="draws with the H-inf norm (the rest: eigenvalues, response)")
    ap.add_argument("--out", default=str(RESULTS))
    ap.add_argument("--plot-only", action="store_true", help="redraw scaling.png from the existing scaling.csv")
    args = ap.parse_args()
    if args.plot_only:
        df = pd.read_csv(Path(args.out) / "scaling.csv")
        plot(df, exponents(df), Path(args.out) / "scaling.png")
        return
    runner.configure(workers=args.workers)
    runner.prestart(stages.WARM_MODULES)
    sizes = args.sizes or (QUICK_SIZES if args.quick else SIZES)
    mc_n = 0 if args.quick else args.mc_n
    header = (f"N-area scaling, {args.case}, N = {list(sizes)}, chain and ring; sound design (keeps_delta_a) with "
              f"{args.workers} runner workers{'' if args.no_joint else ', paired with the old joint solve'}")
    print(header, flush=True)
    t0 = time.perf_counter()
    rows, mc_design = [], None
    for n in sizes:
        for topo in ("chain", "ring"):
            out = run_system((args.case, topo, n, not args.no_joint))
            rs, d = out
            rows += rs
            for r in rs:
                print(f"  {topo} N={n} {r['part']}: {r['seconds']:.2f} s wall, ok={r['ok']}: {r['detail']}", flush=True)
            if topo == "chain" and n == mc_n:
                mc_design = d
    if mc_n and mc_design is None and mc_n not in sizes:
        _, mc_design = run_system((args.case, "chain", mc_n, False))
    if mc_n and mc_design is not None:
        rows.append(mc_row(args.case, mc_n, mc_design, args.mc_draws, args.mc_hinf))
        print(f"  chain N={mc_n} robustness_mc: {rows[-1]['seconds']:.1f} s: {rows[-1]['detail']}", flush=True)
    total = time.perf_counter() - t0
    df = pd.DataFrame(rows).reindex(columns=COLUMNS)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    tmp = out / "scaling.csv.tmp"
    df.to_csv(tmp, index=False, float_format="%.6g")
    os.replace(tmp, out / "scaling.csv")
    ex = exponents(df[df["part"] != "robustness_mc"])
    plot(df, ex, out / "scaling.png")
    text = [header]

    def say(line: str) -> None:
        print(line)
        text.append(line)

    for col, what in (("seconds", "wall"), ("cpu_seconds", "CPU (main process)")):
        wide = df.pivot_table(index=["topology", "N"], columns="part", values=col, sort=False)[
            [p for p in PARTS if p in set(df["part"])]]
        say(f"{what} time (s):")
        say(wide.to_string(float_format=lambda x: f"{x:8.3f}"))
    syn = df[df["part"] == "synthesis"]
    say("every design: certified (true loop) and verified (true-loop H-inf < gamma, non-conserved eigenvalues in the LHP):")
    say(syn[["topology", "N", "certified", "verified", "true_loop_hinf", "distinct_areas"]].to_string(index=False))
    bad = df[~df["ok"].astype(bool)]
    if len(bad):
        say("not ok:")
        say(bad[["topology", "N", "part", "detail"]].to_string(index=False))
    say("growth exponents, slope of log t on log N (least squares over N >= 3; _last: between the two largest N):")
    say(ex.to_string(index=False, float_format=lambda x: f"{x:.2f}"))
    for n, goal in TARGETS.items():
        for topo in ("chain", "ring"):
            g = df[(df["N"] == n) & (df["topology"] == topo) & df["part"].isin(["synthesis", "verification"])]
            if len(g):
                tot = float(g["seconds"].sum())
                say(f"N = {n} {topo}: designed and verified in {tot:.1f} s wall (goal <= {goal:g} s: "
                    f"{'met' if tot <= goal else 'NOT met'}), load average {g['load_avg_1min'].max():.1f}")
    say(f"wrote {out / 'scaling.csv'}, {out / 'scaling.png'}, {out / 'scaling.txt'}; total {total:.1f} s; load average "
        f"{df['load_avg_1min'].min():.1f}-{df['load_avg_1min'].max():.1f} on {os.cpu_count()} CPUs during the run")
    # the printed tables beside the csv they come from, so the two cannot drift apart
    tmp = out / "scaling.txt.tmp"
    tmp.write_text("\n".join(text) + "\n")
    os.replace(tmp, out / "scaling.txt")


if __name__ == "__main__":
    main()
