"""The claims protocol: what a ledger row is, and the rules every row obeys.

A row of ``claims.csv`` (columns :data:`COLUMNS`, in this order) is one claim
of the paper, under one *reading*, checked on one *design*:

* ``id``, ``section``, ``claim``: the claim and where the paper makes it
  (sections, equations and figures by their compiled numbers);
* ``scope``: ``paper`` (about the paper's printed results: its theorems as
  printed, its printed gains, its figures' text), ``ours`` (a check of our
  own designs against the paper's method), ``beyond`` (a study the paper
  does not make). The headline counts only ``paper``, one verdict per claim
  id (:func:`claim_verdicts`), its rows counted apart (:func:`counts`);
* ``reading``: how the claim's words are read, fixed before any number is
  measured: a short label and its definition (``label: definition``). Where
  the text admits two readings, each has its own rows;
* ``implied_by_paper``: ``yes`` / ``no`` / ``""`` (undecided): which reading
  the paper's own equations imply (the reason is in the ``check`` text);
* ``design``: the design the row checks (``published`` = the printed gains,
  ``integrated``, ``separated``, ``separated_matched``, ...), ``""`` when
  the row is about no design (an LMI as printed, the figures);
* ``check``: how the reading is measured; ``measured``: the numbers;
  ``verdict``: ``reproduced`` / ``not reproduced`` / ``not checkable`` (the
  reason in ``measured``) for scope ``paper``; ``holds`` / ``fails`` /
  ``not checkable`` for ``ours`` and ``beyond``, which check our designs and
  studies, not a result the paper printed, so nothing there is "reproduced".

Rules (:func:`problems` returns every violation; a test runs it on the real
ledger): the key (id, reading, design) is unique; one (id, reading) has the
same claim, section, check and implied_by_paper text for every design, so
that no design is judged by a different yardstick; scopes and verdicts take
only the values above, each verdict a word of its row's scope.
"""
from __future__ import annotations

from dataclasses import dataclass

import pandas as pd

REPRODUCED, NOT_REPRODUCED, NOT_CHECKABLE = "reproduced", "not reproduced", "not checkable"
HOLDS, FAILS = "holds", "fails"
SCOPES = ("paper", "ours", "beyond")
#: The verdict words of each scope: a check of our own design or study is no replication of the paper.
VERDICTS_BY_SCOPE = {"paper": (REPRODUCED, NOT_REPRODUCED, NOT_CHECKABLE), "ours": (HOLDS, FAILS, NOT_CHECKABLE),
                     "beyond": (HOLDS, FAILS, NOT_CHECKABLE)}
VERDICTS = (REPRODUCED, NOT_REPRODUCED, HOLDS, FAILS, NOT_CHECKABLE)
_WORDED = {REPRODUCED: HOLDS, NOT_REPRODUCED: FAILS}
_PASSED = {REPRODUCED: True, HOLDS: True, NOT_REPRODUCED: False, FAILS: False}
IMPLIED = ("yes", "no", "")
COLUMNS = ["id", "scope", "section", "claim", "reading", "implied_by_paper", "design", "check", "measured",
           "verdict"]
KEY = ["id", "reading", "design"]
#: Columns that must not vary between the designs of one (id, reading).
SAME_FOR_EVERY_DESIGN = ["section", "claim", "check", "implied_by_paper"]


@dataclass(frozen=True)
class Reading:
    """One reading of a claim, written before measuring."""

    label: str
    definition: str
    check: str                 # how it is measured: identical for every design
    implied: str = ""          # "yes" / "no" / "": is this the reading the paper's equations imply

    @property
    def text(self) -> str:
        return f"{self.label}: {self.definition}"


def verdict(ok: bool) -> str:
    """A check's verdict, in the words of scope ``paper`` (:func:`worded` gives a row's own)."""
    return REPRODUCED if ok else NOT_REPRODUCED


def worded(v: str, scope: str) -> str:
    """A check's verdict in the words of the row's scope: ``holds`` / ``fails`` outside ``paper``."""
    return v if scope == "paper" else _WORDED.get(v, v)


def passed(v: str) -> bool | None:
    """True for reproduced / holds, False for not reproduced / fails, None for not checkable."""
    return _PASSED.get(v)


def counts(ledger: pd.DataFrame, scope: str | None = "paper") -> dict[str, int]:
    """Verdict counts over the rows of one scope (``None``: every row); every verdict of that scope is a key."""
    rows = ledger if scope is None else ledger[ledger["scope"] == scope]
    vc = rows["verdict"].value_counts()
    return {v: int(vc.get(v, 0)) for v in (VERDICTS if scope is None else VERDICTS_BY_SCOPE[scope])}


def counts_by_scope(ledger: pd.DataFrame) -> dict[str, dict[str, int]]:
    return {s: counts(ledger, s) for s in SCOPES}


#: The id-level verdict of a claim whose candidate readings disagree while the paper implies none of them.
MIXED = "mixed"
#: Designs whose rows speak for the printed results: the printed gains, and rows about no design.
PRINTED = ("published", "")
_PREFERENCE = ("yes", "", "no")


def _label(reading) -> str:
    return str(reading).split(":", 1)[0].strip()


def claim_verdicts(ledger: pd.DataFrame, scope: str = "paper") -> pd.DataFrame:
    """One verdict per claim id of ``scope``: the printed gains' rows under the reading the paper implies.

    An id's candidate rows are its rows of the scope for the printed gains (design ``published`` or
    none), or all its rows of the scope where it has none of those; among them the readings marked
    implied (``yes``), else the undecided ones, else the rest. Their common verdict is the id's; when
    they disagree (the paper implies none of several readings, and they differ) the id is ``mixed``.
    Columns: ``id``, ``verdict``, ``reading`` (the labels the verdict rests on), ``rows`` (the id's
    rows in the scope) and ``differ`` (the id's other decided rows whose verdict differs, as text:
    readings and designs, grouped by verdict; empty when none does)."""
    cols = ["id", "verdict", "reading", "rows", "differ"]
    rows = ledger[ledger["scope"] == scope] if "scope" in ledger.columns else ledger
    if rows.empty:
        return pd.DataFrame(columns=cols)
    blank = pd.Series("", index=rows.index)
    rows = rows.assign(
        _design=rows["design"].fillna("").astype(str) if "design" in rows else blank,
        _implied=(rows["implied_by_paper"].fillna("").astype(str).str.strip().str.lower()
                  if "implied_by_paper" in rows else blank),
        _label=rows["reading"].map(_label) if "reading" in rows else blank)
    out = []
    for cid, g in rows.groupby("id", sort=False):
        cand = g[g["_design"].isin(PRINTED)]
        cand = cand if len(cand) else g
        pick = cand
        for mark in _PREFERENCE:
            if (cand["_implied"] == mark).any():
                pick = cand[cand["_implied"] == mark]
                break
        verdicts = list(dict.fromkeys(pick["verdict"]))
        v = verdicts[0] if len(verdicts) == 1 else MIXED
        # a row left undecided disagrees with nothing: only decided verdicts other than the id's are listed
        other = g[~g["verdict"].eq(v) & g["verdict"].map(passed).notna()]
        differ = []
        for ov, og in other.groupby("verdict", sort=False):
            designs = [d for d in dict.fromkeys(og["_design"]) if d not in PRINTED]
            differ.append(", ".join(dict.fromkeys(og["_label"])) + (f" ({', '.join(designs)})" if designs else "")
                          + f": {ov}")
        out.append((cid, v, ", ".join(dict.fromkeys(pick["_label"])), len(g), "; ".join(differ)))
    return pd.DataFrame(out, columns=cols)


def counts_by_id(ledger: pd.DataFrame, scope: str = "paper") -> dict[str, int]:
    """Claim ids per id-level verdict of :func:`claim_verdicts` (every verdict of the scope, and mixed)."""
    vc = claim_verdicts(ledger, scope)["verdict"].value_counts()
    return {v: int(vc.get(v, 0)) for v in (*VERDICTS_BY_SCOPE.get(scope, VERDICTS), MIXED)}


def problems(ledger: pd.DataFrame) -> list[str]:
    """Every violation of the protocol in ``ledger`` (empty when it obeys it)."""
    out = []
    if list(ledger.columns) != COLUMNS:
        out.append(f"columns {list(ledger.columns)} != {COLUMNS}")
        return out
    dup = ledger[ledger.duplicated(KEY, keep=False)]
    for _, r in dup.drop_duplicates(KEY).iterrows():
        out.append(f"duplicate key ({r['id']}, {r['reading']!r}, {r['design']!r})")
    for col, allowed in (("scope", SCOPES), ("verdict", VERDICTS), ("implied_by_paper", IMPLIED)):
        bad = ledger[~ledger[col].isin(allowed)]
        for _, r in bad.iterrows():
            out.append(f"{r['id']} / {r['design']!r}: {col} = {r[col]!r} not in {allowed}")
    for scope, allowed in VERDICTS_BY_SCOPE.items():
        bad = ledger[(ledger["scope"] == scope) & ledger["verdict"].isin(VERDICTS) & ~ledger["verdict"].isin(allowed)]
        for _, r in bad.iterrows():
            out.append(f"{r['id']} / {r['design']!r}: verdict {r['verdict']!r} is not a word of scope {scope} "
                       f"{allowed}")
    for (cid, reading), g in ledger.groupby(["id", "reading"], sort=False):
        for col in SAME_FOR_EVERY_DESIGN:
            if g[col].nunique() > 1:
                out.append(f"{cid} / {reading!r}: {col} differs between designs {list(g['design'])}")
    for _, r in ledger.iterrows():
        if not str(r["reading"]).strip() or ":" not in str(r["reading"]):
            out.append(f"{r['id']} / {r['design']!r}: reading {r['reading']!r} is not 'label: definition'")
        if r["verdict"] == NOT_CHECKABLE and not str(r["measured"]).strip():
            out.append(f"{r['id']} / {r['design']!r}: not checkable without a reason")
    return out
