"""The design half of the sensitivity study (``pipeline.studies.sensitivity``): every synthesis of
its grid, as the stage ``<case>/sensitivity_designs``.

The grid (stated before measuring; the module ``sensitivity``'s docstring says why these axes):

* the gamma line: gamma = f x the paper's gamma, f in ``GAMMA_FACTORS`` = 2^(k/2), k = -2..6
  (0.5, 0.707, 1, 1.414, 2, 2.83, 4, 5.66, 8), both designs (``DESIGNS``) at every gamma, with the
  case file's choices;
* the varied choices, each one cell (``axis``, ``value``) at the paper's gamma and at the
  comparison gamma (``compare_gamma``): the paper's gamma when both designs are certified there, else
  the smallest gamma of the line above it where they are (Case 1: the separated baseline is not
  certifiable at 7.5, its smallest gamma is about 7.75, so the comparison gamma is 7.5 x 1.414 =
  10.6; Case 2: the paper's gamma, so its varied cells are at that gamma only):
    - ``observer_decay`` x0.5 and x2 and ``observer_weight`` x0.1 and x10 (``RULE_FACTORS``): the
      ``[synthesis]`` keys of the integrated design's rule (``sound.rule_parameters``), set in the
      cell's case file; the separated baseline has no such key (its rule is ``pipeline.lmi.rule``'s), so
      the cell's baseline is the line's at the same gamma. Not varied when it would not change the
      problem (``not_varied``): Case 2 has observer_decay = 0 (x0.5 and x2 are 0 again; its observers'
      decay bound is the observer strip's b = -2);
    - ``outputs``: C_x and C_e each flipped between the two choices the case files use
      (``OUTPUT_FLIP``: identity <-> frequency; Case 1 identity -> frequency, Case 2 frequency ->
      identity), for both designs: the cell's separated baseline is designed with the same C_x, C_e
      (``separated`` reads them from the case file, like for like);
    - ``formulation``: the simplified variant the case file names (``simplified``, read by
      ``integrated.formulation``; the old integrated design, ``integrated.integrated(variant=...)``,
      certified on that variant's simplified loop) against the line's separated baseline;
    - ``rule_steps``: the case's own ``rule_steps`` instead of this study's ``STEPS``, to show
      whether the reduced step count decides a verdict: at the comparison gamma only, since a
      verdict exists only where both designs are certified (and its 15 steps cost Case 1 ~6 s).
  The strips of a Theorem 3 case are the paper's data, not a choice: never varied. eps1 and eps2
  enter neither design (``pipeline.synthesis.sound`` docstring: the Young bounds they weight are replaced by
  the network storage and the neighbour weight, both decision variables; ``pipeline.synthesis.separated``
  docstring: the couplings they weight are absent by separation), so the eps grid of the earlier
  study varied nothing: dropped, eps1, eps2 kept as columns.

The integrated design is the one the pipeline uses (``integrated.formulation(case)["design"]``):
for ``keeps_delta_a`` (both paper cases) ``sound.design`` at the cell's gamma and choices, started
from the main design's certified point (``certificate_integrated.json`` of the synthesize stage,
``sound.point_from_record``), ``STEPS`` steps of the design rule, through ``map`` inside the task (a
cell is already one task of ``map_tasks``; no pool of pools). A point certified at a smaller gamma is
certified at a larger one, so phase 1 is empty above the case gamma; below it phase 1 (at most
``sound.FEASIBILITY_STEPS`` steps) may or may not reach a certified point: an uncertified cell is
a result (certified False, with the reason), never dropped. ``STEPS`` = 3, fewer than the cases'
rule_steps (15 and 8), for cost: measured on the 2-core machine (2026-12-17, shared, load ~7),
this stage takes 61 s of CPU for Case 1 (34 syntheses: ~1.5 s a 3-step cell, ~6 s a 15-step one or a
10-step phase 1, ~1 s a separated design) and 33 s for Case 2 (24 syntheses; its outputs cell's
failing phase 1 alone 9 s); at 15 steps Case 1's would be about twice that. So a cell's integrated
design is the main design moved ``STEPS`` rule steps at the cell's gamma and choices, not a fresh
run of the synthesize stage's procedure, and the paper cell's design is the main design plus
``STEPS`` steps, not the main design itself (measured, Case 1 at 7.5: K moves 7 %, L_i1 48 %, ITAE
of df 16.1 -> 16.8 Hz s^2: the rule has not converged after the main design's 15 steps). The
``rule_steps`` axis measures what the reduction changes. Case 2's rule steps all end without a
point (the solver answers infeasible_inaccurate from the main design's point, as in the synthesize
stage's own 8 steps), so its keeps_delta_a cells are the main design itself (K_change = 0).
The separated baseline: ``separated.separated(plant, case, gamma=g)`` at exactly the cell's gamma
(no gamma search; a SynthesisError is an uncertified cell with its reason).

Own module, so that editing the response half (simulation, verdict rule, figure) changes only the
response stage's code key and does not re-run the syntheses (stage keys hash their modules' source).

The study is two stages, split as the rest of the pipeline is (design, then response):

* ``<case>/sensitivity_designs`` (``run_designs`` here; fields ``stages.DESIGN_FIELDS``; needs
  ``certificate_integrated.json``). Every synthesis of the grid through ``synthesize`` (one
  adapter) via ``runner.map_tasks`` in two rounds (the gamma line, then the varied choices, whose
  comparison gamma depends on the line's certificates). Writes
    - ``sensitivity_designs.csv``, one row per synthesis (``CELLS_COLUMNS``): cell (1-based: the
      line's cells 1 to 9 in ``GAMMA_FACTORS`` order, then the varied cells), design (integrated /
      separated), axis (``AXES``), value (the varied choice's value at the cell; the gamma on the
      line), factor (value over the case file's, numeric choices), gamma, gamma_factor, eps1, eps2
      (the case file's: recorded, entering no LMI), Cx, Ce, formulation (keeps_delta_a, the simplified
      variant, or separated), observer_decay, observer_weight, steps (the keeps_delta_a rule's, empty
      for the other designs), feasibility_steps (phase-1 steps taken from the start; 0: the start
      point was certified at the cell), K_change, L1_change (max over areas of ||K_i - K_i0||_F /
      ||K_i0||_F, and the same for L_i1, against the main design's gains: how far the cell's
      integrated design is from it), designed (its method's own certificate passed), certified_loop
      (``lmi.variants.loop_class``), certified (on the true loop), reason; key (cell, design);
    - ``sensitivity_gains.csv``, the designed cells' gains in the gains.csv layout
      (``design.to_frame``) with the cell in front: cell, design, area (1-based), matrix (K, L1,
      L, Phi, G, H of Eqs. (3), (11)), row, col (1-based), value (repr-exact, so the response
      stage simulates bit-identical gains).
* ``<case>/sensitivity`` (``sensitivity.run``; fields ``stages.RESPONSE_FIELDS``; needs the two
  files above). Pairs every integrated design with the separated one of the same gamma, C_x and C_e,
  simulates every certified design, applies the rule and writes sensitivity.csv,
  sensitivity_summary.csv and figures/sensitivity.{png,svg}.
"""
from __future__ import annotations

import dataclasses
import json
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from ..paper.cases import Case
from ..model.design import GAINS_COLUMNS as DESIGN_GAINS_COLUMNS, Design, from_frame, to_frame
from ..infra.errors import InputError, SynthesisError
from ..model.plant import build_plant
from ..model.outputs import case_choices, choice_label
from ..infra.loops import TRUE_LOOPS
from ..infra.parallel import map_tasks
from ..lmi.variants import loop_class

GAMMA_FACTORS = tuple(2.0 ** (k / 2) for k in range(-2, 7))
DESIGNS = ("integrated", "separated")
#: Rule steps of every keeps_delta_a cell from the main design's point (module docstring: why 3).
STEPS = 3
#: The integrated design rule's keys varied, with their factors on the case file's value.
RULE_FACTORS = (("observer_decay", (0.5, 2.0)), ("observer_weight", (0.1, 10.0)))
#: The other of the two output choices the case files use.
OUTPUT_FLIP = {"identity": "frequency", "frequency": "identity"}
AXES = ("gamma", "observer_decay", "observer_weight", "outputs", "formulation", "rule_steps")
START_NAME = "certificate_integrated.json"
DESIGNS_NAME = "sensitivity_designs.csv"
GAINS_NAME = "sensitivity_gains.csv"
CELLS_COLUMNS = ["cell", "design", "axis", "value", "factor", "gamma", "gamma_factor", "eps1", "eps2", "Cx", "Ce",
                 "formulation", "observer_decay", "observer_weight", "steps", "feasibility_steps", "K_change",
                 "L1_change", "designed", "certified_loop", "certified", "reason"]
GAINS_COLUMNS = ["cell", *DESIGN_GAINS_COLUMNS]


@dataclass(frozen=True)
class Cell:
    """One synthesis point: ``changes`` are the case file's ``[synthesis]`` keys set at the cell;
    ``method`` the integrated design's formulation (``keeps_delta_a`` or a variant of the paper's
    LMIs); ``steps`` its rule steps (keeps_delta_a only); ``separated``: the cell has its own
    separated synthesis (else it shares the line's at its gamma)."""

    n: int
    axis: str
    value: str
    factor: float
    gamma: float
    gamma_factor: float
    changes: tuple = ()
    steps: int | None = None
    method: str = ""
    separated: bool = True


def _fmt(x: float) -> str:
    return f"{x:.10g}"


def main_method(case: Case) -> str:
    """The integrated design's formulation, as the synthesize stage makes it."""
    from ..synthesis.integrated import formulation
    return formulation(case)["design"]


def is_sound(case: Case) -> bool:
    from ..synthesis import sound
    return main_method(case) == sound.NAME


def cell_case(case: Case, cell: Cell) -> Case:
    """The case file as the cell reads it: its ``[synthesis]`` with the cell's changes."""
    if not cell.changes:
        return case
    return dataclasses.replace(case, synthesis={**case.synthesis, **dict(cell.changes)})


def flipped_outputs(case: Case) -> tuple | None:
    """(C_x, C_e) flipped by ``OUTPUT_FLIP``, or None when neither is a choice it flips."""
    cx, ce = case_choices(case.synthesis)
    fx = OUTPUT_FLIP.get(cx) if isinstance(cx, str) else None
    fe = OUTPUT_FLIP.get(ce) if isinstance(ce, str) else None
    if fx is None and fe is None:
        return None
    return (fx or cx), (fe or ce)


def not_varied(case: Case) -> list[tuple[str, str]]:
    """The choices this case does not vary, each with why (sensitivity_summary.csv ``axes_not_varied``)."""
    from ..synthesis import sound
    from ..synthesis.integrated import formulation

    out = [("eps1, eps2", "enter neither design (pipeline.synthesis.sound, pipeline.synthesis.separated docstrings); recorded")]
    method = main_method(case)
    if method == sound.NAME:
        rp = sound.rule_parameters(case)
        if rp["observer_decay"] == 0:
            b = (f"the observer strip's b = {case.observer_strip.b:g}" if case.observer_strip is not None else
                 "none: the observers have no decay bound")
            out.append(("observer_decay", f"0 in the case file: x0.5 and x2 are 0 again; the observers' decay bound is {b}"))
        if rp["rule_steps"] == STEPS:
            out.append(("rule_steps", f"the case file's rule_steps is the study's {STEPS}"))
    else:
        why = f"the case's integrated design is the variant {method!r}, not keeps_delta_a"
        out += [("observer_decay", why), ("observer_weight", why), ("rule_steps", why),
                ("formulation", why + f" (simplified variant {formulation(case)['variant']!r} already)")]
    if flipped_outputs(case) is None:
        cx, ce = case_choices(case.synthesis)
        out.append(("outputs", f"C_x = {choice_label(cx)}, C_e = {choice_label(ce)}: only identity <-> frequency "
                               "is flipped"))
    return out


def line_cells(case: Case) -> list[Cell]:
    """The gamma line's cells, 1-based, in ``GAMMA_FACTORS`` order."""
    m = main_method(case)
    steps = STEPS if is_sound(case) else None
    return [Cell(k + 1, "gamma", _fmt(case.gamma * f), f, case.gamma * f, f, (), steps, m, True)
            for k, f in enumerate(GAMMA_FACTORS)]


def compare_gamma(case: Case, both: dict[float, bool]) -> tuple[float | None, str]:
    """The comparison gamma from ``{gamma: both designs certified}`` on the line: the paper's gamma when both
    are certified there, else the smallest gamma of the line above it where they are (None: no such gamma),
    and why, in words."""
    if both.get(case.gamma):
        return case.gamma, "the paper's gamma: both designs are certified there"
    above = sorted(g for g, b in both.items() if b and g > case.gamma)
    if not above:
        return None, "no gamma of the line at or above the paper's has both designs certified"
    return above[0], (f"both designs are not certified at the paper's gamma = {case.gamma:g}; the smallest gamma "
                      "of the line above it where they are")


def varied_gammas(case: Case, both: dict[float, bool]) -> list[float]:
    """The gammas of the varied cells: the paper's, then the comparison gamma when it differs."""
    g, _ = compare_gamma(case, both)
    return [case.gamma] + ([g] if g is not None and g != case.gamma else [])


def varied_cells(case: Case, gammas: list[float], first: int, compare: float | None = None) -> list[Cell]:
    """The varied choices at each gamma of ``gammas``, numbered from ``first`` (module docstring);
    the ``rule_steps`` cell at the comparison gamma ``compare`` only."""
    from ..synthesis import sound
    from ..synthesis.integrated import formulation

    m = main_method(case)
    sound_case = m == sound.NAME
    skip = {a for a, _ in not_varied(case)}
    out = []
    for g in gammas:
        f = g / case.gamma
        cells = []
        if sound_case:
            rp = sound.rule_parameters(case)
            for key, factors in RULE_FACTORS:
                if key in skip:
                    continue
                for k in factors:
                    v = rp[key] * k
                    cells.append((key, _fmt(v), k, ((key, v),), STEPS, m, False))
        flip = flipped_outputs(case)
        if flip is not None:
            fx, fe = (choice_label(x) for x in flip)
            cells.append(("outputs", fx if fx == fe else f"{fx}, {fe}", float("nan"), (("Cx", flip[0]), ("Ce", flip[1])),
                          STEPS if sound_case else None, m, True))
        if sound_case:
            v = formulation(case)["variant"]
            cells.append(("formulation", v, float("nan"), (), None, v, False))
            n = sound.rule_parameters(case)["rule_steps"]
            if "rule_steps" not in skip and g == compare:
                cells.append(("rule_steps", str(n), n / STEPS, (), n, m, False))
        for axis, value, factor, changes, steps, method, sep in cells:
            out.append(Cell(first + len(out), axis, value, factor, g, f, changes, steps, method, sep))
    return out


# --------------------------------------------------------------------------- the syntheses

def feasibility_steps(attempts: list[dict]) -> int:
    """Phase-1 steps a keeps_delta_a design took (its certificate's ``attempts``)."""
    ks = [int(m.group(1)) for a in attempts if (m := re.match(r"feasibility step (\d+)", str(a.get("purpose", ""))))]
    return max(ks, default=0)


def gain_change(d: Design, start: dict, m: str) -> float:
    """max over areas of ||M_i - M_i0||_F / ||M_i0||_F, M = K or L1 (M_i0: the main design's, ``start``)."""
    return max(float(np.linalg.norm(a[m] - np.asarray(start[m][i], dtype=float))
                     / np.linalg.norm(np.asarray(start[m][i], dtype=float))) for i, a in enumerate(d.areas))


def synthesize(plant, case: Case, cell: Cell, which: str, start: dict | None) -> tuple[Design | None, str, dict]:
    """THE adapter to the synthesis modules: (design or None, why not certified, info).

    ``case`` is the cell's (``cell_case``); ``start`` the main design's certificate point (keeps_delta_a).
    info: {"feasibility_steps", "K_change", "L1_change", "loop" (the certificate's ``certified_loop``)}
    (None where they do not apply)."""
    from ..synthesis import integrated
    from ..synthesis import separated
    from ..synthesis import sound

    info = {"feasibility_steps": None, "K_change": None, "L1_change": None, "loop": None}
    reason = ""
    try:
        if which == "separated":
            d, cert = separated.separated(plant, case, gamma=cell.gamma)
        elif cell.method == sound.NAME:
            d, cert, _ = sound.design(plant, case, gamma=cell.gamma, steps=cell.steps,
                                      start_point=sound.point_from_record(start), map_fn=map)
            info["feasibility_steps"] = feasibility_steps(cert["attempts"])
            reason = "" if d is not None else cert["reason"]
        else:
            d, cert = integrated.integrated(plant, case, gamma=cell.gamma, variant=cell.method, t_star=False)
        info["loop"] = cert.get("certified_loop")
    except SynthesisError as err:
        msg = str(err)
        prefix = f"{case.path}: synthesis: "
        return None, msg[len(prefix):] if msg.startswith(prefix) else msg, info
    if d is not None and which == "integrated" and start is not None:
        info.update(K_change=gain_change(d, start, "K"), L1_change=gain_change(d, start, "L1"))
    return d, reason, info


def design_task(task: tuple) -> tuple[Design | None, str, dict]:
    """One synthesis: (case file, cell, design, start point) -> ``synthesize``'s answer."""
    case, cell, which, start = task
    return synthesize(build_plant(case.system), cell_case(case, cell), cell, which, start)


def _nan_if_none(value):
    """A table cell: NaN where a design has no value."""
    return float("nan") if value is None else value


def _row(case: Case, cell: Cell, which: str, out: tuple) -> dict:
    from ..synthesis import sound

    d, reason, info = out
    loop = loop_class(info.get("loop"), d is not None)
    cc = cell_case(case, cell)
    cx, ce = case_choices(cc.synthesis)
    rule = which == "integrated" and cell.method == sound.NAME
    rp = sound.rule_parameters(cc) if rule else {}
    nan = float("nan")
    return {"cell": cell.n, "design": which, "axis": cell.axis, "value": cell.value, "factor": cell.factor,
            "gamma": cell.gamma, "gamma_factor": cell.gamma_factor, "eps1": case.eps1, "eps2": case.eps2,
            "Cx": choice_label(cx), "Ce": choice_label(ce),
            "formulation": "separated" if which == "separated" else cell.method,
            "observer_decay": rp.get("observer_decay", nan), "observer_weight": rp.get("observer_weight", nan),
            "steps": cell.steps if rule else nan, "feasibility_steps": _nan_if_none(info["feasibility_steps"]),
            "K_change": _nan_if_none(info["K_change"]), "L1_change": _nan_if_none(info["L1_change"]),
            "designed": d is not None, "certified_loop": loop, "certified": loop in TRUE_LOOPS, "reason": reason}


def _run(case: Case, cells: list[Cell], start, desc: str, rows: list, designs: dict) -> None:
    tasks = [(case, c, w, start) for c in cells for w in (DESIGNS if c.separated else ("integrated",))]
    for (_, c, w, _), out in zip(tasks, map_tasks(design_task, tasks, desc=desc)):
        rows.append(_row(case, c, w, out))
        if out[0] is not None:
            designs[(c.n, w)] = out[0]


def designs_study(case: Case, start: dict | None) -> tuple[pd.DataFrame, dict[tuple[int, str], Design]]:
    """Every synthesis of the grid: (cells table, {(cell, design): Design} of the certified ones).

    ``start``: the main design's certificate point (``read_start``; None for a case whose integrated
    design is a variant of the paper's LMIs). Two rounds: the gamma line, then the varied cells at
    ``varied_gammas`` (which read the line's certificates)."""
    rows, designs = [], {}
    line = line_cells(case)
    _run(case, line, start, f"sensitivity designs, gamma line {case.name}", rows, designs)
    both = {c.gamma: all((c.n, w) in designs for w in DESIGNS) for c in line}
    var = varied_cells(case, varied_gammas(case, both), len(line) + 1, compare_gamma(case, both)[0])
    _run(case, var, start, f"sensitivity designs, varied choices {case.name}", rows, designs)
    return pd.DataFrame(rows, columns=CELLS_COLUMNS), designs


def read_start(outdir: Path, case: Case) -> dict | None:
    """The main integrated design's certified point (``certificate_integrated.json``, synthesize stage),
    checked: written for this case file's formulation and gamma, certified, with a point. None for a case
    whose integrated design is not keeps_delta_a (its cells start from nothing)."""
    from ..synthesis import sound

    if not is_sound(case):
        return None
    path = Path(outdir) / START_NAME
    try:
        cert = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(path, "<file>", f"no such file (written by {case.name}/synthesize)") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise InputError(path, "<file>", f"not JSON ({err})") from None
    if not isinstance(cert, dict):
        raise InputError(path, "<file>", "not a certificate (a JSON object)")
    variant = (cert.get("formulation") or {}).get("variant") if isinstance(cert.get("formulation"), dict) else None
    if variant != sound.NAME:
        raise InputError(path, "formulation.variant", f"{variant!r}, the case file's integrated design is "
                                                      f"{sound.NAME!r}: re-run {case.name}/synthesize")
    g = (cert.get("parameters") or {}).get("case_gamma") if isinstance(cert.get("parameters"), dict) else None
    if g != case.gamma:
        raise InputError(path, "parameters.case_gamma", f"{g!r}, the case file's gamma is {case.gamma!r} (written "
                                                        f"for another case file? re-run {case.name}/synthesize)")
    if cert.get("certified") is not True:
        raise InputError(path, "certified", f"{cert.get('certified')!r}: the main design is not certified, so no "
                                            "cell can start from it")
    pt = cert.get("point")
    n = case.system.n_areas
    try:
        p, _ = sound.point_from_record(pt)
        if not (len(p.K) == len(p.L1) == len(p.P) == n):
            raise ValueError(f"{len(p.K)} K, {len(p.L1)} L1, {len(p.P)} P blocks for {n} areas")
    except (TypeError, KeyError, ValueError, AttributeError) as err:
        raise InputError(path, "point", f"not a certificate point ({err})") from None
    return pt


# --------------------------------------------------------------------------- the files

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
    cells = pd.read_csv(cells_path, keep_default_na=False, na_values=[""], dtype={"value": str, "reason": str,
                                                                                  "Cx": str, "Ce": str})
    gains = pd.read_csv(gains_path)
    for path, frame, cols in ((cells_path, cells, CELLS_COLUMNS), (gains_path, gains, GAINS_COLUMNS)):
        missing = [c for c in cols if c not in frame.columns]
        if missing:
            raise InputError(path, "columns",
                             f"missing {', '.join(missing)} (written by the sensitivity_designs stage)")
    cells["reason"] = cells["reason"].fillna("")
    flags = {True: True, False: False, "True": True, "False": False}
    for col in ("designed", "certified"):
        bad = [v for v in cells[col] if not isinstance(v, (bool, np.bool_, str)) or v not in flags]
        if bad:
            raise InputError(cells_path, col, f"not a boolean: {bad[0]!r}")
        cells[col] = cells[col].map(flags).astype(bool)
    bad = sorted(set(cells["design"]) - set(DESIGNS))
    if bad:
        raise InputError(cells_path, "design", f"unknown design {bad[0]!r} (allowed: {', '.join(DESIGNS)})")
    bad = sorted(set(cells["axis"]) - set(AXES))
    if bad:
        raise InputError(cells_path, "axis", f"unknown axis {bad[0]!r} (allowed: {', '.join(AXES)})")
    designs = {}
    by_cell = {k: g for k, g in gains.groupby(["cell", "design"], sort=False)}
    for r in cells[cells["designed"]].itertuples():
        sub = by_cell.get((r.cell, r.design))
        if sub is None:
            raise InputError(gains_path, "cell",
                             f"no gains for designed cell {r.cell} ({r.design}) of {cells_path.name}")
        designs[(int(r.cell), r.design)] = from_frame(sub, r.design)
    return cells, designs


def run_designs(case: Case, outdir: Path) -> list[Path]:
    """Stage ``<case>/sensitivity_designs``: the case file and certificate_integrated.json ->
    sensitivity_designs.csv, sensitivity_gains.csv."""
    from ..infra.artifacts import write_csv

    outdir = Path(outdir)
    cells, designs = designs_study(case, read_start(outdir, case))
    return [write_csv(outdir / DESIGNS_NAME, cells), write_csv(outdir / GAINS_NAME, gains_frame(designs))]
