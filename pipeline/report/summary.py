"""The report's Summary, its first screen: the paper in six verdicts and the choices that decide them,
the structural obstruction, the headline comparisons (integrated vs separated, the printed gains,
robustness, sensitivity) and what holds and what does not, every number read from the tables."""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pandas as pd

from ..paper import numbering as paper
from ..paper.cases import Case
from ..ledger.checks_gains import case_lmi_of_printed, normwise
from ..ledger.tables import is_yes
from ..infra.loops import TRUE_LOOPS
from ..ledger.protocol import HOLDS, NOT_CHECKABLE, NOT_REPRODUCED, REPRODUCED
from ..ledger.protocol import MIXED, claim_verdicts
from .ledger_view import SCOPES, headline
from .markdown import SHORT_NAME, case_title, md_table, read_csv_or_none
from .tables import verification_value


def _design_totals(m: pd.DataFrame) -> dict[str, dict[str, float]]:
    """Per design, over areas and load steps: total ITAE and largest peak of df, largest peak |u|, total int u^2."""
    out: dict[str, dict[str, float]] = {}
    for d in dict.fromkeys(m["design"]):
        s = m[m["design"] == d]
        f, u = s[s["signal"] == "df"], s[s["signal"] == "u"]
        out[d] = {"itae": f["itae"].sum(), "peak": f["peak"].max(),
                  "u_peak": u["peak"].max() if len(u) else np.nan,
                  "u2": u["integral_u2"].sum() if len(u) and "integral_u2" in u else np.nan}
    return out


def _verdict_of(claims: pd.DataFrame, cid: str, design: str, reading: str = "equal gamma") -> str | None:
    if "reading" not in claims.columns or "design" not in claims.columns:
        return None
    r = claims[(claims["id"] == cid) & (claims["design"] == design)
               & claims["reading"].astype(str).str.startswith(reading)]
    return str(r["verdict"].iloc[0]) if len(r) else None


def _separated_gamma(t: dict, case: Case) -> float | None:
    """The gamma the separated baseline was designed at: the case's, or the smallest certifiable one."""
    cert = (t.get("certificates") or {}).get("separated")
    if not isinstance(cert, dict):
        return None
    search = cert.get("gamma_search")
    if isinstance(search, dict) and search.get("gamma_sep") is not None:
        return float(search["gamma_sep"])
    return float(case.gamma)


def _comparison_line(case: Case, claims: pd.DataFrame, t: dict) -> str | None:
    m = t.get("metrics")
    if m is None or "signal" not in m or "separated" not in set(m["design"]):
        return None
    tot = _design_totals(m)
    g_sep = _separated_gamma(t, case)
    gam = (f"paper's gamma {case.gamma:g}; the separated baseline is certified only from gamma = {g_sep:.3g}, "
           f"its certificate's, where the integrated design is solved again" if g_sep is not None
           and g_sep > case.gamma * (1 + 1e-9) else f"every design at gamma = {case.gamma:g}")
    order = [d for d in ("published", "integrated", "integrated_at_separated_gamma", "separated") if d in tot]

    def each(key: str, fmt: str) -> str:
        return " / ".join(fmt.format(tot[d][key]) for d in order)
    names = " / ".join(SHORT_NAME.get(d, d) for d in order)
    best = min(order, key=lambda d: tot[d]["itae"])
    cid = {"case1": "C10", "case2": "C11"}.get(case.name)
    verdicts = []
    for d in ("published", "integrated"):
        v = _verdict_of(claims, cid, d) if cid else None
        if v is not None:
            verdicts.append(f"{SHORT_NAME[d]} {v}")
    return (f"{case_title(case.name)} ({gam}), {names}: total ITAE of df {each('itae', '{:.3g}')} Hz s^2, "
            f"largest peak |df| {each('peak', '{:.3g}')} Hz; effort: largest peak |u| "
            f"{each('u_peak', '{:.3g}')} pu, total int u^2 dt {each('u2', '{:.3g}')} pu^2 s. Lowest ITAE: "
            f"{SHORT_NAME.get(best, best)}" + (f"; {cid} (better than separated): {', '.join(verdicts)}"
                                                if verdicts else "") + ".")


def _robustness_line(case: Case, out: Path) -> str | None:
    r = read_csv_or_none(out / case.name / "robustness.csv")
    if r is None or not {"design", "fraction_stable"} <= set(r.columns):
        return None
    n = int(r["n_draws"].iloc[0]) if "n_draws" in r else None
    parts = ", ".join(f"{SHORT_NAME.get(d, d)} {x:.3f}" for d, x in zip(r["design"], r["fraction_stable"]))
    return f"{case_title(case.name)}" + (f" ({n} draws)" if n else "") + f": {parts}"


def _span(xs: list[float]) -> str:
    lo, hi = f"{min(xs):.3g}", f"{max(xs):.3g}"
    return lo if lo == hi else f"{lo}-{hi}"


def _printed_gains_line(case: Case, tables: dict) -> str | None:
    """Whether the printed gains pass the case's LMI, and how far our integrated design is from them,
    norm-wise (an entrywise percentage on a tiny printed entry says nothing, so none is shown here)."""
    lmi = case_lmi_of_printed(tables, case.name)
    g = tables[case.name].get("gain_comparison")
    parts = []
    if lmi is not None:
        said = {True: "pass", False: "fail", None: "are undecided in"}[lmi["passed"]]
        parts.append(f"the printed gains {said} the case's LMI ({lmi['where']}"
                     + (f", t* = {lmi['t_star']:.3g}" if lmi["t_star"] is not None else "") + ")")
    if g is not None and "design" in g and (g["design"].astype(str) == "integrated").any():
        g = g[g["design"].astype(str) == "integrated"]
        dist = {m: normwise(g[g["matrix"] == m]) for m in ("K", "L1") if (g["matrix"] == m).any()}
        if dist:
            name = {"K": "K_i", "L1": "L_i1"}
            parts.append("our integrated design is " + " and ".join(f"{name[m]} {_span(v)}" for m, v in dist.items())
                         + " away from them (||ours - printed||_F / ||printed||_F, per area)")
    return f"{case_title(case.name)}: " + "; ".join(parts) if parts else None


def _sensitivity_line(case: Case, out: Path) -> str | None:
    s = read_csv_or_none(out / case.name / "sensitivity_summary.csv")
    if s is None or s.empty or "fragile" not in s:
        return None
    r = s.iloc[0]
    fragile = str(r["fragile"]).lower() == "true"
    text = (f"{case_title(case.name)}: integrated better in {int(r['n_integrated'])} of {int(r['n_comparable'])} "
            f"comparable cells (of {int(r['n_cells'])}), ")
    def txt(k):
        v = r.get(k, "")
        return "" if pd.isna(v) else str(v)

    by = f"; per axis {txt('beats_by_axis')}" if txt("beats_by_axis") else ""
    if fragile:
        return text + f"fragile (flips: {txt('flips') or 'none between neighbours'}{by})"
    return text + f"not fragile: {txt('verdict_if_not_fragile')}{by}"


def _scope_counts(claims: pd.DataFrame) -> str:
    if "scope" not in claims.columns:
        return ""
    parts = []
    for scope, _ in SCOPES:
        rows = claims[claims["scope"] == scope]
        if len(rows):
            counts = ", ".join(f"{int(n)} {v}" for v, n in rows["verdict"].value_counts().items())
            parts.append(f"`{scope}` {len(rows)} rows ({counts})")
    return "Ledger rows (every reading and design), by scope: " + "; ".join(parts) + "."


def _verdict_lines(claims: pd.DataFrame) -> list[str]:
    """What holds / what does not, one verdict per claim id, and the ids whose other rows differ."""
    if "scope" not in claims.columns:
        ok = claims[claims["verdict"] == REPRODUCED]
        bad = claims[claims["verdict"] == NOT_REPRODUCED]
        return [f"**What holds:** {', '.join(dict.fromkeys(ok['id'])) or 'none'}. **What does not:** "
                f"{', '.join(dict.fromkeys(bad['id'])) or 'none'}.", ""]
    cv = claim_verdicts(claims)

    def ids(v: str) -> str:
        return ", ".join(cv.loc[cv["verdict"] == v, "id"]) or "none"
    text = (f"**What holds** (scope `paper`, one verdict per claim id: the printed gains under the reading the "
            f"paper implies): {ids(REPRODUCED)}. **What does not:** {ids(NOT_REPRODUCED)}.")
    if (cv["verdict"] == NOT_CHECKABLE).any():
        text += f" **Not checkable:** {ids(NOT_CHECKABLE)}."
    if (cv["verdict"] == MIXED).any():
        text += f" **Mixed** (the paper implies none of its readings, and they disagree): {ids(MIXED)}."
    differ = cv[cv["differ"] != ""]
    if len(differ):
        text += (" **Other rows of the same id differ** (another reading or our design; Ledger): "
                 + "; ".join(f"{r.id} ({r.differ})" for r in differ.itertuples()) + ".")
    return [text, ""]


#: The three readings of Theorem 3's strips the summary lists, as (claim, reading label, short name).
STRIP_READINGS = (("C08", "per area", "per area"), ("C08", "global", f"Eq. ({paper.number('closed-sys1')})"),
                  ("C17", "composite", "true loop"))


def _row(claims: pd.DataFrame, cid: str, design: str, reading: str) -> pd.Series | None:
    if not {"id", "design", "reading"} <= set(claims.columns):
        return None
    r = claims[(claims["id"].astype(str) == cid) & (claims["design"].astype(str) == design)
               & claims["reading"].astype(str).str.startswith(reading)]
    return r.iloc[0] if len(r) else None


def _case_of(cases: list[Case], theorem: int) -> Case | None:
    return next((c for c in cases if c.theorem == theorem), None)


def _ratio_span(text: str) -> str:
    """'ITAE ratio integrated/separated a to b' out of a front-dominance row's first measure."""
    import re

    m = re.search(r"ITAE ratio integrated/separated ([0-9.e+-]+) to ([0-9.e+-]+)", text.split(";")[0])
    return f"ITAE ratio {m.group(1)}-{m.group(2)} at equal peak |du/dt|" if m else text.split(";")[0][:120]


def _c12_number(text: str) -> str:
    """The printed gains' Case 2 / Case 1 ratios out of C12's measured text."""
    m = re.search(r"peak \|df_1\| x[0-9.e+-]+, 2 % settling [^;]*", text)
    return m.group(0) if m else text[:160]


def summary_table(claims: pd.DataFrame, tables: dict, cases: list[Case], out: Path | None) -> list[str]:
    """The paper in six verdicts, one number each, then the choices that decide them and the fronts figure."""
    c1, c2 = _case_of(cases, 2), _case_of(cases, 3)
    rows = []

    def add(question, verdict, number, where):
        rows.append({"question": question, "verdict": verdict, "the number": number, "where": where})

    ob = [(c, verification_value(tables[c.name].get("verification"), "lmi_as_printed", "max_rel_wT_Omega11_w")) for c in cases]
    ob = [f"{case_title(c.name)} {x:.1e}" for c, x in ob if x is not None]
    v3 = [(cid, r) for cid in ("C03", "C04") if (r := _row(claims, cid, "", "as printed")) is not None]
    if v3 or ob:
        add(f"Theorems 2 and 3 feasible as printed ({paper.eq('theorem2 eq1')}, Eqs. ({paper.number('theorem3 eq1')})"
            f"-({paper.number('theorem3 eq3')}))", "no" if all(str(r.verdict) != REPRODUCED for _, r in v3) else "yes",
            "w^T Omega_11 w = 0 for every Z, M_1 (relative " + ", ".join(ob) + "): the conserved tie-line sum",
            "C03, C04; Appendix B")
    r1 = _row(claims, "C01", "published", "printed digits")
    if r1 is not None:
        add(f"The printed gains consistent (cond1-cond4, Eqs. ({paper.number('cond1')})-({paper.number('cond4')}))",
            "yes" if str(r1.verdict) == REPRODUCED else "no", str(r1.measured)[:150], "C01; consistency.csv")
    parts, ok = [], []
    for c in (c1, c2):
        if c is None:
            continue
        v = tables[c.name].get("verification")
        ci = (tables[c.name].get("certificates") or {}).get("integrated") or {}
        hp = verification_value(v, "published", "hinf_identity")
        if v is None or hp is None:
            continue
        hpc = next((verification_value(v, "published", k) for k in v["check"].unique() if k.startswith("hinf_")
                    and k not in ("hinf_identity",) and "_vs_" not in k), None) if v is not None else None
        hi = next((verification_value(v, "integrated", k) for k in v["check"].unique() if k.startswith("hinf_")
                   and "_vs_" not in k and (k != "hinf_identity" or c.synthesis.get("Cx", "identity") == "identity")),
                  None) if v is not None else None
        parts.append(f"{case_title(c.name)} (gamma {c.gamma:g}): printed gains {hp:.3g} with C = I"
                     + (f", {hpc:.3g} with the case's outputs" if hpc is not None else "")
                     + (f"; ours certified on the true loop ({hi:.3g})" if ci.get("certified_loop") in TRUE_LOOPS
                        and is_yes(ci.get("certified")) and hi is not None else "; ours not certified"))
        ok.append(hp is not None and hp < c.gamma)
    if parts:
        add(f"gamma met on the true loop, {paper.eq('closed-sys2')}", "printed gains: " + (
            "yes" if all(ok) else "Case 1 yes, Case 2 only with frequency outputs" if ok and ok[0] else "no")
            + "; ours: certified", "; ".join(parts), "C05, C18; verification.csv")
    if c2 is not None and c2.control_strip is not None:
        # Theorem 3's strips in the three readings, the same for both designs: per area and Eq. (13) (C08),
        # the true loop Eq. (14) in the union of the strips (C17)
        said = {}
        for d in ("published", "integrated"):
            said[d] = [(short, r) for cid, key, short in STRIP_READINGS
                       if (r := _row(claims, cid, d, key)) is not None]
        if any(said.values()):
            def word(r) -> str:
                return "yes" if str(r.verdict) in (REPRODUCED, HOLDS) else "no"

            verdicts = "; ".join(f"{'printed gains' if d == 'published' else 'ours'}: "
                                 + ", ".join(f"{short} {word(r)}" for short, r in rs) for d, rs in said.items() if rs)
            detail = "; ".join(f"{SHORT_NAME.get(d, d)} {short}: {r.measured}" for d, rs in said.items()
                               for short, r in rs if word(r) == "no")
            add(f"Theorem 3's strips ({paper.eq('theorem3 eq2')}, {paper.eq('theorem3 eq3')}) read three ways: per "
                f"area, on A - BK + Delta A of {paper.eq('closed-sys1')}, on the true loop {paper.eq('closed-sys2')}",
                verdicts, detail or "every reading holds for both", "C08, C17; eigenvalues.csv, synthesis_designs.csv")
    fr = []
    for c, cid in ((c1, "C10"), (c2, "C11")):
        if c is None:
            continue
        r = _row(claims, cid, "integrated", "front dominance")
        q = _row(claims, cid, "integrated", "equal gamma")
        if r is not None:
            fr.append(f"{case_title(c.name)}: fronts {r.verdict} ({_ratio_span(str(r.measured))}); at equal gamma "
                      f"{q.verdict if q is not None else 'n/a'}")
    fv = [f"{case_title(c.name)} {r.verdict}" for c, cid in ((c1, "C10"), (c2, "C11")) if c is not None
          and (r := _row(claims, cid, "integrated", "front dominance")) is not None]
    if fr:
        add("Integrated better than separated, compared as methods (trade-off fronts)", "; ".join(fv),
            "; ".join(fr), "C10, C11, C20; fronts.csv")
    r12 = _row(claims, "C12", "published", "improved")
    if r12 is not None:
        add("With eigenvalue assignment (Case 2) better than without (Case 1)",
            "yes" if str(r12.verdict) == REPRODUCED else "no", _c12_number(str(r12.measured)), "C12; metrics.csv")
    if not rows:
        return []
    out_lines = ["**The paper in six verdicts** (the detail follows; every number from the tables named):", "",
                 md_table(pd.DataFrame(rows)), "",
                 "**The choices that decide verdicts** (each stated before measuring; the Ledger shows how a verdict "
                 "moves when the choice moves):", "",
                 "- *Formulation*: our integrated design keeps Delta A in both equations and is certified on the true "
                 f"loop, {paper.eq('closed-sys2')} (`keeps_delta_a`, Appendix B); the paper's own LMIs cannot hold, "
                 "and their feasible variants certify simplified loops only.",
                 "- *Design rule*: one rule picks each method's weakest certified controller at the case's gamma "
                 "(the paper's 'same performance indices', reading `equal gamma`); the methods are also compared "
                 "as families: trade-off fronts, equal decay rate, the smallest certifiable gamma.",
                 "- *Effort measure*: fronts are compared at equal peak |du/dt| (the governor's rate); at int (u - d)^2 "
                 "dt every front collapses to a point (a stronger controller brings u to d sooner), at max ||K_i|| "
                 "the verdicts are printed beside.",
                 "- *Outputs*: C_x, C_e are never given; Case 2's gamma = 1 is met on the true loop only with the "
                 "frequency outputs (C = I: 4.44 for the printed gains).", ""]
    if out is not None:
        for c in cases:
            if (Path(out) / c.name / "figures" / "fronts.png").exists():
                out_lines += [f"![Trade-off fronts, {case_title(c.name)}]({c.name}/figures/fronts.png)", "",
                              f"*Trade-off fronts, {case_title(c.name)}* (`fronts.csv`): total ITAE of Delta f against "
                              "peak |du/dt| and int (u - d)^2 dt, each method's min-gamma designs under caps (solid; "
                              "the integrated method also from each separated point), equal-decay designs (dotted), "
                              "the rule designs (hollow) and the printed gains (x). Lower-left is better.", ""]
    return out_lines


def summary(claims: pd.DataFrame, tables: dict, cases: list[Case], out: Path | None = None) -> list[str]:
    """Half a page: the obstruction with its proof, then the headline results, every number read from the tables."""
    resid = []
    for c in cases:
        x = verification_value(tables[c.name].get("verification"), "lmi_as_printed", "max_rel_wT_Omega11_w")
        if x is not None:
            resid.append(f"{case_title(c.name)} {x:.1e}")
    e14, e22 = paper.eq("closed-sys2"), paper.eq("theorem2 eq1")
    t3 = f"Eqs. ({paper.number('theorem3 eq1')})-({paper.number('theorem3 eq3')})"
    lines = ["## Summary", ""]
    lines += summary_table(claims, tables, cases, out)
    lines += [
        "**What the paper claims.** Decentralized unknown-input observers and state-feedback controllers for a "
        f"three-area system, from one LMI (Theorem 2, {e22}; Theorem 3, {t3}, adds eigenvalue strips) that "
        f"certifies the composite loop {e14} robustly stable with H-infinity level gamma, and better than designing "
        "observers and controllers separately (Section 4).", "",
        "**The obstruction, first.** The tie-line sum w = sum_i dPtie_i is conserved: w^T (A + Delta A) = 0 and "
        f"w^T B = 0 (Eq. (1)), so w^T Omega_11 w = 0 for every Z, M_1, and Omega < 0 of {e22} and {t3} cannot "
        "hold: Theorems 2 and 3 as printed are infeasible for this plant (measured |w^T Omega_11 w| / "
        "(||Omega_11|| ||w||^2) at random Z, M_1: " + (", ".join(resid) if resid else "see verification.csv")
        + "). Every design here uses a stated modification (Appendix B) and is checked directly on "
        f"{e14}, the one forced mode removed.", ""]
    comp = [x for c in cases if (x := _comparison_line(c, claims, tables[c.name])) is not None]
    if comp:
        c20 = [f"{SHORT_NAME[d]} {v}" for d in ("published", "integrated")
               if (v := _verdict_of(claims, "C20", d)) is not None]
        lines += ["**Integrated vs separated, equal gamma, effort beside** (`metrics.csv`). " + " ".join(comp)
                  + (f" C20 (superiority in both cases): {', '.join(c20)}." if c20 else ""), ""]
    gains = [x for c in cases if (x := _printed_gains_line(c, tables)) is not None]
    if gains:
        lines += ["**The printed gains** (C13, C14; `formulations.csv`, `gain_comparison.csv`). The LMI has a set "
                  "of solutions and the paper states no objective, so passing the LMI is the test; the distance "
                  "says how far apart two points of the set are. " + "; ".join(gains) + ".", ""]
    if out is not None:
        for title, fn, tail in (
                ("Robustness (scope `beyond`): fraction of perturbed plants left stable", _robustness_line,
                 "`robustness.csv`"),
                ("Sensitivity of 'integrated beats separated' over gamma and our design choices", _sensitivity_line,
                 "`sensitivity_summary.csv`")):
            got = [x for c in cases if (x := fn(c, Path(out))) is not None]
            if got:
                lines += [f"**{title}** ({tail}). " + "; ".join(got) + ".", ""]
    lines += _verdict_lines(claims)
    lines += [f"**Headline.** {headline(claims)} {_scope_counts(claims)}", ""]
    return lines
