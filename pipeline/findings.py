"""Findings prose of the synthesis and sweep stages, written from their tables and certificates."""
from __future__ import annotations

import numpy as np
import pandas as pd

from . import lmi, rule
from .cases import Case
from .design import Design
from .gaindiff import relative_errors


def _pct(x):
    return f"{100 * x:.0f} %"


def _t(x, status=None):
    """t* for text: the number when the solve was optimal, else its status (never a NaN)."""
    if x is None or (isinstance(x, float) and not np.isfinite(x)):
        return f"none ({status})" if status else "none"
    return f"{x:.3g}"


def findings_text(case: Case, f: dict, certs: dict, ver: pd.DataFrame, pub: Design, designs: dict,
                  obstruction: dict) -> str:
    """synthesis_findings.md: everything that needs no formulation sweep (that is formulations_findings.md)."""
    ci = certs["integrated"]
    cs = certs["separated"]
    lines = [f"# Synthesis findings: {case.name}", ""]
    hint = ci.get("pilot_hint")
    lines += ["## Formulation used for the `integrated` design", "",
              f"Variant `{f['variant']}` ({lmi.VARIANTS[f['variant']].doc}), C_x = {lmi.choice_label(f['Cx'])}, "
              f"C_e = {lmi.choice_label(f['Ce'])}, objective `{f['objective']}` (feasp's auxiliary problem "
              f"min t s.t. every LMI << t I, run to its optimum in scaled coordinates; MATLAB's feasp stops at "
              f"the first t < 0, so its point, and the published gains, are one of many).",
              f"Certified: t* = {ci['t_star']:.4g}, largest recomputed eigenvalue of the scaled Omega = "
              f"{ci['lmi_lambda_max']['Omega']['lmax_scaled']:.3e} (original coordinates "
              f"{ci['lmi_lambda_max']['Omega']['lmax']:.3e}), solver status {ci['status']}, "
              f"{ci['iterations']} iterations, {ci['total_wall_time_s']:.2f} s for all solves of this design"
              + (" (after the decoupled variant's solve, whose scaling is the first pilot scaling)"
                 if hint and hint.get("used") else "") + ".", ""]
    if f["Cx"] == "identity" and f["Ce"] == "identity":
        lines += ["C_x = C_e = I: the paper gives z_c in R^n with C_x, C_e 'given constant matrices', i.e. n x n; "
                  "the identity is the natural reading, and the gamma bound then covers the whole state and "
                  "estimation error.", ""]
    else:
        lines += [f"C_x = {lmi.choice_label(f['Cx'])}, C_e = {lmi.choice_label(f['Ce'])} (the paper never gives "
                  "them); with C_x = C_e = I this case's integrated design is not certified in any variant (the "
                  "t* of every variant and C choice is in formulations_findings.md). The gamma bound then covers "
                  "only those outputs; the norm with C = I is reported below for every design.", ""]
    lines += ["## Why not as printed", "",
              "w = sum_i dPtie_i satisfies w^T (A + Delta A) = 0 and w^T B = 0, so w^T Omega_11 w = 0 for every "
              f"Z, M_1 (measured at {obstruction['draws']} random Z, M_1: largest |w^T Omega_11 w| / "
              f"(||Omega_11|| ||w||^2) = {obstruction['max_rel_wT_Omega11_w']:.1e}): Omega < 0 is impossible"
              + (f", and with b_1 < 0 so is the control strip of Eq. (28) (smallest w^T (Omega_11 - 2 b_1 Z) w = "
                 f"{obstruction['min_wT_strip_right_w']:.3g} > 0)" if obstruction.get("min_wT_strip_right_w")
                 is not None else "")
              + ". The same holds for *any* sufficient condition valid for Eq. (14): its matrix has an eigenvalue "
                "at 0 for every gain, and a strict Lyapunov inequality cannot hold for it. So every feasible "
                "variant certifies a modified system (the feasp-like t* of `as_printed` per C choice is in "
                "formulations_findings.md).", ""]
    lines += ["## What the change costs the guarantee", ""]
    if f["variant"] == "interactions_as_uncertainty":
        lines += ["Without Delta A Z in Omega_11 the LMI certifies the loop whose x-equation has no interaction "
                  "term (the interactions enter only through the eps1 bound on the observer error). It says "
                  "nothing about Eq. (14) itself; the H-inf norm and the strips below are therefore checked "
                  "directly on Eq. (14) with the conserved mode removed exactly (it is uncontrollable from d).", ""]
    elif f["variant"] == "decoupled":
        lines += ["With Delta A out of the LMI altogether, the LMI is N independent per-area problems: it "
                  "certifies each area as if disconnected (with the observer-controller coupling B K e still "
                  "bounded by eps2). Nothing about the interconnection is guaranteed; the H-inf norm and the "
                  "strips are checked directly on Eq. (14) below.", ""]
    g = cs.get("gamma_search")
    lines += ["## The separated baseline's gamma", ""]
    if g is None or g["gamma_sep"] == case.gamma:
        lines += [f"Every separated area problem is certified at the case gamma = {case.gamma:g}; the baseline "
                  "is designed there.", ""]
    else:
        steps = ", ".join(f"{st['gamma']:.4g} ({'certified' if st['certified'] else 'not certified'})"
                          for st in g["steps"])
        lines += [f"Not every separated area problem is certified at the case gamma: {g['reason']}. Smallest common "
                  f"gamma at which every area problem is certified, by bisection to {100 * g['tol']:.0f} % "
                  f"(one value for all areas, so the baseline stays uniform): gamma_sep = {g['gamma_sep']:.4g} "
                  f"(largest tried and not certified: {g['largest_uncertified']:.4g}); steps: {steps}. "
                  f"The baseline is designed at gamma = {g['safety_factor']:g} x gamma_sep = "
                  f"{g['gamma_design']:.4g} (off the boundary, where the binding problem's Z is nearly singular: "
                  "see `synthesis.separated`). Its H-inf norm is nevertheless checked against the case gamma "
                  "below, like every design's.", ""]
    lines += ["## Results per design", "",
              "| design | H-inf (C=I) | H-inf (case choice) | gamma | per-area strips / stability | global (no conserved mode) |",
              "|---|---|---|---|---|---|"]
    for name in ["published", "integrated", "separated"]:
        v = ver[ver.design == name]
        hid = v[v.check == "hinf_identity"].value.item()
        hch = v[v.check.str.startswith("hinf_") & ~v.check.str.contains("identity") & ~v.check.str.contains("python")]
        hch = hch.value.item() if len(hch) else hid
        area = v[v.check.str.startswith("area")]
        glob = v[v.check.str.startswith("global")]
        lines.append(f"| {name} | {hid:.4g} | {hch:.4g} | {case.gamma:g} | "
                     f"{'all pass' if area.passed.all() else 'fail: ' + ', '.join(area[~area.passed].check)} | "
                     f"{'all pass' if glob.passed.astype(bool).all() else 'fail: ' + ', '.join(glob[~glob.passed.astype(bool)].check)} |")
    lines += [""]
    rel = {k: relative_errors(pub, [a["K"] for a in d.areas], [a["L1"] for a in d.areas])
           for k, d in designs.items()}
    lines += ["## Distance to the published gains", "",
              "| design | area | K max | K median | L1 max | L1 median | ||dL1||/||L1|| |", "|---|---|---|---|---|---|---|"]
    for k, r in rel.items():
        for i in range(len(pub.areas)):
            a = i + 1
            lines.append(f"| {k} | {a} | {_pct(r[f'K_max_rel_area{a}'])} | {_pct(r[f'K_median_rel_area{a}'])} | "
                         f"{_pct(r[f'L1_max_rel_area{a}'])} | {_pct(r[f'L1_median_rel_area{a}'])} | "
                         f"{_pct(r[f'L1_norm_rel_area{a}'])} |")
    lines += ["", "LMI solutions are not unique; differences of this size are expected from a different point of "
                  "the same feasible set and say nothing by themselves about the paper's numbers."]
    return "\n".join(lines) + "\n"


def sweep_findings_text(case: Case, f: dict, sweep: pd.DataFrame) -> str:
    """formulations_findings.md: what the formulation sweep shows."""
    lines = [f"# Formulation sweep findings: {case.name}", "",
             f"{len(sweep)} rows (variant x C_x, C_e) in formulations.csv; the case file's formulation is "
             f"`{f['variant']}`, C_x = {lmi.choice_label(f['Cx'])}, C_e = {lmi.choice_label(f['Ce'])} "
             "(column in_case_file); its row comes from the same solves as the integrated design.", ""]
    sp = sweep[sweep.variant == "as_printed"]
    lines += ["## As printed", "",
              "Structurally infeasible (w^T Omega_11 w = 0 for every Z, M_1; no pilot solve is run for it). "
              "Measured feasp-like t*: "
              + ", ".join(f"{_t(r.t_star, r.t_status)} (C_x={r.Cx}, C_e={r.Ce})" for r in sp.itertuples())
              + " - never negative.", ""]
    idn = sweep[(sweep.Cx == "identity") & (sweep.Ce == "identity")]
    lines += ["## With C_x = C_e = I", "",
              "; ".join(f"{r.variant}: {'certified' if r.certified else 'not certified'}, t* {_t(r.t_star, r.t_status)}"
                        for r in idn.itertuples()) + ".", ""]
    cert_rows = sweep[sweep.certified & sweep.filter(like="K_max_rel").notna().all(axis=1)] \
        if "K_max_rel_area1" in sweep else sweep.iloc[:0]
    if len(cert_rows):
        kmax = cert_rows.filter(like="K_max_rel").max(axis=1)
        kmed = cert_rows.filter(like="K_median_rel").max(axis=1)
        n_areas = len(cert_rows.filter(like="K_max_rel").columns)

        def describe(r):
            return (f"`{r.variant}`, C_x={r.Cx}, C_e={r.Ce}: K error max per area "
                    + ", ".join(_pct(r[f'K_max_rel_area{i + 1}']) for i in range(n_areas))
                    + "; median per area " + ", ".join(_pct(r[f'K_median_rel_area{i + 1}']) for i in range(n_areas))
                    + f"; H-inf (C=I) {r['hinf_identity']:.4g}")
        b1, b2 = cert_rows.loc[kmax.idxmin()], cert_rows.loc[kmed.idxmin()]
        lines += ["## Closest to the published K", "",
                  "Two rankings of the certified rows (they need not agree):",
                  f"- smallest largest entrywise K error over the areas: {describe(b1)};",
                  f"- smallest largest per-area median K error: {describe(b2)}."]
        case_row = cert_rows[cert_rows.in_case_file.astype(bool)]
        if len(case_row):
            lines += [f"- the case file's formulation: {describe(case_row.iloc[0])}."]
        lines += ["", ("Within 10 % (largest error): a finding." if kmax.min() <= 0.10 else
                       "No formulation reproduces the published K within 10 %."), ""]
    if "published_t_star" in sweep:
        lines += ["## Do the published gains satisfy the LMIs?", "",
                  "With K, L1 fixed to the printed values (Z, Q free), feasp-like t* per formulation (status "
                  "shown where the solve was not `optimal`; such a point is never counted as certified): "
                  + "; ".join(f"{r.variant} C_x={r.Cx} C_e={r.Ce}: "
                              f"{'certified' if r.published_certified else 'not certified'} "
                              f"(t* {_t(r.published_t_star, r.published_t_status)}"
                              + (f", recomputed margin {r.published_t_recomputed:.3g}"
                                 if r.published_t_status != "optimal" and r.published_t_recomputed is not None
                                 and np.isfinite(r.published_t_recomputed) else "") + ")"
                              for r in sweep.itertuples()) + ".", ""]
    return "\n".join(lines) + "\n"


def synthesis_text(case: Case, certs: dict, ver: pd.DataFrame, comp: pd.DataFrame, designs: list) -> str:
    """synthesis_findings.md: the design rule, every design's gamma, gain bounds, checks and distances."""
    ci, cs = certs["integrated"], certs["separated"]
    lines = [f"# Synthesis findings: {case.name}", "", "## Design rule (every design)", "",
             f"`{rule.NAME}`: {rule.DOC}; kappa = {rule.KAPPA:g}, solve margin {rule.SOLVE_MARGIN:g}, certificate "
             f"margin {lmi.DELTA / 2:g} (scaled coordinates). No radius bound: the design does not depend on one "
             "(tests/test_rule.py). Units w of each bound: its value at the formulation's feasibility point.", "",
             "## Designs", "", "| design | gamma | eps1 | eps2 | C_x | C_e | objective | rho_K per area |", "|---|---|---|---|---|---|---|---|"]
    for name, c in certs.items():
        if "parameters" not in c:
            continue
        p, fm = c["parameters"], c["formulation"]
        rk = ", ".join(f"{v:.3g}" for v in (c.get("rule") or {}).get("rho_K") or [])
        lines.append(f"| {name} | {p['gamma']:.4g} | {p['eps1']:g} | {p['eps2']:g} | {fm['Cx']} | {fm['Ce']} | "
                     f"{fm['objective']} | {rk} |")
    lines += ["", "eps1, eps2 enter no LMI of the separated baseline: the couplings they weight in Theorems 1-2 "
              "are absent by separation (pipeline/separated.py, (S1)-(S5)).", ""]
    g = cs.get("gamma_search")
    lines += ["## The separated baseline's gamma", ""]
    if g is None:
        lines += [f"Every separated area problem is certified at the case gamma = {case.gamma:g}.", ""]
    else:
        lines += [f"Not certified at the case gamma = {case.gamma:g}: {g['reason_at_case_gamma']}. Smallest certifiable "
                  "gamma per failing problem (min gamma, one solve, same margin and kappa): "
                  + ", ".join(f"{k}: {v:.4g}" for k, v in g["gamma_min"].items())
                  + f". Designed at gamma_sep = (1 + {g['tol']:g}) x the largest = {g['gamma_sep']:.4g}; the integrated "
                  "design is also re-made there (`integrated_at_separated_gamma`).", ""]
    if "separated_matched" in certs:
        c = certs["separated_matched"]
        lines += ["## Matched effort", "", f"||K_i|| of separated and integrated differ by up to "
                  f"{c.get('effort_ratio_before', float('nan')):.3g}x: `separated_matched` re-designs the baseline with "
                  f"rho_K,i capped at the integrated design's; certified: {c.get('certified')}"
                  + (f" ({c.get('reason')})" if not c.get("certified") else "") + ".", ""]
    if "integrated_coupled" in certs:
        c = certs["integrated_coupled"]
        lines += ["## Interactions kept (`integrated_coupled`)", "", f"Variant `{c['variant']}` with the strips: "
                  + ("certified at gamma = " + f"{c.get('gamma_design'):.4g}" if c.get("certified") else
                     f"not certified: {c.get('reason')}") + ".", ""]
    lines += ["## Checks (verification.csv)", "", "| design | H-inf (C=I) | global strips / stability |", "|---|---|---|"]
    for name in ver.design.unique():
        v = ver[ver.design == name]
        h = v[v.check == "hinf_identity"]
        glob = v[v.check.str.startswith("global")]
        if h.empty:
            continue
        lines.append(f"| {name} | {h.value.item():.4g} | "
                     f"{'all pass' if glob.passed.astype(bool).all() else 'fail: ' + ', '.join(glob[~glob.passed.astype(bool)].check)} |")
    nw = comp[(comp.row == 0) & (comp.col == 0)]
    lines += ["", "## Distance to the printed gains, normwise (||M_i - M_pub,i||_F / ||M_pub,i||_F)", "",
              "| design | matrix | area 1 | area 2 | area 3 |", "|---|---|---|---|---|"]
    for (dn, m), s in nw.groupby(["design", "matrix"], sort=False):
        lines.append(f"| {dn} | {m} | " + " | ".join(_pct(x) for x in s.rel_diff) + " |")
    lines += ["", "LMI solutions are not unique: a different point of the same set gives different gains."]
    return "\n".join(lines) + "\n"
