"""The formulation sweep: every variant x (C_x, C_e) by the design rule, tidy in formulations.csv.

Rows are solved by ``integrated.rule_design``, the procedure of the integrated design, so the row of
the case file's formulation is the design (same solves, same numbers). formulations.csv is long:
one row per formulation (variant, C_x, C_e), metric and area (columns ``TIDY_COLUMNS``; ``value``
holds numbers and booleans as 0/1, ``text`` holds statuses and reasons; area 0 = not per area).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from ..lmi import solve as lmi
from ..lmi import rule
from ..infra.artifacts import write_csv, write_text
from ..paper.cases import Case
from ..verify.verification import hinf_of, strip_summary
from ..model.design import from_K_L1, from_published
from ..synthesis.findings import sweep_findings_text
from ..verify.gaindiff import relative_errors
from ..synthesis.integrated import case_spec, formulation, rule_design
from ..model.plant import Plant, build_plant
from ..model.outputs import output_matrix
from ..lmi.variants import VARIANTS
from ..infra.parallel import map_tasks

#: C_x / C_e pairs of the sweep (the paper never states them).
SWEEP_OUTPUTS = (("identity", "identity"), ("frequency", "frequency"), ("zero", "zero"),
                 ("frequency", "zero"), ("identity", "zero"))
KEYS = ["variant", "Cx", "Ce"]
TIDY_COLUMNS = KEYS + ["in_case_file", "metric", "area", "value", "text"]


def formulations(plant: Plant, case: Case, variants=tuple(VARIANTS), outputs=SWEEP_OUTPUTS,
                 analyse_published: bool = True) -> pd.DataFrame:
    """One row per variant x (C_x, C_e): verdict, t*, time, H-inf norm, strips, distance to the published gains.

    Every row is solved by ``solve_formulation``, the procedure of the integrated
    design, so the row of the case file's formulation is the design (same solves,
    same numbers). ``decoupled`` is solved once per C choice and reused as the other
    variants' pilot hint. ``t_status`` / ``t_recomputed``: the min-t solve's status and
    the margin recomputed at its point (``lmi.Outcome``); t_star is empty unless the
    status is ``optimal``, and no row is certified from a non-optimal solve.

    ``published_*``: whether the printed gains satisfy the same formulation
    (decision variables Z, Q only; ``lmi.analyse_gains``): one min-t solve at the
    row's own design scaling (the decoupled hint when the row is not certified),
    falling back to the full pilot ladder whenever that solve is not decisive.

    The C choices are independent (the hint chain stays inside one choice): one task each,
    through ``infra.parallel.map_tasks``.
    """
    outputs = list(outputs)
    tasks = [(plant, case, Cx, Ce, tuple(variants), analyse_published) for Cx, Ce in outputs]
    groups = map_tasks(_sweep_task, tasks, desc=f"{case.name}: formulation sweep")
    return pd.DataFrame([row for g in groups for row in g])


def _sweep_task(task) -> list[dict]:
    return _sweep_group(*task)


def _sweep_group(plant: Plant, case: Case, Cx, Ce, variants: tuple, analyse_published: bool) -> list[dict]:
    """The sweep rows of one (C_x, C_e) choice (see ``formulations``)."""
    f = formulation(case)
    pub = from_published(case.published, plant) if case.published is not None else None
    pubK = [a["K"] for a in pub.areas] if pub else None
    pubL1 = [a["L1"] for a in pub.areas] if pub else None
    N = plant.n_areas
    rows = []
    spec = case_spec(plant, case, Cx=Cx, Ce=Ce)
    dec = None
    for vname in sorted(variants, key=lambda v: v != "decoupled"):   # decoupled first: its scaling is a hint
        hints = (dec.scaling,) if vname != "decoupled" and dec is not None and dec.certified else ()
        out = rule_design(spec, vname, hints)
        if vname == "decoupled":
            dec = out.pilot
        hint = hints[0] if hints else None
        row = {"variant": vname, "Cx": Cx, "Ce": Ce, "objective": rule.NAME, "certified": out.certified,
               "reason": out.reason, "t_star": out.t_star, "t_status": out.t_status,
               "t_recomputed": out.pilot.t_recomputed,
               "n_solves": len(out.attempts), "pilot_hint": "decoupled" if hint is not None else "",
               "in_case_file": vname == f["variant"] and _same(Cx, f["Cx"]) and _same(Ce, f["Ce"])}
        if pub is not None and analyse_published:
            sc = out.scaling if out.certified else (dec.scaling if dec is not None and dec.certified else None)
            po = lmi.analyse_gains(spec, vname, (pubK, pubL1), scaling=sc)
            row["published_certified"] = po.certified
            row["published_t_star"] = po.t_star
            row["published_t_status"] = po.t_status
            row["published_t_recomputed"] = po.t_recomputed
            row["published_n_solves"] = len(po.attempts)
        if out.K is not None:
            d = from_K_L1("candidate", out.K, out.L1, plant)
            row["hinf_identity"] = hinf_of(plant, d, output_matrix("identity", N),
                                           output_matrix("identity", N), crosscheck=False)["norm"]
            row["hinf_choice"] = hinf_of(plant, d, spec.Cx, spec.Ce, crosscheck=False)["norm"]
            row.update(strip_summary(plant, case, d))
            if pub is not None:
                row.update(relative_errors(pub, out.K, out.L1))
        rows.append(row)
    return rows


def _same(choice, case_choice) -> bool:
    """A sweep choice (a name) is the case file's when that is the same name; an explicit matrix
    of the case file is no named choice of the sweep (``==`` on it would compare entry-wise)."""
    return isinstance(choice, str) and isinstance(case_choice, str) and choice == case_choice


def tidy(sweep: pd.DataFrame) -> pd.DataFrame:
    """Wide sweep rows -> TIDY_COLUMNS (a metric named ..._areaK or areaK_... gets area K)."""
    import re
    rows = []
    for r in sweep.to_dict("records"):
        for col, v in r.items():
            if col in KEYS or col == "in_case_file":
                continue
            m = re.match(r"^(.*)_area(\d+)$", col) or re.match(r"^area(\d+)_(.*)$", col)
            if m and col.startswith("area"):
                metric, area = m.group(2), int(m.group(1))
            elif m:
                metric, area = m.group(1), int(m.group(2))
            else:
                metric, area = col, 0
            if isinstance(v, (bool, np.bool_)):
                val, text = float(v), ""
            elif isinstance(v, (int, float, np.floating, np.integer)) and v is not None:
                val, text = float(v), ""
            elif v is None:
                val, text = float("nan"), ""
            else:
                val, text = float("nan"), str(v)
            rows.append((r["variant"], r["Cx"], r["Ce"], bool(r["in_case_file"]), metric, area, val, text))
    return pd.DataFrame(rows, columns=TIDY_COLUMNS)


def run(case: Case, outdir: Path, *, outputs=SWEEP_OUTPUTS) -> list[Path]:
    """Stage: the formulation sweep of one case; writes formulations.csv (tidy) and formulations_findings.md."""
    outdir = Path(outdir)
    plant = build_plant(case.system)
    sweep = formulations(plant, case, outputs=outputs)
    return [write_csv(outdir / "formulations.csv", tidy(sweep)),
            write_text(outdir / "formulations_findings.md", sweep_findings_text(case, formulation(case), sweep))]


def wide(tidy_frame: pd.DataFrame) -> pd.DataFrame:
    """TIDY_COLUMNS -> one row per formulation, one column per metric (areaK suffixed), for readers
    that want the sweep as a table (the inverse of ``tidy`` up to column order and dtypes)."""
    rows = {}
    for r in tidy_frame.itertuples(index=False):
        key = (r.variant, r.Cx, r.Ce)
        row = rows.setdefault(key, {"variant": r.variant, "Cx": r.Cx, "Ce": r.Ce, "in_case_file": bool(r.in_case_file)})
        name = r.metric if r.area == 0 else f"{r.metric}_area{r.area}"
        text = r.text if isinstance(r.text, str) else ""
        row[name] = text if text else r.value
    return pd.DataFrame(list(rows.values()))
