"""Where the printed gains sit in the certified set (issue 8 item 3).

The set: the case file's formulation (variant, C_x, C_e, strips, gamma, eps) at the rule's margin
(``rule.SOLVE_MARGIN``) with the rule's conditioning bound cond(Z_i), cond(Q_i) <= kappa and the
radius ||(Zh, Qh, M1h, M2h)||_2 <= conic.RADIUS of feasp (needed: a linear functional is unbounded
on the set otherwise). It is sampled by N_SAMPLES objectives, each one task of
``infra.parallel.map_tasks`` with its own seed:

* ``min_gain``: the design rule itself (the integrated design's point);
* ``min_trace_Z`` / ``max_trace_Z``: sum_i tr Z_i (original coordinates) down and up;
* ``random_k``: <C_k, (Zh, Qh, M1h, M2h)> with C_k standard normal (seed SEED + k), in the
  scaled coordinates where the radius lives (``objectives.Objective.linear``'s convention).

Every sample point is re-checked with numpy (``recheck.recheck``, ``recheck.certified``); only certified
points count. Per entry of K_i and per eigenvalue (per area, controller A_i - B_i K_i and
observer Phi_i, ranked by real part) the sampled min / median / max, the printed value and
whether it lies in [min, max] are written to feasible_set.csv (``COLUMNS``, one row per
quantity). Also one row ``printed_in_set``: whether the printed K, L1 satisfy the same set's
LMIs and cond bound with Z, Q free (a feasibility solve with the gains fixed).
"""
from __future__ import annotations

from dataclasses import replace
from functools import partial
from pathlib import Path

import numpy as np
import pandas as pd

from ..lmi import solve as lmi
from ..model import closedloop
from ..lmi import rule
from ..infra.artifacts import write_csv, write_text
from ..paper.cases import Case
from ..lmi.conic import DELTA, RADIUS, build, solve
from ..model.design import from_K_L1, from_published
from ..synthesis.integrated import case_spec, decoupled_hint, formulation, rule_design
from ..model.plant import Plant, build_plant
from ..lmi.objectives import Objective, inner_product
from ..lmi.recheck import certified, gains, recheck
from ..lmi.spec import Spec
from ..lmi.variants import VARIANTS
from ..infra.parallel import map_tasks

N_SAMPLES = 30
SEED = 20240814
COLUMNS = ["quantity", "system", "area", "index", "printed", "sampled_min", "sampled_median", "sampled_max",
           "inside", "n_samples"]


def _cost_trace(Z, Q, M1, M2, s, sign):
    return sign * sum(inner_product(np.eye(z.shape[0]), z) for z in Z)


def sample_objective(spec: Spec, kind: str, seed: int | None, kappa: float = rule.KAPPA) -> Objective:
    """The set's constraints (R3) with one objective of the module docstring (radius on)."""
    base = rule.gamma_objective(spec, kappa)
    cond_only = replace(base, name=kind, scalars=tuple(s for s in base.scalars if s != "gamma2"), gamma2=None,
                        radius=True)
    if kind in ("min_trace_Z", "max_trace_Z"):
        return replace(cond_only, cost=partial(_cost_trace, sign=1.0 if kind == "min_trace_Z" else -1.0),
                       cost_scaled=False)
    rng = np.random.default_rng(seed)
    C = tuple([rng.standard_normal(a.shape) for a in shapes] for shapes in _shapes(spec))
    nrm = np.sqrt(sum(float(np.sum(c ** 2)) for cs in C for c in cs))
    C = tuple([c / nrm for c in cs] for cs in C)
    lin = Objective.linear(C, name=kind)
    return replace(cond_only, cost=lin.cost, cost_scaled=True, params=cond_only.params + lin.params)


def _shapes(spec: Spec):
    N = spec.N
    n = [a.shape[0] for a in spec.Ai]
    return ([np.zeros((n[i], n[i])) for i in range(N)], [np.zeros((n[i], n[i])) for i in range(N)],
            [np.zeros((spec.Bi[i].shape[1], n[i])) for i in range(N)],
            [np.zeros((n[i], spec.Ci[i].shape[0])) for i in range(N)])


def _sample(task) -> dict:
    """One task: (spec, variant, scaling, kind, seed) -> {"kind", "status", "certified", "K", "L1"}."""
    spec, variant, scaling, kind, seed = task
    b = build(spec, variant, sample_objective(spec, kind, seed), scaling, margin=rule.SOLVE_MARGIN)
    out = {"kind": kind, "seed": seed, "certified": False, "K": None, "L1": None}
    # a point counts when the numpy re-check passes, whatever the status; a solve whose point does
    # not is retried as every other solve is (equilibration off, same tolerances)
    for settings in ({}, lmi.RETRY_SETTINGS):
        sol = solve(b, settings)
        out["status"] = sol.status
        if sol.Z is None:
            continue
        ch = recheck(spec, VARIANTS[variant], scaling, sol.Z, sol.Q, sol.M1, sol.M2)
        ok, _ = certified(ch, DELTA)
        K, L1, cz, cq = gains(sol.Z, sol.Q, sol.M1, sol.M2)
        out.update(certified=bool(ok and max(cz + cq) <= 1.01 * rule.KAPPA), K=K, L1=L1)
        if out["certified"]:
            break
    return out


def _eigs(plant: Plant, d) -> dict:
    out = {}
    for i in range(plant.n_areas):
        for system, M in (("controller", closedloop.area_controller(plant, d, i)),
                          ("observer", closedloop.area_observer(d, i))):
            ev = np.linalg.eigvals(M)
            ev = ev[np.lexsort((np.abs(ev.imag), ev.real))]
            out[(system, i + 1)] = ev
    return out


def table(plant: Plant, published, samples: list[dict]) -> pd.DataFrame:
    """The per-quantity rows of feasible_set.csv from certified samples."""
    good = [s for s in samples if s["certified"]]
    rows = []
    designs = [from_K_L1("sample", s["K"], s["L1"], plant) for s in good]
    for i, pa in enumerate(published.areas):
        Ks = np.array([np.ravel(s["K"][i]) for s in good]) if good else np.zeros((0, pa["K"].size))
        for j, p in enumerate(np.ravel(pa["K"])):
            rows.append(_row("K", "", i + 1, j + 1, float(p), Ks[:, j] if len(Ks) else np.array([])))
        norms = np.array([np.linalg.norm(s["K"][i]) for s in good])
        rows.append(_row("K_norm", "", i + 1, 0, float(np.linalg.norm(pa["K"])), norms))
    pe = _eigs(plant, published)
    se = [_eigs(plant, d) for d in designs]
    for key, ev in pe.items():
        for k, lam in enumerate(ev):
            re = np.array([e[key][k].real for e in se])
            im = np.array([abs(e[key][k].imag) for e in se])
            rows.append(_row("eig_real", key[0], key[1], k + 1, float(lam.real), re))
            rows.append(_row("eig_abs_imag", key[0], key[1], k + 1, float(abs(lam.imag)), im))
    return pd.DataFrame(rows, columns=COLUMNS)


def _row(q, system, area, index, printed, vals):
    if len(vals) == 0:
        return (q, system, area, index, printed, np.nan, np.nan, np.nan, False, 0)
    lo, med, hi = float(vals.min()), float(np.median(vals)), float(vals.max())
    return (q, system, area, index, printed, lo, med, hi, bool(lo <= printed <= hi), int(len(vals)))


def printed_in_set(spec: Spec, variant: str, scaling, published) -> dict:
    """Do the printed gains satisfy the set (LMIs at the margin, cond <= kappa), Z and Q free?"""
    base = rule.gamma_objective(spec)
    obj = replace(base, name="printed_in_set", scalars=tuple(s for s in base.scalars if s != "gamma2"),
                  gamma2=None, cost=None)
    fixed = ([a["K"] for a in published.areas], [a["L1"] for a in published.areas])
    b = build(spec, variant, obj, scaling, margin=rule.SOLVE_MARGIN, fixed_gains=fixed)
    ok = False
    for settings in ({}, lmi.RETRY_SETTINGS):      # retried unless the re-check passes, as _sample
        sol = solve(b, settings)
        if sol.Z is not None:
            M1 = [k @ z for k, z in zip(fixed[0], sol.Z)]
            M2 = [q @ l for q, l in zip(sol.Q, fixed[1])]
            ok = certified(recheck(spec, VARIANTS[variant], scaling, sol.Z, sol.Q, M1, M2), DELTA)[0]
        if ok:
            break
    return {"status": sol.status, "certified": bool(ok)}


def study(plant: Plant, case: Case, n_samples: int = N_SAMPLES) -> tuple[pd.DataFrame, dict]:
    f = formulation(case)
    spec = case_spec(plant, case)
    hints, _ = decoupled_hint(spec, f["variant"])
    design = rule_design(spec, f["variant"], hints)
    sc = design.scaling
    kinds = ["min_trace_Z", "max_trace_Z"] + [f"random_{k + 1}" for k in range(n_samples - 3)]
    tasks = [(spec, f["variant"], sc, kind, None if kind.endswith("trace_Z") else SEED + k)
             for k, kind in enumerate(kinds)]
    samples = [{"kind": "min_gain", "seed": None, "status": design.point.status if design.point else None,
                "certified": design.certified, "K": design.K, "L1": design.L1}]
    samples += map_tasks(_sample, tasks, desc=f"{case.name}: feasible-set samples")
    pub = from_published(case.published, plant)
    tab = table(plant, pub, samples)
    pin = printed_in_set(spec, f["variant"], sc, pub)
    # printed = 1 (in the set), 0 (the solve ended optimal/infeasible without a certified point), NaN (undecided)
    decided = pin["status"] in ("optimal", "infeasible")
    tab = pd.concat([tab, pd.DataFrame([("printed_in_set", pin["status"], 0, 0,
                                         float(pin["certified"]) if decided or pin["certified"] else np.nan,
                                         np.nan, np.nan, np.nan, pin["certified"], 1)], columns=COLUMNS)],
                    ignore_index=True)
    meta = {"n_objectives": len(samples), "n_certified": sum(s["certified"] for s in samples),
            "statuses": [s["status"] for s in samples], "printed_in_set": pin}
    return tab, meta


def findings_text(case: Case, tab: pd.DataFrame, meta: dict) -> str:
    k = tab[tab.quantity == "K"]
    e = tab[tab.quantity == "eig_real"]
    lines = [f"# Feasible set: {case.name}", "",
             f"{meta['n_objectives']} objectives (min gain, min/max tr Z, {meta['n_objectives'] - 3} random linear "
             f"functionals) over the case file's formulation at the rule's margin, cond <= {rule.KAPPA:g}, radius "
             f"{RADIUS:g}: {meta['n_certified']} certified points (statuses: "
             + ", ".join(f"{v} {meta['statuses'].count(v)}" for v in sorted(set(map(str, meta['statuses']))))
             + "). Printed gains in that set (Z, Q free): "
             + ("yes" if meta["printed_in_set"]["certified"] else
                "no" if meta["printed_in_set"]["status"] in ("optimal", "infeasible") else "undecided")
             + f" (solve status {meta['printed_in_set']['status']}).", "",
             f"K entries inside the sampled range: {int(k.inside.sum())} of {len(k)}; closed-loop eigenvalues "
             f"(real part, per area controller and observer) inside: {int(e.inside.sum())} of {len(e)}.", "",
             "| area | ||K_pub|| | sampled ||K|| min | median | max |", "|---|---|---|---|---|"]
    for r in tab[tab.quantity == "K_norm"].itertuples():
        lines.append(f"| {r.area} | {r.printed:.4g} | {r.sampled_min:.4g} | {r.sampled_median:.4g} | {r.sampled_max:.4g} |")
    return "\n".join(lines) + "\n"


def run(case: Case, outdir: Path) -> list[Path]:
    """Stage: feasible_set.csv, feasible_set_findings.md and figures/feasible_set.{png,svg} of one case."""
    outdir = Path(outdir)
    plant = build_plant(case.system)
    tab, meta = study(plant, case)
    from . import plots
    return [write_csv(outdir / "feasible_set.csv", tab),
            write_text(outdir / "feasible_set_findings.md", findings_text(case, tab, meta)),
            *plots.feasible_set_figure(case, tab, outdir / "figures" / "feasible_set")]
