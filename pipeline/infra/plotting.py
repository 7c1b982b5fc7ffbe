"""One look for every figure of the package: the Agg backend, the rc settings, the legend text and
line style of each design, and the deterministic, atomic PNG + SVG writer.

Here, below every layer that draws (``report.figures`` for the paper's Figs. 3-8,
``studies.plots`` for the studies), so the studies need not import the report to look like it.
Output is deterministic: a fixed SVG hash salt, no dates in the metadata.
"""
from __future__ import annotations

import io
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

from .artifacts import write_bytes  # noqa: E402

#: Legend text per design: what each curve is, not where its gains come from.
LEGEND = {"published": "printed gains (simulated here)", "integrated": "our integrated design",
          "separated": "separated baseline",
          "integrated_at_separated_gamma": "our integrated design at the baseline's gamma",
          "integrated_coupled": "our integrated design, interactions kept",
          "separated_matched": "separated baseline at matched effort"}
STYLE = {"published": dict(color="0.25", ls="--", lw=1.1, marker="x"),
         "integrated": dict(color="C0", ls="-", lw=1.2, marker="o"),
         "separated": dict(color="C3", ls="-.", lw=1.2, marker="s")}
#: Styles handed out, in order, to designs that have none of their own.
OTHER_STYLES = (dict(color="C2", ls=":", lw=1.2, marker="^"), dict(color="C4", ls=(0, (5, 1)), lw=1.2, marker="v"),
                dict(color="C1", ls=(0, (3, 1, 1, 1)), lw=1.2, marker="D"), dict(color="C5", ls=":", lw=1.2, marker="P"))
RC = {"svg.hashsalt": "zhao-lan-lfc", "svg.fonttype": "path", "figure.dpi": 100, "savefig.dpi": 130,
      "font.size": 9}


def label(design: str) -> str:
    """The legend text of ``design`` (its name with spaces when it has none)."""
    return LEGEND.get(design, design.replace("_", " "))


def design_style(design: str, order: list[str] | None = None) -> dict:
    """Line style of ``design``; a design without one of its own gets the next of OTHER_STYLES in
    the order the designs of the figure are drawn, so two such designs never share a style."""
    if design in STYLE:
        return STYLE[design]
    others = [d for d in (order or [design]) if d not in STYLE]
    return OTHER_STYLES[others.index(design) % len(OTHER_STYLES)] if design in others else OTHER_STYLES[0]


def save(fig, stem: Path) -> list[Path]:
    """PNG and SVG beside each other, atomically, without dates (deterministic bytes)."""
    out = []
    for ext, meta in (("png", {"Software": None}), ("svg", {"Date": None, "Creator": None})):
        buf = io.BytesIO()
        fig.savefig(buf, format=ext, metadata=meta)
        out.append(write_bytes(stem.with_suffix(f".{ext}"), buf.getvalue()))
    return out
