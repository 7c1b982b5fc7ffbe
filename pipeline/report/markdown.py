"""Small text helpers of the report: markdown tables, the volatile and copy markers, fragments read
from the case folders, CSVs read leniently, shortened cells, case titles and short design names.

Lines that change from run to run (timings, provenance) sit between a line ``<!-- volatile -->`` and
a line ``<!-- /volatile -->`` so the reference comparison can ignore them.
"""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pandas as pd

VOLATILE_OPEN, VOLATILE_CLOSE = "<!-- volatile -->", "<!-- /volatile -->"
_TIMING = re.compile(r"\b\d+(?:\.\d+)?\s?s (?:for|wall|per)\b|\bwall time\b|\bseconds\b", re.I)


def _cell(v, floatfmt: str) -> str:
    if isinstance(v, (float, np.floating)):
        return "" if np.isnan(v) else floatfmt.format(v)
    if v is None or (isinstance(v, float) and np.isnan(v)):
        return ""
    return str(v).replace("|", "\\|").replace("\n", " ")


def md_table(df: pd.DataFrame | None, floatfmt: str = "{:.4g}") -> str:
    if df is None or df.empty:
        return "_(none)_\n"
    cols = list(df.columns)
    out = ["| " + " | ".join(str(c).replace("|", "\\|") for c in cols) + " |", "|" + "---|" * len(cols)]
    for row in df.itertuples(index=False):
        out.append("| " + " | ".join(_cell(v, floatfmt) for v in row) + " |")
    return "\n".join(out) + "\n"


def copy_of(name: str, lines: list[str]) -> list[str]:
    """``lines`` (a table rendered verbatim from the CSV ``name``) between markers: ``compare`` checks
    the CSV itself with its own tolerances and masks the copy (pipeline.run.compare.COPY)."""
    return ["", f"<!-- copy of {name} -->", "", *lines, "", "<!-- /copy -->", ""]


def volatile(lines: list[str]) -> list[str]:
    """``lines`` wrapped in the markers the reference comparison skips."""
    return ["", VOLATILE_OPEN, "", *lines, "", VOLATILE_CLOSE, ""]


def read_fragment(path: Path, demote: int = 3) -> list[str]:
    """A markdown fragment with headings pushed down ``demote`` levels; lines quoting timings are volatile."""
    if not path.exists():
        return []
    out = []
    for line in path.read_text(encoding="utf-8").splitlines():
        line = "#" * demote + line if line.startswith("#") else line
        out += volatile([line]) if _TIMING.search(line) else [line]
    return out


def read_csv_or_none(path: Path) -> pd.DataFrame | None:
    try:
        return pd.read_csv(path) if path.exists() else None
    except (pd.errors.EmptyDataError, pd.errors.ParserError, UnicodeDecodeError):
        return None


def case_title(name: str) -> str:
    return f"Case {name[4:]}" if name.startswith("case") and name[4:].isdigit() else name


_NUM = re.compile(r"[-+]?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?")


def shorten(text: str, n: int = 90) -> str:
    """The first words of ``text`` up to ``n`` characters, every number counted as one character, then
    " ...": where a long cell is cut does not depend on how many digits its numbers print with
    (measured: "max peak ..." on one floating-point path, "max peak 0.00215 ..." on another, and the
    report's text no longer matched the reference's)."""
    text = str(text)
    width = len(_NUM.sub("0", text))
    if width <= n:
        return text
    out, used = [], 0
    for word in text.split(" "):
        w = len(_NUM.sub("0", word)) + (1 if out else 0)
        if used + w > n - 1:
            break
        out.append(word)
        used += w
    return " ".join(out) + " ..."


#: Design names short enough for a sentence of the Summary (the figures' legends are longer).
SHORT_NAME = {"published": "printed", "integrated": "integrated", "integrated_at_separated_gamma":
              "integrated at the baseline's gamma", "separated": "separated", "separated_matched":
              "separated at matched effort", "integrated_coupled": "integrated, interactions kept"}
