"""The checks of the printed gains (C13, C14: gain_comparison.csv, formulations.csv, feasible_set.csv)
and of the baselines' performance indices (C21: the certificates)."""
from __future__ import annotations

import math

import numpy as np
import pandas as pd

from .protocol import NOT_CHECKABLE, Reading, verdict
from .tables import INTEGRATED, PUBLISHED, SEPARATED, is_yes, missing, safe_ratio, table, truthy

GAIN_TOLERANCE = 0.10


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
        out.append(safe_ratio(num, den))
    return out


def gains_match(t, case, rd, d):
    if rd.label == "feasible set":
        return _feasible_set(t, case)
    g = table(t, case, "gain_comparison")
    if g is None:
        return missing("gain_comparison.csv", case)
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

