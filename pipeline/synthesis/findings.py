"""Findings prose of the synthesis and sweep stages, written from their tables and certificates."""
from __future__ import annotations

import numpy as np
import pandas as pd

from ..lmi import rule
from ..paper.cases import Case
from ..lmi.conic import DELTA
from ..infra.loops import TRUE_LOOPS
from ..model.outputs import choice_label


def _pct(x):
    return f"{100 * x:.0f} %"


def _t(x, status=None):
    """t* for text: the number when the solve was optimal, else its status (never a NaN)."""
    if x is None or (isinstance(x, float) and not np.isfinite(x)):
        return f"none ({status})" if status else "none"
    return f"{x:.3g}"


def _differs(a, b) -> bool:
    """Two margins that are both numbers and not the same one (what the text shows must not depend on a
    status word, which differs between floating-point paths for the same point)."""
    try:
        a, b = float(a), float(b)
    except (TypeError, ValueError):
        return False
    return bool(np.isfinite(a) and np.isfinite(b) and abs(a - b) > 1e-9 * max(abs(a), abs(b), 1e-12))


def sweep_findings_text(case: Case, f: dict, sweep: pd.DataFrame) -> str:
    """formulations_findings.md: what the formulation sweep shows."""
    lines = [f"# Formulation sweep findings: {case.name}", "",
             f"{len(sweep)} rows (variant x C_x, C_e) in formulations.csv; the case file's formulation is "
             f"`{f['variant']}`, C_x = {choice_label(f['Cx'])}, C_e = {choice_label(f['Ce'])} "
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
                  "With K, L1 fixed to the printed values (Z, Q free), feasp-like t* per formulation, the "
                  "margin numpy recomputes at the solve's point (the solver's status word, advice only, is in "
                  "`formulations.csv`; the last point's margin is shown where it differs from t*): "
                  + "; ".join(f"{r.variant} C_x={r.Cx} C_e={r.Ce}: "
                              f"{'certified' if r.published_certified else 'not certified'} "
                              f"(t* {_t(r.published_t_star, r.published_t_status)}"
                              + (f", last point's margin {r.published_t_recomputed:.3g}"
                                 if _differs(r.published_t_recomputed, r.published_t_star) else "") + ")"
                              for r in sweep.itertuples()) + ".", ""]
    return "\n".join(lines) + "\n"


def _first_and_polish(attempts: list, objective: str, key: str) -> tuple[float | None, int]:
    """(value ``key`` of the last rule solve before the polish, number of polish solves)."""
    att = [a for a in attempts or [] if a.get("objective") == objective]
    first = [a for a in att if "(polish)" not in a["purpose"] and a.get(key) is not None]
    return (first[-1][key] if first else None), sum("(polish)" in a["purpose"] for a in att)


def polish_rows(certs: dict) -> list[dict]:
    """Per design and problem: the rule's objective at its first solve and after the polish
    (``rule.polish``), from the certificates' attempts. Integrated: the whole objective; separated:
    per area problem, the gain bound rho (``tr R`` times its unit)."""
    rows = []
    for name, c in certs.items():
        if "parameters" not in c:
            continue
        if c.get("formulation", {}).get("variant") == "separated":
            for i, area in enumerate(c.get("areas") or []):
                for part, rec in area.items():
                    first, n_pol = _first_and_polish(rec.get("attempts"), "min_gain", "rho")
                    if first is None:
                        continue
                    final = (rec.get("bound") or {}).get("rho")     # the accepted (certified) solve's
                    rows.append({"design": name, "problem": f"{part} area {i + 1}", "first": first,
                                 "polished": final if final is not None else float("nan"), "resolves": n_pol})
        else:
            first, n_pol = _first_and_polish(c.get("attempts"), rule.NAME, "value")
            if first is None:
                continue
            r = c.get("rule") or {}
            final = (rule.objective_value(r["rho_K"], r["rho_L"], r["weights"])
                     if r.get("rho_K") and r.get("rho_L") and r.get("weights") else float("nan"))
            rows.append({"design": name, "problem": "all areas (objective)", "first": first,
                         "polished": final, "resolves": n_pol})
    return rows


def polish_lines(certs: dict) -> list[str]:
    rows = polish_rows(certs)
    if not rows:
        return []
    out = ["## Polish of the rule's solve (every design)", "",
           "Clarabel's \"Solved\" depends on the coordinates of the solve; the rule is re-solved "
           f"{rule.POLISH_MAX} times, each pass in the coordinates of the previous pass's point, the margin "
           "held where it was (the same problem each time), and a pass replaces the design when its "
           f"objective is lower by more than {rule.POLISH_RTOL:g} (`pipeline/lmi/rule.py`). Objective at the first "
           "solve and after:", "", "| design | problem | first solve | after polish | polish solves |", "|---|---|---|---|---|"]
    for r in rows:
        out.append(f"| {r['design']} | {r['problem']} | {r['first']:.4g} | {r['polished']:.4g} | {r['resolves']} |")
    return out + [""]


def certified_loops_lines(certs: dict, ver: pd.DataFrame, case: Case) -> list[str]:
    """Per design: the loop its own certificate speaks about, and the true loop's own numbers beside it
    (the smallest gamma the true-loop certificate proves with its gains fixed; the H-infinity norm of
    Eq. (14)). "Certified" here means certified on the true loop, Eq. (14)."""
    out = ["## Which loop each certificate speaks about", "",
           "| design | its certificate's loop | its certificate holds | true loop: certified gamma (gains fixed) | "
           "true loop: H-inf norm (C = I) |", "|---|---|---|---|---|"]
    for name in ver.design.unique():
        if name == "lmi_as_printed":
            continue
        v = ver[ver.design == name]
        tl = v[v.check == "true_loop_certified_gamma"]
        h = v[v.check == "hinf_identity"]
        c = certs.get(name, {})
        loop = c.get("certified_loop", "none (printed gains)")
        holds = "" if not c else ("yes" if c.get("certified") else "no")
        g = tl.value.item() if len(tl) else float("nan")
        out.append(f"| {name} | {loop} | {holds} | {'none' if not np.isfinite(g) else f'{g:.4g}'} | "
                   f"{h.value.item():.4g} |" if len(h) else f"| {name} | {loop} | {holds} | {g:.4g} | |")
    return out + ["", f"The case gamma is {case.gamma:g}. Only the true-loop column certifies Eq. (14); a per-area or "
                      "simplified-loop certificate says nothing about the interconnected loop.", ""]


def synthesis_text(case: Case, certs: dict, ver: pd.DataFrame, comp: pd.DataFrame, designs: list) -> str:
    """synthesis_findings.md: the design rule, every design's gamma, gain bounds, checks and distances."""
    ci, cs = certs["integrated"], certs["separated"]
    lines = [f"# Synthesis findings: {case.name}", ""]
    if ci.get("certified_loop") in TRUE_LOOPS:
        st = ci.get("start") or {}
        ru = ci.get("rule") or {}
        lines += ["## The integrated design (`keeps_delta_a`, pipeline/synthesis/sound.py)", "",
                  f"Certified on the true loop: {ci.get('certified_loop_doc')}. {ci['formulation']['objective_doc']}. "
                  f"Start: per-area LQR with state weights {st.get('qx')} and observer weights {st.get('qo', [None])[0]} "
                  f"(the first rung of the start ladder inside the strips), cond(P_i) <= {st.get('kappa', float('nan')):g}; "
                  f"multipliers c = {ci['multipliers']['c']:.4g} (network storage), beta = {ci['multipliers']['beta']:.4g} "
                  f"(neighbour weight); {ru.get('rule_steps')} rule steps, observer decay {ru.get('observer_decay')} 1/s, "
                  f"observer weight {ru.get('observer_weight')}; margin {ci.get('margin')} 1/s in the certificate's own "
                  f"coordinates. eps1, eps2 enter no LMI of this certificate.", ""]
    lines += ["## Design rule of the separated baseline and of the paper's LMI variants", "",
             f"`{rule.NAME}`: {rule.DOC}; kappa = {rule.KAPPA:g}, solve margin {rule.SOLVE_MARGIN:g}, certificate "
             f"margin {DELTA / 2:g} (scaled coordinates). No radius bound: the design does not depend on one "
             "(tests/lmi/test_rule.py). Units w of each bound: its value at the formulation's feasibility point, rounded to a power of two.", "",
             "## Designs", "", "| design | gamma | eps1 | eps2 | C_x | C_e | objective | rho_K per area |", "|---|---|---|---|---|---|---|---|"]
    for name, c in certs.items():
        if "parameters" not in c:
            continue
        p, fm = c["parameters"], c["formulation"]
        rks = c.get("rho_K") if c.get("certified_loop") in TRUE_LOOPS else (c.get("rule") or {}).get("rho_K")
        rk = ", ".join(f"{v:.3g}" for v in rks or [])
        lines.append(f"| {name} | {p['gamma']:.4g} | {p['eps1']:g} | {p['eps2']:g} | {fm['Cx']} | {fm['Ce']} | "
                     f"{fm['objective']} | {rk} |")
    lines += ["", "rho_K,i: the integrated design's is the energy-to-peak bound of u_i in its true-loop certificate's "
              "Lyapunov metric, the others' K_i Z_i K_i^T in their own (pipeline/lmi/rule.py): different metrics, not "
              "comparable across designs. eps1, eps2 enter no LMI of the separated baseline: the couplings they "
              "weight in Theorems 1-2 are absent by separation (pipeline/synthesis/separated.py, (S1)-(S5)).", ""]
    lines += certified_loops_lines(certs, ver, case)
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
    lines += polish_lines(certs)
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
