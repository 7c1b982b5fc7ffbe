"""Figures of the robustness and sensitivity studies (PNG + SVG, deterministic bytes).

Same conventions as the paper's figures (``pipeline.infra.plotting``): Agg backend, its rc settings
(fixed SVG hash salt, no dates in the metadata), written atomically through ``plotting.save``. Nothing is computed
here: every number drawn comes from the tables the studies write.
"""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.ticker import FuncFormatter, NullLocator  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402

from ..paper.cases import Case  # noqa: E402
from ..infra.plotting import LEGEND, RC, STYLE, save  # noqa: E402

#: Tick labels: short enough for four designs under one small panel.
TICK = {"published": "printed gains\n(simulated\nhere)", "integrated": "our\nintegrated", "separated": "separated\nbaseline",
        "integrated_at_separated_gamma": "integrated at\nbaseline's γ", "integrated_coupled": "integrated,\ninteractions kept",
        "separated_matched": "separated,\nmatched effort"}


def _color(design: str) -> str:
    return STYLE.get(design, {}).get("color", "C2")


def _box(ax, data: list[np.ndarray], names: list[str], ylabel: str, log: bool = False, bad: str = "unstable"):
    """Box plot (whiskers 5-95 %) of the finite values per design; the count of non-finite ones
    (``bad``: unstable, or not settled) goes into the design's tick label, not over the data.
    ``log``: a log axis when the finite values span more than a decade."""
    finite = [d[np.isfinite(d)] for d in data]
    pos = np.arange(1, len(names) + 1)
    keep = [k for k, f in enumerate(finite) if f.size]
    if keep:
        bp = ax.boxplot([finite[k] for k in keep], positions=pos[keep], widths=0.55, whis=(5, 95),
                        showfliers=True, flierprops=dict(ms=2, alpha=0.4), patch_artist=True)
        for patch, k in zip(bp["boxes"], keep):
            patch.set_facecolor(_color(names[k]))
            patch.set_alpha(0.35)
    labels = []
    for n, d in zip(names, data):
        n_bad = int(np.count_nonzero(~np.isfinite(d)))
        # count and word on two lines: "1000 unsettled" was wider than a box column and ran into the next label
        labels.append(TICK.get(n, n) + (f"\n{n_bad}\n{bad}" if n_bad else ""))
    ax.set_xticks(pos, labels, fontsize=6)
    ax.set_xlim(0.4, len(names) + 0.6)
    ax.set_ylabel(ylabel)
    allf = np.concatenate(finite) if finite else np.array([])
    if log and allf.size and allf.min() > 0 and allf.max() / allf.min() > 10:
        ax.set_yscale("log")
    ax.grid(True, axis="y", lw=0.3, alpha=0.6)


def robustness_figure(case: Case, mc: pd.DataFrame, table: pd.DataFrame, stem: Path) -> list[Path]:
    """Four panels: fraction stable (with the deterministic margin), and the distributions over
    the draws of peak |df| (first step), 2 % settling time (absolute band) and the H-inf norm."""
    names = list(table["design"])
    with plt.rc_context(RC):
        fig, axes = plt.subplots(1, 4, figsize=(12.8, 3.9), gridspec_kw={"width_ratios": [1.15, 1, 1, 1]})
        ax = axes[0]
        x = np.arange(len(names))
        ax.bar(x, table["fraction_stable"], color=[_color(n) for n in names], alpha=0.7, gid="fraction_stable")
        for k, r in enumerate(table.itertuples()):
            # short text: four designs share a small panel; "s" is explained in the title
            cap = "≥ " if r.margin_capped else ""
            ax.annotate(f"{r.fraction_stable:.3f}\ns {cap}{r.margin_s:.2f}", (k, r.fraction_stable),
                        ha="center", va="bottom", fontsize=6)
        ax.set_xticks(x, [TICK.get(n, n) for n in names], fontsize=6)
        ax.set_ylim(0, 1.18)
        ax.set_ylabel(f"fraction stable ({int(table['n_draws'].iloc[0])} draws)")
        ax.set_title("Stability (global loop); s = uniform\nscale margin over fixed directions", fontsize=7.5)
        by = {n: mc[mc["design"] == n] for n in names}
        _box(axes[1], [by[n]["peak_df"].to_numpy(float) for n in names], names, r"peak $|\Delta f|$ (Hz)")
        axes[1].set_title("Peak frequency deviation, first step", fontsize=8)
        _box(axes[2], [by[n]["settling"].to_numpy(float) for n in names], names, "2 % settling time (s)",
             bad="unsettled")
        axes[2].set_title("Settling, band = 2 % of printed peak\n(unsettled: unstable, or not in the window)",
                          fontsize=7.5)
        n_h = int(table["n_hinf"].iloc[0])
        _box(axes[3], [by[n].loc[by[n]["draw"] < n_h, "hinf"].to_numpy(float) for n in names], names,
             r"$\|G_{z_c d}\|_\infty$", log=True)
        axes[3].set_title(f"H-inf norm (first {n_h} draws)", fontsize=8)
        fig.suptitle(f"Robustness to Table 1 perturbations (M, D, T_ch, T_g ±30 %, R ±20 %, T_ij ±50 %), "
                     f"gains fixed: {case.name}", fontsize=9)
        fig.tight_layout()
        out = save(fig, Path(stem))
        plt.close(fig)
    return out


#: Verdict -> (colour, label) of the sensitivity figure's markers.
VERDICTS = {"integrated": ("#4c9be8", "integrated better"), "separated": ("#e8704c", "separated better"),
            "mixed": ("#8c8c8c", "mixed"), "not_comparable": ("#ffffff", "not comparable (uncertified)")}


def _finish_below(fig, handles, labels, title: str, stem) -> list[Path]:
    """Legend in four columns under the axes, the title, the layout, PNG + SVG; the figure closed."""
    fig.legend(handles, labels, loc="lower center", ncol=4, fontsize=7, frameon=False)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout(rect=(0, 0.09, 1, 1))
    out = save(fig, Path(stem))
    plt.close(fig)
    return out


def _ratio_axes(ax, xs: list[float], ratios: list[float]) -> None:
    """Log axes around the drawn ratios and 1, the line of equal ITAE, the side where integrated wins shaded."""
    vals = [r for r in ratios if np.isfinite(r) and r > 0] + [1.0]
    lo, hi = min(vals) / 1.6, max(vals) * 1.6
    ax.set_yscale("log")
    ax.set_ylim(lo, hi)
    ax.set_xscale("log")
    ax.axhspan(lo, 1.0, color=VERDICTS["integrated"][0], alpha=0.08, lw=0, zorder=0)
    ax.axhline(1.0, color="k", lw=0.6)
    ax.grid(True, which="both", lw=0.3, alpha=0.5)
    plain = FuncFormatter(lambda v, _: f"{v:g}")
    ax.yaxis.set_major_formatter(plain)
    # label the minor ticks 2, 3, 5 of every decade (the leading digit, also below 1: 0.2, 0.3, 0.5)
    ax.yaxis.set_minor_formatter(FuncFormatter(lambda v, _: f"{v:g}" if f"{v:.0e}"[0] in "235" else ""))
    ax.tick_params(axis="y", which="minor", labelsize=7)
    if xs:
        span = max(xs) / min(xs)
        pad = span ** 0.06 if span > 1 else 1.3
        ax.set_xlim(min(xs) / pad, max(xs) * pad)


def _ratio_line(ax, rows: pd.DataFrame, x: str, gid: str, **style) -> None:
    """ITAE ratio (integrated / separated) at the comparable cells, a marker per cell in its verdict's
    colour; the uncertified cells as crosses on the lower edge, where no ratio exists."""
    comp = rows[rows["verdict"] != "not_comparable"].sort_values(x)
    ax.plot(comp[x].to_numpy(float), comp["itae_ratio"].to_numpy(float), gid=gid, **style)
    for r in comp.itertuples():
        ax.plot([getattr(r, x)], [r.itae_ratio], ls="none", marker="o", ms=6, mec="k", mew=0.5,
                mfc=VERDICTS[r.verdict][0], zorder=4)
    nc = rows[rows["verdict"] == "not_comparable"]
    if len(nc):
        ax.plot(nc[x].to_numpy(float), np.full(len(nc), 0.03), ls="none", marker="x", ms=6, color="0.35",
                transform=ax.get_xaxis_transform(), clip_on=False, gid=f"{gid}/not_comparable")


#: Marker of each varied choice's cells, by axis, in the order of the axis's values in the table.
VARIED_MARKERS = {"observer_decay": ("<", ">"), "observer_weight": ("v", "^"), "outputs": ("s", "s"),
                  "formulation": ("D", "D"), "rule_steps": ("P", "P")}
#: Horizontal step (log2 of gamma) between a gamma's varied cells, drawn just right of it: the line's gammas
#: are 0.5 apart in log2, so up to 9 varied cells fit before the next.
VARIED_STEP = 0.05


def _varied_keys(varied: pd.DataFrame) -> list[tuple[str, str, str]]:
    """(axis, value, marker) of every varied choice, in the table's cell order."""
    keys, seen = [], {}
    for r in varied.sort_values("cell").itertuples() if "cell" in varied else varied.itertuples():
        k = (r.axis, str(r.value))
        if k not in seen:
            n = sum(1 for a, _ in seen if a == r.axis)
            ms = VARIED_MARKERS.get(r.axis, ("*",))
            seen[k] = ms[min(n, len(ms) - 1)]
            keys.append((*k, seen[k]))
    return keys


def _label(axis: str, value: str, rows: pd.DataFrame) -> str:
    if axis == "rule_steps" and "factor" in rows and len(rows):
        return f"{value} rule steps (the other cells {float(value) / float(rows['factor'].iloc[0]):.0f})"
    return {"observer_decay": f"observer_decay = {value} 1/s", "observer_weight": f"observer_weight = {value}",
            "outputs": f"C_x, C_e = {value}", "formulation": f"formulation: {value}"}.get(axis, f"{axis} = {value}")


def sensitivity_figure(case: Case, grid: pd.DataFrame, stem: Path) -> list[Path]:
    """The ITAE ratio integrated / separated (sum over areas and steps of |df|) against gamma on the gamma
    line (solid; the ratio of the largest peaks dashed), and every varied-choice cell at its gamma (a marker
    per choice, drawn just right of its gamma, ``VARIED_STEP``). Below 1 the integrated design has the lower
    ITAE; the verdict 'integrated better' needs that and a peak ratio <= 1 (fill colour = the cell's
    verdict); a cell that is not comparable has no ratio and is drawn on the lower edge (x on the line,
    a hollow grey marker for a varied cell)."""
    line = grid[grid["axis"] == "gamma"].sort_values("gamma")
    varied = grid[grid["axis"] != "gamma"]
    keys = _varied_keys(varied)
    with plt.rc_context(RC):
        fig, ax = plt.subplots(figsize=(9.0, 5.2))
        comp = line[line["verdict"] != "not_comparable"]
        vcomp = varied[varied["verdict"] != "not_comparable"]
        xs = list(line["gamma"]) + [g * 2 ** (VARIED_STEP * (len(keys) + 1)) for g in varied["gamma"]]
        _ratio_axes(ax, xs, list(comp["itae_ratio"]) + list(comp["peak_ratio"]) + list(vcomp["itae_ratio"]))
        ax.plot(comp["gamma"].to_numpy(float), comp["peak_ratio"].to_numpy(float), color="0.45", ls="--", lw=1.0,
                marker="^", ms=4, mfc="none", gid="peak_ratio/gamma")
        _ratio_line(ax, line, "gamma", "itae_ratio/gamma", color="C0", lw=1.4)
        handles = [Line2D([], [], color="C0", lw=1.4, marker="o", ms=5, mfc="w", mec="k", mew=0.5),
                   Line2D([], [], color="0.45", ls="--", lw=1.0, marker="^", ms=4, mfc="none")]
        labels = ["gamma line: ITAE ratio", "gamma line: peak ratio"]
        for j, (axis, value, marker) in enumerate(keys):
            rows = varied[(varied["axis"] == axis) & (varied["value"].astype(str) == value)]
            shift = 2 ** (VARIED_STEP * (j + 1))
            c = rows[rows["verdict"] != "not_comparable"]
            for r in c.itertuples():
                ax.plot([r.gamma * shift], [r.itae_ratio], ls="none", marker=marker, ms=6.5, mec="k", mew=0.6,
                        mfc=VERDICTS[r.verdict][0], zorder=5, gid=f"varied/{axis}={value}")
            nc = rows[rows["verdict"] == "not_comparable"]
            if len(nc):
                ax.plot(nc["gamma"].to_numpy(float) * shift, np.full(len(nc), 0.03), ls="none", marker=marker, ms=6,
                        mfc="none", mec="0.45", mew=0.8, transform=ax.get_xaxis_transform(), clip_on=False,
                        gid=f"varied/{axis}={value}/not_comparable")
            handles.append(Line2D([], [], ls="none", marker=marker, ms=6.5, mec="k", mew=0.6, mfc="none"))
            labels.append(_label(axis, value, rows))
        gammas = sorted(line["gamma"].astype(float))
        ax.set_xticks(gammas, [f"{g:.3g}" for g in gammas])
        ax.xaxis.set_minor_locator(NullLocator())
        ax.axvline(case.gamma, color="0.3", lw=0.8, ls=":")
        ax.annotate(f"paper: γ = {case.gamma:g}", (case.gamma, 0.97), xycoords=("data", "axes fraction"),
                    xytext=(-3, 0), textcoords="offset points", ha="right", va="top", fontsize=7, color="0.3")
        ax.set_xlabel(r"$\gamma$ (log; varied choices just right of their $\gamma$); $\varepsilon_1$ = %g, "
                      r"$\varepsilon_2$ = %g (enter neither design)" % (case.eps1, case.eps2))
        ax.set_ylabel("integrated / separated (log)")
        handles += [Line2D([], [], ls="none", marker="o", ms=6, mec="k", mew=0.5, mfc=VERDICTS[v][0])
                    for v in ("integrated", "separated", "mixed")]
        handles += [Line2D([], [], ls="none", marker="x", ms=6, color="0.35"),
                    Patch(color=VERDICTS["integrated"][0], alpha=0.15)]
        labels += [VERDICTS[v][1] for v in ("integrated", "separated", "mixed")] + [
            "not comparable (a design uncertified; lower edge)", "ITAE ratio < 1: integrated lower"]
        rows_ = -(-len(handles) // 4)
        fig.legend(handles, labels, loc="lower center", ncol=4, fontsize=7, frameon=False)
        fig.suptitle(f"Sensitivity of 'integrated beats separated' (lower total ITAE of Δf and no larger peak): "
                     f"{case.name}", fontsize=9)
        fig.tight_layout(rect=(0, 0.035 * rows_ + 0.02, 1, 1))
        out = save(fig, Path(stem))
        plt.close(fig)
        return out


def feasible_set_figure(case: Case, tab: pd.DataFrame, stem: Path) -> list[Path]:
    """Where the printed gains sit in the sampled certified set (``feasible_set.csv``).

    Left: per area and entry of K_i, the sampled range (bar, min to max over the certified
    samples, median tick) and the printed value (marker: filled when inside the range, open
    when outside); symlog axis, because entries span four decades and change sign. Right: the
    real parts of the per-area controller and observer eigenvalues, same encoding (1/s)."""
    k = tab[tab["quantity"] == "K"].reset_index(drop=True)
    e = tab[tab["quantity"] == "eig_real"].reset_index(drop=True)

    def panel(ax, rows: pd.DataFrame, labels: list[str], ylabel: str, linthresh: float):
        x = np.arange(len(rows))
        ax.vlines(x, rows["sampled_min"], rows["sampled_max"], color="C0", lw=4, alpha=0.35,
                  label="sampled range (certified points)")
        ax.scatter(x, rows["sampled_median"], marker="_", color="C0", s=60, label="sampled median")
        inside = rows["inside"].astype(str).eq("True").to_numpy()
        ax.scatter(x[inside], rows["printed"][inside], marker="o", color=_color("published"), s=14,
                   label="printed value, inside")
        ax.scatter(x[~inside], rows["printed"][~inside], marker="o", facecolors="none",
                   edgecolors="C3", s=18, label="printed value, outside")
        ax.set_yscale("symlog", linthresh=linthresh)
        ax.set_xticks(x, labels, fontsize=5.5, rotation=90)
        ax.set_ylabel(ylabel)
        ax.grid(True, axis="y", lw=0.3, alpha=0.6)

    from ..model.plant import STATE_NAMES
    n = int(k["n_samples"].max()) if len(k) else 0
    with plt.rc_context(RC):
        fig, axes = plt.subplots(1, 2, figsize=(11.5, 4.2), gridspec_kw={"width_ratios": [1, 2]})
        panel(axes[0], k, [f"K{int(r.area)},{STATE_NAMES[int(r.index) - 1]}" for r in k.itertuples()],
              "entry of K_i (symlog)", 1.0)
        axes[0].set_title(f"Controller gains K_i: {int(k['inside'].astype(str).eq('True').sum())}/{len(k)} "
                          "printed entries inside", fontsize=8)
        panel(axes[1], e, [f"{'c' if r.system == 'controller' else 'o'}{int(r.area)}.{int(r.index)}"
                           for r in e.itertuples()], "Re(eigenvalue) (1/s, symlog)", 1.0)
        axes[1].set_title(f"Per-area eigenvalues (c = A_i - B_iK_i, o = Phi_i): "
                          f"{int(e['inside'].astype(str).eq('True').sum())}/{len(e)} printed real parts inside",
                          fontsize=8)
        handles, labels = axes[1].get_legend_handles_labels()
        return _finish_below(fig, handles, labels,
                             f"The printed gains against {n} certified points of the LMI set (case file's "
                             f"formulation, design rule's margin): {case.name}", stem)


FRONT_X = (("int_u_minus_d_sq", "transient effort  Σᵢ ∫(uᵢ − dᵢ)² dt (pu² s)"),
           ("peak_du_dt", "peak |du/dt| (pu/s)"))


def fronts_figure(case: Case, w: pd.DataFrame, outdir: Path) -> list[Path]:
    """fronts.{png,svg}: total ITAE of df against two effort measures, per method its min-gamma designs under
    caps (solid, circles), the integrated method's designs seeded from the separated front (solid, diamonds),
    the equal-decay designs (dotted, squares), each method's rule design (hollow circle) and the printed gains
    (x); log-log axes. ``w``: fronts.csv pivoted wide (``studies.fronts.wide``)."""
    from matplotlib.ticker import NullFormatter

    fams = (("gamma_cap", "-", "o", 3.5, "min gamma, caps x1..x1000 of its rule design"),
            ("seeded", "-", "D", 3.5, "min gamma from each separated point, its effort capped"),
            ("decay", ":", "s", 4.0, "min gamma with every eigenvalue left of -0.1, -0.3, -1"))
    with plt.rc_context(RC):
        fig, axes = plt.subplots(1, len(FRONT_X), figsize=(9.0, 4.3))
        handles, labels = [], []
        for ax, (xk, xlabel) in zip(axes, FRONT_X):
            for m in ("integrated", "separated"):
                color = STYLE.get(m, {}).get("color", "C0")
                for fam, ls, mk, ms, text in fams:
                    f = w[(w["method"] == m) & (w["family"] == fam) & (w["designed"] > 0)].sort_values("point")
                    if f.empty:
                        continue
                    h, = ax.plot(f[xk], f["itae_df"], color=color, ls=ls, marker=mk, ms=ms, lw=1.1,
                                 alpha=0.9 if fam != "seeded" else 0.7)
                    if ax is axes[0]:
                        handles.append(h)
                        labels.append(f"{LEGEND.get(m, m)}: {text}")
                r = w[(w["method"] == m) & (w["family"] == "rule")]
                ax.plot(r[xk], r["itae_df"], color=color, marker="o", ms=9, mfc="none", ls="none")
            p = w[w["method"] == "published"]
            hp, = ax.plot(p[xk], p["itae_df"], color="0.25", marker="x", ms=7, ls="none")
            if ax is axes[0]:
                handles.append(hp)
                labels.append(LEGEND.get("published", "printed gains"))
                hr, = ax.plot([], [], color="0.4", marker="o", ms=9, mfc="none", ls="none")
                handles.append(hr)
                labels.append("each method's rule design (case gamma)")
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.xaxis.set_minor_formatter(NullFormatter())
            ax.yaxis.set_minor_formatter(NullFormatter())
            ax.set_xlabel(xlabel)
            ax.set_ylabel("total ITAE of Δf (Hz s²)")
            ax.grid(True, which="both", lw=0.3, alpha=0.5)
        fig.legend(handles, labels, loc="lower center", ncol=2, fontsize=6.5, frameon=False)
        fig.suptitle(f"Trade-off fronts, {case.name}: lower-left is better (fronts.csv)", fontsize=9)
        fig.tight_layout(rect=(0, 0.2, 1, 1))
        stem = Path(outdir) / "figures" / "fronts"
        out = save(fig, stem)
        plt.close(fig)
        return out
