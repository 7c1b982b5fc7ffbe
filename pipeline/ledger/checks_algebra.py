"""The checks of Section 3.1's printed algebra and of the LMIs as printed: C01 and C02 (consistency.csv),
C03 and C04 (formulations.csv, verification.csv), C22 (the integrated designs' certificates)."""
from __future__ import annotations

from .protocol import NOT_CHECKABLE, verdict
from .tables import SEPARATED, missing, table, truthy
from ..infra.loops import TRUE_LOOPS


# --------------------------------------------------------------------------- Section 3.1: printed algebra

def consistency(t, case, rd, d):
    parts, oks = [], []
    for c in t:
        df = t[c].get("consistency")
        if df is None or df.empty:
            parts.append(f"{c}: consistency.csv missing")
            continue
        worst = df.loc[df["max_residual"].idxmax()]
        oks.append(bool(df["passed"].all()))
        parts.append(f"{c}: {int(df['passed'].sum())}/{len(df)} pass, largest residual {worst['max_residual']:.2e} "
                     f"({worst['condition']}, area {worst['area']}, printed precision {worst['printed_precision']:.0e})")
    if not oks:
        return "; ".join(parts) or "no case", NOT_CHECKABLE
    return "; ".join(parts), verdict(all(oks))


def decoupling(t, case, rd, d):
    parts, ok, seen = [], True, 0
    for c in t:
        df = t[c].get("consistency")
        if df is None:
            parts.append(f"{c}: consistency.csv missing")
            continue
        r = df[df["condition"] == "cond4"]["max_residual"].max()
        seen += 1
        ok &= bool(r == 0.0)
        parts.append(f"{c}: max |Psi_i F_i| = {r:.1e}")
    if not seen:
        return "; ".join(parts) or "no case", NOT_CHECKABLE
    return "; ".join(parts), verdict(ok)


def feasible_as_printed(t, case, rd, d):
    fm = table(t, case, "formulations")
    if fm is None:
        return missing("formulations.csv", case)
    rows = fm[fm["variant"] == "as_printed"]
    if rows.empty:
        return f"{case}: no as_printed row in formulations.csv", NOT_CHECKABLE
    best = rows.loc[rows["t_star"].idxmin()]
    feas = bool(truthy(rows["certified"]).any())
    v = table(t, case, "verification")
    ob = v[v["design"] == "lmi_as_printed"].set_index("check")["value"] if v is not None else {}
    why = (f"; at random Z_i > 0, M_1i: max |w^T Omega_11 w| / (||Omega_11|| |w|^2) = "
           f"{ob['max_rel_wT_Omega11_w']:.1e} (w = sum of dPtie_i)" if "max_rel_wT_Omega11_w" in ob else "")
    if "min_wT_strip_right_w" in ob:
        why += f", min w^T (Omega_11 - 2 b_1 Z) w = {ob['min_wT_strip_right_w']:.3g} > 0"
    return (f"{case}: as printed, smallest feasp-like margin t* = {best['t_star']:.3e} over {len(rows)} C_x/C_e "
            f"choices (t* < 0 needed; certified: {feas})" + why), verdict(feas)


KEEPS_INTERACTIONS = "any variant but decoupled and as_printed"


def kept_interactions(t, case, rd, d):
    """C22: an integrated design certified on the true loop (Delta A in both equations of Eq. (14)) at the
    case's gamma, with C_x = C_e = I (reading "kept, C = I") or the case file's outputs; the paper-LMI
    variants of formulations.csv are quoted beside it, never judged: none of them keeps Delta A x in the
    state equation (issue 18)."""
    certs = (t.get(case) or {}).get("certificates") or {}
    case_gamma = None
    kept = []
    for n, c in certs.items():
        f, p = c.get("formulation"), c.get("parameters")
        if n.startswith(SEPARATED) or not isinstance(f, dict) or not isinstance(p, dict):
            continue
        if isinstance(p.get("case_gamma"), (int, float)):
            case_gamma = float(p["case_gamma"])
        if c.get("certified_loop") not in TRUE_LOOPS:
            continue
        kept.append((n, c, f, p))
    if rd.label.endswith("C = I"):
        sel = [k for k in kept if k[2].get("Cx") == "identity" and k[2].get("Ce") == "identity"]
        what = "C_x = C_e = I"
    else:
        sel, what = kept, "the case file's outputs"
    msg_fm = ""
    fm = table(t, case, "formulations")
    if fm is not None and {"variant", "certified"} <= set(fm.columns):
        rows = fm[~fm["variant"].isin(["as_printed"])]
        ok = truthy(rows["certified"])
        msg_fm = (f"; formulations.csv (paper-LMI variants, none keeps Delta A x in the state equation): "
                  f"{int(ok.sum())}/{len(rows)} certified for their own simplified loops")
    if not sel:
        return (f"{case}: no integrated design certified for the true loop with {what} was made"
                + msg_fm), NOT_CHECKABLE
    at = [(n, c, p) for n, c, _, p in sel if case_gamma is None or
          (isinstance(p.get("gamma"), (int, float)) and p["gamma"] <= case_gamma * (1 + 1e-12))]
    good = [(n, p) for n, c, p in at if c.get("certified")]
    msg = (f"{case}: " + "; ".join(f"{n}: certified_loop {c.get('certified_loop')}, certified {bool(c.get('certified'))} at gamma = "
                                   f"{p.get('gamma'):g} (C_x = {f.get('Cx')}, C_e = {f.get('Ce')})"
                                   for n, c, f, p in sel) + msg_fm)
    return msg, verdict(bool(good))

