"""Trade-off fronts of the two methods, per case: compare the methods, not one design rule's pick.

Why. The design rule (``pipeline.synthesis.sound``, ``pipeline.lmi.rule``) minimises a gain bound at a fixed gamma,
so it returns the weakest controller each method's LMI admits; the integrated method's set is looser,
so its weakest member is weaker, and "integrated vs separated at equal gamma" compares how weak each
set lets a controller be, not which method designs better loops. A front spans each method's
designs from weak to strong and lets the comparison be made at equal effort.

The families (stated before measuring, the same for both methods where both can have them):
* ``gamma_cap``: for each cap factor c in ``CAP_FACTORS`` (10 values, 1 to 1000, log-spaced), the design
  of smallest certifiable gamma with every area's controller gain bound rho_K,i <= c x rho_K,i of that
  method's own rule design at the case gamma (``certificate_<design>.json``):
  - integrated (``keeps_delta_a``): min gamma^2 over the true-loop certificate (``pipeline.synthesis.ica``,
    ``FRONT_STEPS`` steps from the rule design's certified point, which meets every cap c >= 1), with
    the case's strips; rho_K,i = [K_i, -K_i] P_i^-1 [K_i, -K_i]^T (the energy-to-peak bound of u_i);
  - separated: every area's controller at its smallest gamma under the cap, every observer at its
    smallest gamma (``separated.min_gamma_area``), the design's gamma the largest of those; rho_K,i =
    K_i Z_i K_i^T, its certificate per area.
  The caps are each method's knob, in its own Lyapunov metric; the comparison is made on measured
  quantities of the implemented loop (``evaluate``), never on the caps. Measured: min gamma does not
  ask the integrated method for a stronger controller (Case 1: max ||K_i|| 0.65-0.85 for every cap;
  gamma certified on the true loop falls 6.6 -> 5.8), so its cap family stays where its rule design is.
* ``seeded`` (integrated only): from separated front points ``SEEDED_POINTS``, min gamma with every
  area's gain bound capped at the seed's own (true-loop metric): the integrated method at no more
  effort than the baseline's design, which spans the baseline's effort range.
* ``decay``: each method's design of smallest gamma with every controller and observer eigenvalue left
  of -alpha, alpha in ``DECAY_RATES`` (``decay_case``: the integrated design's control strip on
  A - BK + Delta A, the separated baseline's per area, what each method can impose).
* ``rule`` (point 0): each method's rule design at the case gamma, and the printed gains.

Per design (``evaluate``, the case's load steps, the exact simulation of ``pipeline.simulation.simulate``):
ITAE and peak of df, dPtie and ACE (totals over areas and load steps, each window from its step to the
next, as metrics.csv), the largest 2 % settling time of df (band: 2 % of that window's peak of the
same design), the transient effort (peak |du/dt|, peak |u - d|, int (u - d)^2 dt, the total variation
of u: u tends to d after every step, so int u^2 and peak |u| are mostly the steady input every design
must supply), max ||K_i||, the true-loop H-infinity norm for C = I and for the frequency outputs, the
slowest observer pole and the slowest eigenvalue of Eq. (14) without the conserved mode.

Comparisons (``pipeline.ledger.checks_performance``) read fronts.csv: dominance over the shared effort range
(integrated better only where its ITAE lies below the separated front at equal transient effort,
log-linear interpolation between front points), equal effort, and each method's smallest gamma.

Two stages, design then response, as the sensitivity study: ``<case>/fronts_designs``
(``fronts_designs.run_designs``: every design, no load step read) and ``<case>/fronts`` (``run``: reads
fronts_designs.csv and fronts_gains.csv and the case's load steps, simulates every design, writes
fronts.csv, tidy: method, family, point, knob, metric (``METRICS``), value; and figures/fronts.*).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from ..paper.cases import Case
from ..model.design import Design, from_K_L1
from ..model.plant import build_plant
from .fronts_designs import read_designs
from ..infra.parallel import map_tasks

FRONTS_NAME = "fronts.csv"
COLUMNS = ["method", "family", "point", "knob", "metric", "value"]
#: The metrics of fronts.csv, in order, with their units (schema.py documents them).
METRICS = ("designed", "certified", "gamma", "itae_df", "itae_dptie", "itae_ace", "peak_df", "peak_dptie", "peak_ace",
           "settling_df", "peak_du_dt", "peak_u_minus_d", "int_u_minus_d_sq", "total_variation_u", "max_norm_K",
           "hinf_identity", "hinf_frequency", "slowest_observer_pole", "slowest_composite_pole")


def evaluate(plant, case: Case, d: Design) -> dict:
    """The measured quantities of the module docstring for one design (``METRICS`` but certified, gamma)."""
    from ..verify import verification as checks
    from ..model import closedloop
    from ..simulation import metrics
    from ..simulation import simulate
    from ..verify.eigen import conserved_mask
    from ..model.plant import conserved_tie_mode
    from ..model.outputs import case_choices, output_matrix

    N = plant.n_areas
    tr = simulate.simulate(plant, d, case)
    t = tr.t
    wins = metrics.step_windows(case)
    out = {k: 0.0 for k in ("itae_df", "itae_dptie", "itae_ace", "peak_df", "peak_dptie", "peak_ace", "settling_df")}
    sig = {"df": tr.x[:, 0::5], "dptie": tr.x[:, 3::5], "ace": tr.ace}
    for j, (t0, t1, _) in enumerate(wins):
        m = metrics.window_mask(t, t0, t1, j == len(wins) - 1)
        tau = t[m] - t0
        for name, Y in sig.items():
            for i in range(N):
                y = Y[m, i]
                out[f"itae_{name}"] += metrics.itae(tau, y, 0.0, t0=0.0)
                out[f"peak_{name}"] = max(out[f"peak_{name}"], float(np.abs(y).max()))
                if name == "df":
                    ts = metrics.settling_time(tau, y)
                    out["settling_df"] = max(out["settling_df"], ts) if np.isfinite(ts) else float("inf")
    ud = tr.u - tr.d
    out["peak_du_dt"] = max(metrics.peak_rate(t, tr.u[:, i]) for i in range(N))
    out["peak_u_minus_d"] = float(np.abs(ud).max())
    out["int_u_minus_d_sq"] = float(sum(metrics.integral_square(t, ud[:, i]) for i in range(N)))
    out["total_variation_u"] = float(np.abs(np.diff(tr.u, axis=0)).sum())
    out["max_norm_K"] = float(max(np.linalg.norm(a["K"]) for a in d.areas))
    cx, ce = case_choices(case.synthesis)
    for label, Cx, Ce in (("identity", output_matrix("identity", N), output_matrix("identity", N)),
                          ("frequency", output_matrix("frequency", N), output_matrix("frequency", N))):
        out[f"hinf_{label}"] = checks.hinf_of(plant, d, Cx, Ce, crosscheck=False)["norm"]
    out["slowest_observer_pole"] = float(max(np.linalg.eigvals(a["Phi"]).real.max() for a in d.areas))
    Acl, _, _ = closedloop.composite(plant, d)
    W = conserved_tie_mode(plant)
    ev, cons = conserved_mask(Acl, np.vstack([W, np.zeros_like(W)]))
    out["slowest_composite_pole"] = float(ev[~cons].real.max())
    return out


def _evaluate_task(task):
    case, rec = task
    plant = build_plant(case.system)
    if rec["design"] is None:
        return {k: float("nan") for k in METRICS[3:]}
    d = from_K_L1("front", [np.array(k) for k, _ in rec["design"]], [np.array(m) for _, m in rec["design"]], plant)
    return evaluate(plant, case, d)


def fronts(case: Case, outdir: Path) -> pd.DataFrame:
    """fronts.csv's rows from the design stage's files: every method, family, point and metric."""
    recs = read_designs(Path(outdir))
    evals = map_tasks(_evaluate_task, [(case, r) for r in recs], desc=f"{case.name}: front responses")
    rows = []
    for r, ev in zip(recs, evals):
        vals = {"designed": float(r["design"] is not None), "certified": float(r["certified"]),
                "gamma": r["gamma"] if r["gamma"] is not None else float("nan"), **ev}
        rows += [(r["method"], r["family"], r["point"], r["knob"], k, float(vals[k])) for k in METRICS]
    return pd.DataFrame(rows, columns=COLUMNS)


def wide(f: pd.DataFrame) -> pd.DataFrame:
    """One row per (method, point), one column per metric."""
    keys = ["method", "family", "point"]
    knob = f.groupby(keys, sort=False, dropna=False)["knob"].first()
    out = f.pivot_table(index=keys, columns="metric", values="value", sort=False, dropna=False)
    out = out.loc[knob.index]          # only the (method, family, point) that exist, in table order
    out.insert(0, "knob", knob.to_numpy())
    return out.reset_index()


def run(case: Case, outdir: Path) -> list[Path]:
    """Stage ``<case>/fronts``: fronts_designs.csv, fronts_gains.csv (and the case's load steps) ->
    fronts.csv and figures/fronts.{png,svg}."""
    from ..infra.artifacts import write_csv
    from . import plots

    outdir = Path(outdir)
    table = fronts(case, outdir)
    written = [write_csv(outdir / FRONTS_NAME, table)]
    written += plots.fronts_figure(case, wide(table), outdir)
    return written
