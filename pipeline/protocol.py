"""The claims protocol: what a ledger row is, and the rules every row obeys.

A row of ``claims.csv`` (columns :data:`COLUMNS`, in this order) is one claim
of the paper, under one *reading*, checked on one *design*:

* ``id``, ``section``, ``claim``: the claim and where the paper makes it
  (sections, equations and figures by their compiled numbers);
* ``scope``: ``paper`` (about the paper's printed results: its theorems as
  printed, its printed gains, its figures' text), ``ours`` (a check of our
  own designs against the paper's method), ``beyond`` (a study the paper
  does not make). The headline counts only ``paper`` (:func:`counts`);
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
