"""The paper's result figures, redrawn from the archive and the eigenvalue table only.

Numbered as in the compiled paper (:mod:`pipeline.paper.numbering`). Case 1:
Fig. 3 (eigenvalues), Fig. 4 (frequency deviations Delta f_i, Hz),
Fig. 5 (tie-line deviations Delta P_tie,i, pu). Case 2: Figs. 6, 7, 8 likewise,
with Theorem 3's strips (Eqs. (27)-(29)) shaded. The deviation figures add,
per load step (read from the archive's d), a panel of the 20 s around it.
Two figures the paper does not draw are added per case: the transient
control effort u_i - d_i (pu; u_i tends to the load d_i after each step, so
u_i itself is mostly what every design must supply) and the estimation error
e_i(t) = x_i - xhat_i (Eq. (10)) of the states the observer must estimate,
dPm_i and dPv_i (y_i = [df_i, dPtie_i, int ACE_i] is measured).

Every design present is drawn: "printed gains (simulated here)" are the
paper's printed K_i, L_i simulated by this pipeline (the paper's own images
are not in its source), "our integrated design" and "separated baseline" are
our syntheses; any other design name in the archive gets a neutral style.
Curves come from ``timeseries.mcap`` via :mod:`pipeline.simulation.archive`,
eigenvalues from ``eigenvalues.csv``; nothing is simulated or recomputed here.

The eigenvalue map has a symlog real axis (linear within |Re| < 0.1 1/s), so
the slow modes that set the response are not squashed by the fast observer
poles near -1000; it shows the per-area systems (A_i - B_i K_i, Phi_i) beside
the interconnected control system A - BK + Delta A (Eq. (13) with e = 0) and
the composite matrix of Eq. (14) (diag Phi_i needs no panel of its own: its
eigenvalues are the per-area Phi_i's), with the conserved tie-line mode
(eigenvalue 0 for every gain) marked.

Each curve's Line2D carries a ``gid`` naming its source (topic and field, or
design/scope/system) so tests can compare the plotted data with the archive.
Legends sit outside the axes. Output is deterministic: fixed SVG hash salt,
no dates in the metadata.
"""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402

from ..paper import numbering as paper  # noqa: E402
from ..infra.plotting import RC, design_style, label, save  # noqa: E402
from ..paper.cases import Case  # noqa: E402

FIG_DIR = "figures"
#: Per-area eigenvalues are drawn as the area number itself, so they cannot be mistaken for a design marker.
AREA_MARKERS = tuple(f"${k}$" for k in range(1, 10))
SIGNAL_LABEL = {"df": (r"$\Delta f_{%d}$ (Hz)", "Frequency deviation"),
                "dPtie": (r"$\Delta P_{tie,%d}$ (pu)", "Tie-line power deviation"),
                "u": (r"$u_{%d}$ (pu)", "Control effort"),
                "u_minus_d": (r"$(u - d)_{%d}$ (pu)", "Transient control effort"),
                "df_err": (r"$e_{\Delta f,%d}$ (Hz)", "Estimation error"),
                "dPtie_err": (r"$e_{\Delta P_{tie},%d}$ (pu)", "Estimation error"),
                "dPm_err": (r"$e_{\Delta P_{m},%d}$ (pu)", "Estimation error"),
                "dPv_err": (r"$e_{\Delta P_{v},%d}$ (pu)", "Estimation error")}
#: The states the observers must estimate: y_i = [df_i, dPtie_i, int ACE_i] is measured (model.py), so the
#: errors that show what an observer does are those of dPm_i and dPv_i.
UNMEASURED_ERRORS = ["dPm_err", "dPv_err"]
#: Zoom panels of the deviation figures: this long a window per load step (s), starting this much before it.
ZOOM, ZOOM_BEFORE = 20.0, 1.0
#: Below this |Re| (1/s) the symlog axis is linear.
LINTHRESH = 0.1
#: Files of one case: key -> stem; the result figures carry the compiled paper number.
EXTRA = {"u": "control_effort", "err": "estimation_error"}
PAPER_STEMS = {"eig": "eigenvalues", "df": "frequency_deviation", "dPtie": "tie_line_deviation"}


def _topics_by_design(frames: dict[str, pd.DataFrame]) -> dict[str, list[str]]:
    out: dict[str, list[str]] = {}
    for name in frames:
        out.setdefault(name.split("/")[1], []).append(name)
    return out


def _area(topic_name: str) -> int:
    return int(topic_name.rsplit("area", 1)[1])


def _legend_below(fig, handles, ncol=None) -> None:
    """One legend for the whole figure, under the axes, so it never covers data."""
    # three columns at most: four long design names in one row ran off a 7-inch figure
    fig.legend(handles=handles, loc="lower center", ncol=ncol or min(len(handles), 3), fontsize=7,
               frameon=False, bbox_to_anchor=(0.5, 0.0))


def _design_handles(designs: list[str], lines: bool = True) -> list:
    out = []
    for d in designs:
        st = design_style(d, designs)
        if lines:
            out.append(Line2D([], [], color=st["color"], ls=st["ls"], lw=st["lw"], label=label(d)))
        else:
            out.append(Line2D([], [], color=st["color"], ls="none", marker=st["marker"], mfc="none",
                              label=label(d)))
    return out


def load_steps(frames: dict[str, pd.DataFrame]) -> list[float]:
    """Times (s) at which any area's load d_i changes, read from the archive (the first design's topics:
    every design is simulated under the same loads)."""
    by_design = _topics_by_design(frames)
    first = next(iter(by_design.values()), [])
    times: set[float] = set()
    for name in first:
        f = frames[name]
        d, t = f["d"].to_numpy(), f["t"].to_numpy()
        times.update(float(x) for x in t[np.flatnonzero(np.diff(d) != 0) + 1])
    return sorted(times)


def _zoom_window(t_step: float, t_end: float) -> tuple[float, float]:
    return t_step - ZOOM_BEFORE, min(t_step - ZOOM_BEFORE + ZOOM, t_end)


def timeseries_figure(frames: dict[str, pd.DataFrame], signals: list[str], title: str, zoom: bool = False):
    """One row per area, one column per signal, one curve per design, against time (s). ``zoom``: one more
    column per load step (one signal only), the ZOOM seconds around it, so a peak that lasts a second is not
    a spike on a 300 s axis; its curves are the archive's samples in that window (gid ``topic:signal@k``)."""
    by_design = _topics_by_design(frames)
    designs = list(by_design)
    n_areas = max(_area(t) for t in frames)
    steps = load_steps(frames) if zoom else []
    t_end = max(float(f["t"].iloc[-1]) for f in frames.values())
    n_cols = len(signals) + len(steps)
    width = (7.0 if len(signals) == 1 else 9.0) + 1.9 * len(steps)
    fig = plt.figure(figsize=(width, 1.9 * n_areas + 1.1 + (0.2 if steps else 0.0)))
    gs = fig.add_gridspec(n_areas, n_cols, width_ratios=[2.6] * len(signals) + [1.0] * len(steps))
    axes = np.empty((n_areas, n_cols), dtype=object)
    for i in range(n_areas):
        for j in range(n_cols):
            share = axes[0, j] if i else None
            axes[i, j] = fig.add_subplot(gs[i, j], sharex=share)
    for design, topics in by_design.items():
        st = design_style(design, designs)
        for name in sorted(topics, key=_area):
            f = frames[name]
            t = f["t"].to_numpy()
            for j, sig in enumerate(signals):
                y = f[sig].to_numpy()
                axes[_area(name) - 1, j].plot(t, y, color=st["color"], ls=st["ls"], lw=st["lw"],
                                              label=label(design), gid=f"{name}:{sig}")
            for k, ts in enumerate(steps, start=1):
                lo, hi = _zoom_window(ts, t_end)
                w = (t >= lo) & (t <= hi)
                axes[_area(name) - 1, len(signals) + k - 1].plot(
                    t[w], f[signals[0]].to_numpy()[w], color=st["color"], ls=st["ls"], lw=st["lw"],
                    gid=f"{name}:{signals[0]}@{k}")
    for i in range(n_areas):
        for j in range(n_cols):
            ax = axes[i, j]
            sig = signals[min(j, len(signals) - 1)]
            if j < len(signals):
                ax.set_ylabel(SIGNAL_LABEL[sig][0] % (i + 1))
                for ts in steps:     # where the zoom panels look
                    ax.axvline(ts, color="0.6", lw=0.5, ls=":", zorder=0)
            else:
                k = j - len(signals) + 1
                ax.set_xlim(*_zoom_window(steps[k - 1], t_end))
                ax.tick_params(labelsize=7)
                if i == 0:
                    ax.set_title(f"step {k}: t = {steps[k - 1]:g} s", fontsize=8)
            ax.grid(True, lw=0.3, alpha=0.6)
            ax.axhline(0.0, color="k", lw=0.4)
            if i < n_areas - 1:
                ax.tick_params(labelbottom=False)
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    if steps:
        axes[0, 0].set_title(f"whole run; right: {ZOOM:g} s around each load step (dotted lines)", fontsize=8)
    fig.suptitle(title)
    legend_room = 0.06 if len(designs) <= 3 else 0.085                        # room for a second legend row
    if steps:
        # fixed margins (inches): tight_layout measures every tick label of every panel, 3 s for the 15
        # panels of a Case 2 figure, against milliseconds here, and the panels' labels are alike
        w, h = fig.get_size_inches()
        fig.subplots_adjust(left=0.85 / w, right=1 - 0.12 / w, top=1 - 0.62 / h, bottom=legend_room + 0.42 / h,
                            wspace=0.32, hspace=0.12)
    else:
        fig.tight_layout(rect=(0, legend_room, 1, 1))
    _legend_below(fig, _design_handles(designs))
    return fig


def deviation_figure(frames: dict[str, pd.DataFrame], signal: str, title: str, zoom: bool = False):
    return timeseries_figure(frames, [signal], title, zoom=zoom)


def with_transient_effort(frames: dict[str, pd.DataFrame]) -> dict[str, pd.DataFrame]:
    """The frames with u - d (column ``u_minus_d``): u_i tends to d_i after every step, so u itself is
    mostly the load every design must supply, and u - d is the part the designs choose."""
    return {k: f.assign(u_minus_d=f["u"] - f["d"]) for k, f in frames.items()}


def _strip(part: pd.DataFrame):
    s = part[["strip_low", "strip_high"]].dropna()
    return None if s.empty else (float(s.iloc[0, 0]), float(s.iloc[0, 1]))


def _panels() -> list[tuple[str, str, str]]:
    """(scope selector, system, title) of the eigenvalue figure's four panels, in axes order. The global
    observer diag(Phi_i) is block diagonal, so its eigenvalues are the per-area ones: the lower right
    panel shows the composite matrix of Eq. (14) instead, the loop the paper simulates."""
    return [("area", "controller", r"control system $A_i - B_i K_i$"),
            ("global", "controller", r"interconnected $A - BK + \Delta A$ (Eq. (%s), $e = 0$)"
             % paper.number("closed-sys1")),
            ("area", "observer", r"observer $\Phi_i$"),
            ("composite", "closed_loop", r"composite closed loop, Eq. (%s): states $(x, e)$"
             % paper.number("closed-sys2"))]


def eigen_figure(eig: pd.DataFrame, title: str):
    """Eigenvalues in the complex plane: per area (left: A_i - B_i K_i, Phi_i), the interconnected
    control system A - BK + Delta A (upper right) and the composite matrix of Eq. (14) (lower right);
    colour = design, marker = area number (per-area panels). Strips a < Re < b of Theorem 3 shaded
    where the case has one (the composite panel: their union); the conserved tie-line mode circled."""
    designs = list(dict.fromkeys(eig["design"]))
    fig, axes = plt.subplots(2, 2, figsize=(9.5, 6.6), squeeze=False)
    reals = eig.loc[eig["scope"].str.startswith("area") | eig["scope"].isin(["global", "composite"]), "real"].abs()
    left = -10 ** np.ceil(np.log10(max(float(reals.max()), 1.0) * 1.2))
    extra = []
    strip_seen = conserved_seen = False
    for k, (scope_sel, system, ttl) in enumerate(_panels()):
        ax = axes.flat[k]
        in_scope = eig["scope"].str.startswith("area") if scope_sel == "area" else eig["scope"] == scope_sel
        part = eig[in_scope & (eig["system"] == system)]
        strip = _strip(part)
        if strip:
            ax.axvspan(*strip, color="0.85", alpha=0.8, lw=0, zorder=0)
            strip_seen = strip_seen or strip
        for d in designs:
            st = design_style(d, designs)
            sub = part[part["design"] == d]
            for scope in dict.fromkeys(sub["scope"]):
                g = sub[sub["scope"] == scope]
                mk = AREA_MARKERS[(int(scope[4:]) - 1) % len(AREA_MARKERS)] if scope.startswith("area") \
                    else st["marker"]
                ax.plot(g["real"].to_numpy(), g["imag"].to_numpy(), ls="none", marker=mk, mfc="none", ms=6 if scope.startswith("area") else 5,
                        mew=0.6 if scope.startswith("area") else 0.9, color=st["color"], gid=f"{d}/{scope}/{system}")
            cons = sub[sub["mode"].astype(str) == "conserved_tie_sum"]
            if not cons.empty:
                conserved_seen = True
                ax.plot(cons["real"].to_numpy(), cons["imag"].to_numpy(), ls="none", marker="o", ms=13,
                        mfc="none", mec="k", mew=0.8, zorder=5)
        ax.set_xscale("symlog", linthresh=LINTHRESH, linscale=0.6)
        ax.set_xlim(left, LINTHRESH * 0.6)
        ax.set_title(ttl, fontsize=9)
        ax.set_xlabel(r"Re $\lambda$ (1/s, symlog: linear for |Re| < %g)" % LINTHRESH)
        ax.set_ylabel(r"Im $\lambda$ (rad/s)")
        ax.axvline(0.0, color="k", lw=0.4)
        ax.axhline(0.0, color="k", lw=0.4)
        ax.grid(True, lw=0.3, alpha=0.6)
    n_areas = max([int(s[4:]) for s in eig["scope"] if str(s).startswith("area")] or [0])
    extra += [Line2D([], [], color="0.4", ls="none", marker=AREA_MARKERS[k % len(AREA_MARKERS)], mfc="none",
                     label=f"area {k + 1}") for k in range(n_areas)]
    if strip_seen:
        extra.append(Patch(color="0.85", label="Theorem 3 strip a < Re < b (composite panel: their union)"))
    if conserved_seen:
        extra.append(Line2D([], [], ls="none", marker="o", ms=9, mfc="none", mec="k",
                            label=r"conserved tie-line mode ($\lambda = 0$ for every gain)"))
    fig.suptitle(title)
    fig.tight_layout(rect=(0, 0.09, 1, 1))
    _legend_below(fig, _design_handles(designs, lines=False) + extra, ncol=4)
    return fig


def figure_names(case: Case) -> dict[str, str]:
    """File stems of one case's figures: ``fig<compiled number>_<what>`` for the paper's result
    figures (``fig3_eigenvalues`` for Case 1), ``<case>_<what>`` for the others."""
    out = {}
    for key, stem in PAPER_STEMS.items():
        n = paper.fig_number(case.name, key)
        out[key] = f"fig{n}_{stem}" if n else f"{case.name}_{stem}"
    out.update({k: f"{case.name}_{v}" for k, v in EXTRA.items()})
    return out


def _case_title(name: str) -> str:
    return f"Case {name[4:]}" if name.startswith("case") and name[4:].isdigit() else name


def _title(case: Case, key: str, text: str) -> str:
    n = paper.fig_number(case.name, key)
    prefix = f"Fig. {n} (redrawn here): " if n else "" if key in PAPER_STEMS else "Not in the paper: "
    return f"{prefix}{text}, {_case_title(case.name)}"


def build(case: Case, frames: dict[str, pd.DataFrame], eig: pd.DataFrame) -> dict[str, object]:
    """All figures of one case, as matplotlib Figures keyed like ``figure_names``."""
    with plt.rc_context(RC):
        return {"eig": eigen_figure(eig, _title(case, "eig", "Eigenvalues of the control systems and observers")),
                "df": deviation_figure(frames, "df", _title(case, "df", SIGNAL_LABEL["df"][1]), zoom=True),
                "dPtie": deviation_figure(frames, "dPtie", _title(case, "dPtie", SIGNAL_LABEL["dPtie"][1]),
                                          zoom=True),
                "u": deviation_figure(with_transient_effort(frames), "u_minus_d",
                                      _title(case, "u", "transient control effort $u_i - d_i$ "
                                             "($u_i = -K_i \\hat x_i$ tends to the load $d_i$)")),
                "err": timeseries_figure(frames, UNMEASURED_ERRORS,
                                         _title(case, "err", "estimation error $e_i = x_i - \\hat x_i$ of the "
                                                "unmeasured states"))}


def run(case: Case, outdir: Path) -> list[Path]:
    """Stage: ``timeseries.mcap`` + ``eigenvalues.csv`` -> ``figures/*.png, *.svg``."""
    from ..simulation.archive import ARCHIVE_NAME, read_topics

    outdir = Path(outdir)
    frames = read_topics(outdir / ARCHIVE_NAME)
    eig = pd.read_csv(outdir / "eigenvalues.csv")
    names = figure_names(case)
    # Stale names (an older numbering) must not linger beside the new ones and reach the report.
    keep = {f"{n}.{e}" for n in names.values() for e in ("png", "svg")}
    for old in (outdir / FIG_DIR).glob("fig*_*.*"):
        if old.name not in keep and old.suffix in (".png", ".svg") and old.stem.split("_", 1)[1] in PAPER_STEMS.values():
            old.unlink()
    written = []
    with plt.rc_context(RC):
        figs = build(case, frames, eig)
        for key, fig in figs.items():
            written += save(fig, outdir / FIG_DIR / names[key])
            plt.close(fig)
    return written
