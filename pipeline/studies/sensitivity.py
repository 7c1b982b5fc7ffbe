"""Sensitivity of the main verdict, "integrated beats separated", to gamma, eps1 and eps2.

Section 4: "the integrated design is compared with the conventional decentralized separated
designs ... solved by H-inf optimization using the same performance indices", and (4.2) "the
integrated strategy has better LFC performance than the separated one". This study asks whether
that verdict (for OUR integrated design and OUR separated baseline, both built by
``pipeline.synthesis`` with the case file's formulation, C_x, C_e, objective and strips) survives
a change of the design parameters the paper picked.

Grid (a cross, stated before measuring):
* the gamma line: gamma = f x the paper's gamma, f in ``GAMMA_FACTORS`` (0.5 to 2, log-spaced),
  at the paper's eps1, eps2;
* the eps grid: eps1 x eps2 = (f1 x paper eps1) x (f2 x paper eps2), f1, f2 in ``EPS_FACTORS``
  (0.1, 1, 10), at one gamma: the paper's if the separated baseline is certified there, else the
  smallest gamma of the line above the paper's at which it is (Case 1: the baseline is not
  certifiable at 7.5, ``separated.smallest_gamma``), so that the eps grid compares something.
  The cell's gamma is recorded in every row and in the summary.
Both designs at a cell use the cell's gamma (like for like); the separated baseline has no eps
(``synthesis`` module docstring: eps1, eps2 bound couplings it ignores), so it is designed once
per gamma and shared by the cells with that gamma. Case 2's integrated formulation
(``decoupled``, case2.toml) has no eps1 term either (``variants.VARIANTS``: no interaction bound), so
its cells move with eps2 only: measured, the three eps1 columns are identical.

The rule, ONE for every cell (``RULE``): both designs must be certified at the cell (else the cell
is ``not_comparable``, with the reason: never dropped); then, with the exact simulation of the
case's load steps (``simulate.simulate``) and the windows of ``metrics.step_windows``,
  ITAE = sum over areas i and steps j of int_{window j} (t - t_j) |df_i(t)| dt   (Hz s^2),
  peak = max over areas and steps of |df_i(t)|                                  (Hz),
"integrated" iff ITAE_int < ITAE_sep and peak_int <= peak_sep; "separated" iff the mirror
holds; "mixed" otherwise; ``integrated_beats_separated`` is True only for "integrated". Control
effort is recorded beside it (never part of the rule): peak |u_i| (pu) and sum_i int u_i^2 dt
(pu^2 s) over the horizon, sum_i int (u_i - d_i)^2 dt (pu^2 s: u_i's distance from its
steady state, u_i = d_i once df = 0 and ACE_i = 0, so it measures the transient effort that
int u^2, dominated by carrying the load, hides) and max_i ||K_i||_2.

Fragility: the verdict is fragile iff ``integrated_beats_separated`` takes both values over the
comparable cells; every pair of neighbouring comparable cells (along gamma on the line, along
eps1 or eps2 in the eps grid) where it changes is listed as a flip (sensitivity_summary.csv
``flips``; ``three_way_flips`` lists the neighbours whose three-way verdict differs, e.g.
separated -> mixed, which does not make the main verdict fragile).

Two stages, split as the rest of the pipeline is (design, then response), so that an edit of a
load step re-runs the simulations only, not the 18 syntheses (issue 9 item 3):

* ``<case>/sensitivity_designs``: module ``sensitivity_designs`` (its own, so that an edit of this
  response half leaves the syntheses' code key alone); fields ``stages.DESIGN_FIELDS``; every
  synthesis of the grid -> ``sensitivity_designs.csv`` (one row per cell and design: cell,
  design, grid, gamma, eps1, eps2, gamma_factor, eps1_factor, eps2_factor, certified, reason)
  and ``sensitivity_gains.csv`` (the certified designs in the gains.csv layout with the cell:
  cell, design, area, matrix, row, col, value); the columns are defined in that module's docstring.
* ``<case>/sensitivity`` (``run``; fields ``stages.RESPONSE_FIELDS``, i.e. the above plus
  simulation (horizon, dt) and disturbance (load steps); needs the two files above). Simulates
  every certified design (``response_task`` via ``map_tasks``), applies RULE and writes
  sensitivity.csv, sensitivity_summary.csv and figures/sensitivity.{png,svg}.

``study(case)`` is both halves in memory (the tests' entry point).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from ..cases import Case
from ..closedloop import implemented
from ..design import Design
from ..errors import InputError
from ..metrics import integral_square, step_windows, window_mask
from ..metrics import itae as metric_itae
from ..model import N_STATES, I_DF, build_plant
from ..simulate import simulate
from .robustness import conserved_basis, reduced
from .runner import map_tasks
# the grid and the design half, re-exported: callers and tests see one study
from .sensitivity_designs import (CELLS_COLUMNS, DESIGNS, DESIGNS_NAME, EPS_FACTORS, GAINS_COLUMNS,  # noqa: F401
                                  GAINS_NAME, GAMMA_FACTORS, cell_case, designs_study, eps_grid_gamma,
                                  read_designs, _eps_cells)

RULE = ("integrated beats separated iff both are certified at the cell's (gamma, eps1, eps2) and the "
        "integrated design's total ITAE of |df| (sum over areas and load steps) is lower AND its largest "
        "peak |df| (over areas and steps) is no larger; 'separated' for the mirror; 'mixed' otherwise")
SENSITIVITY_NAME = "sensitivity.csv"
SUMMARY_NAME = "sensitivity_summary.csv"
FIGURE_STEM = "sensitivity"


def design_metrics(plant, design: Design, case: Case) -> dict:
    """ITAE (Hz s^2), peak |df| (Hz), peak |u| (pu), int u^2 (pu^2 s), max ||K_i||, max Re of the
    global loop less the conserved mode, for one design under the case's load steps."""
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


METRIC_KEYS = ("itae", "peak_df", "peak_u", "u2", "u2_dev", "K_norm", "max_re")


def row(case: Case, axis: str, cell: tuple, factors: tuple, a: dict, b: dict) -> dict:
    v, why = verdict(a, b)
    r = {"case": case.name, "axis": axis, "gamma": cell[0], "eps1": cell[1], "eps2": cell[2],
         "gamma_factor": factors[0], "eps1_factor": factors[1], "eps2_factor": factors[2],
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
    """One certified design simulated under the cell's case: {certified, reason, metrics...}."""
    case, _, design = task
    return {"certified": True, "reason": "", **design_metrics(build_plant(case.system), design, case)}


def responses(case: Case, cells: pd.DataFrame, designs: dict[tuple[int, str], Design],
              source: str = DESIGNS_NAME) -> tuple[pd.DataFrame, dict]:
    """The grid's rows (sensitivity.csv) from the designs, and the eps grid's gamma with its reason.

    Every certified design is simulated once (``response_task`` through ``map_tasks``); a cell
    whose design is not certified keeps its reason. ``source`` names the cells table in errors."""
    g0, e10, e20 = case.gamma, case.eps1, case.eps2
    recs = cells.to_dict("records")
    todo = [r for r in recs if (int(r["cell"]), r["design"]) in designs]
    res = map_tasks(response_task, [(cell_case(case, r["gamma"], r["eps1"], r["eps2"]), r["design"],
                                     designs[(int(r["cell"]), r["design"])]) for r in todo],
                    desc=f"sensitivity responses {case.name}")
    out = {(int(r["cell"]), r["design"]): m for r, m in zip(todo, res)}
    integ, sep = {}, {}
    for r in recs:
        key = (int(r["cell"]), r["design"])
        m = out.get(key, {"certified": False, "reason": r["reason"]})
        if r["design"] == "integrated":
            integ[(r["gamma"], r["eps1"], r["eps2"])] = m
        elif r["grid"] == "gamma_line":
            sep[r["gamma"]] = m
    line = [g0 * f for f in GAMMA_FACTORS]

    def need(d, k, what):
        if k not in d:
            raise InputError(source, "cell", f"no {what} (written for another case file? "
                                             f"re-run {case.name}/sensitivity_designs)")
        return d[k]

    sep_ok = {g: need(sep, g, f"separated design at gamma = {g:.17g}")["certified"] for g in line}
    g_eps, why = eps_grid_gamma(case, sep_ok)
    rows = []
    g_eps_factor = GAMMA_FACTORS[line.index(g_eps)]
    for g, f in zip(line, GAMMA_FACTORS):
        axis = "both" if g == g_eps else "gamma"
        rows.append(row(case, axis, (g, e10, e20), (f, 1.0, 1.0),
                        need(integ, (g, e10, e20), f"integrated design at gamma = {g:.17g}"), sep[g]))
    for e1, e2, f1, f2 in _eps_cells(case):
        if (e1, e2) == (e10, e20):
            continue
        a = need(integ, (g_eps, e1, e2),
                 f"integrated design at gamma = {g_eps:.17g}, eps1 = {e1:.17g}, eps2 = {e2:.17g}")
        rows.append(row(case, "eps", (g_eps, e1, e2), (g_eps_factor, f1, f2), a, sep[g_eps]))
    return pd.DataFrame(rows), {"eps_grid_gamma": g_eps, "eps_grid_gamma_reason": why}


def study(case: Case) -> tuple[pd.DataFrame, dict]:
    """Both halves in memory (the two stages without their files): the grid and the eps grid's gamma."""
    return responses(case, *designs_study(case))

def _beats(r):
    return None if r["verdict"] == "not_comparable" else bool(r["integrated_beats_separated"])


def _three_way(r):
    return None if r["verdict"] == "not_comparable" else r["verdict"]


def flips(grid: pd.DataFrame, val=_beats) -> list[str]:
    """Neighbouring comparable cells where ``val`` (default: integrated_beats_separated) differs."""
    out = []

    line = grid[grid["axis"].isin(["gamma", "both"])].sort_values("gamma").to_dict("records")
    for a, b in zip(line, line[1:]):
        if None not in (val(a), val(b)) and val(a) != val(b):
            out.append(f"gamma {a['gamma']:.4g} ({a['verdict']}) -> {b['gamma']:.4g} ({b['verdict']}) "
                       f"at eps1 = {a['eps1']:g}, eps2 = {a['eps2']:g}")
    eps = grid[grid["axis"].isin(["eps", "both"])]
    cells = {(r["eps1_factor"], r["eps2_factor"]): r for r in eps.to_dict("records")}
    for (f1, f2), a in sorted(cells.items()):
        for nb, what in (((_next(f1), f2), "eps1"), ((f1, _next(f2)), "eps2")):
            b = cells.get(nb)
            if b is not None and None not in (val(a), val(b)) and val(a) != val(b):
                out.append(f"{what} {a[what]:g} ({a['verdict']}) -> {b[what]:g} ({b['verdict']}) at gamma = "
                           f"{a['gamma']:.4g}, {'eps2' if what == 'eps1' else 'eps1'} = "
                           f"{a['eps2' if what == 'eps1' else 'eps1']:g}")
    return out


def _next(f: float) -> float | None:
    k = EPS_FACTORS.index(f)
    return EPS_FACTORS[k + 1] if k + 1 < len(EPS_FACTORS) else None


def summarise(case: Case, grid: pd.DataFrame, extra: dict) -> pd.DataFrame:
    comp = grid[grid["verdict"] != "not_comparable"]
    vals = set(bool(v) for v in comp["integrated_beats_separated"])
    ref = grid[(grid["gamma_factor"] == 1.0) & (grid["eps1_factor"] == 1.0) & (grid["eps2_factor"] == 1.0)]
    fl = flips(grid)
    return pd.DataFrame([{
        "case": case.name, "rule": RULE, "n_cells": len(grid), "n_comparable": len(comp),
        **{f"n_{v}": int((grid["verdict"] == v).sum()) for v in ("integrated", "separated", "mixed", "not_comparable")},
        "paper_cell_gamma": case.gamma, "paper_cell_eps1": case.eps1, "paper_cell_eps2": case.eps2,
        "paper_cell_verdict": ref["verdict"].iloc[0] if len(ref) else "",
        "paper_cell_reason": ref["reason"].iloc[0] if len(ref) else "",
        **extra,
        "fragile": len(vals) > 1,
        "verdict_if_not_fragile": ("" if len(vals) != 1 else
                                   "integrated beats separated" if vals.pop() else "integrated does not beat separated"),
        "flips": "; ".join(fl),
        "three_way_flips": "; ".join(flips(grid, _three_way))}])


def run(case: Case, outdir: Path) -> list[Path]:
    """Stage ``<case>/sensitivity``: sensitivity_designs.csv, sensitivity_gains.csv (and the case
    file's load steps) -> sensitivity.csv, sensitivity_summary.csv, figures/sensitivity.{png,svg}."""
    from ..artifacts import write_csv
    from . import plots

    outdir = Path(outdir)
    grid, extra = responses(case, *read_designs(outdir), source=str(outdir / DESIGNS_NAME))
    written = [write_csv(outdir / SENSITIVITY_NAME, grid),
               write_csv(outdir / SUMMARY_NAME, summarise(case, grid, extra))]
    written += plots.sensitivity_figure(case, grid, outdir / "figures" / FIGURE_STEM)
    return written
