"""The Body's sections, one per paper section: 3.1 (consistency of the printed gains), 3.2 (H-infinity
norms, the certificates' loops, the formulation grid), 3.3 (eigenvalues against the strips), and a
case section (4.1, 4.2: figures, gains, responses, study summaries, findings) per case."""
from __future__ import annotations

from pathlib import Path

import pandas as pd

from ..infra.loops import LOOP_CLASSES
from ..paper import numbering as paper
from ..paper.cases import Case
from ..ledger.tables import is_yes
from .captions import figure_block
from .ledger_view import claims_in
from .markdown import case_title, copy_of, md_table, read_csv_or_none, read_fragment
from .tables import (REFERENCED_ONLY, STUDY_SUMMARIES, against_published, certified_grid, consistency_summary,
                     effort_summary, eig_compact, gain_norms, gains_side_by_side, generic_summary, verification_rows,
                     verification_value)

#: Tables known by name; any other CSV in a case folder is rendered generically in its case section.
KNOWN_TABLES = {"gains.csv", "synthesis_gains.csv", "synthesis_designs.csv", "gain_comparison.csv", "consistency.csv", "eigenvalues.csv",
                "verification.csv", "formulations.csv", "metrics.csv"}


def section_3_1(claims, tables, cases) -> list[str]:
    lines = [claims_in(claims, "3.1"), "",
             f"cond1-cond4 (Eqs. ({paper.number('cond1')})-({paper.number('cond4')})) for the printed gains, "
             "entrywise within the rounding of the printed digits:", ""]
    frames = [tables[c.name]["consistency"].assign(case=c.name) for c in cases
              if tables[c.name].get("consistency") is not None]
    if frames:
        df = pd.concat(frames, ignore_index=True)
        lines += [md_table(consistency_summary(df)), "", "Every area and condition: `consistency.csv`.", ""]
    return lines


def section_3_2(claims, tables, cases) -> list[str]:
    lines = [claims_in(claims, "3.2"), "",
             f"H-infinity norm of {paper.eq('closed-sys2')} per design (conserved mode removed exactly; it is "
             "uncontrollable from d), against the case's gamma (`verification.csv`):", ""]
    frames = []
    for c in cases:
        v = verification_rows(tables[c.name].get("verification"), ["hinf_identity", "hinf_frequency_frequency",
                                                                "gamma_sep", "gamma_used"])
        if v is not None:
            frames.append(v.assign(case=c.name))
    if frames:
        df = pd.concat(frames, ignore_index=True)
        lines += [md_table(df[["case", *[x for x in df.columns if x != "case"]]]), ""]
    lines += certificate_loops(tables, cases)
    lines += ["Which variants of the paper's own LMIs (Theorems 2/3 and their simplified variants) hold on their own "
              "loops at the case's gamma, with the feasp-like margin t* (t* < 0 needed; none of them is a certificate "
              "of the true loop, Eq. (14): `as_printed` would be but cannot hold, the others drop Delta A from the "
              "state equation or altogether; the full sweep is in Appendix C, the variants in Appendix B):", ""]
    for c in cases:
        f = tables[c.name].get("formulations")
        if f is None:
            continue
        if {"variant", "Cx", "Ce"} <= set(f.columns):
            case_file = ""
            if "in_case_file" in f:
                sel = f[f["in_case_file"].astype(str).str.lower() == "true"]
                if len(sel):
                    r = sel.iloc[0]
                    case_file = f" The case file uses `{r['variant']}` with C_x {r['Cx']}, C_e {r['Ce']}."
            lines += [f"{case_title(c.name)}.{case_file}", "", md_table(certified_grid(f)), ""]
            if "certified" in f and "t_star" in f:
                odd = f[(f["t_star"] < 0) & ~f["certified"].astype(str).str.lower().isin(["1", "true", "1.0"])]
                if len(odd):
                    lines += [f"{len(odd)} cell(s) with t* < 0 are not certified: the LMIs recomputed at the "
                              "solution, or the conditioning bound, failed (`reason` in `formulations.csv`).", ""]
        else:
            lines += [f"{case_title(c.name)}:", "", md_table(generic_summary(f)), ""]
    return lines


def certificate_loops(tables: dict, cases: list[Case]) -> list[str]:
    """Per design: the loop its own certificate speaks about, and the true loop's own numbers beside it."""
    rows = []
    for c in cases:
        t = tables[c.name]
        v = t.get("verification")
        certs = t.get("certificates") or {}
        if v is None:
            continue
        for d in dict.fromkeys(v["design"]):
            if d == "lmi_as_printed":
                continue
            cert = certs.get(d) or {}
            tl = verification_value(v, d, "true_loop_certified_gamma")
            h = verification_value(v, d, "hinf_identity")
            hc = None
            for chk in v.loc[v["design"] == d, "check"]:
                if chk.startswith("hinf_") and chk != "hinf_identity" and "_vs_" not in chk:
                    hc = (chk, verification_value(v, d, chk))
            e = t.get("eigenvalues")
            obs = (e[(e["design"].astype(str) == d) & (e["system"] == "observer")
                     & e["scope"].astype(str).str.startswith("area")]["real"] if e is not None else pd.Series([], dtype=float))
            rows.append({"case": c.name, "design": d,
                         "its certificate's loop": cert.get("certified_loop", "none (printed gains)"),
                         "holds": ("" if not cert else "yes" if is_yes(cert.get("certified")) else "no"),
                         "gamma (design)": (cert.get("parameters") or {}).get("gamma", float("nan")),
                         "true loop: gamma the certificate proves, gains fixed": tl if tl is not None else float("nan"),
                         "true loop: H-inf, C = I": h if h is not None else float("nan"),
                         "true loop: H-inf, case's C": hc[1] if hc else h if h is not None else float("nan"),
                         "slowest observer pole, max Re Phi_i (1/s)": float(obs.max()) if len(obs) else float("nan")})
    if not rows:
        return []
    return ["Which loop each design's certificate speaks about, and the true loop's own numbers beside it "
            "(`verification.csv`: the smallest gamma the true-loop certificate proves with the design's gains "
            "fixed, and the H-infinity norm of Eq. (14); only the integrated design's own certificate is of the "
            "true loop), and the slowest observer pole of every design (`eigenvalues.csv`: a slow observer "
            "tail dominates ITAE, whatever the controller does):", "", md_table(pd.DataFrame(rows)), ""]


def section_3_3(claims, tables, cases) -> list[str]:
    lines = [claims_in(claims, "3.3"), "",
             "Eigenvalues per design against the strips (Case 2) or stability (Case 1): per area, as the paper "
             f"draws them, and globally, on the interconnected loop of {paper.eq('closed-sys2')}:", ""]
    for c in cases:
        e = tables[c.name].get("eigenvalues")
        if e is not None:
            strips = (f" Control strip {c.control_strip.a:g} < Re < {c.control_strip.b:g}, observer strip "
                      f"{c.observer_strip.a:g} < Re < {c.observer_strip.b:g}." if c.control_strip else
                      " No strip.")
            lines += [f"{case_title(c.name)}.{strips}", "", md_table(eig_compact(e)), ""]
    lines += ["Per area and scope, with the leftmost eigenvalues: `eigenvalues.csv` (every eigenvalue).", ""]
    return lines + region_readings(tables, cases) + loop_counts(tables, cases)


#: The design tables whose rows carry ``certified_loop`` (which loop each design's certificate is of).
DESIGN_TABLES = ("synthesis_designs", "fronts_designs", "sensitivity_designs")


def region_readings(tables: dict, cases: list[Case]) -> list[str]:
    """Theorem 3's strips read three ways for every design of the synthesis (``synthesis_designs.csv``):
    the smallest margin of each reading, 1/s, positive inside (pipeline/verify/regions.py)."""
    rows = []
    for c in cases:
        sd = tables[c.name].get("synthesis_designs")
        if sd is None or c.control_strip is None:
            continue
        for r in sd.itertuples():
            rows.append({"case": c.name, "design": r.design, "certified_loop": r.certified_loop,
                         "per area (A_i - B_i K_i, Phi_i)": r.region_per_area,
                         "control system (A - BK + Delta A, Phi)": r.region_eq13,
                         "true loop (union strip)": r.region_true_loop})
    if not rows:
        return []
    return ["Theorem 3's strips read three ways (`synthesis_designs.csv`; pipeline/verify/regions.py): per area, on "
            f"the control-system matrix of {paper.eq('closed-sys1')}, and on the loop that runs, "
            f"{paper.eq('closed-sys2')} with Delta A in both equations, whose eigenvalues no longer split into "
            "controller and observer sets (the reading adopted: every non-conserved eigenvalue in the union of the "
            "two strips). Each cell is the smallest distance of an eigenvalue to its region's nearer edge, in 1/s, "
            "positive inside. Our integrated design is synthesised with all three as constraints and gated on them "
            "with a margin; the printed gains and the separated baseline are measured alike.", "",
            md_table(pd.DataFrame(rows), "{:.4g}"), ""]


def loop_counts(tables: dict, cases: list[Case]) -> list[str]:
    """Designs per ``certified_loop`` value in every design table, and the designs the region gate refused
    (with their eigenvalue)."""
    rows, refused = [], []
    for c in cases:
        for name in DESIGN_TABLES:
            f = tables[c.name].get(name)
            if f is None or "certified_loop" not in f:
                continue
            n = f["certified_loop"].astype(str).value_counts()
            rows.append({"case": c.name, "table": f"{name}.csv", **{k: int(n.get(k, 0)) for k in LOOP_CLASSES}})
            if "reason" in f:
                why = f["reason"].fillna("").astype(str)
                for r, w in zip(f.itertuples(), why):
                    if w.startswith("region gate"):
                        label = getattr(r, "design", "") if name != "sensitivity_designs" else f"cell {r.cell}"
                        refused.append(f"- {c.name}, `{name}.csv`, {label}: {w}")
    if not rows:
        return []
    return (["Designs per `certified_loop` (which loop each design's certificate is of; only `true_loop` and "
             "`true_loop_strips` are called certified; the printed gains are `none`: audited, not certified):", "",
             md_table(pd.DataFrame(rows)), "",
             f"Designs the region gate refused: {len(refused)}" + (":" if refused else "."), ""]
            + refused + ([""] if refused else []))


def case_section(case: Case, claims: pd.DataFrame, t: dict, out: Path, section: str | None) -> list[str]:
    d = out / case.name
    lines = [f"Theorem {case.theorem}, gamma = {case.gamma:g}, eps1 = {case.eps1:g}, eps2 = {case.eps2:g}"
             + (f", control strip ({case.control_strip.a:g}, {case.control_strip.b:g}), observer strip "
                f"({case.observer_strip.a:g}, {case.observer_strip.b:g})" if case.control_strip else "") + ".", ""]
    if section:
        lines += [claims_in(claims, section), ""]
    lines += figure_block(case, out, t)
    if t.get("gains") is not None:
        lines += ["### Gains", "", "Controller gains K_i, printed and ours (`gains.csv`):", "",
                  md_table(gains_side_by_side(t["gains"])), "",
                  "Size of the gains, norm-wise (a large K buys speed with control effort):", "",
                  md_table(gain_norms(t["gains"]), "{:.4g}"), ""]
    if t.get("gain_comparison") is not None:
        lines += ["Entry by entry, every design against the printed gains: `gain_comparison.csv` (an entrywise "
                  "percentage on a tiny printed entry says little; the normwise distances are in the synthesis "
                  "findings below).", ""]
    m = t.get("metrics")
    if m is not None and "signal" in m:
        lines += ["### Responses", "", "Ratios of df metrics (design / printed gains), over areas and load steps; "
                  "1 means the same response (every step in `metrics.csv`):", "",
                  md_table(against_published(m), "{:.3g}"), ""]
        eff = effort_summary(m)
        if eff is not None:
            lines += ["Control effort per design (`metrics.csv`):", "", md_table(eff, "{:.3g}"), ""]
    for name, (title, fn) in STUDY_SUMMARIES.items():
        df = read_csv_or_none(d / name)
        if df is not None and not df.empty:
            if name == "fronts.csv":
                # fronts.csv's own values, one row per design: a copy, compared as the CSV itself
                body = fn(df, read_csv_or_none(d / "fronts_designs.csv"))
                lines += [f"### {title} (`{name}`)", ""] + copy_of(f"{case.name}/{name}", [md_table(body, "{:.3g}")])
                continue
            lines += [f"### {title} (`{name}`)", "", md_table(fn(df), "{:.3g}"), ""]
    refs = [f"`{n}` ({what})" for n, what in REFERENCED_ONLY.items() if (d / n).exists()]
    for p in sorted(d.glob("*.csv")):
        if p.name not in KNOWN_TABLES and p.name not in STUDY_SUMMARIES and p.name not in REFERENCED_ONLY:
            df = read_csv_or_none(p)
            if df is not None:
                lines += [f"### `{p.name}`", "", md_table(generic_summary(df)), ""]
    if refs:
        lines += ["Also in the case folder: " + "; ".join(refs) + ".", ""]
    frag = []
    for name in ("findings.md", "synthesis_findings.md"):
        frag += read_fragment(d / name, demote=2) + [""]
    lines += frag
    return lines
