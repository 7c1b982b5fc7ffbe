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

``run(case, outdir)`` is the stage; everything else is a pure function.
"""
from __future__ import annotations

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


def integrated(plant: Plant, case: Case, gamma: float | None = None) -> tuple[Design, dict]:
    """The integrated design of the case file's formulation; SynthesisError unless certified."""
    f = formulation(case)
    spec = case_spec(plant, case, gamma=gamma)
    variant = lmi.VARIANTS[f["variant"]]
    out = lmi.synthesize(spec, variant, f["objective"])
    obstruction = lmi.structural_obstruction(spec, variant, plant) if variant.delta_a_in_omega11 else None
    cert = integrated_certificate(case, spec, out, f, obstruction)
    if not out.certified:
        raise SynthesisError(f"{case.path}: synthesis: integrated design ({f['variant']}, C_x={lmi.choice_label(f['Cx'])}, "
                             f"C_e={lmi.choice_label(f['Ce'])}, gamma={spec.gamma:g}) not certified: {out.reason}; "
                             f"feasp-like t* = {lmi._fmt(out.t_star)}")
    return from_K_L1("integrated", out.K, out.L1, plant), cert


def separated(plant: Plant, case: Case, gamma: float | None = None) -> tuple[Design, dict]:
    """The separated baseline (module docstring); SynthesisError unless every area problem is certified."""
    f = formulation(case)
    spec = case_spec(plant, case, gamma=gamma)
    K, L1, areas = [], [], []
    for i in range(plant.n_areas):
        rec = {}
        for part in ("controller", "observer"):
            r = lmi.separated_area(spec, i, part, f["objective"])
            rec[part] = {"certified": r["certified"], "reason": r["reason"], "t_star": r["t_star"],
                         "lmi_lambda_max": _checks_json(r.get("checks")), "min_eig": r.get("min_eig"),
                         "cond": r.get("cond"), "attempts": r["attempts"],
                         "status": r["attempts"][-1]["status"], "iterations": r["attempts"][-1]["iterations"],
                         "solve_time_s": r["attempts"][-1]["solve_time"]}
            if not r["certified"]:
                raise SynthesisError(f"{case.path}: synthesis: separated design not certified: {r['reason']}; "
                                     f"feasp-like t* = {lmi._fmt(r['t_star'])}")
            (K if part == "controller" else L1).append(r["gain"])
        areas.append(rec)
    cert = {"design": "separated", "case": case.name, "solver": "CLARABEL",
            "formulation": {"Cx": lmi.choice_label(f["Cx"]), "Ce": lmi.choice_label(f["Ce"]),
                            "objective": f["objective"], "doc": separated.__module__ + " docstring / lmi.separated_lmis"},
            "parameters": {"gamma": spec.gamma, "control_strips": spec.control_strips,
                           "observer_strips": spec.observer_strips},
            "solver_settings": lmi.CLARABEL_SETTINGS, "margin": lmi.DELTA, "radius": lmi.RADIUS,
            "certified": True, "areas": areas}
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
    return pd.DataFrame(rows, columns=VERIFICATION_COLUMNS)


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
                 analyse_published: bool = True) -> pd.DataFrame:
    """One row per variant x (C_x, C_e): verdict, t*, time, H-inf norm, strips, distance to the published gains.

    ``published_t_star``: the feasp-like t* of the same LMIs with K, L1 fixed
    to the published gains (decision variables Z, Q only), i.e. whether the
    printed gains satisfy that formulation at all.
    """
    f = formulation(case)
    pub = from_published(case.published, plant) if case.published is not None else None
    pubK = [a["K"] for a in pub.areas] if pub else None
    pubL1 = [a["L1"] for a in pub.areas] if pub else None
    N = plant.n_areas
    rows = []
    for Cx, Ce in outputs:
        spec = case_spec(plant, case, Cx=Cx, Ce=Ce)
        hint = None
        for vname in sorted(variants, key=lambda v: v != "decoupled"):   # decoupled first: its scaling is a hint
            t0 = time.perf_counter()
            out = lmi.synthesize(spec, vname, f["objective"], hints=(hint,) if hint is not None else ())
            elapsed = time.perf_counter() - t0
            if vname == "decoupled" and out.certified:
                hint = out.scaling
            row = {"variant": vname, "Cx": Cx, "Ce": Ce, "objective": f["objective"], "certified": out.certified,
                   "reason": out.reason, "t_star": out.t_star, "t_status": out.t_status, "solve_time_s": elapsed,
                   "n_solves": len(out.attempts), "in_case_file": (vname == f["variant"] and Cx == f["Cx"]
                                                                  and Ce == f["Ce"])}
            if pub is not None and analyse_published:
                po = lmi.synthesize(spec, vname, "feasibility", fixed_gains=(pubK, pubL1),
                                    hints=(hint,) if hint is not None else ())
                row["published_certified"] = po.certified
                row["published_t_star"] = po.t_star
            if out.K is not None:
                d = from_K_L1("candidate", out.K, out.L1, plant)
                row["hinf_identity"] = hinf_of(plant, d, lmi.output_matrix("identity", N),
                                               lmi.output_matrix("identity", N), crosscheck=False)["norm"]
                row["hinf_choice"] = hinf_of(plant, d, spec.Cx, spec.Ce, crosscheck=False)["norm"]
                row.update(strip_summary(plant, case, d))
                if pub is not None:
                    row.update(relative_errors(pub, out.K, out.L1))
            rows.append(row)
    return pd.DataFrame(rows)


# --------------------------------------------------------------------------- findings


def _pct(x):
    return f"{100 * x:.0f} %"


def findings_text(case: Case, f: dict, certs: dict, sweep: pd.DataFrame, ver: pd.DataFrame, pub: Design,
                  designs: dict) -> str:
    ci = certs["integrated"]
    lines = [f"# Synthesis findings: {case.name}", ""]
    lines += ["## Formulation used for the `integrated` design", "",
              f"Variant `{f['variant']}` ({lmi.VARIANTS[f['variant']].doc}), C_x = {lmi.choice_label(f['Cx'])}, "
              f"C_e = {lmi.choice_label(f['Ce'])}, objective `{f['objective']}` (feasp's auxiliary problem "
              f"min t s.t. every LMI << t I, run to its optimum in scaled coordinates; MATLAB's feasp stops at "
              f"the first t < 0, so its point, and the published gains, are one of many).",
              f"Certified: t* = {ci['t_star']:.4g}, largest recomputed eigenvalue of the scaled Omega = "
              f"{ci['lmi_lambda_max']['Omega']['lmax_scaled']:.3e} (original coordinates "
              f"{ci['lmi_lambda_max']['Omega']['lmax']:.3e}), solver status {ci['status']}, "
              f"{ci['iterations']} iterations, {ci['total_wall_time_s']:.2f} s for all solves of this design.", ""]
    lines += ["## Why not as printed", ""]
    sp = sweep[(sweep.variant == "as_printed")]
    lines += ["w = sum_i dPtie_i satisfies w^T (A + Delta A) = 0 and w^T B = 0, so w^T Omega_11 w = 0 for every "
              "Z, M_1: Omega < 0 is impossible, and with b_1 < 0 so is the control strip of Eq. (22). "
              "Measured: feasp-like t* of `as_printed` = "
              + ", ".join(f"{r.t_star:.3g} (C_x={r.Cx}, C_e={r.Ce})" for r in sp.itertuples() if r.t_star is not None
                          and np.isfinite(r.t_star))
              + " - never negative. The same holds for *any* sufficient condition valid for Eq. (13): its matrix "
                "has an eigenvalue at 0 for every gain, and a strict Lyapunov inequality cannot hold for it. "
                "So every feasible variant certifies a modified system.", ""]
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
    if f["Cx"] != "identity" or f["Ce"] != "identity":
        idn = sweep[(sweep.Cx == "identity") & (sweep.Ce == "identity")]
        ts = ", ".join(f"{r.variant}: {'certified' if r.certified else 'not certified'}, t* {r.t_star:.3g}"
                       for r in idn.itertuples() if r.t_star is not None and np.isfinite(r.t_star))
        lines += [f"With C_x = C_e = I: {ts}. The case file uses C_x = {lmi.choice_label(f['Cx'])}, "
                  f"C_e = {lmi.choice_label(f['Ce'])} for both designs (the separated baseline must use the same "
                  "performance output, and with C = I its controller problem is not certified in every area: "
                  "Z_i tends to singular along df_i). The gamma bound then covers only those outputs; the "
                  "norm with C = I is reported below for every design.", ""]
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
    cert_rows = sweep[sweep.certified & sweep.filter(like="K_max_rel").notna().all(axis=1)]
    if len(cert_rows):
        kmax = cert_rows.filter(like="K_max_rel").max(axis=1)
        best = cert_rows.loc[kmax.idxmin()]
        lines += ["", f"Closest certified formulation of the sweep: `{best.variant}`, C_x={best.Cx}, C_e={best.Ce}: "
                      f"largest K error over the areas {_pct(kmax.min())}, median K error per area "
                      + ", ".join(_pct(best[f'K_median_rel_area{i + 1}']) for i in range(len(pub.areas)))
                      + (" (within 10 %: a finding)" if kmax.min() <= 0.10 else " (no formulation reproduces "
                                                                                   "the published K within 10 %)")
                      + "."]
    if "published_t_star" in sweep:
        lines += ["", "## Do the published gains satisfy the LMIs?", "",
                  "With K, L1 fixed to the printed values (Z, Q free), feasp-like t* per formulation: "
                  + "; ".join(f"{r.variant} C_x={r.Cx} C_e={r.Ce}: "
                              f"{'certified' if r.published_certified else 'not certified'} (t* {r.published_t_star:.3g})"
                              for r in sweep.itertuples() if r.published_t_star is not None
                              and np.isfinite(r.published_t_star)) + "."]
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- stage


def run(case: Case, outdir: Path) -> list[Path]:
    """Stage: synthesise, verify and compare; write the synthesis artifacts of one case into ``outdir``.

    Writes certificate_integrated.json, certificate_separated.json,
    synthesis_gains.csv (gains.csv format, designs integrated and separated),
    formulations.csv, verification.csv, gain_comparison.csv and
    synthesis_findings.md. Raises SynthesisError (-> one line, exit 2) when
    the case file's formulation or the baseline cannot be certified.
    """
    outdir = Path(outdir)
    plant = build_plant(case.system)
    if case.published is None:
        raise SynthesisError(f"{case.path}: published: the synthesis comparison needs the published gains file")
    f = formulation(case)
    d_int, c_int = integrated(plant, case)
    d_sep, c_sep = separated(plant, case)
    pub = from_published(case.published, plant)
    sweep = formulations(plant, case)
    ver = verification(plant, case, [pub, d_int, d_sep])
    comp = gain_comparison(pub, [d_int, d_sep])
    prov = provenance()
    c_int["provenance"] = prov
    c_sep["provenance"] = prov
    written = [write_json(outdir / "certificate_integrated.json", _jsonable(c_int)),
               write_json(outdir / "certificate_separated.json", _jsonable(c_sep)),
               write_csv(outdir / "synthesis_gains.csv", pd.concat([to_frame(d_int), to_frame(d_sep)],
                                                                   ignore_index=True)),
               write_csv(outdir / "formulations.csv", sweep),
               write_csv(outdir / "verification.csv", ver),
               write_csv(outdir / "gain_comparison.csv", comp),
               write_text(outdir / "synthesis_findings.md",
                          findings_text(case, f, {"integrated": c_int}, sweep, ver, pub,
                                        {"integrated": d_int, "separated": d_sep}))]
    return written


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
