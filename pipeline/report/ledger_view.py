"""The claims ledger as the report shows it: the headline count, the Ledger section (one table per
scope, long cells shortened), the full texts behind the shortened cells for the HTML's tooltips, and
the line citing a paper section's ledger rows."""
from __future__ import annotations

import pandas as pd

from ..ledger.protocol import counts_by_id
from .markdown import md_table, shorten

SCOPES = [("paper", "Claims about the paper's printed results"),
          ("ours", "Checks of our designs against the paper's method"),
          ("beyond", "Studies the paper does not make")]


def headline(claims: pd.DataFrame) -> str:
    """The count of claims, one per claim id (the rows are counted apart, by :func:`_scope_counts`)."""
    if "scope" not in claims.columns:
        counts = claims["verdict"].value_counts()
        return (f"{len(claims)} ledger rows (the ledger has no scope column yet, so every row is counted): "
                + ", ".join(f"{int(n)} {v}" for v, n in counts.items()) + ".")
    n = counts_by_id(claims)
    parts = [f"{k} {v}" for v, k in n.items() if k]
    k = sum(n.values())
    return (f"{k} claim{'' if k == 1 else 's'} about the paper's printed results (scope `paper`), one verdict per "
            "claim id: the printed gains under the reading the paper implies: " + ", ".join(parts) + ".")


#: Widths (characters) of the ledger's shortened cells; the full texts are in claims.csv.
LEDGER_WIDTH = {"claim": 90, "reading": 80, "check": 70, "measured": 170}


def _reading_cell(reading, implied) -> str:
    text = shorten(reading, LEDGER_WIDTH["reading"])
    mark = str(implied).strip().lower()
    return text + (" **(implied)**" if mark in ("yes", "true") else "")


def ledger_table(rows: pd.DataFrame) -> pd.DataFrame:
    """One line per ledger row: the quoted claim and the check once per claim id (later rows of the same id
    leave them blank, read them upwards), the reading (marked where the paper's equations imply it), the
    design, what was measured, shortened (the full text is in ``claims.csv``), and the verdict, never dropped."""
    out = []
    prev_id, prev_check = None, None
    for r in rows.to_dict("records"):
        cid = r.get("id", "")
        first = cid != prev_id
        check = str(r.get("check", "") or "")
        row = {"id": cid}
        if "claim" in r:
            row["the paper's sentence"] = f"\u201c{shorten(r['claim'], LEDGER_WIDTH['claim'])}\u201d" if first else ""
        if "reading" in r:
            row["reading"] = _reading_cell(r["reading"], r.get("implied_by_paper", ""))
        if "design" in r:
            row["design"] = "" if pd.isna(r["design"]) else r["design"]
        if "check" in r:
            row["check"] = shorten(check, LEDGER_WIDTH["check"]) if first or check != prev_check else "(same)"
        if "measured" in r:
            row["measured"] = shorten(r["measured"], LEDGER_WIDTH["measured"])
        row["verdict"] = r.get("verdict", "")
        out.append(row)
        prev_id, prev_check = cid, check
    return pd.DataFrame(out)


def full_texts(claims: pd.DataFrame) -> dict[str, str]:
    """{shortened ledger cell, as the table shows it: the full text} for the HTML's tooltips."""
    out: dict[str, str] = {}
    for col, n in LEDGER_WIDTH.items():
        if col not in claims.columns:
            continue
        for v in dict.fromkeys(claims[col].dropna().astype(str)):
            short = shorten(v, n)
            if short == v:
                continue
            shown = short.replace("\n", " ")
            full = v.replace("\n", " ")
            out[shown] = full
            if col == "claim":
                out[f"\u201c{shown}\u201d"] = full
            if col == "reading":
                out[f"{shown} **(implied)**"] = full
    return out


def ledger_section(claims: pd.DataFrame) -> list[str]:
    lines = ["## Ledger", "",
             "Every checkable sentence of Sections 3 and 4, one row per claim, reading and design. The reading "
             "is stated before measuring and applied to every design alike; where the paper admits two readings "
             "each has its row, and the one its own equations imply is marked **(implied)**. Long texts are shortened here "
             "(ending in ...); `claims.csv` holds them in full. A blank sentence or \u201c(same)\u201d check "
             "repeats the row above.", ""]
    if "scope" not in claims.columns:
        return lines + [headline(claims), "", md_table(ledger_table(claims)), ""]
    for scope, title in SCOPES:
        rows = claims[claims["scope"] == scope]
        if rows.empty:
            continue
        counts = ", ".join(f"{int(n)} {v}" for v, n in rows["verdict"].value_counts().items())
        lines += [f"### {title} (scope `{scope}`)", "",
                  f"{len(rows)} rows over {rows['id'].nunique()} claim ids; rows: {counts}.", "",
                  md_table(ledger_table(rows.drop(columns="scope"))), ""]
    other = claims[~claims["scope"].isin([s for s, _ in SCOPES])]
    if not other.empty:
        lines += ["### Other rows", "", md_table(ledger_table(other)), ""]
    return lines


def _sections_of(value) -> set[str]:
    return {s.strip() for s in str(value).split(",")}


def claims_in(claims: pd.DataFrame, section: str) -> str:
    """One line naming the ledger rows about ``section`` with their verdicts (ids link in the HTML)."""
    rows = claims[claims["section"].map(lambda s: section in _sections_of(s))]
    if rows.empty:
        return ""
    parts = []
    for cid, g in rows.groupby("id", sort=False):
        verdicts = list(dict.fromkeys(g["verdict"]))
        parts.append(f"{cid} ({', '.join(verdicts)})")
    return "Ledger rows about this section: " + "; ".join(parts) + "."
