"""Trade-off fronts of the two methods, per case: compare the methods, not one design rule's pick.

Why. The design rule (``pipeline.sound``, ``pipeline.rule``) minimises a gain bound at a fixed gamma,
so it returns the weakest controller each method's LMI admits; the integrated method's set is looser,
so its weakest member is weaker, and "integrated vs separated at equal gamma" compares how weak each
set lets a controller be, not which method designs better loops. A front spans each method's
designs from weak to strong and lets the comparison be made at equal effort.

The families (stated before measuring, the same for both methods where both can have them):
* ``gamma_cap``: for each cap factor c in ``CAP_FACTORS`` (10 values, 1 to 1000, log-spaced), the design
  of smallest certifiable gamma with every area's controller gain bound rho_K,i <= c x rho_K,i of that
  method's own rule design at the case gamma (``certificate_<design>.json``):
  - integrated (``keeps_delta_a``): min gamma^2 over the true-loop certificate (``pipeline.ica``,
    ``FRONT_STEPS`` steps from the rule design's certified point, which meets every cap c >= 1), with
    the case's strips; rho_K,i = [K_i, -K_i] P_i^-1 [K_i, -K_i]^T (the energy-to-peak bound of u_i);
  - separated: every area's controller at its smallest gamma under the cap, every observer at its
    smallest gamma (``separated.min_gamma_area``), the design's gamma the largest of those; rho_K,i =
    K_i Z_i K_i^T, its certificate per area.
  The caps are each method's knob, in its own Lyapunov metric; the comparison is made on measured
  quantities of the implemented loop (``evaluate``), never on the caps. Measured: min gamma does not
  ask the integrated method for a stronger controller (Case 1: max ||K_i|| 0.65-0.85 for every cap;
  gamma certified on the true loop falls 6.6 -> 5.8), so its cap family stays where its rule design is.
* ``seeded`` (integrated only): from separated front points ``SEEDED_POINTS``, min gamma with every
  area's gain bound capped at the seed's own (true-loop metric): the integrated method at no more
  effort than the baseline's design, which spans the baseline's effort range.
* ``decay``: each method's design of smallest gamma with every controller and observer eigenvalue left
  of -alpha, alpha in ``DECAY_RATES`` (``decay_case``: the integrated design's control strip on
  A - BK + Delta A, the separated baseline's per area, what each method can impose).
* ``rule`` (point 0): each method's rule design at the case gamma, and the printed gains.

Per design (``evaluate``, the case's load steps, the exact simulation of ``pipeline.simulate``):
ITAE and peak of df, dPtie and ACE (totals over areas and load steps, each window from its step to the
next, as metrics.csv), the largest 2 % settling time of df (band: 2 % of that window's peak of the
same design), the transient effort (peak |du/dt|, peak |u - d|, int (u - d)^2 dt, the total variation
of u: u tends to d after every step, so int u^2 and peak |u| are mostly the steady input every design
must supply), max ||K_i||, the true-loop H-infinity norm for C = I and for the frequency outputs, the
slowest observer pole and the slowest eigenvalue of Eq. (14) without the conserved mode.

Comparisons (``pipeline.claim_checks``) read fronts.csv: dominance over the shared effort range
(integrated better only where its ITAE lies below the separated front at equal transient effort,
log-linear interpolation between front points), equal effort, and each method's smallest gamma.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from ..cases import Case
from ..design import Design, from_K_L1
from ..errors import SynthesisError
from ..model import build_plant
from .runner import map_tasks

CAP_FACTORS = tuple(float(10 ** (3 * k / 9)) for k in range(10))
#: Decay rates of the equal-decay family (1/s): every controller and observer eigenvalue left of -alpha.
DECAY_RATES = (0.1, 0.3, 1.0)
#: Left edge of the decay strips (1/s): far enough left that no design's eigenvalue reaches it.
DECAY_LEFT = -100.0
METHODS = ("integrated", "separated")
FAMILIES = ("gamma_cap", "seeded", "decay")
FRONT_STEPS = 3
#: Separated front points the seeded family starts from (1-based): every other cap and the last, the
#: span of the separated front at half the cost (measured: 2.4 s of CPU a seeded point, Case 1).
SEEDED_POINTS = (1, 3, 5, 7, 10)
FRONTS_NAME = "fronts.csv"
COLUMNS = ["method", "family", "point", "knob", "metric", "value"]
#: The metrics of fronts.csv, in order, with their units (schema.py documents them).
METRICS = ("certified", "gamma", "itae_df", "itae_dptie", "itae_ace", "peak_df", "peak_dptie", "peak_ace",
           "settling_df", "peak_du_dt", "peak_u_minus_d", "int_u_minus_d_sq", "total_variation_u", "max_norm_K",
           "hinf_identity", "hinf_frequency", "slowest_observer_pole", "slowest_composite_pole")


def _rho_refs(outdir: Path) -> dict:
    """Each method's rule design: its per-area gain bounds rho_K,i and what a front point starts from."""
    ci = json.loads((outdir / "certificate_integrated.json").read_text())
    cs = json.loads((outdir / "certificate_separated.json").read_text())
    return {"integrated": {"rho": [float(v) for v in ci["rho_K"]], "point": ci["point"]},
            "separated": {"rho": [float(v) for v in cs["rule"]["rho_K"]],
                          "weight": [float(a["controller"]["weight"]) for a in cs["areas"]]}}


def decay_case(case: Case, alpha: float) -> Case:
    """The case with strips asking every controller and observer eigenvalue left of -alpha (kept where
    the case's own strips ask more)."""
    import dataclasses

    from ..cases import Strip

    ctrl = case.control_strip
    obs = case.observer_strip
    c = Strip(min(ctrl.a, DECAY_LEFT) if ctrl else DECAY_LEFT, min(ctrl.b, -alpha) if ctrl else -alpha)
    o = Strip(min(obs.a, DECAY_LEFT) if obs else DECAY_LEFT, min(obs.b, -alpha) if obs else -alpha)
    return dataclasses.replace(case, control_strip=c, observer_strip=o)


def decay_task(task: tuple) -> dict:
    """One point of the equal-decay family: each method's design of smallest gamma with the strips of
    ``decay_case`` (the integrated design's control strip on A - BK + Delta A, the separated baseline's
    per area: what each method can impose); no cap. Smallest gamma, not the rule at the case gamma:
    measured, with Re < -0.1 on A - BK + Delta A no start of the integrated method is certified at
    Case 1's gamma = 7.5 within 10 feasibility steps, and the separated baseline has no design at 7.5."""
    case, method, k, alpha = task
    plant = build_plant(case.system)
    dc = decay_case(case, alpha)
    name = f"{method}_decay_{k + 1}"
    try:
        if method == "integrated":
            from .. import sound

            d, cert, _ = sound.design(plant, dc, gamma=None, name=name, objective="min_gamma", steps=FRONT_STEPS,
                                      map_fn=map)
            return {"method": method, "family": "decay", "point": k + 1, "knob": alpha, "design": _gains(d),
                    "gamma": cert["parameters"]["gamma"] if d is not None else None, "reason": cert["reason"]}
        return _separated_min_gamma(plant, dc, method, "decay", k, alpha, None)
    except SynthesisError as err:
        return {"method": method, "family": "decay", "point": k + 1, "knob": alpha, "design": None,
                "gamma": None, "reason": str(err)}


def _separated_min_gamma(plant, case: Case, method: str, family: str, k: int, knob: float, ref) -> dict:
    """The separated method's min-gamma design: every area's controller (capped when ``ref``) and observer
    at its smallest gamma (``separated.min_gamma_area``), the design's gamma the largest."""
    from .. import separated
    from ..integrated import case_spec

    spec = case_spec(plant, case)
    K, L1, gam, why = [], [], [], []
    for i in range(plant.n_areas):
        cap = None if ref is None else knob * ref["rho"][i]
        w = 1.0 if ref is None else ref["weight"][i]
        rc = separated.min_gamma_area(spec, i, "controller", cap=cap, w=w)
        ro = separated.min_gamma_area(spec, i, "observer")
        for r in (rc, ro):
            gam.append(r["gamma"])
            if not r["certified"]:
                why.append(r["reason"])
        K.append(rc["gain"])
        L1.append(ro["gain"])
    ok = not why and all(g is not None for g in gam)
    d = from_K_L1(f"{method}_{family}_{k + 1}", K, L1, plant) if ok else None
    return {"method": method, "family": family, "point": k + 1, "knob": knob, "design": _gains(d),
            "gamma": max(gam) if ok else None, "reason": "; ".join(why)}


def seeded_task(task: tuple) -> dict:
    """The integrated method at the separated front's effort: from separated front point k (its gains,
    certified on the true loop by the analysis, ``ica.initial_point``), min gamma with every area's gain
    bound capped at the seed's own (in the true-loop certificate's metric): the integrated method's
    answer at no more effort than the baseline's design, the direction that is feasible (the reverse,
    a separated design capped at the integrated one's bound, is not: the rule gives the separated
    method's smallest bound, which the integrated designs' lie far below)."""
    case, k, knob, gains = task
    plant = build_plant(case.system)
    from .. import ica, sound

    if gains is None:
        return {"method": "integrated", "family": "seeded", "point": k + 1, "knob": knob, "design": None,
                "gamma": None, "reason": "the seed is not certified"}
    pb = sound.problem(plant, case, None)
    K = [np.array(a) for a, _ in gains]
    L1 = [np.array(m) for _, m in gains]
    for kappa in ica.KAPPA_LADDER:
        pb.kappa = kappa
        pt, an = ica.initial_point(pb, K, L1)
        if an["gamma"] is not None:
            break
    else:
        return {"method": "integrated", "family": "seeded", "point": k + 1, "knob": knob, "design": None,
                "gamma": None, "reason": "the seed has no true-loop certificate at any gamma"}
    caps = tuple(ica._rho(pt.K[i], pt.P[i]) * (1 + 1e-6) for i in range(plant.n_areas))
    d, cert, _ = sound.design(plant, case, gamma=None, name=f"integrated_seeded_{k + 1}", caps=caps,
                              objective="min_gamma", steps=FRONT_STEPS, start_point=(pt, pb.kappa), map_fn=map)
    return {"method": "integrated", "family": "seeded", "point": k + 1, "knob": knob, "design": _gains(d),
            "gamma": cert["parameters"]["gamma"] if d is not None else None, "reason": cert["reason"]}


def front_task(task: tuple) -> dict:
    """One point of the min-gamma family under caps: {"method", "family", "point", "knob", "design" (gains)
    or None, "gamma", "reason"}."""
    case, method, k, c, ref = task
    plant = build_plant(case.system)
    name = f"{method}_front_{k + 1}"
    if method == "integrated":
        from .. import sound

        caps = tuple(c * r for r in ref["rho"])
        d, cert, _ = sound.design(plant, case, gamma=None, name=name, caps=caps, objective="min_gamma",
                                  steps=FRONT_STEPS, start_point=sound.point_from_record(ref["point"]),
                                  map_fn=map)
        return {"method": method, "family": "gamma_cap", "point": k + 1, "knob": c, "design": _gains(d), "gamma":
                cert["parameters"]["gamma"] if d is not None else None, "reason": cert["reason"]}
    return _separated_min_gamma(plant, case, method, "gamma_cap", k, c, ref)


def _gains(d: Design | None):
    return None if d is None else [(a["K"].tolist(), a["L1"].tolist()) for a in d.areas]


def evaluate(plant, case: Case, d: Design) -> dict:
    """The measured quantities of the module docstring for one design (``METRICS`` but certified, gamma)."""
    from .. import checks, closedloop, metrics, simulate
    from ..eigen import conserved_mask
    from ..model import conserved_tie_mode
    from ..outputs import case_choices, output_matrix

    N = plant.n_areas
    tr = simulate.simulate(plant, d, case)
    t = tr.t
    wins = metrics.step_windows(case)
    out = {k: 0.0 for k in ("itae_df", "itae_dptie", "itae_ace", "peak_df", "peak_dptie", "peak_ace", "settling_df")}
    sig = {"df": tr.x[:, 0::5], "dptie": tr.x[:, 3::5], "ace": tr.ace}
    for j, (t0, t1, _) in enumerate(wins):
        m = metrics.window_mask(t, t0, t1, j == len(wins) - 1)
        tau = t[m] - t0
        for name, Y in sig.items():
            for i in range(N):
                y = Y[m, i]
                out[f"itae_{name}"] += metrics.itae(tau, y, 0.0, t0=0.0)
                out[f"peak_{name}"] = max(out[f"peak_{name}"], float(np.abs(y).max()))
                if name == "df":
                    ts = metrics.settling_time(tau, y)
                    out["settling_df"] = max(out["settling_df"], ts) if np.isfinite(ts) else float("inf")
    ud = tr.u - tr.d
    out["peak_du_dt"] = max(metrics.peak_rate(t, tr.u[:, i]) for i in range(N))
    out["peak_u_minus_d"] = float(np.abs(ud).max())
    out["int_u_minus_d_sq"] = float(sum(metrics.integral_square(t, ud[:, i]) for i in range(N)))
    out["total_variation_u"] = float(np.abs(np.diff(tr.u, axis=0)).sum())
    out["max_norm_K"] = float(max(np.linalg.norm(a["K"]) for a in d.areas))
    cx, ce = case_choices(case.synthesis)
    for label, Cx, Ce in (("identity", output_matrix("identity", N), output_matrix("identity", N)),
                          ("frequency", output_matrix("frequency", N), output_matrix("frequency", N))):
        out[f"hinf_{label}"] = checks.hinf_of(plant, d, Cx, Ce, crosscheck=False)["norm"]
    out["slowest_observer_pole"] = float(max(np.linalg.eigvals(a["Phi"]).real.max() for a in d.areas))
    Acl, _, _ = closedloop.composite(plant, d)
    W = conserved_tie_mode(plant)
    ev, cons = conserved_mask(Acl, np.vstack([W, np.zeros_like(W)]))
    out["slowest_composite_pole"] = float(ev[~cons].real.max())
    return out


def _evaluate_task(task):
    case, rec = task
    plant = build_plant(case.system)
    if rec["design"] is None:
        return {k: float("nan") for k in METRICS[2:]}
    d = from_K_L1("front", [np.array(k) for k, _ in rec["design"]], [np.array(m) for _, m in rec["design"]], plant)
    return evaluate(plant, case, d)


def _marked(case: Case, outdir: Path) -> list[dict]:
    """Point 0 of each method, its rule design (synthesis_gains.csv), and of ``published``, the printed
    gains: the designs the report compared before the fronts, marked on them."""
    from ..design import from_frame, from_published

    plant = build_plant(case.system)
    gains = pd.read_csv(Path(outdir) / "synthesis_gains.csv")
    certs = {m: json.loads((Path(outdir) / f"certificate_{m}.json").read_text()) for m in METHODS}
    out = []
    for m in METHODS:
        d = from_frame(gains, m)
        out.append({"method": m, "family": "rule", "point": 0, "knob": float("nan"), "design": _gains(d),
                    "gamma": certs[m]["parameters"]["gamma"], "reason": "the rule design"})
    if case.published is not None:
        d = from_published(case.published, plant)
        out.append({"method": "published", "family": "rule", "point": 0, "knob": float("nan"), "design": _gains(d),
                    "gamma": float("nan"), "reason": "the printed gains"})
    return out


def fronts(case: Case, outdir: Path) -> pd.DataFrame:
    """fronts.csv's rows: every method, cap factor and metric; point 0 = the rule designs and the
    printed gains (``_marked``)."""
    ref = _rho_refs(Path(outdir))
    tasks = [(case, m, k, c, ref[m]) for m in METHODS for k, c in enumerate(CAP_FACTORS)]
    recs = _marked(case, outdir) + map_tasks(front_task, tasks, desc=f"{case.name}: fronts")
    seeds = [r for r in recs if r["method"] == "separated" and r["family"] == "gamma_cap"
             and r["point"] in SEEDED_POINTS]
    recs += map_tasks(seeded_task, [(case, r["point"] - 1, r["knob"], r["design"]) for r in seeds],
                      desc=f"{case.name}: integrated at the separated front's effort")
    recs += map_tasks(decay_task, [(case, m, k, a) for m in METHODS for k, a in enumerate(DECAY_RATES)],
                      desc=f"{case.name}: equal decay")
    evals = map_tasks(_evaluate_task, [(case, r) for r in recs], desc=f"{case.name}: front responses")
    rows = []
    for r, ev in zip(recs, evals):
        vals = {"certified": float(r["design"] is not None),
                "gamma": r["gamma"] if r["gamma"] is not None else float("nan"), **ev}
        rows += [(r["method"], r["family"], r["point"], r["knob"], k, float(vals[k])) for k in METRICS]
    return pd.DataFrame(rows, columns=COLUMNS)


def wide(f: pd.DataFrame) -> pd.DataFrame:
    """One row per (method, point), one column per metric."""
    keys = ["method", "family", "point"]
    knob = f.groupby(keys, sort=False, dropna=False)["knob"].first()
    out = f.pivot_table(index=keys, columns="metric", values="value", sort=False, dropna=False)
    out = out.loc[knob.index]          # only the (method, family, point) that exist, in table order
    out.insert(0, "knob", knob.to_numpy())
    return out.reset_index()


def run(case: Case, outdir: Path) -> list[Path]:
    """Stage: certificate_integrated.json, certificate_separated.json (the rule designs' points and
    gain bounds) -> fronts.csv and figures/fronts.{png,svg}."""
    from ..artifacts import write_csv
    from . import plots

    outdir = Path(outdir)
    table = fronts(case, outdir)
    written = [write_csv(outdir / FRONTS_NAME, table)]
    written += plots.fronts_figure(case, wide(table), outdir)
    return written
