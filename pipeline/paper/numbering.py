"""The compiled paper's numbering: ``\\label`` -> the number a reader of the PDF sees.

Read from ``paper_cases/numbering.tsv`` (a copy of the table produced by
compiling the paper's LaTeX with pdflatex, two passes), so the project cites
Eq. (14) for the composite loop ``closed-sys2``, (22) for Theorem 2's LMI,
(27)-(29) for Theorem 3's, and Fig. 3 to Fig. 8 for the result figures,
whatever order the labels have in the source. Like Table 1, it is a fact
about the paper, kept with the case files.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from ..infra.paths import REPO

NUMBERING = REPO / "paper_cases" / "numbering.tsv"

#: Result figures of Section 4 by content: (case, quantity) -> label in the LaTeX source.
RESULT_FIGURES = {("case1", "eig"): "fig4", ("case1", "df"): "fig2", ("case1", "dPtie"): "fig3",
                  ("case2", "eig"): "fig7", ("case2", "df"): "fig5", ("case2", "dPtie"): "fig6"}


@dataclass(frozen=True)
class Label:
    label: str
    kind: str      # equation, figure, section, theorem, lemma, table
    number: str    # as printed: "14", "3.2"
    page: int


def parse(text: str, source: str = "numbering.tsv") -> dict[str, Label]:
    """Rows ``label<TAB>kind<TAB>number<TAB>page``; ``#`` lines are comments."""
    out: dict[str, Label] = {}
    for k, line in enumerate(text.splitlines(), start=1):
        if not line.strip() or line.startswith("#"):
            continue
        parts = line.split("\t")
        if len(parts) != 4:
            raise ValueError(f"{source}: line {k}: expected 4 tab-separated fields, got {len(parts)}")
        out[parts[0]] = Label(parts[0], parts[1], parts[2], int(parts[3]))
    return out


@lru_cache(maxsize=None)
def labels(path: Path = NUMBERING) -> dict[str, Label]:
    return parse(Path(path).read_text(encoding="utf-8"), str(path))


def number(label: str) -> str:
    """Compiled number of ``label``: ``number("closed-sys2") == "14"``."""
    return labels()[label].number


def eq(label: str) -> str:
    """``"Eq. (14)"`` for ``closed-sys2``."""
    return f"Eq. ({number(label)})"


def fig_number(case: str, quantity: str) -> int | None:
    """Compiled figure number of a result figure (``quantity`` in df, dPtie, eig), None if not in the paper."""
    lab = RESULT_FIGURES.get((case, quantity))
    return int(number(lab)) if lab else None


def numbers(kind: str) -> set[str]:
    return {v.number for v in labels().values() if v.kind == kind}


# --------------------------------------------------------------------------- checking references in our text

import re  # noqa: E402

_NUM = r"\((\d+)\)"
_SEP = r"\s*(?:-|–|to|and|,|, and)\s*"
#: "Eq. (14)", "Eqs. (27)-(29)", "LMI (22)", "LMIs (27), (28), and (29)", "Equation (10)"
EQ_REF = re.compile(r"\b(?:Eqs?\.|Equations?|LMIs?|BMI)\s*" + _NUM + r"((?:" + _SEP + _NUM + r")*)")
#: "Fig. 3", "Figs. 4-5", "Figures 4 - 5", "Fig. 3 to Fig. 8"
FIG_REF = re.compile(r"\b(?:Figs?\.|Figures?)\s*(\d+)((?:\s*(?:-|–|to|and|,)\s*(?:Figs?\.\s*)?\d+)*)\b")
#: What a reference is about, from the words nearest to it -> the labels it must point to.
#: Equations: nearest keyword wins; figures: quantity and case.
EQ_TOPICS = [
    # the composite form of the plant, observers, controllers is not the composite loop
    (r"composite(?! form| matri| n-area| model)|closed-loop system|closed loop system|closed-sys2|g_\{?z_?c ?d\}?"
     r"|h-inf|hinf|h_inf|h-infinity|certif", ("closed-sys2",)),
    (r"\blmis? (?:of|in)\b", ("theorem2 eq1", "theorem3 eq1", "theorem3 eq2", "theorem3 eq3")),
    (r"theorem 1|theorem1|\bbmi\b", ("theorem1 eq1",)),
    (r"theorem 2|theorem2", ("theorem2 eq1",)),
    (r"theorem 3|theorem3|strip (?:lmis?|of eq|conditions?|inequalit)", ("theorem3 eq1", "theorem3 eq2",
                                                                            "theorem3 eq3")),
    (r"cond[1-4]", ("cond1", "cond2", "cond3", "cond4")),
    (r"error dynamics|estimation error", ("error dynamic1",)),
    (r"\bplant\b|power system model|state-space model", ("sys i", "sys")),
    (r"dv/dt|\bv_?dot\b|dissipation inequality", ("dot Vx", "dot Ve", "dot Ve 2", "J")),
]
#: Without topic words, the kind of inequality still says which it is: the only BMI is Theorem 1's (15);
#: the LMIs are Theorem 2's (22) and Theorem 3's (27)-(29).
PREFIX_TOPICS = {"bmi": ("theorem1 eq1",), "lmi": ("theorem2 eq1", "theorem3 eq1", "theorem3 eq2", "theorem3 eq3"),
                 "lmis": ("theorem2 eq1", "theorem3 eq1", "theorem3 eq2", "theorem3 eq3")}
FIG_TOPICS = [(r"eigenvalue", "eig"), (r"frequency|\\delta f|delta f|\bdf\b", "df"),
              (r"tie-line|tie line|dptie|p_?tie", "dPtie")]
_CASE = re.compile(r"case\s*([12])\b")
WINDOW_BEFORE, WINDOW_AFTER = 70, 40


def _nums(first: str, rest: str, pattern: str) -> list[int]:
    out = [int(first)] + [int(x) for x in re.findall(pattern, rest)]
    if len(out) == 2 and re.search(r"-|–|to", rest):
        out = list(range(out[0], out[1] + 1))     # a range names every number in it
    return out


def _closest(window: str, at: int, end: int, topics) -> tuple[int, object] | None:
    best = None
    for rx, target in topics:
        for m in re.finditer(rx, window):
            # words before a reference usually describe it ("the composite loop of Eq. (14)"); words
            # after it count at three times their distance
            d = at - m.end() if m.end() <= at else 3 * (m.start() - end) if m.start() >= end else 0
            if best is None or abs(d) < best[0]:
                best = (abs(d), target)
    return best


def _nearest(window: str, at: int, end: int, topics) -> tuple[int, object] | None:
    """The topic whose words lie nearest the reference ``window[at:end]``. A parenthesis right after
    the reference ("Fig. 3 (Case 1 eigenvalues)") describes it, so its words win."""
    m = re.match(r"\s*\(([^)]*)\)?", window[end:])
    if m:
        hit = _closest(m.group(1), 0, 0, topics)
        if hit:
            return hit
    return _closest(window, at, end, topics)


def check_references(text: str, source: str = "<text>") -> list[str]:
    """Every "Eq. (n)" / "Fig. n" in ``text`` that names no label of the compiled paper, or names the
    wrong one for what the words beside it describe (e.g. the composite loop cited as 13: it is 14).
    One line per problem: ``source:line: reference: problem``."""
    eqs, figs = numbers("equation"), numbers("figure")
    out = []
    for k, line in enumerate(text.splitlines(), start=1):
        low = line.lower()
        for m in EQ_REF.finditer(line):
            ns = _nums(m.group(1), m.group(2) or "", _NUM)
            ref = m.group(0)
            bad = [n for n in ns if str(n) not in eqs]
            if bad:
                out.append(f"{source}:{k}: {ref!r}: no equation ({bad[0]}) in the compiled paper")
                continue
            lo = max(0, m.start() - WINDOW_BEFORE)
            # the words around the reference, without its own prefix word ("LMI", "Eq.")
            window = low[lo:m.start()] + " " * (m.end() - m.start()) + low[m.end():m.end() + WINDOW_AFTER]
            hit = _nearest(window, m.start() - lo, m.end() - lo, EQ_TOPICS)
            prefix = ref.split("(")[0].strip().lower()
            if hit is None and prefix in PREFIX_TOPICS:
                hit = (0, PREFIX_TOPICS[prefix])
            if hit:
                allowed = {int(number(lab)) for lab in hit[1]}
                if not set(ns) <= allowed:
                    want = ", ".join(f"({n})" for n in sorted(allowed))
                    out.append(f"{source}:{k}: {ref!r} next to '{hit[1][0]}' words: expected {want}")
        for m in FIG_REF.finditer(line):
            ns = _nums(m.group(1), m.group(2) or "", r"(\d+)")
            ref = m.group(0)
            bad = [n for n in ns if str(n) not in figs]
            if bad:
                out.append(f"{source}:{k}: {ref!r}: no Fig. {bad[0]} in the compiled paper")
                continue
            if len(ns) != 1:
                if {1, 2} & set(ns):   # the result figures are 3 to 8; the first two are the model diagrams
                    out.append(f"{source}:{k}: {ref!r}: a range of result figures is within Figs. 3-8")
                continue
            lo = max(0, m.start() - WINDOW_BEFORE)
            window = low[lo:m.end() + WINDOW_AFTER]
            hit = _nearest(window, m.start() - lo, m.end() - lo, FIG_TOPICS)
            if hit:
                cases = set(_CASE.findall(window)) or {"1", "2"}
                allowed = {fig_number(f"case{c}", hit[1]) for c in cases}
                if ns[0] not in allowed:
                    out.append(f"{source}:{k}: {ref!r} next to '{hit[1]}' words: expected Fig. "
                               + " or ".join(str(n) for n in sorted(allowed)))
    return out
