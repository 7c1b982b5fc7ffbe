"""The report's Appendix: glossary, formulation variants, the full formulation sweep, where the per-step
metrics are, and provenance with the stage run times (volatile)."""
from __future__ import annotations

import json
import re
from pathlib import Path

import pandas as pd

from ..paper import numbering as paper
from ..infra.provenance import provenance
from ..paper.cases import Case
from .markdown import case_title, copy_of, md_table, read_fragment, volatile

#: Run-dependent columns never shown outside the volatile block.
TIME_COLUMNS = re.compile(r"(^|_)time_s$|solve_time|wall")


GLOSSARY = [
    ("printed gains (simulated here)", "the K_i, L_i, Phi_i, G_i, H_i printed in Section 4, simulated by this "
     "pipeline (design name `published`); the paper's figure images are not in its source."),
    ("our integrated design", "gains from the case file's LMI formulation (Appendix B), design name "
     "`integrated`; `integrated_coupled` keeps the area interactions where a variant allows it."),
    ("separated baseline", "Section 4's comparison: per area, an H-infinity controller and, separately, an "
     "observer, the interactions treated as disturbances (design name `separated`; `separated_matched` is the "
     "same re-designed at the integrated design's control effort)."),
    ("feasp-like t*", "the optimum of MATLAB feasp's auxiliary problem: minimise t subject to every LMI "
     "matrix <= t I. The LMIs are feasible iff t* < 0. feasp stops at the first t < 0; we solve to the "
     "optimum, so t* also measures how infeasible a formulation is."),
    ("certified", "certified on the true loop: Eq. (14) with Delta A in both equations, on the invariant "
     "subspace w^T x = 0, by the certificate of pipeline/synthesis/dissipative.py, every LMI recomputed with numpy at the "
     "solution with its margin (whatever the solver's status word). A certificate of a simplified loop (a variant "
     "of the paper's LMIs, or the separated baseline's per-area problems) is called that, with the loop named "
     "(`certified_loop` in every certificate), never 'certified' alone."),
    ("true loop", "Eq. (14) itself: x' = (A - BK + Delta A) x + BK e + F d, e' = Phi e + Psi Delta A x, z_c = "
     "C_x x + C_e e, the conserved tie-line mode excluded (it is uncontrollable from d and trajectories from rest "
     "never leave w^T x = 0)."),
    ("trade-off front", "a family of one method's designs from weak to strong (pipeline/studies/fronts.py): "
     "min gamma under caps on the controllers' gain bounds; methods are compared at equal measured effort."),
    ("scaled coordinates", "the decision variables are substituted Z = s_z Zh, Q = s_q Qh and every LMI L is "
     "imposed as S L S < 0 with a fixed diagonal S that makes it O(1); congruence keeps the sign, so "
     "only the size of a margin such as t* depends on the scaling (both are recorded)."),
    ("pilot", "a first feasibility solve (for example of the `decoupled` variant) whose solution sets the "
     "scaling S of the harder solve that follows; the pilot hint is the variant it came from."),
    ("conserved mode", "the eigenvalue 0 of A - BK + Delta A that belongs to w = sum_i dPtie_i for every "
     "gain; it is never excited from zero initial state and is excluded, exactly, from every global check."),
    ("per-area / global reading", "eigenvalues of each area alone (A_i - B_i K_i, Phi_i) or of the "
     f"interconnected loop (A - BK + Delta A, {paper.eq('closed-sys2')}); the paper draws the first, its "
     "theorems speak of the second."),
    ("C_x, C_e", "the performance output z_c = C_x x + C_e e of the H-infinity bound: `identity` (the whole "
     "state and error), `frequency` (Delta f_i only) or `zero`."),
    ("scope", "`paper`: a claim about the paper's printed results (the headline counts only these), judged "
     "reproduced or not; `ours`: a check of our designs against the paper's method; `beyond`: a study the paper "
     "does not make. Rows of `ours` and `beyond` hold or fail: they replicate nothing the paper printed."),
    ("ITAE, settling time", "int (t - t_step) |y| dt over a step's window; 2 % settling time after the step "
     "(units in DATA.md)."),
    ("index base", "every index (area, state, row, column, step) is 1-based, as in the paper; state order per "
     "area: df, dPm, dPv, dPtie, intACE."),
]


VARIANT_TEXT = {
    "as_printed": f"Theorems 2 and 3 exactly as printed (Theorem 2: {paper.eq('theorem2 eq1')}; Theorem 3: "
                  f"Eqs. ({paper.number('theorem3 eq1')})-({paper.number('theorem3 eq3')})). Structurally "
                  "infeasible (the obstruction in the Summary).",
    "interactions_as_uncertainty": "Omega_11 without Delta A Z; the interactions enter only through the eps1 "
                                   "bound (Omega_15), the paper's 'area-interactions treated as system "
                                   "uncertainty' taken at its word. Certifies the loop without Delta A x in the "
                                   "x-equation; the true loop is checked afterwards.",
    "decoupled": "Delta A left out of the LMI entirely: N independent per-area integrated designs.",
}


def appendix(cases: list[Case], tables: dict, out: Path) -> list[str]:
    lines = ["## Appendix", "", "### A. Glossary", ""]
    lines += [f"- **{k}**: {v}" for k, v in GLOSSARY] + [""]
    lines += ["### B. Formulation variants", "",
              "The LMI variants of `pipeline/lmi/variants.py`; the case file picks one, the sweep tries them all:", ""]
    seen = dict(VARIANT_TEXT)
    for c in cases:
        f = tables[c.name].get("formulations")
        if f is not None and "variant" in f:
            for v in dict.fromkeys(f["variant"].astype(str)):
                seen.setdefault(v, "see `pipeline/lmi/variants.py`.")
    lines += [f"- `{k}`: {v}" for k, v in seen.items()] + [""]
    lines += ["### C. Formulation sweep (full)", "",
              "Every variant x (C_x, C_e), once (`formulations.csv`; run times are in Appendix E):", ""]
    for c in cases:
        f = tables[c.name].get("formulations")
        if f is not None:
            f = f[[x for x in f.columns if not TIME_COLUMNS.search(str(x))]]
            lines += [f"#### {case_title(c.name)}", ""] + copy_of(f"{c.name}/formulations.csv", [md_table(f)]) + [""]
            lines += read_fragment(out / c.name / "formulations_findings.md", demote=3) + [""]
    lines += ["### D. Per-step metrics", "",
              "Every design, area, load step, signal (df, dPtie, ACE, u) and metric, with its unit, is in each "
              "case's `metrics.csv` (long: one value per row; columns in `DATA.md`); the body shows their ratios "
              "and totals.", ""]
    lines += ["### E. Provenance and run times", ""]
    lines += volatile(_provenance_lines(cases, out))
    return lines


def _provenance_lines(cases: list[Case], out: Path) -> list[str]:
    prov = provenance()
    lines = [f"Python {prov['python']}; " + ", ".join(f"{k} {v}" for k, v in prov["packages"].items())
             + f"; git commit {prov['git_commit']} (dirty: {prov['git_dirty']}); {prov['os']}.", ""]
    try:
        stages = json.loads((out / "manifest.json").read_text(encoding="utf-8")).get("stages", {})
    except (OSError, ValueError, AttributeError):
        stages = {}
    if isinstance(stages, dict) and stages:
        rows = [{"stage": k, "seconds (last run that wrote it)": v.get("seconds")} for k, v in stages.items()
                if isinstance(v, dict)]
        total = sum(float(r["seconds (last run that wrote it)"] or 0) for r in rows)
        lines += ["Stage run times (`manifest.json`):", "", md_table(pd.DataFrame(rows), "{:.2f}"),
                  "", f"Sum of the stage times: {total:.1f} s. Independent stages run side by side on the "
                  "process pool (`pipeline/run/stages.py`), so a cold run's wall time is shorter; `make bench` "
                  "measures both.", ""]
    lines += ["Case files: " + ", ".join(f"`{c.path.name}`" for c in cases) + "."]
    return lines
