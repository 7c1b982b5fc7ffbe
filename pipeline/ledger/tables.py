"""What every claim check reads: a case's artifact tables, the designs a claim is checked on, and the
helpers the checks share (a table cell read as a yes, a ratio with its degenerate cases named). No claim
of its own.

Every check has the signature ``(tables, case, reading, design) -> (measured,
verdict)``: ``tables`` as :func:`pipeline.ledger.claims.load_tables` returns them,
``case`` the case folder name (None for a claim about no single case),
``reading`` the :class:`~pipeline.ledger.protocol.Reading` (its label picks the
variant of the check), ``design`` the design of the row. A check never
raises on a missing table, design or degenerate number (a zero load step, a
zero peak, an unsettled response): it says what is missing and returns
``not checkable``. The checks, by claim: :mod:`.checks_algebra` (C01-C04,
C22), :mod:`.checks_closed_loop` (C05, C07, C08, C17-C19),
:mod:`.checks_performance` (C10-C12, C20), :mod:`.checks_gains` (C13, C14,
C21), :mod:`.checks_beyond` (B01, B02).
"""
from __future__ import annotations

import math

import numpy as np
import pandas as pd

from .protocol import NOT_CHECKABLE

PUBLISHED, SEPARATED, MATCHED, INTEGRATED = "published", "separated", "separated_matched", "integrated"
CONSERVED = "conserved_tie_sum"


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


def missing(what: str, case) -> tuple[str, str]:
    return f"{case}: {what} missing", NOT_CHECKABLE


def safe_ratio(a: float, b: float) -> float:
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

