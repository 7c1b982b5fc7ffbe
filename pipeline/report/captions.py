"""The figures of a case section: every PNG of the case in the paper's order, each with a caption
saying what to look at, its numbers read from the tables."""
from __future__ import annotations

import re
from pathlib import Path

from ..infra.plotting import label  # the legend text, so a caption names the curve as drawn
from ..paper import numbering as paper
from ..paper.cases import Case
from .markdown import SHORT_NAME, case_title, read_csv_or_none
from .tables import verification_value


def _fig_numbers(case: str) -> dict[str, int | None]:
    return {k: paper.fig_number(case, k) for k in ("eig", "df", "dPtie")}


#: Captions of the studies' figures (pipeline/studies/plots.py), by a word of their file name.
STUDY_CAPTIONS = [
    ("sensitivity", "Look where the ITAE ratio (integrated / separated) crosses 1, on the gamma line and at the "
                    "varied choices' markers: there the verdict 'integrated beats separated' can flip, and a verdict "
                    "that takes both values is fragile (`sensitivity.csv`)."),
    ("robust", "Compare the spread of each design's distribution under the perturbed plants, not only its median "
               "(fraction stable and norms in `robustness.csv`)."),
    ("feasible", "Look at how far the sample reaches: its range is kept finite by the conditioning bound and "
                 "feasp's radius, so a printed value outside it is not outside the set; whether the printed gains "
                 "are in the set is the LMI test of the ledger's C13 and C14 (`feasible_set.csv`)."),
    ("fronts", "Lower-left is better: compare the methods' curves at the same effort, not one rule design against "
               "another; the numbers of every point are in the table below (`fronts.csv`)."),
    ("effort", "Look at how much control each design spends for its performance (`metrics.csv`)."),
]


def caption(case: Case, kind: str, t: dict) -> str:
    """One sentence saying what to look at, with the numbers read from the tables."""
    v, m = t.get("verification"), t.get("metrics")
    if kind == "eigenvalues":
        parts = []
        for d in (list(dict.fromkeys(t["gains"]["design"])) if t.get("gains") is not None else []):
            x = verification_value(v, d, "global_controller_without_conserved_mode_max_re")
            if x is not None:
                parts.append(f"{label(d)} {x:.3g}")
        strip = (f" against the control strip b = {case.control_strip.b:g}" if case.control_strip else "")
        return ("Compare the left column (each area alone, as the paper draws it) with the right: the interconnected "
                "control system A - BK + Delta A (top) and the composite loop of "
                f"{paper.eq('closed-sys2')}, controllers and observers together (bottom). The rightmost global control "
                "eigenvalue, conserved mode excluded, is "
                + ("; ".join(parts) if parts else "in eigenvalues.csv") + f" 1/s{strip}; the circled eigenvalue "
                "at 0 is the conserved tie-line sum, fixed for every gain.")
    if kind in ("frequency_deviation", "tie_line_deviation"):
        sig = "df" if kind == "frequency_deviation" else "dPtie"
        unit = "Hz" if sig == "df" else "pu"
        if m is not None and "signal" in m:
            pk = m[m["signal"] == sig].groupby("design", sort=False)["peak"].max()
            nums = "; ".join(f"{label(d)} {x:.3g} {unit}" for d, x in pk.items())
            return (f"Look at the peak after each load step and how fast it dies out (the panels on the right: "
                    f"the 20 s around each step): largest peak per design {nums}; the printed gains are simulated "
                    "here, the paper's own image is not in its source.")
        return "Look at the peak after each load step and how fast it dies out (right: the 20 s around each step)."
    if kind == "control_effort":
        return ("Look at how long u_i - d_i takes to return to 0 after each step: u_i settles at its area's load d_i, "
                "as integral action requires, so u_i itself is mostly the load every design must supply and "
                "u_i - d_i is the effort the designs differ in (the paper does not draw u_i).")
    if kind == "estimation_error":
        return ("Look at the scale of each design's error in the states its observer must estimate, dPm_i and "
                "dPv_i (df_i, dPtie_i and int ACE_i are measured): the load steps are decoupled from e (cond4, "
                f"{paper.eq('cond4')}), so what remains is driven by the area interactions through the error "
                f"dynamics, {paper.eq('error dynamic1')}.")
    r = t.get("robustness")
    if "robust" in kind and r is not None and {"design", "fraction_stable"} <= set(r.columns):
        fr = ", ".join(f"{SHORT_NAME.get(d, d)} {x:.3f}" for d, x in zip(r["design"], r["fraction_stable"]))
        return ("Compare the bars, the fraction of perturbed plants each design leaves stable (" + fr + "), then "
                "the spread of each box, not only its median; a tick label counts the draws that are unstable or "
                "never settle, which no box can show (`robustness.csv`).")
    ss = t.get("sensitivity_summary")
    if "sensitivity" in kind and ss is not None and "fragile" in ss and len(ss):
        x = ss.iloc[0]
        return ("Look where the ITAE ratio (integrated / separated) crosses 1, on the gamma line and at the varied "
                "choices' markers (drawn just right of their gamma): below it the integrated design has the lower "
                "ITAE, and 'integrated beats separated' needs that and a peak ratio of at most 1; here integrated "
                f"is better in {int(x['n_integrated'])} of {int(x['n_comparable'])} comparable cells, so the verdict "
                "is " + ("fragile" if str(x["fragile"]).lower() == "true" else "not fragile")
                + " (markers on the lower edge: a design not certified there; `sensitivity.csv`).")
    for word, text in STUDY_CAPTIONS:
        if word in kind:
            return text
    return f"Figure `{kind}` of a study stage: look at how the designs differ; its numbers are in the case's tables."


def figure_block(case: Case, out: Path, t: dict) -> list[str]:
    """Every PNG of the case, the paper's result figures first, each with a caption."""
    d = out / case.name / "figures"
    pngs = sorted(d.glob("*.png")) if d.exists() else []
    t = {**t, "sensitivity_summary": read_csv_or_none(out / case.name / "sensitivity_summary.csv")}
    nums = _fig_numbers(case.name)
    order = {f"fig{nums['eig']}_eigenvalues": 0, f"fig{nums['df']}_frequency_deviation": 1,
             f"fig{nums['dPtie']}_tie_line_deviation": 2, f"{case.name}_control_effort": 3,
             f"{case.name}_estimation_error": 4}
    pngs.sort(key=lambda p: (order.get(p.stem, 9), p.stem))
    lines = []
    for p in pngs:
        m = re.match(r"fig(\d+)_(.+)", p.stem)
        kind = m.group(2) if m else p.stem.removeprefix(f"{case.name}_")
        if m:
            title = f"Fig. {m.group(1)} (redrawn here): {kind.replace('_', ' ')}, {case_title(case.name)}"
        elif p.stem in order:
            title = f"Not in the paper: {kind.replace('_', ' ')}, {case_title(case.name)}"
        else:
            title = f"Not in the paper: {kind.replace('_', ' ')} study, {case_title(case.name)}"
        lines += [f"![{title}]({case.name}/figures/{p.name})", "", f"*{title}.* {caption(case, kind, t)}", ""]
    return lines
