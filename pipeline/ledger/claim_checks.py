"""The checks behind the claims ledger: pure functions of artifact tables.

Every check has the signature ``(tables, case, reading, design) -> (measured,
verdict)``: ``tables`` as :func:`pipeline.claims.load_tables` returns them,
``case`` the case folder name (None for a claim about no single case),
``reading`` the :class:`~pipeline.protocol.Reading` (its label picks the
variant of the check), ``design`` the design of the row. A check never
raises on a missing table, design or degenerate number (a zero load step, a
zero peak, an unsettled response): it says what is missing and returns
``not checkable``.
"""
from __future__ import annotations

import math

import numpy as np
import pandas as pd

from ..simulation.metrics import wide
from .protocol import NOT_CHECKABLE, NOT_REPRODUCED, REPRODUCED, Reading, verdict

PUBLISHED, SEPARATED, MATCHED, INTEGRATED = "published", "separated", "separated_matched", "integrated"
CONSERVED = "conserved_tie_sum"
#: "almost on the real axis": damping ratio zeta = -Re/|lambda| >= 1/sqrt(2), the usual 45-degree line
#: (|Im| <= |Re|). The paper gives no number; the threshold is ours, stated in the ledger.
ZETA_ALMOST_REAL = 2 ** -0.5
#: Efforts that differ by more than this factor call for the matched-effort comparison (Issue 8 item 5).
EFFORT_RATIO = 2.0
GAIN_TOLERANCE = 0.10
ROBUST_FRACTION = 0.99


# --------------------------------------------------------------------------- tables and designs

def table(t: dict, case: str | None, name: str):
    if case is None or case not in t:
        return None
    return t[case].get(name)


def theorems(t: dict) -> dict[str, int]:
    """{case: 2 or 3}: from a certificate's ``theorem`` field, else strips in eigenvalues.csv (Theorem 3)."""
    out = {}
    for c, tabs in t.items():
        th = None
        for cert in (tabs.get("certificates") or {}).values():
            v = cert.get("theorem") if isinstance(cert, dict) else None
            if v in (2, 3):
                th = v
                break
        if th is None:
            e = tabs.get("eigenvalues")
            if e is not None and "strip_low" in e:
                th = 3 if pd.to_numeric(e["strip_low"], errors="coerce").notna().any() else 2
        if th is not None:
            out[c] = th
    return out


def designs_of(t: dict, case: str | None) -> list[str]:
    for name in ("gains", "verification", "eigenvalues"):
        df = table(t, case, name)
        if df is not None and "design" in df:
            return [d for d in dict.fromkeys(df["design"].astype(str)) if not d.startswith("lmi_")]
    return []


def all_designs(t, case, rd) -> list[str]:
    return designs_of(t, case)


def integrated_strategy(t, case, rd) -> list[str]:
    """The printed gains and our integrated designs: every design but the separated baselines. For the
    readings that compare the methods on their fronts, the integrated method (and the printed gains, which
    front dominance places against the separated front)."""
    have = designs_of(t, case)
    if rd.label == "front dominance":
        return [d for d in (PUBLISHED, INTEGRATED) if d in have]
    if rd.label in ("equal decay", "equal effort on the fronts", "smallest gamma"):
        return [d for d in (INTEGRATED,) if d in have]
    return [d for d in have if not d.startswith(SEPARATED)]


def baselines(t, case, rd) -> list[str]:
    return [d for d in designs_of(t, case) if d.startswith(SEPARATED)]


def only(name: str):
    return lambda t, case, rd: [name]


def in_both_cases(t, case, rd) -> list[str]:
    c1, c2 = paper_case(t, 2), paper_case(t, 3)
    if c1 is None or c2 is None:
        return [""]
    return [d for d in designs_of(t, c1) if d in designs_of(t, c2)]


def paper_case(t: dict, theorem: int) -> str | None:
    names = [c for c, th in theorems(t).items() if th == theorem]
    return names[0] if names else None


def not_checkable(reason: str):
    return lambda t, case, rd, d: (reason, NOT_CHECKABLE)


def _missing(what: str, case) -> tuple[str, str]:
    return f"{case}: {what} missing", NOT_CHECKABLE


def _ratio(a: float, b: float) -> float:
    """a / b with the degenerate cases named: equal -> 1, b = 0 -> inf, inf / inf -> nan."""
    if a == b:
        return 1.0
    if b == 0:
        return math.inf
    return a / b


def is_yes(v) -> bool:
    """A table cell read as a yes: True, "true"/"yes", a non-zero number; NaN and text otherwise are no."""
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, float, np.integer, np.floating)):
        return bool(v == v and v != 0)                    # NaN (an empty cell) is no
    text = str(v).strip().lower()
    if text in ("true", "yes"):
        return True
    try:
        x = float(text)
    except ValueError:
        return False
    return x == x and x != 0


def truthy(s: pd.Series) -> pd.Series:
    """Each cell read as yes/no, whatever the table's encoding: bool, 0/1 ints, 1.0/0.0 floats (tidy
    tables pivoted wide carry flags as floats), "True"/"False" or "1"/"0" strings; empty is no."""
    return s.map(is_yes).astype(bool)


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
        return _missing("formulations.csv", case)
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
        if c.get("certified_loop") != "true_loop":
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
    msg = (f"{case}: " + "; ".join(f"{n}: certified_loop true_loop, certified {bool(c.get('certified'))} at gamma = "
                                   f"{p.get('gamma'):g} (C_x = {f.get('Cx')}, C_e = {f.get('Ce')})"
                                   for n, c, f, p in sel) + msg_fm)
    return msg, verdict(bool(good))


# --------------------------------------------------------------------------- H-infinity (C05)

HINF_ROW = {"C = I": "hinf_identity", "frequency outputs": "hinf_frequency_frequency"}


def hinf(t, case, rd, d):
    check = HINF_ROW[rd.label]
    for name, col in (("verification", "check"), ("readings", "quantity")):
        v = table(t, case, name)
        if v is None or col not in v:
            continue
        r = v[(v["design"].astype(str) == d) & (v[col] == check)]
        if r.empty:
            continue
        value, limit = float(r["value"].iloc[0]), float(r["limit"].iloc[0])
        if not math.isfinite(value):
            return f"{case}, {d}: Eq. (14) unstable without the conserved mode ({name}.csv {check})", NOT_REPRODUCED
        return f"{case}, {d}: ||G_zcd||_inf = {value:.4g} vs gamma = {limit:g} ({name}.csv {check})", \
            verdict(value < limit)
    return f"{case}, {d}: no {check} row in verification.csv or readings.csv", NOT_CHECKABLE


# --------------------------------------------------------------------------- eigenvalues (C07, C08, C17, C18, C19)

def _eig(t, case, d) -> pd.DataFrame | None:
    e = table(t, case, "eigenvalues")
    if e is None:
        return None
    e = e[e["design"].astype(str) == d]
    return None if e.empty else e


def _free(e: pd.DataFrame) -> pd.DataFrame:
    """Without the conserved tie-line mode."""
    return e[e["mode"].astype(str) != CONSERVED]


def _inside(e: pd.DataFrame) -> pd.Series:
    return e["inside"].astype(str).eq("True")


def _has_strip(e: pd.DataFrame) -> bool:
    return bool(pd.to_numeric(e["strip_low"], errors="coerce").notna().any())


def _select(e: pd.DataFrame, label: str) -> pd.DataFrame:
    """The eigenvalues a reading is about (conserved mode excluded where the reading says so)."""
    if label.startswith("per area"):
        return e[e["scope"].astype(str).str.startswith("area")]
    if label.startswith("interconnected"):
        g = e[((e["scope"] == "global") & (e["system"] == "controller")) | (e["scope"] == "composite")]
        return _free(g)
    if label.startswith("global"):
        return pd.concat([_free(e[(e["scope"] == "global") & (e["system"] == "controller")]),
                          e[(e["scope"] == "global") & (e["system"] == "observer")]])
    if label.startswith("composite"):
        return _free(e[e["scope"] == "composite"])
    raise ValueError(f"no eigenvalue selection for reading {label!r}")


def _zeta_min(e: pd.DataFrame) -> tuple[float, float]:
    """(smallest damping ratio, largest |Im| rad/s); an eigenvalue at 0 has no damping ratio and is skipped."""
    lam = np.abs(e["real"] + 1j * e["imag"])
    z = (-e["real"] / lam)[lam > 0]
    return float(z.min()) if len(z) else math.nan, float(e["imag"].abs().max())


def almost_real(t, case, rd, d):
    e, b = _eig(t, case, d), _eig(t, case, SEPARATED)
    if e is None:
        return f"{case}: no eigenvalues of {d}", NOT_CHECKABLE
    zd, imd = _zeta_min(_select(e, rd.label))
    msg = f"{case}, {d}: smallest damping ratio {zd:.3f}, max |Im| {imd:.3g} rad/s"
    if b is None:
        return msg + "; no separated baseline to compare with", NOT_CHECKABLE
    zb, imb = _zeta_min(_select(b, rd.label))
    msg += f"; separated: {zb:.3f}, max |Im| {imb:.3g} rad/s"
    if math.isnan(zd) or math.isnan(zb):
        return msg + " (no damping ratio defined)", NOT_CHECKABLE
    return msg, verdict(zd >= ZETA_ALMOST_REAL and zd >= zb)


def strips(t, case, rd, d):
    e = _eig(t, case, d)
    if e is None:
        return f"{case}: no eigenvalues of {d}", NOT_CHECKABLE
    if not _has_strip(e):
        return f"{case}: eigenvalues.csv carries no strips", NOT_CHECKABLE
    s = _select(e, rd.label)
    out = s[~_inside(s)]
    n_cons = int((e[(e["scope"] == "global") & (e["system"] == "controller")]["mode"].astype(str) == CONSERVED).sum())
    msg = f"{case}, {d}: {len(s) - len(out)}/{len(s)} inside"
    if len(out):
        msg += "; outside: " + ", ".join(f"{r.system} Re = {r.real:.3f}" for r in out.itertuples())
    if rd.label.startswith("global"):
        msg += f" ({n_cons} conserved mode(s) at 0 excluded)"
    return msg, verdict(len(out) == 0 and len(s) > 0)


def composite_strip(t, case, rd, d):
    return strips(t, case, rd, d)


def robustly_stable(t, case, rd, d):
    if rd.label.startswith("global"):
        e = _eig(t, case, d)
        if e is None:
            return f"{case}: no eigenvalues of {d}", NOT_CHECKABLE
        s = _free(e[e["scope"] == "composite"])
        if s.empty:
            return f"{case}, {d}: no composite eigenvalues", NOT_CHECKABLE
        n_cons = int((e[e["scope"] == "composite"]["mode"].astype(str) == CONSERVED).sum())
        re = float(s["real"].max())
        return (f"{case}, {d}: largest Re of Eq. (14) without the conserved mode = {re:.4g} "
                f"({n_cons} conserved mode(s) excluded)"), verdict(re < 0)
    r = table(t, case, "readings")
    if r is None or "quantity" not in r:
        return f"{case}: readings.csv missing", NOT_CHECKABLE
    r = r[r["design"].astype(str) == d].set_index("quantity")
    if "stable_interactions_0_to_1" not in r.index:
        return f"{case}, {d}: no interaction-scaling rows in readings.csv", NOT_CHECKABLE
    v = r["value"]
    ok = bool(v["stable_interactions_0_to_1"] == 1)
    worst = float(v.get("max_re_interactions_0_to_1", math.nan))
    margin = float(v.get("interaction_margin", math.nan))
    note = str(r["note"].get("interaction_margin", "")) if "note" in r else ""
    return (f"{case}, {d}: stable at every sampled s in (0, 1]: {ok} (largest Re over the grid {worst:.4g} 1/s); "
            f"interaction margin s = {margin:.4g}" + (f" ({note})" if note else "")), verdict(ok)


def not_better_placed(t, case, rd, d):
    e, b = _eig(t, case, d), _eig(t, case, SEPARATED)
    if e is None:
        return f"{case}: no eigenvalues of {d}", NOT_CHECKABLE
    if b is None:
        return f"{case}: no separated baseline", NOT_CHECKABLE
    label = "per area" if rd.label.startswith("per area") else "global"
    rd_, rb = float(_select(e, label)["real"].max()), float(_select(b, label)["real"].max())
    return (f"{case}: slowest eigenvalue Re {rd_:.4g} ({d}) vs {rb:.4g} (separated)"), verdict(rd_ >= rb)


# --------------------------------------------------------------------------- performance with effort (C10, C11, C20)

C10_CHECK = ("metrics.csv, per area and load step, df and dPtie: 2 % settling time with the band shared by every "
             "design (2 % of the printed gains' peak), peak |y|, zero crossings; passes when the design settles "
             "no later, peaks no higher and crosses zero no more often than the baseline in every cell; effort "
             f"(largest peak |u|, largest peak |du/dt|, total int u^2 dt) beside; the matched-effort row is needed "
             f"where peak |u| or peak |du/dt| differ by more than {EFFORT_RATIO:g}x")
C11_CHECK = ("metrics.csv: total ITAE (over areas and steps) and largest peak of df, dPtie and ACE; passes when "
             "the design's ITAE is smaller and its largest peak no larger than the baseline's for every signal; "
             "effort (largest peak |u|, largest peak |du/dt|, total int u^2 dt) beside; the matched-effort row is "
             f"needed where peak |u| or peak |du/dt| differ by more than {EFFORT_RATIO:g}x")
C20_CHECK = ("the same design in both paper cases: C10's check in the Theorem 2 case and C11's in the Theorem 3 case "
             "under this reading; passes when both pass")


#: wide(metrics) per long table object: one ledger reads the same metrics.csv ~30 times (measured:
#: 140 pivots of 6 ms in five ledgers of the claims tests). Keyed by identity, checked on use.
_WIDE: dict[int, tuple[pd.DataFrame, pd.DataFrame]] = {}


def _metrics(t, case) -> pd.DataFrame | None:
    """The case's metrics table, one column per metric (readers select from it, never modify it)."""
    m = table(t, case, "metrics")
    if m is None or m.empty:
        return None
    if "metric" not in m.columns:
        return m
    hit = _WIDE.get(id(m))
    if hit is None or hit[0] is not m:
        if len(_WIDE) >= 8:
            _WIDE.pop(next(iter(_WIDE)))
        hit = _WIDE[id(m)] = (m, wide(m))
    return hit[1]


def effort(m: pd.DataFrame, d: str) -> dict[str, float] | None:
    """Largest peak |u|, largest peak |du/dt| (over areas and steps) and total int u^2 dt of one design."""
    u = m[(m["design"] == d) & (m["signal"] == "u")] if "signal" in m else m.iloc[0:0]
    if u.empty or not {"peak", "peak_rate", "integral_u2"} <= set(u.columns):
        return None
    return {"peak": float(u["peak"].max()), "peak_rate": float(u["peak_rate"].max()),
            "integral_u2": float(u["integral_u2"].sum())}


def _effort_text(ea, eb, d, base) -> tuple[str, float]:
    if ea is None or eb is None:
        return "effort: no u metrics", math.nan
    r = max(max(_ratio(ea[k], eb[k]), _ratio(eb[k], ea[k])) for k in ("peak", "peak_rate"))
    return (f"effort {d} vs {base}: peak |u| {ea['peak']:.3g} vs {eb['peak']:.3g} pu, peak |du/dt| "
            f"{ea['peak_rate']:.3g} vs {eb['peak_rate']:.3g} pu/s, int u^2 {ea['integral_u2']:.3g} vs "
            f"{eb['integral_u2']:.3g} pu^2 s (ratio {r:.3g}x)"), r


def _performance(t, case, rd, d, compare) -> tuple[str, str]:
    m = _metrics(t, case)
    if m is None:
        return _missing("metrics.csv", case)
    have = set(m["design"])
    if d not in have:
        return f"{case}: no metrics of {d}", NOT_CHECKABLE
    if rd.label == "matched effort":
        eq_text, ratio = _effort_text(effort(m, d), effort(m, SEPARATED), d, SEPARATED) \
            if SEPARATED in have else ("no separated metrics", math.nan)
        if MATCHED in have:
            base = MATCHED
        elif ratio <= EFFORT_RATIO:
            # efforts already within the factor: the equal-gamma baseline is a matched-effort one, so its
            # comparison is this reading's answer, not a missing design
            text, ok = compare(m, d, SEPARATED)
            return (f"{case}: efforts within {EFFORT_RATIO:g}x, so the equal-gamma baseline '{SEPARATED}' is "
                    f"already at matched effort and its comparison stands: {text}; {eq_text}; "
                    f"{gamma_text(t, case, d, SEPARATED)}"), (NOT_CHECKABLE if ok is None else verdict(ok))
        else:
            need = "efforts differ by more than 2x" if ratio > EFFORT_RATIO else "effort unknown"
            return f"{case}: no design named {MATCHED} ({need}; {eq_text})", NOT_CHECKABLE
    else:
        base = SEPARATED
        if base not in have:
            return f"{case}: no design named {base}", NOT_CHECKABLE
    text, ok = compare(m, d, base)
    eff, _ = _effort_text(effort(m, d), effort(m, base), d, base)
    text = f"{case}: {text}; {eff}; {gamma_text(t, case, d, base)}"
    return text, (NOT_CHECKABLE if ok is None else verdict(ok))


def design_gamma(t, case, d) -> float | None:
    """The gamma a design was certified at (its certificate), None without one (the printed gains)."""
    cert = ((t.get(case) or {}).get("certificates") or {}).get(d)
    g = (cert or {}).get("parameters", {}).get("gamma") if isinstance(cert, dict) else None
    return float(g) if isinstance(g, (int, float)) else None


def gamma_text(t, case, d, base) -> str:
    def one(x):
        g = design_gamma(t, case, x)
        return f"{x} {g:.4g}" if g is not None else f"{x} {'printed' if x == PUBLISHED else 'unknown'}"
    return f"gamma: {one(d)}, {one(base)}"


def _cells(m, d, base, sig):
    s = m[m["signal"] == sig]
    a = s[s["design"] == d].set_index(["area", "step"])
    b = s[s["design"] == base].set_index(["area", "step"]).reindex(a.index)
    return a, b


def _compare_damping(m, d, base):
    parts, ok = [], True
    for sig in ("df", "dPtie"):
        a, b = _cells(m, d, base, sig)
        n = len(a)
        if not n or b["peak"].isna().any():
            return f"{sig}: cells of {d} and {base} do not pair", None
        ts_a, ts_b = a["settling_time"].fillna(np.inf).to_numpy(), b["settling_time"].fillna(np.inf).to_numpy()
        faster = int(np.sum(ts_a <= ts_b))
        smaller = int(np.sum(a["peak"].to_numpy() <= b["peak"].to_numpy()))
        fewer = int(np.sum(a["zero_crossings"].to_numpy() <= b["zero_crossings"].to_numpy()))
        parts.append(f"{sig}: {d} settles no later in {faster}/{n}, peak no larger in {smaller}/{n}, no more zero "
                     f"crossings in {fewer}/{n} (area x step); total ITAE {a['itae'].sum():.3g} vs "
                     f"{b['itae'].sum():.3g}")
        ok &= faster == n and smaller == n and fewer == n
    return "; ".join(parts), ok


def _compare_itae(m, d, base):
    parts, ok = [], True
    for sig in ("df", "dPtie", "ACE"):
        s = m[m["signal"] == sig]
        a, b = s[s["design"] == d], s[s["design"] == base]
        if a.empty or b.empty:
            return f"{sig}: no metrics", None
        ia, ib = a["itae"].sum(), b["itae"].sum()
        pa, pb = a["peak"].max(), b["peak"].max()
        parts.append(f"{sig}: ITAE {ia:.3g} vs {ib:.3g}, max peak {pa:.3g} vs {pb:.3g}")
        ok &= bool(ia < ib and pa <= pb)
    return "; ".join(parts) + f" ({d} vs {base})", ok


def damped_faster(t, case, rd, d):
    return _FRONT_READINGS[rd.label](t, case, rd, d) if rd.label in _FRONT_READINGS else \
        _performance(t, case, rd, d, _compare_damping)


def better_itae(t, case, rd, d):
    return _FRONT_READINGS[rd.label](t, case, rd, d) if rd.label in _FRONT_READINGS else \
        _performance(t, case, rd, d, _compare_itae)


def superiority(t, case, rd, d):
    c1, c2 = paper_case(t, 2), paper_case(t, 3)
    if c1 is None or c2 is None:
        return "needs a Theorem 2 and a Theorem 3 case", NOT_CHECKABLE
    v1 = damped_faster(t, c1, rd, d)[1]
    v2 = better_itae(t, c2, rd, d)[1]
    said = {REPRODUCED: "passes", NOT_REPRODUCED: "fails"}     # neutral words: the row may be scope paper or ours
    msg = f"{c1} (C10's check): {said.get(v1, v1)}; {c2} (C11's check): {said.get(v2, v2)}"
    if NOT_CHECKABLE in (v1, v2):
        return msg, NOT_CHECKABLE
    return msg, verdict(v1 == v2 == REPRODUCED)


def superiority_designs(t, case, rd):
    c1, c2 = paper_case(t, 2), paper_case(t, 3)
    if c1 is None or c2 is None:
        return [""]
    return [d for d in integrated_strategy(t, c1, rd) if d in designs_of(t, c2)]


# --------------------------------------------------------------------------- Case 2 vs Case 1 (C12)

C12_CHECK = ("metrics.csv of the Theorem 2 and Theorem 3 cases: first verifies that their first load step is the same "
             "(every area's increment, non-zero), else not checkable; then, for the area with the largest increment, "
             "peak |df| and 2 % settling of df after that step, Case 2 over Case 1 (a response not settled within "
             "its window settles later than the window's length, no more is known: the settling ratio is then "
             "bounded on one side and decides only where the bound does, else not checkable, unless the peak "
             "ratio already fails; each case's band is 2 % of its own printed gains' peak, so a smaller printed "
             "peak in Case 2 makes its band tighter and the settling ratio conservative); peak |u| of both cases beside (peak |du/dt| is not "
             "compared across cases: it is grid-limited and the cases' grids differ)")


def first_step(m: pd.DataFrame) -> dict[int, float] | None:
    """{area: load increment (pu)} of step 1, from metrics.csv's d rows (None without them)."""
    if "signal" not in m or "increment" not in m:
        return None
    d = m[(m["signal"] == "d") & (m["step"] == 1)]
    if d.empty:
        return None
    d = d[d["design"] == d["design"].iloc[0]]
    return {int(a): float(v) for a, v in zip(d["area"], d["increment"])}


def case2_vs_case1(t, case, rd, d):
    c1, c2 = paper_case(t, 2), paper_case(t, 3)
    if c1 is None or c2 is None or not d:
        return "needs a Theorem 2 and a Theorem 3 case with common designs", NOT_CHECKABLE
    m1, m2 = _metrics(t, c1), _metrics(t, c2)
    if m1 is None or m2 is None:
        return "metrics.csv missing", NOT_CHECKABLE
    s1, s2 = first_step(m1), first_step(m2)
    if s1 is None or s2 is None:
        return "metrics.csv records no load increments", NOT_CHECKABLE
    if s1.keys() != s2.keys() or any(not math.isclose(s1[k], s2[k], rel_tol=1e-12, abs_tol=0.0) for k in s1):
        return f"assumption fails: first load step differs ({c1}: {s1}, {c2}: {s2})", NOT_CHECKABLE
    area = max(s1, key=lambda k: abs(s1[k]))
    if s1[area] == 0 or not math.isfinite(s1[area]):
        return f"assumption fails: the first load step is {s1[area]} pu in every area", NOT_CHECKABLE

    def cell(m):
        r = m[(m["design"] == d) & (m["signal"] == "df") & (m["step"] == 1) & (m["area"] == area)]
        return None if r.empty else r.iloc[0]

    a, b = cell(m1), cell(m2)
    if a is None or b is None:
        return f"no df metrics of {d} in both cases", NOT_CHECKABLE
    if a["peak"] == 0:
        return f"{c1}: peak |df_{area}| of {d} is 0", NOT_CHECKABLE
    pk = _ratio(float(b["peak"]), float(a["peak"]))
    greatly = rd.label.startswith("greatly")

    def passes(r: float) -> bool:
        return r <= 0.5 if greatly else r < 1.0
    settle, st_text = _settling_ratio(a, b, passes)
    eff_1, eff_2 = effort(m1, d), effort(m2, d)
    # peak |du/dt| is left out here: it is grid-limited and the two cases are archived on different grids
    eff = (f"; effort {c1} -> {c2}: peak |u| {eff_1['peak']:.3g} -> {eff_2['peak']:.3g} pu" if eff_1 and eff_2
           else "; effort: no u metrics")
    text = (f"{d}: first step {s1[area]:+g} pu in area {area} in both cases; Case 2 over Case 1: peak "
            f"|df_{area}| x{pk:.3g}, 2 % settling {st_text}" + eff)
    if not passes(pk):
        return text + f" (the peak ratio fails {'<= 1/2' if greatly else '< 1'}, which decides: both must pass)", \
            NOT_REPRODUCED
    if settle is None:
        return text, NOT_CHECKABLE
    return text, verdict(settle)


def _settling_ratio(a, b, passes) -> tuple[bool | None, str]:
    """Whether the settling ratio Case 2 / Case 1 passes, and its text; None when it cannot be told.

    A response that never enters the band within its window settles later than the window's length
    after the step, no more is known: the ratio is then bounded on one side only, and decides only
    when that bound does (Case 1 settled at 67 s, Case 2 not within its 10 s window: not comparable)."""
    def window(r) -> float:
        try:
            w = float(r["window_end"]) - float(r["step_time"])
        except (KeyError, TypeError, ValueError):
            return math.nan
        return w if math.isfinite(w) else math.nan

    ts1 = float(a["settling_time"]) if pd.notna(a["settling_time"]) else math.inf
    ts2 = float(b["settling_time"]) if pd.notna(b["settling_time"]) else math.inf
    w1, w2 = window(a), window(b)
    if math.isfinite(ts1) and math.isfinite(ts2):
        st = _ratio(ts2, ts1)
        return passes(st), f"{ts1:.3g} s -> {ts2:.3g} s (x{st:.3g})"
    if not math.isfinite(ts1) and not math.isfinite(ts2):
        return None, (f"not settled in either case (Case 1 > {w1:.3g} s, Case 2 > {w2:.3g} s): not comparable")
    if math.isfinite(ts1):          # Case 2 unsettled: ratio > w2 / ts1
        lo = w2 / ts1 if ts1 > 0 else math.inf
        if math.isfinite(lo) and not passes(lo):
            return False, f"{ts1:.3g} s -> not settled within {w2:.3g} s (x > {lo:.3g})"
        return None, f"{ts1:.3g} s -> not settled within {w2:.3g} s (x > {lo:.3g}: not decided)"
    hi = ts2 / w1 if w1 > 0 else math.nan      # Case 1 unsettled: ratio < ts2 / w1
    if math.isfinite(hi) and passes(hi):
        return True, f"not settled within {w1:.3g} s -> {ts2:.3g} s (x < {hi:.3g})"
    return None, f"not settled within {w1:.3g} s -> {ts2:.3g} s (x < {hi:.3g}: not decided)"


# --------------------------------------------------------------------------- printed gains (C13, C14)

GAIN_READINGS = (
    Reading("entrywise", f"every entry of our integrated K_i and L_i1 within {GAIN_TOLERANCE:.0%} of the printed one",
            "gain_comparison.csv: largest |relative difference| over the entries of K and L1; not a meaningful "
            "target where the certified set is large (see the feasible-set reading); not implied: the paper states "
            "no objective that would single out its gains", "no"),
    Reading("normwise", f"||K_i - K_i,pub||_F / ||K_i,pub||_F and the same for L_i1 within {GAIN_TOLERANCE:.0%} in "
            "every area", "gain_comparison.csv: per-area Frobenius-norm relative difference of K and L1; not "
            "implied: the paper states no objective that would single out its gains", "no"),
    Reading("feasible set", "the printed K_i, L_i1 lie in the case's certified LMI set: with them fixed (Z_i, Q_i "
            "free) the case file's LMI formulation is certified", "formulations.csv, the case file's row "
            "(in_case_file): published_certified and the feasp-like t* with the printed gains fixed; where it is "
            "missing, feasible_set.csv's printed_in_set row (the same LMIs at the design rule's margin and "
            "conditioning bound). Beside it, not judged: the range a sample of the set spans (feasible_set.csv), "
            "which the conditioning bound cond(Z_i), cond(Q_i) <= kappa and feasp's radius keep finite, so a "
            "printed gain outside that range is no evidence against it; implied: the paper obtains its gains by "
            "solving the LMI, which has a set of solutions and no stated objective", "yes"),
)


def gain_designs(t, case, rd):
    if rd.label == "feasible set":
        return [PUBLISHED]
    g = table(t, case, "gain_comparison")
    if g is None or "design" not in g:
        return [INTEGRATED]
    return [d for d in dict.fromkeys(g["design"].astype(str)) if not d.startswith(SEPARATED)]


def _times(x: float) -> str:
    """A relative difference as a plain number: a tiny printed entry makes it huge, and "83680.1%" reads as
    a measurement where "837 times the printed entry's size" says what it is."""
    if not math.isfinite(x):
        return f"{x}"
    return f"{x:.3g}" if x < 10 else f"{x:.0f} (a difference {x:.0f} times the printed entry's size)"


def normwise(g: pd.DataFrame) -> list[float]:
    """Per area, ||ours - printed||_F / ||printed||_F over gain_comparison.csv rows of one design and matrix."""
    out = []
    for _, sa in g.groupby("area"):
        den = float(np.sqrt((sa["published"] ** 2).sum()))
        num = float(np.sqrt(((sa["reproduced"] - sa["published"]) ** 2).sum()))
        out.append(_ratio(num, den))
    return out


def gains_match(t, case, rd, d):
    if rd.label == "feasible set":
        return _feasible_set(t, case)
    g = table(t, case, "gain_comparison")
    if g is None:
        return _missing("gain_comparison.csv", case)
    g = g[g["design"].astype(str) == d] if "design" in g else g
    parts, ok = [], True
    for mat in ("K", "L1"):
        s = g[g["matrix"] == mat]
        if s.empty:
            continue
        if rd.label == "entrywise":
            rel = s["rel_diff"].abs()
            parts.append(f"{mat}: largest |relative difference| {_times(rel.max())}, median {_times(rel.median())}")
            ok &= bool(rel.max() <= GAIN_TOLERANCE)
        else:
            per = normwise(s)
            parts.append(f"{mat}: per-area ||diff||/||printed|| = " + ", ".join(_times(x) for x in per))
            ok &= bool(max(per) <= GAIN_TOLERANCE)
    if not parts:
        return f"{case}: no K or L1 rows for {d}", NOT_CHECKABLE
    return f"{case}, {d}: " + "; ".join(parts), verdict(ok)




def case_lmi_of_printed(t, case) -> dict | None:
    """The case's LMI tested on the printed gains (formulations.csv, the case file's row: the printed K,
    L1 fixed, Z, Q free): {"where", "passed" (True / False / None = undecided), "t_star", "status"}."""
    fm = table(t, case, "formulations")
    if fm is None or not {"in_case_file", "published_certified"} <= set(fm.columns):
        return None
    row = fm[truthy(fm["in_case_file"])]
    if row.empty:
        return None
    r = row.iloc[0]
    status = str(r.get("published_t_status", "") or "")
    ts = r.get("published_t_star", np.nan)
    ok = is_yes(r["published_certified"])
    return {"where": f"{r['variant']}, C_x = {r['Cx']}, C_e = {r['Ce']}",
            "passed": True if ok else False if status in ("optimal", "infeasible") else None,
            "t_star": float(ts) if pd.notna(ts) else None, "status": status}


def _printed_lmi_test(t, case) -> tuple[str | None, bool | None]:
    """The LMI test of the printed gains: (text, True / False / None = undecided or not run).

    First the case file's row of formulations.csv; then the feasible-set study's printed_in_set row
    (the same LMIs at the rule's margin and cond bound), which can only add a certificate: a point
    certified there passes the looser test too."""
    parts, decided = [], None
    c = case_lmi_of_printed(t, case)
    if c is not None:
        tstar = f", t* = {c['t_star']:.3g}" if c["t_star"] is not None else ""
        decided = c["passed"]
        parts.append(f"the printed gains pass the case's LMI ({c['where']}: certified{tstar}; formulations.csv)"
                     if decided else
                     f"the printed gains fail the case's LMI ({c['where']}: not certified{tstar}; formulations.csv)"
                     if decided is False else
                     f"the case's LMI test of the printed gains is undecided ({c['where']}: solve status "
                     f"{c['status'] or 'unknown'})")
    f = table(t, case, "feasible_set")
    if f is not None and "quantity" in f:
        pin = f[f["quantity"].astype(str) == "printed_in_set"]
        if len(pin):
            r = pin.iloc[0]
            status = str(r.get("system", "") or "")
            ok = is_yes(r.get("inside", False))
            said = ("certified" if ok else "not certified" if status in ("optimal", "infeasible")
                    else f"undecided ({status or 'no status'})")
            parts.append(f"the feasible-set study's own test (rule's margin and cond bound): {said}")
            if ok:
                decided = True
            elif decided is None and status in ("optimal", "infeasible"):
                decided = False
    return ("; ".join(parts) or None), decided


def _kappa(t, case) -> float | None:
    cert = ((t.get(case) or {}).get("certificates") or {}).get(INTEGRATED)
    k = ((cert or {}).get("rule") or {}).get("kappa") if isinstance(cert, dict) else None
    return float(k) if isinstance(k, (int, float)) else None


def _sample_text(t, case) -> str | None:
    """What a bounded sample of the set spans, and what bounds it (reported, not judged)."""
    f = table(t, case, "feasible_set")
    if f is None:
        return None
    col = next((c for c in ("inside", "printed_inside", "published_inside", "in_range") if c in f), None)
    if col is None:
        return f"feasible_set.csv has no inside column (columns {list(f.columns)})"
    k = f.iloc[0:0]
    for c in ("matrix", "quantity", "kind"):
        # "K", "K_1(1,3)", "K[2,1]": a gain entry of K; norms, eigenvalue and L rows are reported apart
        is_k = f[c].astype(str).str.match(r"^K(?![A-Za-z])(?!_norm)") if c in f else None
        if is_k is not None and is_k.any():
            k = f[is_k]
            break
    n = f["n_samples"].max() if "n_samples" in f else f["n_objectives"].max() if "n_objectives" in f else None
    kappa = _kappa(t, case)
    msg = ("sample" + (f" of {int(n)} certified points" if n is not None and pd.notna(n) else "")
           + ", bounded by cond(Z_i), cond(Q_i) <= " + (f"kappa = {kappa:.3g}" if kappa else "kappa")
           + " and feasp's radius")
    if "quantity" in f and {"printed", "sampled_max"} <= set(f.columns):
        nr = f[f["quantity"].astype(str) == "K_norm"].sort_values("area") if "area" in f else f.iloc[0:0]
        if len(nr):
            msg += (": sampled ||K_i|| <= " + ", ".join(f"{x:.4g}" for x in nr["sampled_max"])
                    + " vs printed " + ", ".join(f"{x:.4g}" for x in nr["printed"]) + " (areas "
                    + ", ".join(str(int(a)) for a in nr["area"]) + ")")
    if len(k):
        msg += f"; {int(truthy(k[col]).sum())}/{len(k)} printed K entries inside the sampled range"
    return msg


def _feasible_set(t, case):
    lmi_text, decided = _printed_lmi_test(t, case)
    sample = _sample_text(t, case)
    msg = f"{case}: " + "; ".join(x for x in (lmi_text or "no LMI test of the printed gains (formulations.csv, "
                                             "feasible_set.csv)", sample) if x)
    if decided is None:
        # a bounded sample cannot show membership either way: only an LMI test decides
        return msg, NOT_CHECKABLE
    return msg, verdict(decided)


# --------------------------------------------------------------------------- same indices (C21)

def _indices(cert: dict) -> dict:
    """The performance indices a certificate records, in one form for every design: the strips as the
    set of distinct (a, b) pairs (a per-area list, or one global pair, mean the same strip when the
    pairs agree)."""
    p, f = cert.get("parameters") or {}, cert.get("formulation") or {}
    out = {}
    for k in ("gamma", "eps1", "eps2"):
        if k in p:
            out[k] = p[k]
    for many, one, key in (("control_strips", "control_strip", "control strip"),
                           ("observer_strips", "observer_strip", "observer strip")):
        if many in p:
            v = p[many]
        elif one in p:
            v = None if p[one] is None else [p[one]]
        else:
            continue
        out[key] = None if v is None else sorted({tuple(pair) for pair in v}, key=repr)
    for k in ("Cx", "Ce", "objective"):
        if k in f:
            out[k] = f[k]
    return out


def _same(a, b) -> bool:
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        return math.isclose(a, b, rel_tol=1e-12)
    return a == b


def same_indices(t, case, rd, d):
    certs = (t.get(case) or {}).get("certificates") or {}
    if INTEGRATED not in certs or d not in certs:
        return f"{case}: certificate_{INTEGRATED}.json or certificate_{d}.json missing", NOT_CHECKABLE
    a, b = _indices(certs[INTEGRATED]), _indices(certs[d])
    common = [k for k in a if k in b]
    diff = [f"{k} {b[k]!r} vs {a[k]!r}" for k in common if not _same(a[k], b[k])]
    only = sorted(set(a) ^ set(b))
    msg = (f"{case}, {d} vs integrated: compared {', '.join(common) or 'nothing'}; "
           + (f"differ: {'; '.join(diff)}" if diff else "all equal")
           + (f"; recorded by one only: {', '.join(only)}" if only else ""))
    if "gamma" not in common:
        return msg, NOT_CHECKABLE
    return msg, verdict(not diff)


# --------------------------------------------------------------------------- beyond the paper (B01, B02)

def robustness_designs(t, case, rd):
    r = table(t, case, "robustness")
    if r is None or "design" not in r:
        return designs_of(t, case)
    return list(dict.fromkeys(r["design"].astype(str)))


def robustness(t, case, rd, d):
    r = table(t, case, "robustness")
    if r is None:
        return f"{case}: robustness.csv not written (robustness study)", NOT_CHECKABLE
    if "design" not in r:
        return f"{case}: robustness.csv has no design column", NOT_CHECKABLE
    s = r[r["design"].astype(str) == d]
    if s.empty:
        return f"{case}: no robustness rows for {d}", NOT_CHECKABLE
    if "fraction_stable" in s:
        frac = float(pd.to_numeric(s["fraction_stable"], errors="coerce").mean())
    elif "stable" in s:
        frac = float(truthy(s["stable"]).mean())
    else:
        return f"{case}: robustness.csv has neither fraction_stable nor stable (columns {list(r.columns)})", \
            NOT_CHECKABLE
    if not math.isfinite(frac):
        return f"{case}, {d}: fraction_stable is not a number", NOT_CHECKABLE
    extra = []
    if "draw" in s:
        extra.append(f"{s['draw'].nunique()} draws")
    for c in ("draws", "n_draws", "hinf", "peak_df", "settling", "settling_time", "margin"):
        if c in s:
            v = pd.to_numeric(s[c], errors="coerce")
            if v.notna().any():
                extra.append(f"{c} {float(v.median()):.4g}")
    return (f"{case}, {d}: fraction stable {frac:.3f}" + (f" ({', '.join(extra)}; medians)" if extra else "")), \
        verdict(frac >= ROBUST_FRACTION)


def _cell_wins(s: pd.DataFrame) -> pd.Series | None:
    for c in ("integrated_better", "integrated_wins", "integrated_beats_separated"):
        if c in s:
            return truthy(s[c])
    if "verdict" in s:
        v = s["verdict"].astype(str)
        return v.eq(REPRODUCED) | v.str.lower().str.startswith("integrated")
    return None


def sensitivity(t, case, rd, d):
    """B02: integrated better in every comparable cell of sensitivity.csv. A cell whose verdict is
    ``not_comparable`` (a design not certified there) is no cell of the reading: it is counted apart,
    never as a loss."""
    s = table(t, case, "sensitivity")
    if s is None:
        return f"{case}: sensitivity.csv not written (sensitivity study)", NOT_CHECKABLE
    wins = _cell_wins(s)
    if wins is None or s.empty:
        return f"{case}: sensitivity.csv has no verdict column (columns {list(s.columns)})", NOT_CHECKABLE
    n_nc = 0
    if "verdict" in s:
        undecided = s["verdict"].astype(str).isin([NOT_CHECKABLE, "not_comparable"])
        n_nc = int(undecided.sum())
        s, wins = s[~undecided], wins[~undecided]
        if s.empty:
            return f"{case}: no cell of sensitivity.csv is comparable ({n_nc} not comparable)", NOT_CHECKABLE
    n, k = len(s), int(wins.sum())
    msg = f"{case}: integrated better in {k}/{n} comparable cells" + (f" ({n_nc} not comparable)" if n_nc else "")
    if 0 < k < n:
        first = s[wins != wins.iloc[0]].iloc[0]
        where = []
        if {"axis", "value"} <= set(s.columns) and first["axis"] != "gamma":
            where.append(f"{first['axis']} = {first['value']}")
        # the cell's gamma; a table without axes (an older grid) names its eps too
        coords = ("gamma",) if "axis" in s else ("gamma", "eps1", "eps2")
        where += [f"{c} = {first[c]:g}" for c in coords if c in s]
        msg += " (fragile: differs at " + ", ".join(where) + ")"
    return msg, verdict(k == n)


# --------------------------------------------------------------------------- the methods compared on their fronts (C10, C11, C20)

#: Effort measures a front reading can be read at (fronts.csv metric, in words); the first is the
#: reading's, the others say how the verdict moves when the measure moves. Peak |du/dt| first: the
#: governor's rate is what limits an LFC loop (generation rate constraints are on dP/dt), and it grows
#: with the controller's strength. Not int (u - d)^2 dt, which the first version of this study put first:
#: measured, on the separated front it falls as the caps rise (0.059 -> 0.039 pu^2 s, Case 1: a stronger
#: controller brings u to d sooner), so it orders designs by speed, not by effort, and every front
#: collapses to one point in it; its verdict is printed beside, with max ||K_i||.
FRONT_EFFORTS = (("peak_du_dt", "peak |du/dt|"), ("int_u_minus_d_sq", "transient effort sum_i int (u_i - d_i)^2 dt"),
                 ("max_norm_K", "max ||K_i||"))
#: Points of the shared effort range at which two fronts are compared (log-spaced).
FRONT_SAMPLES = 25
#: Relative ITAE difference two fronts (or a design and a front) must exceed to be told apart: the
#: fronts' designs are boundary optima of min-gamma problems, and they move with the floating-point
#: path. Measured (bench/results/spread.csv, Case 1, default vs OPENBLAS_CORETYPE=Sandybridge): the
#: integrated front's ITAE ratio to the separated one went from 0.963-0.993 to 0.970-1.01 (the seeded
#: designs' ITAE moved 1.1 %, their peak |du/dt| 5.6 %), and "holds" became "fails". 0.05 is 3x the
#: largest movement of the ratio (0.017), the factor every tolerance of the reference takes. Within it
#: the comparison is "not checkable" (not resolved), on every path alike.
FRONT_RESOLUTION = 0.05
FRONT_CHECK = ("fronts.csv (pipeline/studies/fronts.py): each method's family of min-gamma designs under caps on its "
               "controllers' gain bounds; the front = the lower envelope of total ITAE of df against the effort "
               "measure (a point counts at every effort at or above its own), log-linear between points")
DECAY_CHECK = ("fronts.csv family decay: each method's design of smallest gamma with every controller and observer "
               "eigenvalue left of -alpha; passes when, at every alpha both methods certify, the integrated design's "
               "total ITAE of df is lower and its largest peak no larger")
GAMMA_MIN_CHECK = ("fronts.csv and the certificates: the smallest gamma each method certified on any of its designs "
                   "(integrated: on the true loop, Eq. (14); separated: on its area problems, per area)")


def _fronts(t, case) -> pd.DataFrame | None:
    f = table(t, case, "fronts")
    if f is None or "family" not in f:
        return None
    keys = ["method", "family", "point"]
    w = f.pivot_table(index=keys, columns="metric", values="value", aggfunc="first").reset_index()
    return w


def _envelope(pts: pd.DataFrame, x: str) -> tuple[np.ndarray, np.ndarray]:
    """(efforts, ITAE) of the front's lower envelope: points sorted by effort, each kept only if its ITAE
    is below every point of smaller effort (a stronger design that is no better is dominated)."""
    p = pts[np.isfinite(pts[x]) & np.isfinite(pts["itae_df"]) & (pts[x] > 0) & (pts["itae_df"] > 0)]
    p = p.sort_values(x)
    xs, ys, best = [], [], math.inf
    for xv, yv in zip(p[x], p["itae_df"]):
        if yv < best:
            xs.append(float(xv))
            ys.append(float(yv))
            best = yv
    return np.asarray(xs), np.asarray(ys)


def _front_at(xs: np.ndarray, ys: np.ndarray, x: np.ndarray) -> np.ndarray:
    """The envelope at efforts x: log-linear between its points; NaN outside [xs[0], xs[-1]]."""
    if len(xs) == 0:
        return np.full(np.shape(x), np.nan)
    if len(xs) == 1:
        return np.where(np.isclose(x, xs[0], rtol=1e-9), ys[0], np.nan)
    out = np.exp(np.interp(np.log(x), np.log(xs), np.log(ys), left=np.nan, right=np.nan))
    return out


def _front_points(w: pd.DataFrame, method: str) -> pd.DataFrame:
    """A method's front: its min-gamma designs under caps (the integrated method's also those seeded from
    the separated front, which span the baseline's effort range)."""
    fam = ("gamma_cap", "seeded") if method == INTEGRATED else ("gamma_cap",)
    return w[(w["method"] == method) & (w["family"].isin(fam)) & (w["certified"] > 0)]


def front_dominance_text(w: pd.DataFrame, subject: pd.DataFrame, x: str) -> tuple[str, bool | None]:
    """The subject (a front, or one design) against the separated front at equal effort ``x``."""
    sx, sy = _envelope(_front_points(w, SEPARATED), x)
    if len(subject) == 1:
        xv, yv = float(subject[x].iloc[0]), float(subject["itae_df"].iloc[0])
        yb = float(_front_at(sx, sy, np.array([xv]))[0])
        if not np.isfinite(yb):
            rng = f"[{sx.min():.3g}, {sx.max():.3g}]" if len(sx) else "empty"
            return f"effort {xv:.3g} outside the separated front's range {rng}", None
        ok = _resolved(np.array([yv / yb]))
        return (f"ITAE {yv:.3g} vs the separated front's {yb:.3g} at effort {xv:.3g}"
                + ("" if ok is not None else f" (within the resolution {FRONT_RESOLUTION:g})")), ok
    ix, iy = _envelope(subject, x)
    if not len(ix) or not len(sx):
        return "a front with no certified point", None
    lo, hi = max(ix.min(), sx.min()), min(ix.max(), sx.max())
    if not lo < hi:
        return (f"no shared effort range (integrated [{ix.min():.3g}, {ix.max():.3g}], separated "
                f"[{sx.min():.3g}, {sx.max():.3g}])"), None
    xg = np.exp(np.linspace(np.log(lo), np.log(hi), FRONT_SAMPLES))
    a, b = _front_at(ix, iy, xg), _front_at(sx, sy, xg)
    r = a / b
    below = int(np.count_nonzero(r < 1 - FRONT_RESOLUTION))
    above = int(np.count_nonzero(r > 1 + FRONT_RESOLUTION))
    ok = _resolved(r)
    text = (f"shared effort range [{lo:.3g}, {hi:.3g}]: integrated front below the separated one by more than "
            f"{FRONT_RESOLUTION:g} at {below}/{len(xg)} sampled efforts, above it by more than that at {above} "
            f"(ITAE ratio integrated/separated {np.nanmin(r):.3g} to {np.nanmax(r):.3g})"
            + ("" if ok is not None else ": not resolved"))
    return text, ok


def _resolved(ratio: np.ndarray) -> bool | None:
    """True when every ITAE ratio (subject / separated) is below 1 - ``FRONT_RESOLUTION``, False when any
    is above 1 + it (worse somewhere, beyond the resolution), else None (not resolved)."""
    if np.all(ratio < 1 - FRONT_RESOLUTION):
        return True
    if np.any(ratio > 1 + FRONT_RESOLUTION):
        return False
    return None


def front_dominance(t, case, rd, d):
    """Reading (a): the integrated method's front (design ``integrated``) or a single design (the printed
    gains, the rule design) against the separated front at equal effort, in the reading's effort measure
    first and the others beside it."""
    w = _fronts(t, case)
    if w is None:
        return _missing("fronts.csv", case)
    if d == INTEGRATED:
        subject, what = _front_points(w, INTEGRATED), "the integrated method's front"
    elif d == PUBLISHED:
        subject, what = w[(w["method"] == PUBLISHED) & (w["family"] == "rule")], "the printed gains"
    else:
        return f"{case}: {d} is not on the fronts (only the methods and the printed gains are)", NOT_CHECKABLE
    parts, verdicts = [], []
    for x, words in FRONT_EFFORTS:
        text, ok = front_dominance_text(w, subject, x)
        parts.append(f"{words}: {text}")
        verdicts.append(ok)
    msg = f"{case}, {what} vs the separated front: " + "; ".join(parts)
    ok = verdicts[0]
    return msg, (NOT_CHECKABLE if ok is None else verdict(ok))


def equal_decay(t, case, rd, d):
    """Reading (b): at each decay rate alpha both methods certify, integrated lower ITAE and no larger peak."""
    w = _fronts(t, case)
    if w is None:
        return _missing("fronts.csv", case)
    if d != INTEGRATED:
        return f"{case}: the decay family compares the methods (design integrated), not {d}", NOT_CHECKABLE
    f = w[w["family"] == "decay"]
    knob = table(t, case, "fronts")
    alphas = knob[knob["family"] == "decay"].groupby("point")["knob"].first()
    parts, oks = [], []
    for p, alpha in alphas.items():
        a = f[(f["method"] == INTEGRATED) & (f["point"] == p)]
        b = f[(f["method"] == SEPARATED) & (f["point"] == p)]
        if a.empty or b.empty or not (a["certified"].iloc[0] > 0 and b["certified"].iloc[0] > 0):
            parts.append(f"alpha {alpha:g}: not both certified")
            continue
        ia, ib = float(a["itae_df"].iloc[0]), float(b["itae_df"].iloc[0])
        pa, pb = float(a["peak_df"].iloc[0]), float(b["peak_df"].iloc[0])
        oks.append(ia < ib and pa <= pb)
        parts.append(f"alpha {alpha:g}: ITAE {ia:.3g} vs {ib:.3g}, peak {pa:.3g} vs {pb:.3g} "
                     f"(gamma {float(a['gamma'].iloc[0]):.4g} vs {float(b['gamma'].iloc[0]):.4g})")
    msg = f"{case}: " + "; ".join(parts)
    return msg, (NOT_CHECKABLE if not oks else verdict(all(oks)))


def equal_effort(t, case, rd, d):
    """Reading (c): the integrated rule design against the separated front at the rule design's own effort
    (and the separated rule design against the integrated front, where it is in range)."""
    w = _fronts(t, case)
    if w is None:
        return _missing("fronts.csv", case)
    if d != INTEGRATED:
        return f"{case}: the equal-effort reading compares the rule designs on the fronts, not {d}", NOT_CHECKABLE
    x, words = FRONT_EFFORTS[0]
    ri = w[(w["method"] == INTEGRATED) & (w["family"] == "rule")]
    rs = w[(w["method"] == SEPARATED) & (w["family"] == "rule")]
    t1, ok = front_dominance_text(w, ri, x)
    ix, iy = _envelope(_front_points(w, INTEGRATED), x)
    if len(rs):
        xv = float(rs[x].iloc[0])
        yi = float(_front_at(ix, iy, np.array([xv]))[0])
        t2 = (f"the separated rule design: ITAE {float(rs['itae_df'].iloc[0]):.3g} vs the integrated front's "
              f"{yi:.3g} at effort {xv:.3g}" if np.isfinite(yi) else
              f"the separated rule design's effort {xv:.3g} is outside the integrated front's range")
    else:
        t2 = "no separated rule design"
    return f"{case}, {words}: the integrated rule design: {t1}; {t2}", (NOT_CHECKABLE if ok is None else verdict(ok))


def smallest_gamma(t, case, rd, d):
    """Reading (d), the paper's own index: each method's smallest certified gamma over its designs."""
    w = _fronts(t, case)
    if w is None:
        return _missing("fronts.csv", case)
    if d != INTEGRATED:
        return f"{case}: the smallest-gamma reading compares the methods, not {d}", NOT_CHECKABLE
    g = {}
    for m in (INTEGRATED, SEPARATED):
        s = w[(w["method"] == m) & (w["certified"] > 0)]["gamma"]
        s = s[np.isfinite(s)]
        g[m] = float(s.min()) if len(s) else math.nan
    if not all(np.isfinite(v) for v in g.values()):
        return f"{case}: a method with no certified design", NOT_CHECKABLE
    return (f"{case}: smallest certified gamma integrated {g[INTEGRATED]:.4g} (true loop) vs separated "
            f"{g[SEPARATED]:.4g} (per area)"), verdict(g[INTEGRATED] < g[SEPARATED])


#: The readings of C10, C11 and C20 read off the fronts, by label (``claims``).
_FRONT_READINGS = {"front dominance": front_dominance, "equal decay": equal_decay, "equal effort on the fronts":
                   equal_effort, "smallest gamma": smallest_gamma}
