"""The claims ledger: every checkable statement of Sections 3 and 4, checked.

Each claim is quoted from the paper, says how it is checked, gives the
measured numbers and a verdict: ``reproduced``, ``not reproduced`` or
``not checkable`` (with the reason). Checks read only artifact tables, so the
ledger is a pure function of what the earlier stages wrote.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import pandas as pd

REPRODUCED, NOT_REPRODUCED, NOT_CHECKABLE = "reproduced", "not reproduced", "not checkable"
COLUMNS = ["id", "section", "claim", "check", "measured", "verdict"]
TABLES = ("gains", "consistency", "eigenvalues", "verification", "formulations", "metrics", "gain_comparison")


@dataclass(frozen=True)
class Claim:
    id: str
    section: str
    quote: str
    check: str
    measure: Callable[[dict], tuple[str, str]]   # tables -> (measured, verdict)


def load_tables(out: Path, cases: list[str]) -> dict:
    t = {}
    for c in cases:
        t[c] = {}
        for name in TABLES:
            p = out / c / f"{name}.csv"
            t[c][name] = pd.read_csv(p) if p.exists() else None
    return t


def _verdict(ok: bool) -> str:
    return REPRODUCED if ok else NOT_REPRODUCED


def _designs(t: dict, case: str) -> list[str]:
    return list(dict.fromkeys(t[case]["gains"]["design"]))


# --------------------------------------------------------------------------- individual checks

def _consistency(t):
    parts, ok = [], True
    for c in t:
        df = t[c]["consistency"]
        worst = df.loc[df["max_residual"].idxmax()]
        ok &= bool(df["passed"].all())
        parts.append(f"{c}: {int(df['passed'].sum())}/{len(df)} pass, largest residual {worst['max_residual']:.2e} "
                     f"({worst['condition']}, area {worst['area']}, printed precision {worst['printed_precision']:.0e})")
    return "; ".join(parts), _verdict(ok)


def _decoupling(t):
    parts, ok = [], True
    for c in t:
        df = t[c]["consistency"]
        r = df[df["condition"] == "cond4"]["max_residual"].max()
        ok &= r == 0.0
        parts.append(f"{c}: max |Psi_i F_i| = {r:.1e}")
    return "; ".join(parts) + " (H_i = F_i[(C_iF_i)^T C_iF_i]^-1 (C_iF_i)^T equals the printed H_i exactly)", _verdict(ok)


def _feasible_as_printed(case: str):
    def f(t):
        fm = t[case]["formulations"]
        if fm is None:
            return "formulations.csv missing", NOT_CHECKABLE
        if "metric" in fm:      # tidy formulations.csv (issue 10): back to one row per formulation
            from .studies.formulations import wide
            fm = wide(fm)
        rows = fm[fm["variant"] == "as_printed"]
        if rows.empty:
            return "no as_printed row", NOT_CHECKABLE
        best = rows.loc[rows["t_star"].idxmin()]
        feas = bool(rows["certified"].any())
        v = t[case]["verification"]
        ob = v[v["design"] == "lmi_as_printed"].set_index("check")["value"] if v is not None else {}
        why = (f"; at random Z_i > 0, M_1i: max |w^T Omega_11 w| / (||Omega_11|| |w|^2) = "
               f"{ob['max_rel_wT_Omega11_w']:.1e} (w = sum of dPtie_i)" if "max_rel_wT_Omega11_w" in ob else "")
        if "min_wT_strip_right_w" in ob:
            why += f", min w^T (Omega_11 - 2 b_1 Z) w = {ob['min_wT_strip_right_w']:.3g} > 0"
        return (f"as printed, smallest feasp-like margin t* = {best['t_star']:.3e} over {len(rows)} C_x/C_e choices "
                f"(t* < 0 needed; certified: {feas})" + why), _verdict(feas)
    return f


def _hinf(design: str, case: str, reading: str):
    """H-infinity rows of verification.csv for one design and case.

    ``reading`` picks the C_x, C_e the verdict rests on: ``identity`` (the
    paper's z_c in R^n, our reading for the published gains) or ``case_file``
    (the C the integrated design was certified with); both are reported.
    """
    def f(t):
        v = t[case]["verification"]
        if v is None:
            return "verification.csv missing", NOT_CHECKABLE
        # the H-infinity rows themselves, not their cross-check rows (hinf_..._vs_python_control)
        rows = v[(v["design"] == design) & v["check"].str.match(r"^hinf_(?!.*_vs_)")]
        if rows.empty:
            return f"no H-infinity rows for design {design}", NOT_CHECKABLE
        parts = [f"{r['check']}: {r['value']:.4g} vs gamma {r['limit']:g}" for _, r in rows.iterrows()]
        other = rows[rows["check"] != "hinf_identity"]
        basis = rows[rows["check"] == "hinf_identity"] if reading == "identity" or other.empty else other
        return "; ".join(parts) + f" (verdict on {basis['check'].iloc[0]})", _verdict(bool(basis["passed"].all()))
    return f


def _angle_stats(eig: pd.DataFrame, design: str, system: str) -> tuple[float, float]:
    """Largest |Im| (rad/s) and largest |Im|/|lambda| over the per-area matrices."""
    e = eig[(eig["design"] == design) & (eig["system"] == system) & eig["scope"].str.startswith("area")]
    lam = np.abs(e["real"] + 1j * e["imag"])
    return float(e["imag"].abs().max()), float((e["imag"].abs() / lam).max())


#: "almost on the real axis": damping ratio zeta = -Re/|lambda| >= 1/sqrt(2), the usual 45-degree
#: line (|Im| <= |Re|). The paper gives no number; this threshold is ours and is stated in the ledger.
ZETA_ALMOST_REAL = 2 ** -0.5


def _almost_real(design: str):
    return lambda t: _almost_real_of(t, design)


def _almost_real_of(t, design: str):
    eig = t["case1"]["eigenvalues"]
    designs = _designs(t, "case1")
    parts, zmin = [], {}
    for d in designs:
        ci, ca = _angle_stats(eig, d, "controller")
        oi, oa = _angle_stats(eig, d, "observer")
        zmin[d] = float(np.sqrt(1 - max(ca, oa) ** 2))
        parts.append(f"{d}: controllers max|Im| {ci:.3g} rad/s, observers {oi:.3g} rad/s, "
                     f"smallest damping ratio {zmin[d]:.3f}")
    if design not in designs or "separated" not in designs:
        return "; ".join(parts), NOT_CHECKABLE
    ok = zmin[design] >= ZETA_ALMOST_REAL and zmin[design] >= zmin["separated"]
    return "; ".join(parts) + (f" (verdict: {design}'s smallest damping ratio >= {ZETA_ALMOST_REAL:.3f} and "
                               "no smaller than separated's)"), _verdict(ok)


def _strips(design: str):
    def f(t):
        eig = t["case2"]["eigenvalues"]
        e = eig[eig["design"] == design]
        if e.empty:
            return f"no eigenvalues for design {design}", NOT_CHECKABLE
        area = e[e["scope"].str.startswith("area")]
        glob = e[(e["scope"] == "global")]
        n_in = int(area["inside"].astype(str).eq("True").sum())
        g_out = glob[~glob["inside"].astype(str).eq("True")]
        cons = g_out[g_out["mode"].astype(str) == "conserved_tie_sum"]
        other = g_out[g_out["mode"].astype(str) != "conserved_tie_sum"]
        msg = (f"per area: {n_in}/{len(area)} eigenvalues inside; global (A-BK+dA, diag Phi): {len(g_out)} outside, "
               f"{len(cons)} of them the conserved mode at {cons['real'].abs().max() if len(cons) else 0:.1e}")
        if len(other):
            msg += f", others at Re = {', '.join(f'{x:.3f}' for x in other['real'])}"
        return msg + " (verdict on the per-area reading; the global reading is impossible for any gain)", \
            _verdict(n_in == len(area))
    return f


def _against_separated(t: dict, case: str, design: str) -> pd.DataFrame | None:
    """metrics.csv rows of ``design`` and ``separated``, or None when either is missing."""
    m = t[case]["metrics"]
    if m is None or not {design, "separated"} <= set(m["design"]):
        return None
    return m


def _metric_compare(case: str, design: str, signals=("df", "dPtie")):
    def f(t):
        m = _against_separated(t, case, design)
        if m is None:
            return f"needs {design} and separated metrics", NOT_CHECKABLE
        parts, ok = [], True
        for sig in signals:
            s = m[m["signal"] == sig]
            # pair the two designs' rows by area and load step, not by row order
            a = s[s["design"] == design].set_index(["area", "step"])
            b = s[s["design"] == "separated"].set_index(["area", "step"]).reindex(a.index)
            ts_a = a["settling_time"].fillna(np.inf).to_numpy()
            ts_b = b["settling_time"].fillna(np.inf).to_numpy()
            faster = int(np.sum(ts_a <= ts_b))
            smaller = int(np.sum(a["peak"].to_numpy() <= b["peak"].to_numpy()))
            fewer = int(np.sum(a["zero_crossings"].to_numpy() <= b["zero_crossings"].to_numpy()))
            itae = (a["itae"].sum(), b["itae"].sum())
            n = len(a)
            parts.append(f"{sig}: {design} settles no later in {faster}/{n}, peak no larger in {smaller}/{n}, "
                         f"no more zero crossings in {fewer}/{n} (area x step); total ITAE {itae[0]:.3g} vs {itae[1]:.3g}")
            ok &= faster == n and smaller == n and fewer == n
        return "; ".join(parts), _verdict(ok)
    return f


def _better_itae(case: str, design: str):
    def f(t):
        m = _against_separated(t, case, design)
        if m is None:
            return f"needs {design} and separated metrics", NOT_CHECKABLE
        parts, ok = [], True
        for sig in ("df", "dPtie", "ACE"):
            s = m[m["signal"] == sig]
            ia, sa = s[s.design == design]["itae"].sum(), s[s.design == "separated"]["itae"].sum()
            pa, pb = s[s.design == design]["peak"].max(), s[s.design == "separated"]["peak"].max()
            parts.append(f"{sig}: ITAE {ia:.3g} vs {sa:.3g}, max peak {pa:.3g} vs {pb:.3g}")
            ok &= ia < sa and pa <= pb
        return "; ".join(parts) + f" ({design} vs separated)", _verdict(ok)
    return f


def _case2_vs_case1(t):
    """The first load step (+0.1 pu in area 1 at 5 s) is the same in both cases."""
    m1, m2 = t["case1"]["metrics"], t["case2"]["metrics"]
    parts, ok, n = [], True, 0
    for d in ("integrated", "separated", "published"):
        a = m1[(m1.design == d) & (m1.signal == "df") & (m1.step == 1) & (m1.area == 1)]
        b = m2[(m2.design == d) & (m2.signal == "df") & (m2.step == 1) & (m2.area == 1)]
        if a.empty or b.empty:
            continue
        n += 1
        pk = b["peak"].item() / a["peak"].item()
        # not settled within the window counts as infinitely slow
        s1, s2 = (float(x["settling_time"].fillna(np.inf).item()) for x in (a, b))
        st = s2 / s1 if np.isfinite(s1) else (0.0 if np.isfinite(s2) else np.nan)
        parts.append(f"{d}: peak |df_1| x{pk:.2f}, 2% settling {s1:.3g} s -> {s2:.3g} s (Case 2 vs Case 1)")
        if d != "published":
            ok &= pk < 1 and st < 1
    if not n:
        return "no metrics", NOT_CHECKABLE
    return "; ".join(parts), _verdict(ok) if {"integrated", "separated"} <= set(m1.design) else NOT_CHECKABLE


def _gains_within(case: str, limit=0.10):
    def f(t):
        g = t[case]["gain_comparison"]
        if g is None:
            return "gain_comparison.csv missing", NOT_CHECKABLE
        g = g[(g["design"] == "integrated")] if "design" in g else g
        parts, ok = [], True
        for m in ("K", "L1"):
            s = g[g["matrix"] == m]
            if s.empty:
                continue
            rel = s["rel_diff"].abs()
            parts.append(f"{m}: max relative difference {rel.max():.1%}, median {rel.median():.1%}")
            ok &= bool(rel.max() <= limit)
        return "; ".join(parts) + f" (reproduced if every entry within {limit:.0%})", _verdict(ok)
    return f


def _not_checkable(reason: str):
    return lambda t: (reason, NOT_CHECKABLE)


CLAIMS: list[Claim] = [
    Claim("C01", "3.1", "once the matrices L1 and H are obtained, then all the other matrices Phi, G, and L2 can be "
          "calculated from (6)-(9)", "cond1-cond4 for the printed K_i, N_i, G_i, H_i, L_i (L_i1 recovered from N_i), "
          "entrywise within the rounding of the printed digits", _consistency),
    Claim("C02", "3.1", "there always exists a matrix H such that (9) is satisfied, which leads to the total decoupling "
          "of the load disturbance d", "Psi_i F_i for the printed H_i", _decoupling),
    Claim("C03", "4.1", "Solving the LMI (15) gives the controller and observer gains", "Theorem 2 as printed, "
          "gamma = 7.5, eps1 = eps2 = 1e-2: best feasp-like margin t* and certificate", _feasible_as_printed("case1")),
    Claim("C04", "4.2", "Solving the LMIs (21), (22), and (23) together gives the controller and observer gains",
          "Theorem 3 as printed, gamma = 1, eps1 = 1e-4, eps2 = 1e-3, strips: best margin t* and certificate",
          _feasible_as_printed("case2")),
    Claim("C05a", "3.2, 4.1", "the composite closed-loop system (13) is stable with H-infinity performance "
          "||G_zcd|| < gamma", "Case 1 published gains: H-infinity norm d -> z_c of Eq. (13) (conserved mode "
          "removed exactly), verdict with C_x = C_e = I", _hinf("published", "case1", "identity")),
    Claim("C05b", "3.2, 4.2", "the composite closed-loop system (13) is stable with H-infinity performance "
          "||G_zcd|| < gamma", "Case 2 published gains: the same", _hinf("published", "case2", "identity")),
    Claim("C06a", "3.2", "the composite closed-loop system (13) is stable with H-infinity performance ||G_zcd|| < "
          "gamma", "Case 1, our certified integrated design, verdict with the C it was certified for",
          _hinf("integrated", "case1", "case_file")),
    Claim("C06b", "3.2", "the composite closed-loop system (13) is stable with H-infinity performance ||G_zcd|| < "
          "gamma", "Case 2, the same", _hinf("integrated", "case2", "case_file")),
    Claim("C07a", "4.1", "the eigenvalues of the control systems and observers of the integrated strategy are almost "
          "on the real axis", "the printed (integrated) gains: per-area A_i - B_iK_i and Phi_i, smallest damping "
          "ratio, against our separated baseline", _almost_real("published")),
    Claim("C07b", "4.1", "the eigenvalues of the control systems and observers of the integrated strategy are almost "
          "on the real axis", "our integrated design against our separated baseline", _almost_real("integrated")),
    Claim("C08", "4.2", "the eigenvalues of the control system and observers are all assigned to the prescribed "
          "regions", "published gains: per-area and global eigenvalues against the strips", _strips("published")),
    Claim("C09", "4.2", "the eigenvalues of the control system and observers are all assigned to the prescribed "
          "regions", "our integrated design: the same check", _strips("integrated")),
    Claim("C10a", "4.1", "the Delta f_i and Delta P_tie_i are damped to zero with less time, less and smaller "
          "oscillations by the integrated design strategy", "metrics.csv, Case 1: 2% settling, peak, zero crossings "
          "per area and step, the printed gains vs our separated baseline", _metric_compare("case1", "published")),
    Claim("C10b", "4.1", "the Delta f_i and Delta P_tie_i are damped to zero with less time, less and smaller "
          "oscillations by the integrated design strategy", "the same, our integrated design vs our separated",
          _metric_compare("case1", "integrated")),
    Claim("C11a", "4.2", "the integrated strategy has better LFC performance than the separated one", "metrics.csv, "
          "Case 2: total ITAE and largest peak of df, dPtie, ACE, the printed gains vs our separated baseline",
          _better_itae("case2", "published")),
    Claim("C11b", "4.2", "the integrated strategy has better LFC performance than the separated one", "the same, "
          "our integrated design vs our separated", _better_itae("case2", "integrated")),
    Claim("C12", "4.2", "compared with Case 1, the results show that with eigenvalue assignment, the performances of "
          "both the strategies are greatly improved", "the first load step is identical in both cases: peak and "
          "settling of df_1, Case 2 over Case 1", _case2_vs_case1),
    Claim("C13", "4.1", "K_1 = [139.4504 ...] ... L_3 = [...] (the printed Case 1 gains)", "our integrated design vs "
          "the printed K_i and L_i1, entrywise", _gains_within("case1")),
    Claim("C14", "4.2", "K_1 = 10^3 x [2.3518 ...] ... (the printed Case 2 gains)", "our integrated design vs "
          "the printed K_i and L_i1, entrywise", _gains_within("case2")),
    Claim("C15", "1", "they have global optimized performance because of the integrated design strategy",
          "no optimality criterion is defined beyond the H-infinity bound", _not_checkable(
              "'global optimized performance' is not defined; only the H-infinity bound (C05, C06) is checkable")),
    Claim("C16", "4", "Figures 2-7", "compare our curves with the published figures", _not_checkable(
        "the figure images are not in the source (\\includegraphics{ } is empty); only the text's claims about "
        "them (C07-C12) can be checked")),
]


def ledger(tables: dict) -> pd.DataFrame:
    rows = []
    for c in CLAIMS:
        measured, verdict = c.measure(tables)  # a check that crashes is a bug, not a verdict
        rows.append((c.id, c.section, c.quote, c.check, measured, verdict))
    return pd.DataFrame(rows, columns=COLUMNS)
