"""The checks beyond the paper: robustness to Table 1's parameters (B01: robustness.csv) and the verdict's
sensitivity to the design point (B02: sensitivity.csv)."""
from __future__ import annotations

import math

import pandas as pd

from .protocol import NOT_CHECKABLE, REPRODUCED, verdict
from .tables import designs_of, table, truthy

ROBUST_FRACTION = 0.99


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

