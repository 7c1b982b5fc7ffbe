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

NUMBERING = Path(__file__).resolve().parent.parent / "paper_cases" / "numbering.tsv"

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
    return parse(Path(path).read_text(), str(path))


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
