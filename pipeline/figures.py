"""The paper's figures, redrawn from the archive and the eigenvalue table only.

Case 1: Fig. 2 (frequency deviations df_i, Hz), Fig. 3 (tie-line deviations
dPtie_i, pu), Fig. 4 (eigenvalues of the control systems A_i - B_i K_i and
observers Phi_i). Case 2: Figs. 5, 6, 7 likewise, with Theorem 3's strips
shaded. Every design present is drawn (published gains, and the integrated
and separated designs once synthesised). Curves come from
``timeseries.mcap`` via :mod:`pipeline.archive`, eigenvalues from
``eigenvalues.csv``; nothing is simulated or recomputed here.

Each curve's Line2D carries a ``gid`` naming its source (topic and field, or
design/scope/system) so tests can compare the plotted data with the archive.
Output is deterministic: fixed SVG hash salt, no dates in the metadata.
"""
from __future__ import annotations

import io
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402

from .artifacts import write_bytes  # noqa: E402
from .cases import Case  # noqa: E402

FIG_DIR = "figures"
#: Paper figure numbers per case: (frequency, tie line, eigenvalues).
PAPER_FIGURES = {"case1": (2, 3, 4), "case2": (5, 6, 7)}
STYLE = {"published": dict(color="0.35", ls="--", lw=1.0, marker="x"),
         "integrated": dict(color="C0", ls="-", lw=1.2, marker="o"),
         "separated": dict(color="C3", ls="-", lw=1.2, marker="s")}
_OTHER = dict(color="C2", ls=":", lw=1.0, marker="^")
AREA_COLORS = ("C0", "C1", "C2", "C4", "C5", "C6")
RC = {"svg.hashsalt": "zhao-lan-lfc", "svg.fonttype": "path", "figure.dpi": 100, "savefig.dpi": 150,
      "font.size": 9}
SIGNAL_LABEL = {"df": (r"$\Delta f_{%d}$ (Hz)", "Frequency deviation"),
                "dPtie": (r"$\Delta P_{tie,%d}$ (pu)", "Tie-line power flow deviation")}


def _style(design: str) -> dict:
    return STYLE.get(design, _OTHER)


def _topics_by_design(frames: dict[str, pd.DataFrame]) -> dict[str, list[str]]:
    out: dict[str, list[str]] = {}
    for name in frames:
        out.setdefault(name.split("/")[1], []).append(name)
    return out


def deviation_figure(frames: dict[str, pd.DataFrame], signal: str, title: str):
    """One panel per area, one curve per design: ``signal`` against time (s)."""
    by_design = _topics_by_design(frames)
    n_areas = max(len(v) for v in by_design.values())
    fig, axes = plt.subplots(n_areas, 1, sharex=True, figsize=(7.0, 2.1 * n_areas + 0.6), squeeze=False)
    for design, topics in by_design.items():
        st = _style(design)
        for name in sorted(topics, key=lambda s: int(s.rsplit("area", 1)[1])):
            i = int(name.rsplit("area", 1)[1])
            f = frames[name]
            ax = axes[i - 1, 0]
            ax.plot(f["t"].to_numpy(), f[signal].to_numpy(), color=st["color"], ls=st["ls"], lw=st["lw"],
                    label=design, gid=f"{name}:{signal}")
    for i, ax in enumerate(axes[:, 0], start=1):
        ax.set_ylabel(SIGNAL_LABEL[signal][0] % i)
        ax.grid(True, lw=0.3, alpha=0.6)
        ax.axhline(0.0, color="k", lw=0.4)
        ax.legend(loc="upper right", fontsize=7, frameon=False)
    axes[-1, 0].set_xlabel("time (s)")
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def eigen_figure(eig: pd.DataFrame, title: str):
    """Eigenvalues of the per-area control systems (A_i - B_i K_i) and observers
    (Phi_i) in the complex plane, per design (marker) and area (colour); a
    strip a < Re < b of Theorem 3, where the case has one, is shaded."""
    fig, axes = plt.subplots(1, 2, figsize=(9.0, 3.8))
    panels = (("controller", "Control systems $A_i - B_i K_i$"), ("observer", r"Observers $\Phi_i$"))
    sub = eig[eig["scope"].str.startswith("area")]
    for ax, (system, label) in zip(axes, panels):
        part = sub[sub["system"] == system]
        strip = part[["strip_low", "strip_high"]].dropna()
        if not strip.empty:
            a, b = float(strip.iloc[0, 0]), float(strip.iloc[0, 1])
            ax.axvspan(a, b, color="0.85", alpha=0.7, lw=0, label=f"strip {a:g} < Re < {b:g}", zorder=0)
        for design in dict.fromkeys(part["design"]):
            st = _style(design)
            for scope in dict.fromkeys(part[part["design"] == design]["scope"]):
                rows = part[(part["design"] == design) & (part["scope"] == scope)]
                k = int(scope.removeprefix("area"))
                ax.plot(rows["real"].to_numpy(), rows["imag"].to_numpy(), ls="none", marker=st["marker"],
                        mfc="none", ms=6, color=AREA_COLORS[(k - 1) % len(AREA_COLORS)],
                        label=f"{design}, area {k}", gid=f"{design}/{scope}/{system}")
        ax.set_title(label)
        ax.set_xlabel(r"Re $\lambda$ (1/s)")
        ax.set_ylabel(r"Im $\lambda$ (rad/s)")
        ax.axvline(0.0, color="k", lw=0.4)
        ax.axhline(0.0, color="k", lw=0.4)
        ax.grid(True, lw=0.3, alpha=0.6)
        ax.legend(fontsize=6, frameon=False, loc="best")
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def save(fig, stem: Path) -> list[Path]:
    """PNG and SVG beside each other, atomically, without dates (deterministic bytes)."""
    out = []
    for ext, meta in (("png", {"Software": None}), ("svg", {"Date": None, "Creator": None})):
        buf = io.BytesIO()
        fig.savefig(buf, format=ext, metadata=meta)
        out.append(write_bytes(stem.with_suffix(f".{ext}"), buf.getvalue()))
    return out


def figure_names(case: Case) -> dict[str, str]:
    nums = PAPER_FIGURES.get(case.name)
    tag = (lambda k, s: f"fig{nums[k]}_{s}") if nums else (lambda k, s: f"{case.name}_{s}")
    return {"df": tag(0, "frequency_deviation"), "dPtie": tag(1, "tie_line_deviation"),
            "eig": tag(2, "eigenvalues")}


def _title(case: Case, k: int, text: str) -> str:
    nums = PAPER_FIGURES.get(case.name)
    prefix = f"Fig. {nums[k]} (reproduced): " if nums else ""
    return f"{prefix}{text}: {case.name}"


def build(case: Case, frames: dict[str, pd.DataFrame], eig: pd.DataFrame) -> dict[str, object]:
    """All figures of one case, as matplotlib Figures keyed like ``figure_names``."""
    with plt.rc_context(RC):
        return {"df": deviation_figure(frames, "df", _title(case, 0, SIGNAL_LABEL["df"][1])),
                "dPtie": deviation_figure(frames, "dPtie", _title(case, 1, SIGNAL_LABEL["dPtie"][1])),
                "eig": eigen_figure(eig, _title(case, 2, "Eigenvalues of the control systems and observers"))}


def run(case: Case, outdir: Path) -> list[Path]:
    """Stage: ``timeseries.mcap`` + ``eigenvalues.csv`` -> ``figures/*.png, *.svg``."""
    from .archive import ARCHIVE_NAME, read_topics

    outdir = Path(outdir)
    frames = read_topics(outdir / ARCHIVE_NAME)
    eig = pd.read_csv(outdir / "eigenvalues.csv")
    names = figure_names(case)
    written = []
    with plt.rc_context(RC):
        figs = build(case, frames, eig)
        for key, fig in figs.items():
            written += save(fig, outdir / FIG_DIR / names[key])
            plt.close(fig)
    return written
