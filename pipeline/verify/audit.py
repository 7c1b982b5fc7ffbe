"""Audit of a design against the paper's algebra and regions (Section 3, 4).

Pure functions from (plant, design, case) to table rows; ``run`` is the thin
stage that writes ``gains.csv``, ``consistency.csv``, ``eigenvalues.csv`` and
``findings.md`` into a case's artifact folder.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from ..model import closedloop
from . import eigen
from . import regions
from ..infra.artifacts import write_csv, write_text
from ..paper.cases import Case
from ..model.design import Design, from_published, to_frame
from ..infra.errors import InputError
from ..model.plant import Plant, build_plant, conserved_tie_mode
from ..model.observer import condition_residuals, condition_tolerances

CONSISTENCY_COLUMNS = ["area", "condition", "equation", "max_residual", "printed_precision", "passed"]
# Absolute floor for float round-off in evaluating the residuals (the plant has
# entries like 1/0.3); twelve orders below the 4th printed decimal.
FLOAT_ATOL = 1e-12
EQUATIONS = {"cond1": "Eq. (6) Psi A - L1 C - Phi = 0", "cond2": "Eq. (7) Psi B - G = 0",
             "cond3": "Eq. (8) (Psi A - L1 C) H - L2 = 0", "cond4": "Eq. (9) Psi F = 0"}


def consistency(plant: Plant, case: Case, design: Design) -> pd.DataFrame:
    """cond1-cond4 per area for the printed matrices, to printed precision.

    A condition passes when every entry's residual is within the rounding
    bound of the printed entries it involves (``condition_tolerances``);
    ``printed_precision`` is that bound at the entry of largest residual.
    """
    rows = []
    for i, (g, a) in enumerate(zip(case.published, design.areas)):
        A, B, C, F = plant.Ai[i], plant.Bi[i], plant.Ci[i], plant.Fi[i]
        res = condition_residuals(A, B, C, F, a["Phi"], a["G"], a["H"], a["L"], a["L1"])
        tol = condition_tolerances(C, F, a["H"], g.precision["N"], g.precision["G"], g.precision["L"],
                                   g.precision["H"])
        for name in ("cond1", "cond2", "cond3", "cond4"):
            r = np.abs(res[name])
            k = np.unravel_index(np.argmax(r), r.shape)
            rows.append((i + 1, name, EQUATIONS[name], float(r[k]), float(tol[name][k]),
                         bool(np.all(r <= tol[name] + FLOAT_ATOL))))
    return pd.DataFrame(rows, columns=CONSISTENCY_COLUMNS)


def eigen_checks(plant: Plant, case: Case, design: Design) -> dict[tuple[str, str], eigen.EigenCheck]:
    """Every eigenvalue check of one design, keyed by (scope, system).

    Strips: controllers against the case's control strip, observers against
    the observer strip; the composite (Eq. (14)) against the weakest reading
    of Theorem 3's claim 2, the union [min a, max b] of both strips.
    """
    W = conserved_tie_mode(plant)
    out = {}
    for i in range(plant.n_areas):
        out[(f"area{i + 1}", "controller")] = eigen.check(closedloop.area_controller(plant, design, i),
                                                          case.control_strip)
        out[(f"area{i + 1}", "observer")] = eigen.check(closedloop.area_observer(design, i), case.observer_strip)
    out[("global", "controller")] = eigen.check(closedloop.global_controller(plant, design),
                                                case.control_strip, W)
    out[("global", "observer")] = eigen.check(closedloop.global_observer(design), case.observer_strip)
    Acl, _, _ = closedloop.composite(plant, design)
    W2 = np.vstack([W, np.zeros_like(W)])
    out[("composite", "closed_loop")] = eigen.check(Acl, union_strip(case), W2)
    return out


def union_strip(case: Case):
    """The case's true-loop region (``regions.union_strip`` of its two strips; None without both)."""
    return regions.union_strip(case.control_strip, case.observer_strip)


def strip_for(case: Case, system: str):
    return {"controller": case.control_strip, "observer": case.observer_strip,
            "closed_loop": union_strip(case)}[system]


def eigen_frame(plant: Plant, case: Case, designs: list[Design]) -> pd.DataFrame:
    rows = []
    for d in designs:
        for (scope, system), res in eigen_checks(plant, case, d).items():
            rows += eigen.rows(d.name, scope, system, res, strip_for(case, system))
    return pd.DataFrame(rows, columns=eigen.EIG_COLUMNS)


def zero_mode_evidence(plant: Plant, design: Design) -> dict:
    """Numbers behind the conserved-mode finding, for findings.md and tests."""
    W = conserved_tie_mode(plant)
    w = W[:, 0] / W[np.argmax(np.abs(W[:, 0])), 0]
    Mg = closedloop.global_controller(plant, design)
    vals = np.linalg.eigvals(Mg)
    return {
        "dimension": W.shape[1],
        "w": w,
        "wT_AplusdA": float(np.linalg.norm(W.T @ (plant.A + plant.dA))),
        "wT_B": float(np.linalg.norm(W.T @ plant.B)),
        "closest_eig_to_zero": complex(vals[np.argmin(np.abs(vals))]),
    }


def findings_text(case: Case, plant: Plant, published: Design, checks: dict) -> str:
    ev = zero_mode_evidence(plant, published)
    nz = [k for k, v in enumerate(ev["w"]) if abs(v) > 1e-12]
    names = [f"x[{k}]" for k in nz]
    lines = [f"# Findings: {case.name}", "",
             "## The conserved tie-line mode (computed, not assumed)", "",
             f"The left null space of [A + Delta A, B] has dimension {ev['dimension']}; its vector "
             f"(scaled to unit largest entry) has non-zero entries only at state indices {nz} "
             f"({', '.join(names)}), i.e. the tie-line deviations dPtie_i of every area, all with weight "
             f"{ev['w'][nz[0]]:+.6f}. Residuals: ||w^T (A + Delta A)|| = {ev['wT_AplusdA']:.2e}, "
             f"||w^T B|| = {ev['wT_B']:.2e}.", "",
             "So sum_i dPtie_i is conserved by Eq. (1) and cannot be moved by any decentralised (or "
             "centralised) state feedback: A - BK + Delta A has an eigenvalue at 0 for every K "
             f"(published gains: closest eigenvalue to 0 is {ev['closest_eig_to_zero'].real:.3e}"
             f"{ev['closest_eig_to_zero'].imag:+.3e}j). The composite loop of Eq. (14) inherits it.", ""]
    if case.control_strip is not None:
        g = checks[("global", "controller")]
        per_area = all(checks[(f"area{i + 1}", "controller")].all_inside() for i in range(plant.n_areas))
        lines += ["## What it means for the strip claim", "",
                  f"Theorem 3 (and Section 4.2) claims the control-system eigenvalues lie in "
                  f"{case.control_strip.a:g} < Re < {case.control_strip.b:g}. Per area (A_i - B_i K_i), the "
                  f"published gains {'do' if per_area else 'do NOT'} satisfy it. Globally (A - BK + Delta A) "
                  f"it is impossible for any gain, because b = {case.control_strip.b:g} < 0 and one eigenvalue is "
                  f"pinned at 0. Published gains, global controller: all inside = {g.all_inside()}; all inside "
                  f"apart from the conserved mode = {g.all_inside(include_conserved=False)}.", "",
                  "The same mode makes the LMI of Eq. (22) (and Eq. (27)) infeasible as printed: with w as above, "
                  "w^T Omega_11 w = 0 for every Z, M1, so Omega < 0 cannot hold. With zero initial state "
                  "and d entering only the frequency rows, the mode is never excited, so the simulations are "
                  "unaffected (sum dPtie_i stays 0).", ""]
    else:
        lines += ["Case 1 has no strip. The same mode makes the LMI of Eq. (22) infeasible as printed: "
                  "w^T Omega_11 w = 0 for every Z, M1, so Omega < 0 cannot hold. It is never excited from "
                  "zero initial state, so the simulations are unaffected.", ""]
    return "\n".join(lines)


def run(case: Case, outdir: Path, extra: list[Design] = ()) -> list[Path]:
    """Stage: audit the published gains (and any synthesised designs) of one case."""
    plant = build_plant(case.system)
    if case.published is None:
        raise InputError(case.path, "published", "missing: the audit checks the published gains; add "
                                                 "published = \"<file>.toml\"")
    pub = from_published(case.published, plant)
    designs = [pub, *extra]
    outdir = Path(outdir)
    gains = pd.concat([to_frame(d) for d in designs], ignore_index=True)
    written = [write_csv(outdir / "gains.csv", gains),
               write_csv(outdir / "consistency.csv", consistency(plant, case, pub)),
               write_csv(outdir / "eigenvalues.csv", eigen_frame(plant, case, designs)),
               write_text(outdir / "findings.md", findings_text(case, plant, pub, eigen_checks(plant, case, pub)))]
    return written


def run_with_synthesis(case: Case, outdir: Path) -> list[Path]:
    """Stage: the audit over the published gains and the synthesised designs
    in ``synthesis_gains.csv`` (written by the synthesis stage)."""
    from ..model.design import from_frame

    frame = pd.read_csv(Path(outdir) / "synthesis_gains.csv")
    extra = [from_frame(frame, name) for name in dict.fromkeys(frame["design"])]
    return run(case, outdir, extra)
