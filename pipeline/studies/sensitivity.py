"""Sensitivity of the main verdict, "integrated beats separated", to gamma and to the choices that decide it.

Section 4: "the integrated design is compared with the conventional decentralized separated
designs ... solved by H-inf optimization using the same performance indices", and (4.2) "the
integrated strategy has better LFC performance than the separated one". This study asks whether
that verdict, for OUR integrated design (the one the pipeline uses: ``keeps_delta_a``,
``pipeline.synthesis.sound``, certified on the true loop) and OUR separated baseline (``pipeline.synthesis.separated``),
survives a change of gamma and of the choices that we, not the paper, made: the integrated design
rule's observer decay bound and observer weight, the outputs C_x, C_e (never given by the paper),
and the formulation (the simplified variant of the paper's LMIs that the earlier designs used).

Grid (stated before measuring; ``sensitivity_designs`` docstring for the syntheses):
* the gamma line: gamma = 2^(k/2) x the paper's gamma, k = -2..6 (0.5 to 8 x, ``GAMMA_FACTORS``),
  both designs at every gamma, the case file's choices;
* the varied choices (``sensitivity_designs.AXES``), one at a time, at the paper's gamma and at the
  comparison gamma (the paper's when both designs are certified there, else the smallest gamma of the
  line above it where they are: Case 1's separated baseline is not certifiable at 7.5): observer_decay x0.5, x2, observer_weight x0.1, x10
  (integrated only: the baseline of that gamma is the line's), C_x and C_e flipped between identity
  and frequency (both designs: the baseline is re-designed with the flipped outputs, like for like),
  the case file's simplified variant as the integrated design (against the line's baseline), and the
  case's own rule_steps instead of the study's 3 (whether the reduced step count decides anything; at
  the comparison gamma only, where a verdict exists).
eps1 and eps2 enter neither design (``pipeline.synthesis.sound``, ``pipeline.synthesis.separated`` docstrings): the
earlier eps grid varied nothing and is dropped; eps1, eps2 stay recorded as columns.

The rule, ONE for every cell (``RULE``): both designs must be certified at the cell (else the cell
is ``not_comparable``, with the reason: never dropped); then, with the exact simulation of the
case's load steps (``simulate.simulate``) and the windows of ``metrics.step_windows``,
  ITAE = sum over areas i and steps j of int_{window j} (t - t_j) |df_i(t)| dt   (Hz s^2),
  peak = max over areas and steps of |df_i(t)|                                  (Hz),
"integrated" iff ITAE_int < ITAE_sep and peak_int <= peak_sep; "separated" iff the mirror
holds; "mixed" otherwise; ``integrated_beats_separated`` is True only for "integrated". Recorded
beside it (never part of the rule): peak |u_i| (pu), sum_i int u_i^2 dt and sum_i int (u_i - d_i)^2 dt
(pu^2 s: u_i's distance from its steady state u_i = d_i, the transient effort that int u^2, dominated
by carrying the load, hides), max_i ||K_i||_2, the slowest observer pole (max over areas of
Re eig(Phi_i)) and the max Re of the implemented global loop less the conserved tie-line mode.

Fragility: the verdict is fragile iff ``integrated_beats_separated`` takes both values over the
comparable cells, whatever their axis (the gamma line or any varied choice). Flips (summary
``flips``): along the gamma line, neighbouring comparable cells (cells not comparable between them
skipped) whose verdict differs; for a varied choice, the cell against the unvaried cell at the same
gamma (the line's), when both are comparable. ``three_way_flips`` lists the same neighbours whose
three-way verdict differs (e.g. separated -> mixed, which does not make the main verdict fragile);
``beats_by_axis`` counts, per axis, the comparable cells where integrated beats separated, so a
fragility without a flip (a varied cell comparable where its unvaried cell is not) is visible too.

Two stages, split as the rest of the pipeline is (design, then response), so that an edit of a
load step re-runs the simulations only, not the syntheses:

* ``<case>/sensitivity_designs``: module ``sensitivity_designs`` (its own, so that an edit of this
  response half leaves the syntheses' code key alone); its docstring defines its two files.
* ``<case>/sensitivity`` (``run``; fields ``stages.RESPONSE_FIELDS``; needs the two files above).
  Pairs every integrated design with the separated design of the same gamma, C_x and C_e
  (``responses``), simulates every certified design once (``response_task`` via ``map_tasks``),
  applies RULE and writes sensitivity.csv, sensitivity_summary.csv and figures/sensitivity.{png,svg}.

``study(case, start)`` is both halves in memory (the tests' entry point).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from ..paper.cases import Case
from ..model.closedloop import implemented
from ..model.design import Design
from ..infra.errors import InputError
from ..simulation.metrics import integral_square, step_windows, window_mask
from ..simulation.metrics import itae as metric_itae
from ..model.plant import N_STATES, I_DF, build_plant
from ..simulation.simulate import simulate
from .robustness import conserved_basis, reduced
from ..infra.parallel import map_tasks
from .sensitivity_designs import (AXES, DESIGNS, DESIGNS_NAME, GAMMA_FACTORS, STEPS, compare_gamma, designs_study,
                                  is_sound, not_varied, read_designs)

RULE = ("integrated beats separated iff both are certified at the cell (its gamma, C_x, C_e and design choices) "
        "and the integrated design's total ITAE of |df| (sum over areas and load steps) is lower AND its largest "
        "peak |df| (over areas and steps) is no larger; 'separated' for the mirror; 'mixed' otherwise")
SENSITIVITY_NAME = "sensitivity.csv"
SUMMARY_NAME = "sensitivity_summary.csv"
FIGURE_STEM = "sensitivity"
START_TEXT = ("the main design's certified point (certificate_integrated.json), then {steps} rule steps at the "
              "cell's gamma and choices")


def design_metrics(plant, design: Design, case: Case) -> dict:
    """ITAE (Hz s^2), peak |df| (Hz), peak |u| (pu), int u^2 and int (u - d)^2 (pu^2 s), max ||K_i||,
    the slowest observer pole and the max Re of the global loop less the conserved mode (1/s), for one
    design under the case's load steps."""
    tr = simulate(plant, design, case)
    t = tr.t
    wins = step_windows(case)
    itae, peak = 0.0, 0.0
    for j, (t0, t1, _) in enumerate(wins):
        m = window_mask(t, t0, t1, j == len(wins) - 1)
        tau = t[m] - t0
        for i in range(plant.n_areas):
            y = np.abs(tr.x[m, N_STATES * i + I_DF])
            itae += metric_itae(tau, y, t0=0.0)
            peak = max(peak, float(y.max()))
    M, Bd, _ = implemented(plant, design)
    Ar, _, _ = reduced(M, Bd, conserved_basis(plant))
    return {"itae": itae, "peak_df": peak, "peak_u": float(np.abs(tr.u).max()),
            "u2": float(sum(integral_square(t, tr.u[:, i]) for i in range(tr.u.shape[1]))),
            "u2_dev": float(sum(integral_square(t, tr.u[:, i] - tr.d[:, i]) for i in range(tr.u.shape[1]))),
            "K_norm": float(max(np.linalg.norm(a["K"], 2) for a in design.areas)),
            "slowest_observer_pole": float(max(np.linalg.eigvals(a["Phi"]).real.max() for a in design.areas)),
            "max_re": float(np.linalg.eigvals(Ar).real.max())}


def verdict(a: dict, b: dict) -> tuple[str, str]:
    """(verdict, reason) of integrated ``a`` against separated ``b`` by RULE."""
    if not (a["certified"] and b["certified"]):
        why = ("both_uncertified" if not (a["certified"] or b["certified"]) else
               "integrated_uncertified" if not a["certified"] else "separated_uncertified")
        return "not_comparable", why
    if a["itae"] < b["itae"] and a["peak_df"] <= b["peak_df"]:
        return "integrated", ""
    if b["itae"] < a["itae"] and b["peak_df"] <= a["peak_df"]:
        return "separated", ""
    return "mixed", ""


METRIC_KEYS = ("itae", "peak_df", "peak_u", "u2", "u2_dev", "K_norm", "slowest_observer_pole", "max_re")
#: Columns of a cell copied from its integrated design's row of sensitivity_designs.csv.
CELL_KEYS = ("cell", "axis", "value", "factor", "gamma", "gamma_factor", "eps1", "eps2", "Cx", "Ce")
RULE_KEYS = ("observer_decay", "observer_weight", "steps", "feasibility_steps", "K_change", "L1_change")


def row(case: Case, ri: dict, rs: dict, a: dict, b: dict) -> dict:
    """One row of sensitivity.csv: the cell (integrated design's row ``ri`` of the designs table, its
    separated partner ``rs``) and the two designs' results ``a``, ``b``."""
    v, why = verdict(a, b)
    r = {"case": case.name, **{k: ri[k] for k in CELL_KEYS}, "integrated_formulation": ri["formulation"],
         **{k: ri[k] for k in RULE_KEYS}, "separated_cell": int(rs["cell"]),
         "integrated_certified": a["certified"], "separated_certified": b["certified"]}
    for name, res in (("integrated", a), ("separated", b)):
        for k in METRIC_KEYS:
            r[f"{name}_{k}"] = res.get(k, float("nan"))
    comparable = v != "not_comparable"
    r["itae_ratio"] = a["itae"] / b["itae"] if comparable else float("nan")
    r["peak_ratio"] = a["peak_df"] / b["peak_df"] if comparable else float("nan")
    r["u2_ratio"] = a["u2"] / b["u2"] if comparable else float("nan")
    r["u2_dev_ratio"] = a["u2_dev"] / b["u2_dev"] if comparable else float("nan")
    r["verdict"] = v
    r["integrated_beats_separated"] = (v == "integrated") if comparable else pd.NA
    r["reason"] = why
    r["integrated_note"] = a["reason"]
    r["separated_note"] = b["reason"]
    return r


# --------------------------------------------------------------------------- the response side

def response_task(task: tuple[Case, str, Design]) -> dict:
    """One certified design simulated under the case's load steps: {certified, reason, metrics...}."""
    case, _, design = task
    return {"certified": True, "reason": "", **design_metrics(build_plant(case.system), design, case)}


def _same(x, y) -> bool:
    return str(x) == str(y)


def _result_of(results: dict, design_row) -> dict:
    """The simulated result of one design row, or an uncertified stub carrying the row's reason."""
    key = (int(design_row["cell"]), design_row["design"])
    return results.get(key, {"certified": False, "reason": design_row["reason"]})


def responses(case: Case, cells: pd.DataFrame, designs: dict[tuple[int, str], Design],
              source: str = DESIGNS_NAME) -> pd.DataFrame:
    """The grid's rows (sensitivity.csv) from the designs, in cell order.

    Every certified design is simulated once (``response_task`` through ``map_tasks``); a design that
    is not certified keeps its reason. Each integrated design is paired with the separated design of
    the same gamma, C_x and C_e. ``source`` names the cells table in errors."""
    recs = cells.to_dict("records")
    todo = [r for r in recs if (int(r["cell"]), r["design"]) in designs]
    res = map_tasks(response_task, [(case, r["design"], designs[(int(r["cell"]), r["design"])]) for r in todo],
                    desc=f"sensitivity responses {case.name}")
    out = {(int(r["cell"]), r["design"]): m for r, m in zip(todo, res)}
    for f in GAMMA_FACTORS:
        g = case.gamma * f
        for w in DESIGNS:
            if not any(r["axis"] == "gamma" and r["design"] == w and r["gamma"] == g for r in recs):
                raise InputError(source, "cell", f"no {w} design at gamma = {g:.17g} on the gamma line (written for "
                                                 f"another case file? re-run {case.name}/sensitivity_designs)")
    seps = [r for r in recs if r["design"] == "separated"]
    rows = []
    for ri in sorted((r for r in recs if r["design"] == "integrated"), key=lambda r: int(r["cell"])):
        match = [r for r in seps if r["gamma"] == ri["gamma"] and _same(r["Cx"], ri["Cx"]) and _same(r["Ce"], ri["Ce"])]
        if len(match) != 1:
            raise InputError(source, "cell", f"cell {int(ri['cell'])}: {len(match)} separated designs at gamma = "
                                             f"{ri['gamma']:.17g} with C_x = {ri['Cx']}, C_e = {ri['Ce']} (one needed; "
                                             f"re-run {case.name}/sensitivity_designs)")
        rs = match[0]
        rows.append(row(case, ri, rs, _result_of(out, ri), _result_of(out, rs)))
    return pd.DataFrame(rows)


def study(case: Case, start: dict | None) -> pd.DataFrame:
    """Both halves in memory (the two stages without their files): the grid of sensitivity.csv."""
    return responses(case, *designs_study(case, start))


def _beats(r):
    return None if r["verdict"] == "not_comparable" else bool(r["integrated_beats_separated"])


def _three_way(r):
    return None if r["verdict"] == "not_comparable" else r["verdict"]


def flips(grid: pd.DataFrame, val=_beats) -> list[str]:
    """Where ``val`` (default: integrated_beats_separated) changes: neighbouring comparable cells of the
    gamma line, and every varied cell against the line's cell at its gamma (both comparable)."""
    out = []
    line = grid[grid["axis"] == "gamma"].sort_values("gamma").to_dict("records")
    comp = [r for r in line if val(r) is not None]
    for a, b in zip(comp, comp[1:]):
        if val(a) != val(b):
            out.append(f"gamma {a['gamma']:.4g} ({a['verdict']}) -> {b['gamma']:.4g} ({b['verdict']})")
    at = {r["gamma"]: r for r in line}
    for r in grid[grid["axis"] != "gamma"].to_dict("records"):
        u = at.get(r["gamma"])
        if u is not None and None not in (val(r), val(u)) and val(r) != val(u):
            out.append(f"{r['axis']} = {r['value']} at gamma {r['gamma']:.4g}: {r['verdict']} "
                       f"(unvaried: {u['verdict']})")
    return out


def _flip_axes(grid: pd.DataFrame) -> list[str]:
    fl = flips(grid)
    return [a for a in AXES if any(f.startswith(a + " ") for f in fl)]


def beats_by_axis(grid: pd.DataFrame) -> str:
    """Per axis with cells: 'axis: k/n' (k comparable cells where integrated beats separated, of n comparable;
    m not comparable)."""
    parts = []
    for a in AXES:
        g = grid[grid["axis"] == a]
        if not len(g):
            continue
        c = g[g["verdict"] != "not_comparable"]
        k = int(sum(bool(v) for v in c["integrated_beats_separated"]))
        parts.append(f"{a}: {k}/{len(c)}" + (f" ({len(g) - len(c)} not comparable)" if len(g) > len(c) else ""))
    return "; ".join(parts)


def summarise(case: Case, grid: pd.DataFrame) -> pd.DataFrame:
    comp = grid[grid["verdict"] != "not_comparable"]
    vals = set(bool(v) for v in comp["integrated_beats_separated"])
    line = grid[grid["axis"] == "gamma"]
    ref = line[line["gamma_factor"] == 1.0]
    both = {r["gamma"]: bool(r["integrated_certified"]) and bool(r["separated_certified"])
            for r in line.to_dict("records")}
    g_cmp, why = compare_gamma(case, both)
    varied = grid[grid["axis"] != "gamma"]
    fl = flips(grid)
    return pd.DataFrame([{
        "case": case.name, "rule": RULE, "n_cells": len(grid), "n_comparable": len(comp),
        **{f"n_{v}": int((grid["verdict"] == v).sum()) for v in ("integrated", "separated", "mixed", "not_comparable")},
        "gamma_factors": "; ".join(f"{f:.4g}" for f in GAMMA_FACTORS),
        "paper_cell_gamma": case.gamma, "paper_cell_eps1": case.eps1, "paper_cell_eps2": case.eps2,
        "paper_cell_verdict": ref["verdict"].iloc[0] if len(ref) else "",
        "paper_cell_reason": ref["reason"].iloc[0] if len(ref) else "",
        "compare_gamma": g_cmp if g_cmp is not None else float("nan"), "compare_gamma_reason": why,
        "varied_gammas": "; ".join(f"{g:.6g}" for g in sorted(set(varied["gamma"]))),
        "axes_varied": "; ".join(a for a in AXES[1:] if (varied["axis"] == a).any()),
        "axes_not_varied": "; ".join(f"{a}: {w}" for a, w in not_varied(case)),
        "integrated_steps": STEPS if is_sound(case) else float("nan"),
        "integrated_start": START_TEXT.format(steps=STEPS) if is_sound(case) else
                            "no start: the case's variant of the paper's LMIs, designed at each cell",
        "beats_by_axis": beats_by_axis(grid),
        "fragile": len(vals) > 1,
        "fragile_axes": "; ".join(_flip_axes(grid)),
        "verdict_if_not_fragile": ("" if len(vals) != 1 else
                                   "integrated beats separated" if next(iter(vals)) else
                                   "integrated does not beat separated"),
        "n_flips": len(fl),
        "flips": "; ".join(fl),
        "three_way_flips": "; ".join(flips(grid, _three_way))}])


def run(case: Case, outdir: Path) -> list[Path]:
    """Stage ``<case>/sensitivity``: sensitivity_designs.csv, sensitivity_gains.csv (and the case
    file's load steps) -> sensitivity.csv, sensitivity_summary.csv, figures/sensitivity.{png,svg}."""
    from ..infra.artifacts import write_csv
    from . import plots

    outdir = Path(outdir)
    grid = responses(case, *read_designs(outdir), source=str(outdir / DESIGNS_NAME))
    written = [write_csv(outdir / SENSITIVITY_NAME, grid),
               write_csv(outdir / SUMMARY_NAME, summarise(case, grid))]
    written += plots.sensitivity_figure(case, grid, outdir / "figures" / FIGURE_STEM)
    return written
