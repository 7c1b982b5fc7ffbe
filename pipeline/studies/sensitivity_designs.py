"""The design half of the sensitivity study (``pipeline.studies.sensitivity``): every synthesis of
its grid, as the stage ``<case>/sensitivity_designs``.

The grid (stated before measuring; the module ``sensitivity``'s docstring says why): the gamma line
gamma = f x the paper's gamma, f in ``GAMMA_FACTORS``, at the paper's eps1, eps2, with both designs
(``DESIGNS``) at every gamma; and the eps grid (f1 x paper eps1) x (f2 x paper eps2), f1, f2 in
``EPS_FACTORS``, integrated only, at the gamma ``eps_grid_gamma`` picks from the line's separated
certificates. Every synthesis goes through ``synthesize`` (one adapter), through
``runner.map_tasks`` in two rounds (the line, then the eps grid).

Own module, so that editing the response half (simulation, verdict rule, figure) changes only the
response stage's code key and does not re-run the syntheses (stage keys hash their modules' source).

The study is two stages, split as the rest of the pipeline is (design, then response), so that an
edit of a load step re-runs the simulations only, not the 18 syntheses (issue 9 item 3):

* ``<case>/sensitivity_designs`` (``run_designs`` here; fields ``stages.DESIGN_FIELDS``: system
  (Table 1), published, theorem, synthesis (gamma, eps1, eps2, formulation, Cx, Ce, objective),
  regions (strips); no upstream artifact). Every synthesis of the grid through ``synthesize``
  (one adapter) via ``runner.map_tasks`` in two rounds (the gamma line, then the eps grid,
  whose gamma depends on the line's separated certificates). Writes
    - ``sensitivity_designs.csv``, one row per synthesis (``CELLS_COLUMNS``):
      cell (1-based synthesis point: the gamma line's cells 1 to 5 in ``GAMMA_FACTORS``
      order, then the eps grid's cells off the line), design (integrated / separated), grid
      (gamma_line / eps_grid), gamma (H-inf level gamma of Theorems 2-3 at the cell), eps1,
      eps2 (the eps_1, eps_2 of the cell's LMIs), gamma_factor, eps1_factor, eps2_factor
      (the cell's values over the case file's), certified (bool: the design passed its
      certificate), reason (why not, empty when certified); key (cell, design);
    - ``sensitivity_gains.csv``, the certified designs in the gains.csv layout
      (``design.to_frame``) with the cell in front: cell, design, area (1-based), matrix (K, L1,
      L, Phi, G, H of Eqs. (3), (11)), row, col (1-based), value (repr-exact, so the response
      stage simulates bit-identical gains).
* ``<case>/sensitivity`` (``sensitivity.run``; fields ``stages.RESPONSE_FIELDS``, i.e. the above plus
  simulation (horizon, dt) and disturbance (load steps); needs the two files above). Simulates
  every certified design (``response_task`` via ``map_tasks``), applies RULE and writes
  sensitivity.csv, sensitivity_summary.csv and figures/sensitivity.{png,svg}.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pandas as pd

from ..cases import Case
from ..design import GAINS_COLUMNS as DESIGN_GAINS_COLUMNS, Design, from_frame, to_frame
from ..errors import InputError, SynthesisError
from ..model import build_plant
from .runner import map_tasks

GAMMA_FACTORS = (0.5, 2 ** -0.5, 1.0, 2 ** 0.5, 2.0)
EPS_FACTORS = (0.1, 1.0, 10.0)
DESIGNS = ("integrated", "separated")
DESIGNS_NAME = "sensitivity_designs.csv"
GAINS_NAME = "sensitivity_gains.csv"
CELLS_COLUMNS = ["cell", "design", "grid", "gamma", "eps1", "eps2", "gamma_factor", "eps1_factor", "eps2_factor",
                 "certified", "reason"]
GAINS_COLUMNS = ["cell", *DESIGN_GAINS_COLUMNS]


def synthesize(plant, case: Case, which: str) -> tuple[Design | None, str]:
    """THE adapter to the synthesis module: (design, "") or (None, why it is not certified).

    The integrated design reads gamma, eps1, eps2 from ``case``; the separated baseline is
    designed at exactly ``case.gamma`` (no gamma search: a cell that cannot be certified is
    recorded as such).
    """
    from .. import integrated, separated

    try:
        if which == "integrated":
            d, _ = integrated.integrated(plant, case, t_star=False)     # a cell uses the design only
        else:
            d, _ = separated.separated(plant, case, gamma=case.gamma)
        return d, ""
    except SynthesisError as err:
        msg = str(err)
        prefix = f"{case.path}: synthesis: "
        return None, msg[len(prefix):] if msg.startswith(prefix) else msg

def cell_case(case: Case, gamma: float, eps1: float, eps2: float) -> Case:
    return dataclasses.replace(case, gamma=float(gamma), eps1=float(eps1), eps2=float(eps2))


def design_task(task: tuple[Case, str]) -> tuple[Design | None, str]:
    """One synthesis at a cell: (design, "") or (None, why it is not certified)."""
    case, which = task
    return synthesize(build_plant(case.system), case, which)


def eps_grid_gamma(case: Case, sep_certified: dict[float, bool]) -> tuple[float, str]:
    """The eps grid's gamma (module docstring) from the separated baseline's certification on the
    gamma line, ``{gamma: certified}``, and the reason in words."""
    g0 = case.gamma
    line = [g0 * f for f in GAMMA_FACTORS]
    k0 = GAMMA_FACTORS.index(1.0)
    if sep_certified[g0]:
        return g0, "the paper's gamma (the separated baseline is certified there)"
    above = [g for g in line[k0 + 1:] if sep_certified[g]]
    if above:
        return above[0], (f"the separated baseline is not certified at the paper's gamma = {g0:g}; smallest "
                          f"gamma of the line above it where it is: {above[0]:g}")
    return g0, f"the separated baseline is certified at no gamma of the line above the paper's; eps grid at {g0:g}"


def _eps_cells(case: Case) -> list[tuple[float, float, float, float]]:
    """(eps1, eps2, f1, f2) of the eps grid, eps2 slowest (the row order of sensitivity.csv)."""
    return [(case.eps1 * f1, case.eps2 * f2, f1, f2) for f2 in EPS_FACTORS for f1 in EPS_FACTORS]


def designs_study(case: Case) -> tuple[pd.DataFrame, dict[tuple[int, str], Design]]:
    """Every synthesis of the grid: (cells table, {(cell, design): Design} of the certified ones).

    The cells table has one row per synthesis (``CELLS_COLUMNS``): the gamma line's cells
    first (integrated and separated at each gamma, in ``GAMMA_FACTORS`` order), then the eps
    grid's cells not on the line (integrated only), numbered from 1 in that order."""
    g0, e10, e20 = case.gamma, case.eps1, case.eps2
    line = [g0 * f for f in GAMMA_FACTORS]
    tasks = [(cell_case(case, g, e10, e20), w) for g in line for w in DESIGNS]
    res = map_tasks(design_task, tasks, desc=f"sensitivity designs, gamma line {case.name}")
    rows, designs = [], {}

    def add(cell, c, which, factors, grid, out):
        d, reason = out
        rows.append({"cell": cell, "design": which, "grid": grid, "gamma": c.gamma, "eps1": c.eps1,
                     "eps2": c.eps2, "gamma_factor": factors[0], "eps1_factor": factors[1],
                     "eps2_factor": factors[2], "certified": d is not None, "reason": reason})
        if d is not None:
            designs[(cell, which)] = d

    for k, f in enumerate(GAMMA_FACTORS):
        for j, which in enumerate(DESIGNS):
            c, _ = tasks[2 * k + j]
            add(k + 1, c, which, (f, 1.0, 1.0), "gamma_line", res[2 * k + j])
    sep_ok = {g: res[2 * k + 1][0] is not None for k, g in enumerate(line)}
    g_eps, _ = eps_grid_gamma(case, sep_ok)
    f_eps = GAMMA_FACTORS[line.index(g_eps)]
    # an eps cell that coincides with a line cell (the paper's eps, or eps = 0) is not designed twice
    done = {(g, e10, e20) for g in line}
    todo, seen = [], set()
    for e1, e2, f1, f2 in _eps_cells(case):
        if (g_eps, e1, e2) not in done and (e1, e2) not in seen:
            seen.add((e1, e2))
            todo.append(((f_eps, f1, f2), cell_case(case, g_eps, e1, e2)))
    res = map_tasks(design_task, [(c, "integrated") for _, c in todo],
                    desc=f"sensitivity designs, eps grid {case.name}")
    for n, ((factors, c), out) in enumerate(zip(todo, res)):
        add(len(GAMMA_FACTORS) + n + 1, c, "integrated", factors, "eps_grid", out)
    return pd.DataFrame(rows, columns=CELLS_COLUMNS), designs


def gains_frame(designs: dict[tuple[int, str], Design]) -> pd.DataFrame:
    """The certified designs in the gains.csv layout with the cell in front (``GAINS_COLUMNS``)."""
    frames = [to_frame(dataclasses.replace(d, name=which)).assign(cell=cell)
              for (cell, which), d in sorted(designs.items())]
    if not frames:
        return pd.DataFrame(columns=GAINS_COLUMNS)
    return pd.concat(frames, ignore_index=True)[GAINS_COLUMNS]


def read_designs(outdir: Path) -> tuple[pd.DataFrame, dict[tuple[int, str], Design]]:
    """The design stage's two files back: (cells table, {(cell, design): Design})."""
    outdir = Path(outdir)
    cells_path, gains_path = outdir / DESIGNS_NAME, outdir / GAINS_NAME
    cells = pd.read_csv(cells_path, keep_default_na=False)
    gains = pd.read_csv(gains_path)
    for path, frame, cols in ((cells_path, cells, CELLS_COLUMNS), (gains_path, gains, GAINS_COLUMNS)):
        missing = [c for c in cols if c not in frame.columns]
        if missing:
            raise InputError(path, "columns",
                             f"missing {', '.join(missing)} (written by the sensitivity_designs stage)")
    flags = {True: True, False: False, "True": True, "False": False}
    bad = [v for v in cells["certified"] if not isinstance(v, (bool, np.bool_, str)) or v not in flags]
    if bad:
        raise InputError(cells_path, "certified", f"not a boolean: {bad[0]!r}")
    cells["certified"] = cells["certified"].map(flags).astype(bool)
    designs = {}
    by_cell = {k: g for k, g in gains.groupby(["cell", "design"], sort=False)}
    for r in cells[cells["certified"]].itertuples():
        sub = by_cell.get((r.cell, r.design))
        if sub is None:
            raise InputError(gains_path, "cell",
                             f"no gains for certified cell {r.cell} ({r.design}) of {cells_path.name}")
        designs[(int(r.cell), r.design)] = from_frame(sub, r.design)
    return cells, designs

def run_designs(case: Case, outdir: Path) -> list[Path]:
    """Stage ``<case>/sensitivity_designs``: the case file -> sensitivity_designs.csv, sensitivity_gains.csv."""
    from ..artifacts import write_csv

    outdir = Path(outdir)
    cells, designs = designs_study(case)
    return [write_csv(outdir / DESIGNS_NAME, cells), write_csv(outdir / GAINS_NAME, gains_frame(designs))]
