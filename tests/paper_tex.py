"""Parse the gain matrices printed in Section 4 of the paper's LaTeX source.

Used only by the transcription test: the paper lives beside the checkout in
``../shared/paper`` and its text is never copied into the project.
"""
from __future__ import annotations

import re
from pathlib import Path

PAPER = Path(__file__).resolve().parents[2] / "shared" / "paper" / "zhao_lan_integrated_lfc.tex"

_NUM = re.compile(r"-?\d+(?:\.\d+)?")
# "$K_1 = [...]$", "$K_1 = 10^3\times[...]$", "$N_1 = \left[\AR{ccccc} ... \AN\right]$"
_GAIN = re.compile(
    r"(?P<name>[KNGHL])_(?P<area>\d)\s*=\s*(?P<scale>10\^3\s*\\times\s*)?"
    r"(?P<body>\[[^\]]*\]|\\left\[\\AR\{c+\}.*?\\AN\\right\])",
    re.S,
)


def case_sections(tex: str) -> dict[str, str]:
    """The text of Section 4.1 (Case 1) and Section 4.2 (Case 2)."""
    i1 = tex.index(r"\subsection{Case 1")
    i2 = tex.index(r"\subsection{Case 2")
    i3 = tex.index(r"\section{Conclusion")
    return {"case1": tex[i1:i2], "case2": tex[i2:i3]}


def _rows(body: str) -> list[list[str]]:
    if body.startswith("["):
        return [_NUM.findall(body)]
    inner = re.sub(r"^\\left\[\\AR\{c+\}|\\AN\\right\]$", "", body.strip())
    rows = [r for r in inner.split(r"\\") if r.strip()]
    return [_NUM.findall(r) for r in rows]


def parse_gains(section: str) -> dict[tuple[str, int], dict]:
    """Map (matrix, area) -> {"rows": printed number strings, "scale": 1 or 1000}."""
    out = {}
    for m in _GAIN.finditer(section):
        key = (m["name"], int(m["area"]))
        out[key] = {"rows": _rows(m["body"]), "scale": 1000.0 if m["scale"] else 1.0}
    return out


def load() -> dict[str, dict]:
    tex = PAPER.read_text()
    return {case: parse_gains(text) for case, text in case_sections(tex).items()}
