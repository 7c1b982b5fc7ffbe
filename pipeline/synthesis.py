"""Gain synthesis (Theorems 2-3 and the separated baseline), verification and the formulation sweep.

Designs
-------
* ``integrated``: the LMI of Theorem 2 (Case 1) or Theorem 3 (Case 2) in the
  formulation the case file names (``[synthesis] formulation, Cx, Ce,
  objective``; see ``pipeline.lmi`` for the variants and why ``as_printed``
  is infeasible), solved once for all areas with block-diagonal Z, Q, M1, M2.
* ``separated`` (Section 4's baseline; the paper prints no gains for it):
  for every area i separately, with the same gamma, the same C_x, C_e blocks
  and (Case 2) the same strips,
    controller: min t s.t. [[He(A_i Z_i - B_i M_1i), F_i, E_i, Z_i C_xi^T],
                [*, -gamma^2 I, 0, 0], [*, *, -gamma^2 I, 0], [*, *, *, -I]] << t I,
                strip LMIs << t I, -Z_i << t I;  K_i = M_1i Z_i^{-1};
    observer:   min t s.t. [[He(Q_i Psi_i A_i - M_2i C_i), Q_i Psi_i E_i, C_ei^T],
                [*, -gamma^2 I, 0], [*, *, -I]] << t I, strips, -Q_i << t I;
                L_i1 = Q_i^{-1} M_2i,
  where E_i = [Delta A_ij]_{j != i}: the interactions enter as a disturbance
  (the neighbours' states), the observer is designed with the controller
  absent (no B K e), the controller with the observer absent (e = 0). eps1 and
  eps2 have no role: they bound couplings this design ignores.

Verification never trusts an LMI: eigenvalues of every per-area and global
matrix against the strips (``audit.eigen_checks``; the conserved tie-line mode
is identified and reported in its own row), and the H-infinity norm d -> z_c of
Eq. (13) computed by ``pipeline.hinf`` on the loop with that mode removed
exactly, for the published gains too.

``run(case, outdir)`` is the synthesis stage (designs, verification, comparisons: seconds);
``run_sweep(case, outdir)`` the formulation sweep, its own stage (formulations.csv,
formulations_findings.md). Everything else is a pure function.

The separated baseline is designed at the case gamma when every area problem is
certified there, else at SEP_SAFETY times the smallest common certifiable gamma
(``separated_gamma``: bisection), recorded in its certificate and in verification.csv
(rows gamma_sep, gamma_used against the case gamma).
"""
from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np
import pandas as pd

from . import audit, closedloop, hinf, lmi
from .artifacts import provenance, write_csv, write_json, write_text
from .cases import Case
from .design import Design, from_K_L1, from_published, to_frame
from .errors import SynthesisError
from .model import Plant, build_plant, conserved_tie_mode

VERIFICATION_COLUMNS = ["design", "check", "value", "limit", "passed"]
COMPARISON_COLUMNS = ["design", "area", "matrix", "row", "col", "published", "reproduced", "abs_diff", "rel_diff"]
#: C_x / C_e pairs of the sweep (the paper never states them).
SWEEP_OUTPUTS = (("identity", "identity"), ("frequency", "frequency"), ("zero", "zero"),
                 ("frequency", "zero"), ("identity", "zero"))
#: Relative agreement demanded of our H-inf bisection and python-control's (both bisect to ~1e-6).
HINF_CROSSCHECK_RTOL = 1e-4


# --------------------------------------------------------------------------- formulation of a case


def formulation(case: Case) -> dict:
    """The case file's synthesis choices, with the defaults written out."""
    s = case.synthesis
    return {"variant": s.get("formulation", "as_printed"), "Cx": s.get("Cx", "identity"),
            "Ce": s.get("Ce", "identity"), "objective": s.get("objective", "min_t")}


def case_spec(plant: Plant, case: Case, Cx=None, Ce=None, gamma: float | None = None) -> lmi.Spec:
    f = formulation(case)
    return lmi.make_spec(plant, case.gamma if gamma is None else gamma, case.eps1, case.eps2,
                         f["Cx"] if Cx is None else Cx, f["Ce"] if Ce is None else Ce,
                         case.control_strip, case.observer_strip)


# --------------------------------------------------------------------------- certificates


def _checks_json(checks: dict | None) -> dict | None:
    if checks is None:
        return None
    return {k: {kk: float(vv) for kk, vv in v.items()} for k, v in checks.items()}


def integrated_certificate(case: Case, spec: lmi.Spec, out: lmi.Outcome, f: dict, obstruction: dict | None) -> dict:
    sol = out.solution
    design_attempt = next((a for a in reversed(out.attempts) if a["purpose"].startswith("design")), None)
    cert = {
        "design": "integrated", "case": case.name, "theorem": case.theorem,
        "formulation": {"variant": out.variant, "doc": lmi.VARIANTS[out.variant].doc,
                        "Cx": lmi.choice_label(f["Cx"]), "Ce": lmi.choice_label(f["Ce"]), "objective": out.objective},
        "parameters": {"gamma": spec.gamma, "eps1": spec.eps1, "eps2": spec.eps2,
                       "control_strips": spec.control_strips, "observer_strips": spec.observer_strips},
        "solver": "CLARABEL", "solver_version": sol.solver_version if sol else None,
        "solver_settings": lmi.CLARABEL_SETTINGS, "margin": lmi.DELTA, "radius": lmi.RADIUS,
        "status": sol.status if sol else None, "iterations": sol.iterations if sol else None,
        "solve_time_s": sol.solve_time if sol else None,
        "design_wall_time_s": design_attempt["wall_time"] if design_attempt else None,
        "total_wall_time_s": out.total_time, "t_star": out.t_star, "t_status": out.t_status,
        "t_recomputed": out.t_recomputed,
        "t_coordinates": "scaled (S L S << t I, S in 'scaling')",
        "certified": out.certified, "reason": out.reason,
        "lmi_lambda_max": _checks_json(out.checks),
        "min_eig_Z": [float(np.linalg.eigvalsh(z).min()) for z in sol.Z] if sol and sol.Z else None,
        "min_eig_Q": [float(np.linalg.eigvalsh(q).min()) for q in sol.Q] if sol and sol.Q else None,
        "cond_Z": out.cond_Z, "cond_Q": out.cond_Q, "scaling": out.scaling.as_dict(),
        "attempts": out.attempts, "structural_obstruction": obstruction,
    }
    return cert


# --------------------------------------------------------------------------- designs


def solve_formulation(spec: lmi.Spec, variant: str, objective: str,
                      decoupled: lmi.Outcome | None = None) -> tuple[lmi.Outcome, lmi.Outcome | None]:
    """One formulation by the procedure shared by the design and the sweep.

    For a variant other than ``decoupled``, the ``decoupled`` variant at the same spec
    is solved first (or ``decoupled`` is reused) and, if certified, its per-state
    scaling is the first pilot scaling (``hints``): the per-area problems give Z, Q
    of the right magnitude state by state, which the uniform ladder does not. The
    design and the sweep row of the case file's formulation therefore come from the
    same solves (LMI points, and t* in scaled coordinates, depend on the scaling:
    measured in Case 1 with C = I, the hint gives t* = -0.166 and the uniform ladder
    -0.212, with different K). Returns (outcome, the decoupled outcome used).
    """
    if variant == "decoupled":
        return lmi.synthesize(spec, "decoupled", objective), None
    if decoupled is None:
        decoupled = lmi.synthesize(spec, "decoupled", objective)
    hints = (decoupled.scaling,) if decoupled.certified else ()
    return lmi.synthesize(spec, variant, objective, hints=hints), decoupled


def integrated(plant: Plant, case: Case, gamma: float | None = None) -> tuple[Design, dict]:
    """The integrated design of the case file's formulation; SynthesisError unless certified."""
    f = formulation(case)
    spec = case_spec(plant, case, gamma=gamma)
    variant = lmi.VARIANTS[f["variant"]]
    out, dec = solve_formulation(spec, f["variant"], f["objective"])
    obstruction = lmi.structural_obstruction(spec, variant, plant) if variant.delta_a_in_omega11 else None
    cert = integrated_certificate(case, spec, out, f, obstruction)
    cert["pilot_hint"] = (None if dec is None else
                          {"source": "scaling of the decoupled variant's solution at the same spec",
                           "decoupled_certified": dec.certified, "decoupled_t_star": dec.t_star,
                           "used": dec.certified, "decoupled_attempts": dec.attempts})
    if not out.certified:
        raise SynthesisError(f"{case.path}: synthesis: integrated design ({f['variant']}, C_x={lmi.choice_label(f['Cx'])}, "
                             f"C_e={lmi.choice_label(f['Ce'])}, gamma={spec.gamma:g}) not certified: {out.reason}; "
                             f"feasp-like t* = {lmi._fmt(out.t_star)}")
    return from_K_L1("integrated", out.K, out.L1, plant), cert


#: Separated baseline gamma search: relative bisection tolerance, doublings allowed for the
#: bracket's top (gamma * 2**SEP_BRACKET_DOUBLINGS at most), and the safety factor of the
#: design gamma over the smallest certifiable one (see ``separated_gamma``).
SEP_TOL = 0.01
SEP_BRACKET_DOUBLINGS = 6
SEP_SAFETY = 1.05


def _separated_record(r: dict) -> dict:
    return {"certified": r["certified"], "reason": r["reason"], "t_star": r["t_star"],
            "lmi_lambda_max": _checks_json(r.get("checks")), "min_eig": r.get("min_eig"),
            "cond": r.get("cond"), "attempts": r["attempts"],
            "status": r["attempts"][-1]["status"], "iterations": r["attempts"][-1]["iterations"],
            "solve_time_s": r["attempts"][-1]["solve_time"]}


def separated_problems(plant: Plant, case: Case, gamma: float, objective: str,
                       which=None) -> dict:
    """{(area index, part): lmi.separated_area result} at ``gamma`` (all 2N problems, or ``which``)."""
    spec = case_spec(plant, case, gamma=gamma)
    keys = which if which is not None else [(i, p) for i in range(plant.n_areas) for p in ("controller", "observer")]
    return {k: lmi.separated_area(spec, k[0], k[1], objective) for k in keys}


def separated_gamma(plant: Plant, case: Case, objective: str = "min_t", tol: float = SEP_TOL,
                    doublings: int = SEP_BRACKET_DOUBLINGS) -> dict:
    """The smallest common gamma >= case gamma at which every separated area problem is certified.

    Each area problem's feasible set grows with gamma (the scaled disturbance columns
    are F_i / gamma, E_i / gamma: shrinking them keeps any point feasible with the same
    margin), so "every area certified" is monotone in gamma and bisection applies. One
    value for all areas keeps the baseline uniform (the paper's same-gamma comparison).

    1. Solve the 2N problems at the case gamma. If all are certified, gamma_sep = gamma.
    2. Else bracket: gamma * 2**k, k = 1..``doublings``, until every problem that failed
       at the case gamma is certified (SynthesisError if none is).
    3. Geometric bisection of [lo, hi] on those problems until hi / lo <= 1 + tol
       (at most ceil(log2(log(2) / log(1 + tol))) + 1 steps). gamma_sep = hi: certified by
       construction; hi / (1 + tol) <= lo is not (to the tolerance).
    Only the problems that failed at the case gamma are re-solved while bisecting (the
    others are certified at any larger gamma by the monotonicity above; the final design
    re-solves all of them anyway and is checked). Returns {"gamma_sep", "lower", "steps":
    [{"gamma", "certified", "t_star": {...}}], "failing_at_case_gamma", "reason", "at_case_gamma"}.
    """
    g0 = case.gamma
    first = separated_problems(plant, case, g0, objective)
    failing = [k for k, r in first.items() if not r["certified"]]
    name = [f"{p} area {i + 1}" for i, p in failing]
    out = {"case_gamma": g0, "tol": tol, "failing_at_case_gamma": name, "steps": [], "at_case_gamma": first,
           "lower": None}
    if not failing:
        out.update(gamma_sep=g0, reason="every area problem certified at the case gamma")
        return out

    def trial(g, phase):
        res = separated_problems(plant, case, g, objective, failing)
        ok = all(r["certified"] for r in res.values())
        out["steps"].append({"phase": phase, "gamma": g, "certified": ok,
                             "t_star": {f"{p} area {i + 1}": r["t_star"] for (i, p), r in res.items()}})
        return ok

    lo, hi = g0, None
    for k in range(1, doublings + 1):
        g = g0 * 2.0 ** k
        if trial(g, "bracket"):
            hi = g
            break
        lo = g
    if hi is None:
        t = out["steps"][-1]["t_star"]
        raise SynthesisError(
            f"{case.path}: synthesis: separated baseline not certified even at gamma = {g0 * 2.0 ** doublings:g} "
            f"({', '.join(f'{k} t* = {lmi._fmt(v)}' for k, v in t.items())})")
    while hi / lo > 1 + tol:
        mid = (lo * hi) ** 0.5
        if trial(mid, "bisection"):
            hi = mid
        else:
            lo = mid
    t0 = {f"{p} area {i + 1}": first[(i, p)]["t_star"] for i, p in failing}
    out.update(gamma_sep=hi, lower=lo,
               reason=(f"at the case gamma = {g0:g}, not certified: "
                       + ", ".join(f"{k} (t* = {lmi._fmt(v)})" for k, v in t0.items())))
    return out


def separated(plant: Plant, case: Case, gamma: float | None = None) -> tuple[Design, dict]:
    """The separated baseline (module docstring), at the smallest common certifiable gamma.

    With ``gamma`` given: designed at exactly that gamma, SynthesisError unless every area
    problem is certified. Otherwise ``separated_gamma`` finds gamma_sep (= the case gamma
    whenever that is certifiable); above the case gamma the design uses
    gamma_design = SEP_SAFETY * gamma_sep. Why a safety factor: at gamma_sep the best
    margin of the binding area problem is, by construction, close to zero, so its
    min-t point is nearly singular and its gains are those of a boundary point.
    Measured (Case 1, C_x = C_e = I, binding problem: controller of area 3): at
    gamma_sep = 7.54, t* = -8.9e-4, cond(Z_3) = 2.5e7, K_3 ~ 1.4e5; at 1.02 gamma_sep
    t* = -5.3e-3, cond 2.7e6, K_3 ~ 1.7e4; at 1.05 gamma_sep t* = -1.4e-2, cond 1.3e6,
    K_3 ~ 8e3, the conditioning of the areas that do not bind (cond(Z_1) ~ 6.5e5).
    5 % is the smallest of these steps that brings the binding area to the others'
    conditioning, and keeps the baseline's gamma within 5 % of the smallest certifiable
    value. Both gammas, the
    bisection steps and the reason are in the certificate.
    """
    f = formulation(case)
    if gamma is not None:
        search = None
        g_design = gamma
        res = separated_problems(plant, case, gamma, f["objective"])
    else:
        search = separated_gamma(plant, case, f["objective"])
        if search["gamma_sep"] == case.gamma:
            g_design, res = case.gamma, search["at_case_gamma"]
        else:
            g_design = SEP_SAFETY * search["gamma_sep"]
            res = separated_problems(plant, case, g_design, f["objective"])
    K, L1, areas = [], [], []
    for i in range(plant.n_areas):
        rec = {}
        for part in ("controller", "observer"):
            r = res[(i, part)]
            rec[part] = _separated_record(r)
            if not r["certified"]:
                raise SynthesisError(f"{case.path}: synthesis: separated design not certified at gamma = "
                                     f"{g_design:g}: {r['reason']}; feasp-like t* = {lmi._fmt(r['t_star'])}")
            (K if part == "controller" else L1).append(r["gain"])
        areas.append(rec)
    spec = case_spec(plant, case, gamma=g_design)
    cert = {"design": "separated", "case": case.name, "solver": "CLARABEL",
            "formulation": {"Cx": lmi.choice_label(f["Cx"]), "Ce": lmi.choice_label(f["Ce"]),
                            "objective": f["objective"], "doc": separated.__module__ + " docstring / lmi.separated_lmis"},
            "parameters": {"gamma": spec.gamma, "case_gamma": case.gamma, "control_strips": spec.control_strips,
                           "observer_strips": spec.observer_strips},
            "solver_settings": lmi.CLARABEL_SETTINGS, "margin": lmi.DELTA, "radius": lmi.RADIUS,
            "certified": True, "areas": areas}
    if search is not None:
        cert["gamma_search"] = {
            "gamma_sep": search["gamma_sep"], "gamma_design": g_design, "case_gamma": case.gamma,
            "largest_uncertified": search["lower"], "tol": search["tol"],
            "safety_factor": SEP_SAFETY if g_design != case.gamma else 1.0,
            "failing_at_case_gamma": search["failing_at_case_gamma"], "reason": search["reason"],
            "steps": search["steps"]}
    import clarabel
    cert["solver_version"] = clarabel.__version__
    return from_K_L1("separated", K, L1, plant), cert


# --------------------------------------------------------------------------- verification


def hinf_of(plant: Plant, design: Design, Cx: np.ndarray, Ce: np.ndarray, crosscheck: bool = True) -> dict:
    """||G_{z_c d}||_inf of Eq. (13) with the conserved mode removed (and the evidence)."""
    Acl, Bcl, Ccl = closedloop.composite(plant, design, Cx, Ce)
    W = conserved_tie_mode(plant)
    red = hinf.remove_conserved(Acl, Bcl, Ccl, np.vstack([W, np.zeros_like(W)]))
    stable = bool(np.all(np.linalg.eigvals(red.A).real < 0))
    if not stable:
        return {"norm": float("inf"), "peak_rad_s": None, "control": float("inf"), "removed": red.removed_eigs,
                "stable": False}
    g, w = hinf.hinf_norm(red.A, red.B, red.C)
    return {"norm": g, "peak_rad_s": w, "control": hinf.control_norm(red.A, red.B, red.C) if crosscheck else None,
            "removed": red.removed_eigs, "stable": True}


def verification(plant: Plant, case: Case, designs: list[Design]) -> pd.DataFrame:
    """Rows design, check, value, limit, passed for every design (published included).

    Checks: H-inf norm with C_x = C_e = I and with the case file's choice
    (< gamma), our norm vs python-control (relative difference), the conserved
    mode (its eigenvalue, reported, not a failure), stability of the rest of
    Eq. (13), and for each per-area / global controller and observer the
    largest real part (< b, or < 0 without strips) and the smallest (> a),
    the global controller without its conserved eigenvalue.
    """
    f = formulation(case)
    N = plant.n_areas
    choices = [("identity", lmi.output_matrix("identity", N), lmi.output_matrix("identity", N))]
    if not (f["Cx"] == "identity" and f["Ce"] == "identity"):
        choices.append((f"{lmi.choice_label(f['Cx'])}_{lmi.choice_label(f['Ce'])}",
                        lmi.output_matrix(f["Cx"], N), lmi.output_matrix(f["Ce"], N)))
    rows = []
    for d in designs:
        for label, Cx, Ce in choices:
            h = hinf_of(plant, d, Cx, Ce)
            rows.append((d.name, f"hinf_{label}", h["norm"], case.gamma, bool(h["norm"] < case.gamma)))
            if h["stable"]:
                rel = abs(h["norm"] - h["control"]) / h["norm"] if h["norm"] > 0 else 0.0
                rows.append((d.name, f"hinf_{label}_vs_python_control", rel, HINF_CROSSCHECK_RTOL,
                             bool(rel <= HINF_CROSSCHECK_RTOL)))
            if label == "identity":
                rows.append((d.name, "conserved_mode_eigenvalue", float(np.max(np.abs(h["removed"]))), 1e-9,
                             bool(len(h["removed"]) == 1 and np.max(np.abs(h["removed"])) <= 1e-9)))
        checks = audit.eigen_checks(plant, case, d)
        comp = checks[("composite", "closed_loop")]
        rest = comp.values[~comp.conserved]
        rows.append((d.name, "composite_stable_without_conserved_mode", float(rest.real.max()), 0.0,
                     bool(rest.real.max() < 0)))
        for (scope, system), res in checks.items():
            if scope == "composite":
                continue
            vals = res.values[~res.conserved]
            strip = audit.strip_for(case, system)
            name = f"{scope}_{system}"
            if res.conserved.any():
                name += "_without_conserved_mode"
            hi = float(vals.real.max())
            if strip is None:
                rows.append((d.name, f"{name}_max_re", hi, 0.0, bool(hi < 0)))
            else:
                lo = float(vals.real.min())
                rows.append((d.name, f"{name}_max_re", hi, strip.b, bool(hi < strip.b)))
                rows.append((d.name, f"{name}_min_re", lo, strip.a, bool(lo > strip.a)))
    rows += obstruction_rows(plant, case)
    return pd.DataFrame(rows, columns=VERIFICATION_COLUMNS)


#: |w^T Omega_11 w| relative to ||Omega_11|| ||w||^2 below this is zero up to round-off.
OBSTRUCTION_ZERO = 1e-12


def obstruction_rows(plant: Plant, case: Case) -> list[tuple]:
    """The structural reason Theorem 2/3 as printed cannot hold, as measured rows.

    ``lmi_as_printed`` is not a design: its rows record, at random Z_i > 0 and
    M_1i, the largest relative |w^T Omega_11 w| (passed = it is zero, i.e. the
    obstruction is confirmed, so Omega < 0 is impossible) and, for Theorem 3,
    the smallest w^T (Omega_11 - 2 b_1 Z) w (passed = it is > 0, so the right
    strip LMI (22) is impossible too).
    """
    spec = case_spec(plant, case)
    ob = lmi.structural_obstruction(spec, lmi.VARIANTS["as_printed"], plant)
    rows = [("lmi_as_printed", "max_rel_wT_Omega11_w", ob["max_rel_wT_Omega11_w"], OBSTRUCTION_ZERO,
             bool(ob["max_rel_wT_Omega11_w"] <= OBSTRUCTION_ZERO))]
    if ob["min_wT_strip_right_w"] is not None:
        rows.append(("lmi_as_printed", "min_wT_strip_right_w", ob["min_wT_strip_right_w"], 0.0,
                     bool(ob["min_wT_strip_right_w"] > 0)))
    return rows


def strip_summary(plant: Plant, case: Case, design: Design) -> dict:
    """Per area 'pass'/'fail' of controller and observer eigenvalues vs strips (or stability)."""
    out = {}
    checks = audit.eigen_checks(plant, case, design)
    for i in range(plant.n_areas):
        for system in ("controller", "observer"):
            res = checks[(f"area{i + 1}", system)]
            ok = res.all_inside() if res.inside is not None else bool(np.all(res.values.real < 0))
            out[f"area{i + 1}_{system}"] = "pass" if ok else "fail"
    return out


# --------------------------------------------------------------------------- comparisons


def gain_comparison(published: Design, designs: list[Design], matrices=("K", "L1", "Phi", "L")) -> pd.DataFrame:
    """Entry by entry: published, reproduced, |difference|, |difference| / |published| (NaN where published is 0)."""
    rows = []
    for d in designs:
        for i, (pa, ra) in enumerate(zip(published.areas, d.areas)):
            for m in matrices:
                P, R = pa[m], ra[m]
                for (r, c), p in np.ndenumerate(P):
                    a = abs(float(R[r, c]) - float(p))
                    rows.append((d.name, i + 1, m, r + 1, c + 1, float(p), float(R[r, c]), a,
                                 a / abs(p) if p != 0 else float("nan")))
    return pd.DataFrame(rows, columns=COMPARISON_COLUMNS)


def relative_errors(published: Design, K: list, L1: list) -> dict:
    """Max and median entrywise relative error of K_i and L_i1 vs published, per area.

    L1 entries whose published value is below 1e-3 in magnitude are left out of
    the entrywise statistics (the printed L has 4 decimals, so they carry at
    most one significant digit); the normwise error ||dL1||_F / ||L1||_F keeps them.
    """
    out = {}
    for i, pa in enumerate(published.areas):
        rk = np.abs(K[i] - pa["K"]) / np.abs(pa["K"])
        P = pa["L1"]
        mask = np.abs(P) >= 1e-3
        rl = np.abs(L1[i] - P)[mask] / np.abs(P[mask])
        out[f"K_max_rel_area{i + 1}"] = float(rk.max())
        out[f"K_median_rel_area{i + 1}"] = float(np.median(rk))
        out[f"L1_max_rel_area{i + 1}"] = float(rl.max())
        out[f"L1_median_rel_area{i + 1}"] = float(np.median(rl))
        out[f"L1_norm_rel_area{i + 1}"] = float(np.linalg.norm(L1[i] - P) / np.linalg.norm(P))
    return out


# --------------------------------------------------------------------------- formulation sweep


def formulations(plant: Plant, case: Case, variants=tuple(lmi.VARIANTS), outputs=SWEEP_OUTPUTS,
                 analyse_published: bool = True, workers: int | None = 1) -> pd.DataFrame:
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

    ``workers``: the C choices are independent (the hint chain stays inside one
    choice), so with workers > 1 they run in that many processes (``spawn``: no
    fork of a process holding solver or BLAS threads); the rows, and every number in
    them but the wall times, are the same as with workers = 1 (deterministic solves).
    None = as many as there are CPUs and choices.
    """
    outputs = list(outputs)
    if workers is None:
        workers = min(len(outputs), os.cpu_count() or 1)
    args = [(plant, case, Cx, Ce, tuple(variants), analyse_published) for Cx, Ce in outputs]
    if workers <= 1 or len(outputs) <= 1:
        groups = [_sweep_group(*a) for a in args]
    else:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as ex:
            groups = list(ex.map(_sweep_group, *zip(*args)))
    return pd.DataFrame([row for g in groups for row in g])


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
        t0 = time.perf_counter()
        if vname == "decoupled":
            out, _ = solve_formulation(spec, vname, f["objective"])
            dec = out
        else:
            out, dec = solve_formulation(spec, vname, f["objective"], decoupled=dec)
        elapsed = time.perf_counter() - t0
        hint = dec.scaling if dec is not None and dec.certified and vname != "decoupled" else None
        row = {"variant": vname, "Cx": Cx, "Ce": Ce, "objective": f["objective"], "certified": out.certified,
               "reason": out.reason, "t_star": out.t_star, "t_status": out.t_status,
               "t_recomputed": out.t_recomputed, "solve_time_s": elapsed,
               "n_solves": len(out.attempts), "pilot_hint": "decoupled" if hint is not None else "",
               "in_case_file": (vname == f["variant"] and Cx == f["Cx"] and Ce == f["Ce"])}
        if pub is not None and analyse_published:
            t1 = time.perf_counter()
            sc = out.scaling if out.certified else (dec.scaling if dec is not None and dec.certified else None)
            po = lmi.analyse_gains(spec, vname, (pubK, pubL1), scaling=sc)
            row["published_certified"] = po.certified
            row["published_t_star"] = po.t_star
            row["published_t_status"] = po.t_status
            row["published_t_recomputed"] = po.t_recomputed
            row["published_n_solves"] = len(po.attempts)
            row["published_time_s"] = time.perf_counter() - t1
        if out.K is not None:
            d = from_K_L1("candidate", out.K, out.L1, plant)
            row["hinf_identity"] = hinf_of(plant, d, lmi.output_matrix("identity", N),
                                           lmi.output_matrix("identity", N), crosscheck=False)["norm"]
            row["hinf_choice"] = hinf_of(plant, d, spec.Cx, spec.Ce, crosscheck=False)["norm"]
            row.update(strip_summary(plant, case, d))
            if pub is not None:
                row.update(relative_errors(pub, out.K, out.L1))
        rows.append(row)
    return rows


def gamma_rows(case: Case, cert_sep: dict) -> pd.DataFrame:
    """Verification rows of the separated baseline's gamma: the smallest common certifiable
    gamma (bisection) and the gamma it was designed at, each against the case gamma."""
    g = cert_sep.get("gamma_search")
    rows = []
    if g is not None:
        rows.append(("separated", "gamma_sep", g["gamma_sep"], case.gamma, bool(g["gamma_sep"] <= case.gamma)))
        rows.append(("separated", "gamma_used", g["gamma_design"], case.gamma, bool(g["gamma_design"] <= case.gamma)))
    return pd.DataFrame(rows, columns=VERIFICATION_COLUMNS)


# --------------------------------------------------------------------------- findings


def _pct(x):
    return f"{100 * x:.0f} %"


def _t(x, status=None):
    """t* for text: the number when the solve was optimal, else its status (never a NaN)."""
    if x is None or (isinstance(x, float) and not np.isfinite(x)):
        return f"none ({status})" if status else "none"
    return f"{x:.3g}"


def findings_text(case: Case, f: dict, certs: dict, ver: pd.DataFrame, pub: Design, designs: dict,
                  obstruction: dict) -> str:
    """synthesis_findings.md: everything that needs no formulation sweep (that is formulations_findings.md)."""
    ci = certs["integrated"]
    cs = certs["separated"]
    lines = [f"# Synthesis findings: {case.name}", ""]
    hint = ci.get("pilot_hint")
    lines += ["## Formulation used for the `integrated` design", "",
              f"Variant `{f['variant']}` ({lmi.VARIANTS[f['variant']].doc}), C_x = {lmi.choice_label(f['Cx'])}, "
              f"C_e = {lmi.choice_label(f['Ce'])}, objective `{f['objective']}` (feasp's auxiliary problem "
              f"min t s.t. every LMI << t I, run to its optimum in scaled coordinates; MATLAB's feasp stops at "
              f"the first t < 0, so its point, and the published gains, are one of many).",
              f"Certified: t* = {ci['t_star']:.4g}, largest recomputed eigenvalue of the scaled Omega = "
              f"{ci['lmi_lambda_max']['Omega']['lmax_scaled']:.3e} (original coordinates "
              f"{ci['lmi_lambda_max']['Omega']['lmax']:.3e}), solver status {ci['status']}, "
              f"{ci['iterations']} iterations, {ci['total_wall_time_s']:.2f} s for all solves of this design"
              + (" (after the decoupled variant's solve, whose scaling is the first pilot scaling)"
                 if hint and hint.get("used") else "") + ".", ""]
    if f["Cx"] == "identity" and f["Ce"] == "identity":
        lines += ["C_x = C_e = I: the paper gives z_c in R^n with C_x, C_e 'given constant matrices', i.e. n x n; "
                  "the identity is the natural reading, and the gamma bound then covers the whole state and "
                  "estimation error.", ""]
    else:
        lines += [f"C_x = {lmi.choice_label(f['Cx'])}, C_e = {lmi.choice_label(f['Ce'])} (the paper never gives "
                  "them); with C_x = C_e = I this case's integrated design is not certified in any variant (the "
                  "t* of every variant and C choice is in formulations_findings.md). The gamma bound then covers "
                  "only those outputs; the norm with C = I is reported below for every design.", ""]
    lines += ["## Why not as printed", "",
              "w = sum_i dPtie_i satisfies w^T (A + Delta A) = 0 and w^T B = 0, so w^T Omega_11 w = 0 for every "
              f"Z, M_1 (measured at {obstruction['draws']} random Z, M_1: largest |w^T Omega_11 w| / "
              f"(||Omega_11|| ||w||^2) = {obstruction['max_rel_wT_Omega11_w']:.1e}): Omega < 0 is impossible"
              + (f", and with b_1 < 0 so is the control strip of Eq. (22) (smallest w^T (Omega_11 - 2 b_1 Z) w = "
                 f"{obstruction['min_wT_strip_right_w']:.3g} > 0)" if obstruction.get("min_wT_strip_right_w")
                 is not None else "")
              + ". The same holds for *any* sufficient condition valid for Eq. (13): its matrix has an eigenvalue "
                "at 0 for every gain, and a strict Lyapunov inequality cannot hold for it. So every feasible "
                "variant certifies a modified system (the feasp-like t* of `as_printed` per C choice is in "
                "formulations_findings.md).", ""]
    lines += ["## What the change costs the guarantee", ""]
    if f["variant"] == "interactions_as_uncertainty":
        lines += ["Without Delta A Z in Omega_11 the LMI certifies the loop whose x-equation has no interaction "
                  "term (the interactions enter only through the eps1 bound on the observer error). It says "
                  "nothing about Eq. (13) itself; the H-inf norm and the strips below are therefore checked "
                  "directly on Eq. (13) with the conserved mode removed exactly (it is uncontrollable from d).", ""]
    elif f["variant"] == "decoupled":
        lines += ["With Delta A out of the LMI altogether, the LMI is N independent per-area problems: it "
                  "certifies each area as if disconnected (with the observer-controller coupling B K e still "
                  "bounded by eps2). Nothing about the interconnection is guaranteed; the H-inf norm and the "
                  "strips are checked directly on Eq. (13) below.", ""]
    g = cs.get("gamma_search")
    lines += ["## The separated baseline's gamma", ""]
    if g is None or g["gamma_sep"] == case.gamma:
        lines += [f"Every separated area problem is certified at the case gamma = {case.gamma:g}; the baseline "
                  "is designed there.", ""]
    else:
        steps = ", ".join(f"{st['gamma']:.4g} ({'certified' if st['certified'] else 'not certified'})"
                          for st in g["steps"])
        lines += [f"Not every separated area problem is certified at the case gamma: {g['reason']}. Smallest common "
                  f"gamma at which every area problem is certified, by bisection to {100 * g['tol']:.0f} % "
                  f"(one value for all areas, so the baseline stays uniform): gamma_sep = {g['gamma_sep']:.4g} "
                  f"(largest tried and not certified: {g['largest_uncertified']:.4g}); steps: {steps}. "
                  f"The baseline is designed at gamma = {g['safety_factor']:g} x gamma_sep = "
                  f"{g['gamma_design']:.4g} (off the boundary, where the binding problem's Z is nearly singular: "
                  "see `synthesis.separated`). Its H-inf norm is nevertheless checked against the case gamma "
                  "below, like every design's.", ""]
    lines += ["## Results per design", "",
              "| design | H-inf (C=I) | H-inf (case choice) | gamma | per-area strips / stability | global (no conserved mode) |",
              "|---|---|---|---|---|---|"]
    for name in ["published", "integrated", "separated"]:
        v = ver[ver.design == name]
        hid = v[v.check == "hinf_identity"].value.item()
        hch = v[v.check.str.startswith("hinf_") & ~v.check.str.contains("identity") & ~v.check.str.contains("python")]
        hch = hch.value.item() if len(hch) else hid
        area = v[v.check.str.startswith("area")]
        glob = v[v.check.str.startswith("global")]
        lines.append(f"| {name} | {hid:.4g} | {hch:.4g} | {case.gamma:g} | "
                     f"{'all pass' if area.passed.all() else 'fail: ' + ', '.join(area[~area.passed].check)} | "
                     f"{'all pass' if glob.passed.all() else 'fail: ' + ', '.join(glob[~glob.passed].check)} |")
    lines += [""]
    rel = {k: relative_errors(pub, [a["K"] for a in d.areas], [a["L1"] for a in d.areas])
           for k, d in designs.items()}
    lines += ["## Distance to the published gains", "",
              "| design | area | K max | K median | L1 max | L1 median | ||dL1||/||L1|| |", "|---|---|---|---|---|---|---|"]
    for k, r in rel.items():
        for i in range(len(pub.areas)):
            a = i + 1
            lines.append(f"| {k} | {a} | {_pct(r[f'K_max_rel_area{a}'])} | {_pct(r[f'K_median_rel_area{a}'])} | "
                         f"{_pct(r[f'L1_max_rel_area{a}'])} | {_pct(r[f'L1_median_rel_area{a}'])} | "
                         f"{_pct(r[f'L1_norm_rel_area{a}'])} |")
    lines += ["", "LMI solutions are not unique; differences of this size are expected from a different point of "
                  "the same feasible set and say nothing by themselves about the paper's numbers."]
    return "\n".join(lines) + "\n"


def sweep_findings_text(case: Case, f: dict, sweep: pd.DataFrame) -> str:
    """formulations_findings.md: what the formulation sweep shows."""
    lines = [f"# Formulation sweep findings: {case.name}", "",
             f"{len(sweep)} rows (variant x C_x, C_e) in formulations.csv; the case file's formulation is "
             f"`{f['variant']}`, C_x = {lmi.choice_label(f['Cx'])}, C_e = {lmi.choice_label(f['Ce'])} "
             "(column in_case_file); its row comes from the same solves as the integrated design.", ""]
    sp = sweep[sweep.variant == "as_printed"]
    lines += ["## As printed", "",
              "Structurally infeasible (w^T Omega_11 w = 0 for every Z, M_1; no pilot solve is run for it). "
              "Measured feasp-like t*: "
              + ", ".join(f"{_t(r.t_star, r.t_status)} (C_x={r.Cx}, C_e={r.Ce})" for r in sp.itertuples())
              + " - never negative.", ""]
    idn = sweep[(sweep.Cx == "identity") & (sweep.Ce == "identity")]
    lines += ["## With C_x = C_e = I", "",
              "; ".join(f"{r.variant}: {'certified' if r.certified else 'not certified'}, t* {_t(r.t_star, r.t_status)}"
                        for r in idn.itertuples()) + ".", ""]
    cert_rows = sweep[sweep.certified & sweep.filter(like="K_max_rel").notna().all(axis=1)] \
        if "K_max_rel_area1" in sweep else sweep.iloc[:0]
    if len(cert_rows):
        kmax = cert_rows.filter(like="K_max_rel").max(axis=1)
        kmed = cert_rows.filter(like="K_median_rel").max(axis=1)
        n_areas = len(cert_rows.filter(like="K_max_rel").columns)

        def describe(r):
            return (f"`{r.variant}`, C_x={r.Cx}, C_e={r.Ce}: K error max per area "
                    + ", ".join(_pct(r[f'K_max_rel_area{i + 1}']) for i in range(n_areas))
                    + "; median per area " + ", ".join(_pct(r[f'K_median_rel_area{i + 1}']) for i in range(n_areas))
                    + f"; H-inf (C=I) {r['hinf_identity']:.4g}")
        b1, b2 = cert_rows.loc[kmax.idxmin()], cert_rows.loc[kmed.idxmin()]
        lines += ["## Closest to the published K", "",
                  "Two rankings of the certified rows (they need not agree):",
                  f"- smallest largest entrywise K error over the areas: {describe(b1)};",
                  f"- smallest largest per-area median K error: {describe(b2)}."]
        case_row = cert_rows[cert_rows.in_case_file.astype(bool)]
        if len(case_row):
            lines += [f"- the case file's formulation: {describe(case_row.iloc[0])}."]
        lines += ["", ("Within 10 % (largest error): a finding." if kmax.min() <= 0.10 else
                       "No formulation reproduces the published K within 10 %."), ""]
    if "published_t_star" in sweep:
        lines += ["## Do the published gains satisfy the LMIs?", "",
                  "With K, L1 fixed to the printed values (Z, Q free), feasp-like t* per formulation (status "
                  "shown where the solve was not `optimal`; such a point is never counted as certified): "
                  + "; ".join(f"{r.variant} C_x={r.Cx} C_e={r.Ce}: "
                              f"{'certified' if r.published_certified else 'not certified'} "
                              f"(t* {_t(r.published_t_star, r.published_t_status)}"
                              + (f", recomputed margin {r.published_t_recomputed:.3g}"
                                 if r.published_t_status != "optimal" and r.published_t_recomputed is not None
                                 and np.isfinite(r.published_t_recomputed) else "") + ")"
                              for r in sweep.itertuples()) + ".", ""]
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- stages


def run(case: Case, outdir: Path) -> list[Path]:
    """Stage: synthesise, verify and compare; write the synthesis artifacts of one case into ``outdir``.

    Writes certificate_integrated.json, certificate_separated.json,
    synthesis_gains.csv (gains.csv format, designs integrated and separated),
    verification.csv, gain_comparison.csv and synthesis_findings.md. The
    formulation sweep is its own stage (``run_sweep``). Raises SynthesisError
    (-> one line, exit 2) when the case file's formulation or the baseline cannot
    be certified.
    """
    outdir = Path(outdir)
    plant = build_plant(case.system)
    if case.published is None:
        raise SynthesisError(f"{case.path}: published: the synthesis comparison needs the published gains file")
    f = formulation(case)
    d_int, c_int = integrated(plant, case)
    d_sep, c_sep = separated(plant, case)
    pub = from_published(case.published, plant)
    ver = pd.concat([verification(plant, case, [pub, d_int, d_sep]), gamma_rows(case, c_sep)], ignore_index=True)
    comp = gain_comparison(pub, [d_int, d_sep])
    obstruction = lmi.structural_obstruction(case_spec(plant, case), lmi.VARIANTS["as_printed"], plant)
    prov = provenance()
    c_int["provenance"] = prov
    c_sep["provenance"] = prov
    written = [write_json(outdir / "certificate_integrated.json", _jsonable(c_int)),
               write_json(outdir / "certificate_separated.json", _jsonable(c_sep)),
               write_csv(outdir / "synthesis_gains.csv", pd.concat([to_frame(d_int), to_frame(d_sep)],
                                                                   ignore_index=True)),
               write_csv(outdir / "verification.csv", ver),
               write_csv(outdir / "gain_comparison.csv", comp),
               write_text(outdir / "synthesis_findings.md",
                          findings_text(case, f, {"integrated": c_int, "separated": c_sep}, ver, pub,
                                        {"integrated": d_int, "separated": d_sep}, obstruction))]
    return written


def run_sweep(case: Case, outdir: Path, *, outputs=SWEEP_OUTPUTS, workers: int | None = None) -> list[Path]:
    """Stage: the formulation sweep of one case; writes formulations.csv and formulations_findings.md.

    ``outputs`` and ``workers`` are for tests and benchmarks (the stage uses the defaults).
    """
    outdir = Path(outdir)
    plant = build_plant(case.system)
    f = formulation(case)
    sweep = formulations(plant, case, outputs=outputs, workers=workers)
    return [write_csv(outdir / "formulations.csv", sweep),
            write_text(outdir / "formulations_findings.md", sweep_findings_text(case, f, sweep))]


def _jsonable(obj):
    """numpy and non-finite floats -> JSON (NaN/inf as strings, so the file stays strict JSON)."""
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if np.isfinite(v) else str(v)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    if isinstance(obj, complex):
        return [obj.real, obj.imag]
    return obj
