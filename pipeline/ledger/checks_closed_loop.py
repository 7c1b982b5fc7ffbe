"""The checks of the closed loop of Eq. (14): its H-infinity norm (C05: verification.csv, readings.csv)
and its eigenvalues (C07, C08, C17, C18, C19: eigenvalues.csv, readings.csv)."""
from __future__ import annotations

import math

import numpy as np
import pandas as pd

from .protocol import NOT_CHECKABLE, NOT_REPRODUCED, verdict
from .tables import CONSERVED, SEPARATED, table

#: "almost on the real axis": damping ratio zeta = -Re/|lambda| >= 1/sqrt(2), the usual 45-degree line
#: (|Im| <= |Re|). The paper gives no number; the threshold is ours, stated in the ledger.
ZETA_ALMOST_REAL = 2 ** -0.5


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

