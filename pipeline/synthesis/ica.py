"""Inner convex approximation: synthesis with the certificate of ``pipeline.synthesis.dissipative``.

The certificate is bilinear in (Lyapunov matrices, gains): P_i A_cl,i(K_i, L_i1), R A_r(K) and
O_i Phi_i(L_i1). Each product has the form X(theta) Theta(theta) with X, Theta affine (X = P_i W,
Theta = theta(K_i, L_i1); X = R V^T B, Theta = -K V; X = O_i, Theta = -L_i1 C_i). Around a point
theta_0, Young's inequality gives, for any eta > 0,

    He(X Theta) <= He(X_0 Theta + X Theta_0 - X_0 Theta_0) + dX dX^T / eta + eta dTheta^T dTheta,

dX = X - X_0, dTheta = Theta - Theta_0 (expand (dX / sqrt(eta) - sqrt(eta) dTheta^T)(...)^T >= 0).
Replacing He(X Theta) by the right-hand side and taking Schur complements,

    [[L_lin, dX, dTheta^T], [dX^T, -eta I, 0], [dTheta, 0, -I / eta]] <= 0   implies   L_exact <= 0,

an LMI in (P_i, K_i, L_i1, c, beta, ...) jointly (Dinh, Gumussoy, Michiels & Diehl, "Combining
convex-concave decompositions and linearization approaches for solving BMIs", IEEE TAC 57(6),
2012). At theta_0 itself dX = dTheta = 0, so a certified theta_0 stays feasible: each step keeps
the certificate and does not raise the objective (up to the solver's tolerance, which the numpy
re-check absorbs). eta balances the two terms at theta_0: eta = ||X_0||_F / ||Theta_0||_F. c and beta
enter the certificate linearly, so they are decision variables of every step, with the gains.

Procedure (``iterate``), every choice deterministic:
1. Start (``start_gains``): per-area LQR gains, weights from the case file; the linearisation
   point (``initial_point``): ``analyse`` at those gains (P_i, c, beta for the smallest gamma the
   certificate proves with the gains fixed: one convex SDP) and Lyapunov equations for the strips.
2. Phase 1 (feasibility): minimise sigma, the leading block of every LMI shifted by sigma I in the
   scaled coordinates, until the numpy re-check certifies the point at the target gamma and strips.
3. Phase 2 (the design rule): a fixed number of steps minimising
   sum_i rho_K,i + w_L sum_i ||L_i1||_F^2,  rho_K,i >= [K_i, -K_i] P_i^{-1} [K_i, -K_i]^T
   (Schur: |u_i(t)|^2 <= rho_K,i V(t) < rho_K,i gamma^2 ||d||_2^2, the energy-to-peak bound of the
   implemented input u_i = -K_i xhat_i = -K_i (x_i - e_i)), with the observers' decay bound
   Re lambda(Phi_i) < -alpha (the observer criterion: without it the rule makes the observers as
   slow as the certificate allows), or gamma^2 itself (``objective="min_gamma"``, with caps on rho_K,i).
Every step adds a proximal term mu ||theta - theta_0||^2 in scaled coordinates, so each subproblem
has one solution (the step is a function of theta_0, not of the solver's path), and imposes every
LMI with the margin delta in the certificate's own coordinates (``dissipative``). A step's point is
accepted when the numpy re-check passes, whatever the solver's status word (both are recorded); a
rejected step is retried once with a ten times larger proximal weight, then the iteration keeps the
last certified point. No branch reads the status word.

Scaling: each subproblem is posed in the coordinates of its own linearisation point (Lyapunov
matrices X = T Xh T^T with T the Cholesky factor of X_0, gains entrywise by their size at theta_0,
scalars by their value), and each LMI is congruence-scaled by the inverse square root of its
diagonal at theta_0. Congruence keeps the sign; the margins are in the certificate's coordinates,
so neither choice moves the feasible set.

Identical areas (same data and start gains) stay identical along the iteration (the step map is
deterministic and symmetric), so ``iterate`` solves one copy of each (``distinct``): an N-area
chain of Table 1's repeated areas costs what its few distinct area types cost.
"""
from __future__ import annotations

import time

import numpy as np

from ..lmi import blockmat, sdp
from .dissipative import global_controller_reduced, hinf_lambda, theta, true_loop_reduced
from .ica_analysis import analyse, distinct, positive_definite
from .ica_certify import check
from .ica_lmis import floor, gain_bound, objective_value
from .ica_problem import MU, MU_RETRY, SETTINGS, Point, Problem, symm
from .ica_start import lyap
from .ica_step import frame, lin_gamma2, proximal_centre, step
from .ica_problem import DELTA, KAPPA, KAPPA_LADDER
from .ica_start import start_gains

#: The ICA's public names as ``ica.X`` for its callers (``sound``, ``studies.fronts_designs``, the tests):
#: the iteration defined here, and the problem's constants and start it is used with (declared
#: re-exports of ica_problem and ica_start, so a caller needs one import).
__all__ = ["BACKTRACK", "DELTA", "KAPPA", "KAPPA_LADDER", "MULTIPLIER_DIGITS", "SETTINGS", "TRACE", "Point", "Problem",
           "analyse", "backtrack", "check", "distinct", "gain_bound", "initial_point", "iterate", "multiplier_step",
           "objective_value", "region_matrices", "start_gains"]


#: Where the iterates are recorded when not None (a list): the tests and the spread study read it.
TRACE: list | None = None


def initial_point(pb: Problem, K, L1) -> tuple[Point, dict]:
    """Linearisation point at given gains: (P_i, c, beta) of ``analyse`` and Lyapunov equations for the
    strips (``ica_start.lyap``). Returns (point, the analysis record)."""
    K = [np.atleast_2d(np.asarray(k, dtype=float)) for k in K]
    L1 = [np.asarray(m, dtype=float) for m in L1]
    joint = analyse(pb.areas, K, L1, pb.delta, kappa=pb.kappa)
    if joint.get("c") is None:
        c, beta = 1.0, 1.0
    else:
        c, beta = _round(max(joint["c"], 1e-9)), _round(max(joint["beta"], 1e-9))
    an = analyse(pb.areas, K, L1, pb.delta, multipliers=(c, beta), kappa=pb.kappa)
    an["joint"] = {k: joint.get(k) for k in ("gamma", "c", "beta", "status", "passes")}
    P = [np.eye(10) for _ in pb.areas] if an.get("P_list") is None else [positive_definite(p) for p in an["P_list"]]
    pt = Point(K=K, L1=L1, P=P, c=c, beta=beta)
    return region_matrices(pb, pt), an


def region_matrices(pb: Problem, pt: Point) -> Point:
    """The point with a Lyapunov matrix (``ica_start.lyap``) for each region's right half the problem
    has and the point lacks (a start, or a point stored before the region was a constraint)."""
    if pb.observer is not None and pt.O is None:
        pt.O = [lyap(ad.Psi @ ad.A - pt.L1[i] @ ad.C, True, pb.observer[1]) for i, ad in enumerate(pb.areas)]
    if pb.control is not None and pt.R is None:
        pt.R = lyap(global_controller_reduced(pb.plant, pt.K, pb.V), True, pb.control[1])
    if pb.area_control is not None and pt.Y is None:
        pt.Y = [lyap(ad.A - ad.B @ pt.K[i], True, pb.area_control[1]) for i, ad in enumerate(pb.areas)]
    if pb.loop is not None and pt.X is None:
        pt.X = lyap(true_loop_reduced(pb.plant, pb.areas, pt.K, pt.L1, pb.V), True, pb.loop[1])
    return pt


#: Significant digits of the multipliers c, beta, fixed after the start's analysis. Why fixed: with
#: them free every step couples the areas (one SDP for all), and Clarabel's time grew with N
#: (measured: chain of 10 areas 70 s, of 20 areas 189 s); fixed, the areas are independent problems.
#: Why rounded: the analysis' optimum is flat in (c, beta) (any point of a face is optimal), so
#: their last digits depend on the solver's path; two digits of the optimum are stable.
MULTIPLIER_DIGITS = 2


def _round(x: float) -> float:
    return float(f"{x:.{MULTIPLIER_DIGITS - 1}e}")


def iterate(pb: Problem, start: Point, n_feasibility: int, n_rule: int, objective: str = "rule",
            map_fn=map) -> dict:
    """``_iterate`` on the whole problem, or, without a control strip (the only LMI that couples the
    areas once c and beta are fixed), on each distinct area alone (``distinct``: one solve per kind of
    area), through ``map_fn`` (``infra.parallel.map_tasks`` spreads them over a pool or a cluster).
    The union of the areas' certificates is the certificate of the whole (``dissipative``): its gamma
    is the largest of the areas' (equal unless the objective is min_gamma)."""
    if pb.control is not None or len(pb.areas) == 1:
        return _iterate(pb, start, n_feasibility, n_rule, objective)
    return _iterate_decomposed(pb, start, n_feasibility, n_rule, objective, map_fn)


def _start_check(pb: Problem, pt: Point) -> tuple[float, bool, str, dict]:
    """The gamma an iteration works at (``pb.gamma``, or for min-gamma the start's own analysis, a
    hair above it) and the start's re-check there: ``(gamma, ok, why, checks)``."""
    gamma = pb.gamma if pb.gamma is not None else float(np.sqrt(lin_gamma2(pb, pt))) * (1 + 1e-9)
    ok, why, checks = check(pb, pt, gamma)
    return gamma, ok, why, checks


def _iterate_decomposed(pb: Problem, start: Point, n_feasibility: int, n_rule: int, objective: str,
                        map_fn) -> dict:
    """Alternate (a) a multiplier step: the certificate's analysis with the gains fixed, over
    (P_i, c, beta), convex and exact (``multiplier_step``), and (b) one ICA step per distinct area with
    c, beta fixed, the areas independent (through ``map_fn``). Each accepted point is certified. Why
    alternate instead of fixing c, beta: fixed at the start's analysis (rounded), Case 1's area 2 did
    not reach the certificate at gamma = 7.5 in 10 phase-1 steps (measured); with c, beta free in one
    joint step for all areas, Clarabel's time grew with N (chain of 10 areas 70 s, 20 areas 189 s)."""
    _, rep = distinct(pb.areas, start.K, start.L1)
    uniq = sorted(set(rep))
    N = len(pb.areas)
    steps = []
    pt = start
    gamma, ok, why, checks = _start_check(pb, pt)

    def area_steps(phase: int, k: int, g: float):
        nonlocal pt
        subs = [(_sub_problem(pb, j), _sub_point(pt, j), phase, objective) for j in uniq]
        outs = list(map_fn(_area_step_task, subs))
        new = {j: out for j, out in zip(uniq, outs)}
        for j, out in new.items():
            rec = dict(out["record"], area=j + 1, areas=[i + 1 for i in range(N) if rep[i] == j])
            rec["purpose"] = f"{'feasibility' if phase == 1 else objective} step {k}, area {j + 1}"
            steps.append(rec)
        pts = [new[rep[i]]["point"] if new[rep[i]]["point"] is not None else _sub_point(pt, i) for i in range(N)]
        return _assemble(pts, pt.c, pt.beta)

    k = 0
    while not ok and k < n_feasibility and pb.gamma is not None:
        k += 1
        cand = area_steps(1, k, gamma)
        ok, why, checks = check(pb, cand, gamma)
        pt = cand
        if ok:
            break
        m = multiplier_step(pb, pt, gamma, "gamma")
        steps.append(dict(m["record"], purpose=f"multipliers (analysis, min gamma) step {k}"))
        if m["point"] is not None:
            pt = m["point"]
            ok, why, checks = check(pb, pt, gamma)
    if not ok:
        return {"certified": False, "reason": f"no certified point after {k} feasibility steps: {why}",
                "point": pt, "checks": checks, "steps": steps, "gamma": gamma, "distinct_areas": len(uniq)}
    for k in range(1, n_rule + 1):
        m = multiplier_step(pb, pt, gamma, "min_gamma" if objective == "min_gamma" else "rule")
        rec = dict(m["record"], purpose=f"multipliers (analysis, {objective}) step {k}", accepted=False)
        if m["point"] is not None:
            g = m["gamma"] if objective == "min_gamma" else gamma
            ok2, why2, ch2 = check(pb, m["point"], g)
            rec.update(certified=ok2, reason=why2)
            if ok2:
                pt, checks, gamma, rec["accepted"] = m["point"], ch2, g, True
        steps.append(rec)
        if TRACE is not None:
            TRACE.append(("multiplier", k, _snapshot(pt)))
        cand = area_steps(2, k, gamma)
        g = max(_sub_gamma(cand, pb, j) for j in uniq) * (1 + 1e-7) if objective == "min_gamma" else gamma
        ok2, why2, ch2 = check(pb, cand, g)
        if ok2:
            pt, checks, gamma = cand, ch2, g
        if TRACE is not None:
            TRACE.append(("areas", k, _snapshot(pt)))
        steps[-1]["value"] = objective_value(pb, pt)
    return {"certified": True, "reason": "", "point": pt, "checks": checks, "steps": steps, "gamma": gamma,
            "distinct_areas": len(uniq)}


def _snapshot(pt: Point) -> dict:
    return {"K": [np.array(k) for k in pt.K], "L1": [np.array(m) for m in pt.L1], "c": pt.c, "beta": pt.beta,
            "P": [np.array(p) for p in pt.P]}


def _sub_gamma(pt: Point, pb: Problem, i: int) -> float:
    """gamma the area's own LMI proves at the point (min-gamma objective)."""
    sub = _sub_problem(pb, i, None)
    return float(np.sqrt(lin_gamma2(sub, _sub_point(pt, i))))


def _assemble(pts: list, c: float, beta: float) -> Point:
    return Point(K=[p.K[0] for p in pts], L1=[p.L1[0] for p in pts], P=[p.P[0] for p in pts], c=c, beta=beta,
                 O=None if pts[0].O is None else [p.O[0] for p in pts],
                 U=None if pts[0].U is None else [p.U[0] for p in pts])


#: Fractions of a rejected step tried, in order, before a retry with a stronger proximal weight.
BACKTRACK = (0.5, 0.25, 0.125)


def _combine(a: Point, b: Point, t: float) -> Point:
    """(1 - t) a + t b, every matrix of the point (a convex combination of two points of one step's convex
    set is in it)."""
    def one(x, y):
        return None if x is None or y is None else (1 - t) * np.asarray(x) + t * np.asarray(y)

    def mix(xs, ys):
        return None if xs is None or ys is None else [one(x, y) for x, y in zip(xs, ys)]

    return Point(K=mix(a.K, b.K), L1=mix(a.L1, b.L1), P=mix(a.P, b.P), c=(1 - t) * a.c + t * b.c,
                 beta=(1 - t) * a.beta + t * b.beta, O=mix(a.O, b.O), U=None, R=one(a.R, b.R), S=None,
                 Y=mix(a.Y, b.Y), X=one(a.X, b.X))


def backtrack(pb: Problem, lin: Point, new: Point, g_lin: float, g_new: float) -> tuple:
    """A rejected step's point pulled back towards the certified point it was taken from: the first
    fraction t of ``BACKTRACK`` whose point (1 - t) lin + t new the re-check certifies, at gamma^2 the same
    combination of the two (min-gamma objective) or the problem's gamma. Why it is sound: lin meets
    every convex LMI of the step at the re-check's margin delta/2 (it is certified, and the inner
    approximation is exact at lin) and new meets them at delta, so every combination meets them at
    delta/2 (the set is convex); what a step does not constrain, the strips' left halves (Re > a,
    certified per point by a Lyapunov equation, ``left_halves``), holds at lin and, by continuity, near
    it. Measured (Case 2, min gamma under the rule design's own cap): every full step put an observer
    pole left of the strip's a (observer_left_3 margin +23.7) and the front point stayed at its start.
    Returns (point, gamma, checks, record) of the first certified fraction, else None."""
    for t in BACKTRACK:
        pt = _combine(lin, new, t)
        g = pb.gamma if pb.gamma is not None else float(np.sqrt((1 - t) * g_lin ** 2 + t * g_new ** 2)) * (1 + 1e-7)
        ok, why, ch = check(pb, pt, g)
        if ok:
            return pt, g, ch, {"fraction": t}
    return None


def _area_step_task(args) -> dict:
    """One area's ICA step (c, beta fixed) with the acceptance rule of ``_iterate``: the area's own
    re-check, a retry with MU_RETRY x the proximal weight, else no point."""
    sub, pt, phase, objective = args
    mu = MU
    rec = {}
    for _ in range(2):
        r = step(sub, pt, phase, mu, objective)
        rec = _rec("step", 0, r, mu)
        rec["accepted"] = False
        if r["point"] is not None:
            g = r["gamma"] * (1 + 1e-7) if sub.gamma is None else sub.gamma
            ok, why, ch = check(sub, r["point"], g)
            rec.update(certified=ok, reason=why, worst_margin=_worst(ch))
            if ok or phase == 1:
                rec["accepted"] = True
                return {"point": r["point"], "record": rec}
            g0 = sub.gamma if sub.gamma is not None else float(np.sqrt(lin_gamma2(sub, pt)))
            bt = backtrack(sub, pt, r["point"], g0, r["gamma"] if r["gamma"] is not None else g0)
            if bt is not None:
                rec.update(certified=True, reason="", worst_margin=_worst(bt[2]), accepted=True,
                           backtracked=bt[3]["fraction"], gamma=bt[1])
                return {"point": bt[0], "record": rec}
        mu *= MU_RETRY
    return {"point": None, "record": rec}


def multiplier_step(pb: Problem, pt: Point, gamma: float, mode: str, mu: float = MU) -> dict:
    """The certificate's analysis with the gains fixed: over (P_i, c, beta) (one copy per distinct area),
    in the coordinates of ``pt``, minimising gamma^2 (mode "gamma", "min_gamma") or the rule's
    sum_i rho_K,i at ``gamma`` (mode "rule"), with the proximal term. Exact (nothing is bilinear).
    Returns {"point" (certificate matrices updated, gains unchanged) or None, "gamma", "record"}."""
    t0 = time.perf_counter()
    _, rep = distinct(pb.areas, pt.K, pt.L1)
    uniq = sorted(set(rep))
    count = {j: rep.count(j) for j in uniq}
    names = {"c": ((), False), "beta": ((), False)}
    if mode in ("gamma", "min_gamma"):
        names["g2"] = ((), False)
    for j in uniq:
        names[f"P{j}"] = ((10, 10), True)
        names[f"rho{j}"] = ((), False)
    prog = sdp.Program(names)
    x = prog.x
    cs, bs = max(pt.c, 1e-12), max(pt.beta, 1e-12)
    c, beta = x["c"] * cs, x["beta"] * bs
    g2 = x["g2"] * gamma ** 2 if "g2" in names else gamma ** 2
    T = {j: frame(pt.P[j]) for j in uniq}
    rho0 = {j: max(gain_bound(pt.K[j], pt.P[j]), 1e-12) for j in uniq}
    for j in uniq:
        ad = pb.areas[j]
        Acl = ad.A0 + ad.W @ theta(ad, np.asarray(pt.K[j]), np.asarray(pt.L1[j]))
        P = T[j] @ x[f"P{j}"] @ T[j].T
        Lam, N = hinf_lambda(ad, P, P @ Acl, c, beta, g2, blockmat.bmat)
        L0, N0 = hinf_lambda(ad, pt.P[j], pt.P[j] @ Acl, pt.c, pt.beta, gamma ** 2)
        dg = np.abs(np.diag(L0 + pb.delta * N0))
        sc = 1.0 / np.sqrt(np.maximum(dg, 1e-12 * max(1.0, float(dg.max()))))
        prog.nsd((Lam + pb.delta * N) * np.outer(sc, sc))
        Ti = np.linalg.inv(T[j])
        prog.psd(Ti @ floor(P, 10, pb.kappa) @ Ti.T)
        KK0 = np.hstack([pt.K[j], -pt.K[j]])
        G = blockmat.bmat([[(x[f"rho{j}"] * rho0[j]) * np.eye(1), KK0], [KK0.T, P]])
        G0 = np.block([[rho0[j] * np.eye(1), KK0], [KK0.T, pt.P[j]]])
        sg = 1.0 / np.sqrt(np.maximum(np.abs(np.diag(G0)), 1e-300))
        prog.psd(G * np.outer(sg, sg))
        if pb.caps is not None and pb.caps[j] is not None:     # the caps bind P too (rho depends on it)
            prog.nonneg(float(pb.caps[j]) - x[f"rho{j}"] * rho0[j])
        prog.prox(f"P{j}", proximal_centre(T[j], pt.P[j]), mu)
    prog.nonneg(x["c"])
    prog.nonneg(x["beta"])
    prog.prox("c", np.ones((1, 1)), mu)
    prog.prox("beta", np.ones((1, 1)), mu)
    if mode == "rule":
        v0 = sum(count[j] * rho0[j] for j in uniq)
        prog.minimize(sum(x[f"rho{j}"] * (count[j] * rho0[j] / v0) for j in uniq))
    else:
        prog.minimize(x["g2"])
    res = prog.solve(SETTINGS, t0)
    rec = {"status": res.status, "iterations": res.iterations, "solve_time": res.solve_time,
           "wall_time": res.wall_time, "mu": mu, "sigma": None, "gamma": gamma, "certified": False,
           "reason": "no point returned"}
    if res.values is None:
        return {"point": None, "gamma": None, "record": rec}
    v = res.values
    Pj = {j: symm(T[j] @ v[f"P{j}"] @ T[j].T) for j in uniq}
    new = Point(K=list(pt.K), L1=list(pt.L1), P=[Pj[rep[i]] for i in range(len(pb.areas))],
                c=max(float(v["c"]) * cs, 0.0), beta=max(float(v["beta"]) * bs, 0.0), O=pt.O, U=pt.U, R=pt.R,
                Y=pt.Y, X=pt.X)
    g = float(np.sqrt(max(float(v["g2"]), 0.0) * gamma ** 2)) * (1 + 1e-6) if "g2" in names else gamma
    rec["gamma"] = g
    return {"point": new, "gamma": g, "record": rec}


def _sub_problem(pb: Problem, j: int, gamma: float | None = None) -> Problem:
    """Area j alone, c and beta fixed (the point's); ``gamma`` fixes a free gamma at that value."""
    return Problem(areas=[pb.areas[j]], gamma=pb.gamma if gamma is None else gamma, observer=pb.observer,
                   control=None, delta=pb.delta, observer_weight=pb.observer_weight,
                   caps=None if pb.caps is None else (pb.caps[j],), kappa=pb.kappa)


def _sub_point(pt: Point, j: int) -> Point:
    return Point(K=[pt.K[j]], L1=[pt.L1[j]], P=[pt.P[j]], c=pt.c, beta=pt.beta,
                 O=None if pt.O is None else [pt.O[j]], U=None if pt.U is None else [pt.U[j]])


def _iterate_task(args):
    return _iterate(*args)


def _iterate(pb: Problem, start: Point, n_feasibility: int, n_rule: int, objective: str = "rule",
             free: bool = True) -> dict:
    """Phase 1 then phase 2 of the module docstring from ``start``; every step recorded.

    Returns {"certified", "reason", "point", "checks", "steps", "gamma"}: the last certified point
    (phase 2 accepts certified points only). Phase 1 stops at the first step whose point the re-check
    certifies; ``n_feasibility`` steps without one is a failure (reason: the last re-check). With
    ``objective="min_gamma"`` (pb.gamma None) phase 1 is skipped: the start is certified at the gamma
    its own analysis proves, and phase 2 lowers it.
    """
    steps = []
    pt = start
    gamma, ok, why, checks = _start_check(pb, pt)
    k = 0
    while not ok and k < n_feasibility and pb.gamma is not None:
        k += 1
        r = loop_step(pb, pt, 1, free_multipliers=free)
        rec = _rec("feasibility", k, r, MU)
        if r["point"] is not None:
            ok2, why2, ch2 = check(pb, r["point"], gamma)
            rec.update(certified=ok2, reason=why2, worst_margin=_worst(ch2), accepted=True)
            pt, ok, why, checks = r["point"], ok2, why2, ch2
        steps.append(rec)
    if not ok:
        return {"certified": False, "reason": f"no certified point after {k} feasibility steps: {why}",
                "point": pt, "checks": checks, "steps": steps, "gamma": gamma}
    for k in range(1, n_rule + 1):
        mu = MU
        for _ in range(2):
            r = loop_step(pb, pt, 2, mu, objective, free_multipliers=free)
            rec = _rec(objective, k, r, mu)
            rec["accepted"] = False
            if r["point"] is not None:
                g = r["gamma"] * (1 + 1e-7) if pb.gamma is None else gamma
                ok2, why2, ch2 = check(pb, r["point"], g)
                rec.update(certified=ok2, reason=why2, worst_margin=_worst(ch2))
                if ok2:
                    pt, checks, gamma, rec["accepted"] = r["point"], ch2, g, True
                else:
                    bt = backtrack(pb, pt, r["point"], gamma, r["gamma"] if pb.gamma is None else gamma)
                    if bt is not None:
                        pt, gamma, checks = bt[0], bt[1], bt[2]
                        rec.update(certified=True, reason="", worst_margin=_worst(checks), accepted=True,
                                   backtracked=bt[3]["fraction"], gamma=gamma)
            steps.append(rec)
            if rec["accepted"]:
                break
            mu *= MU_RETRY
        rec["value"] = objective_value(pb, pt)
    return {"certified": True, "reason": "", "point": pt, "checks": checks, "steps": steps, "gamma": gamma}


#: How far left of the true loop's edge b (1/s) a step's point must have its slowest eigenvalue for the step
#: without the loop's LMI to stand (``loop_step``): twice the re-check's margin delta / 2, so that the
#: Lyapunov matrix of ``ica_start.lyap`` (half the distance to b) certifies it.
LOOP_SLACK = 2 * DELTA


def loop_step(pb: Problem, lin: Point, phase: int, mu: float = MU, objective: str = "rule",
              free_multipliers: bool = False) -> dict:
    """``ica_step.step`` with the true loop's region LMI (``ica_lmis.lmis``, "loop_right") only where a
    step needs it: first without it; when that step's point has an eigenvalue of the true loop within
    ``LOOP_SLACK`` of the edge b (or beyond), the same step again with it. Either way the point the
    iteration accepts is re-checked with every region (``check``: the loop's Lyapunov matrix from the
    solve, or from a Lyapunov equation at the point). Why not always: the loop's LMI is one matrix of
    size 2n - 1 coupled to every gain; measured (Case 2, N = 3), a step with it 4.4 s against 1.0 s
    without. Record: "loop_lmi" (bool) in the step's result."""
    import dataclasses

    if pb.loop is None:
        return dict(step(pb, lin, phase, mu, objective, free_multipliers), loop_lmi=False)
    r = step(dataclasses.replace(pb, loop=None), lin, phase, mu, objective, free_multipliers)
    pt = r["point"]
    if pt is not None:
        ev = np.linalg.eigvals(true_loop_reduced(pb.plant, pb.areas, pt.K, pt.L1, pb.V)).real
        if ev.max() < pb.loop[1] - LOOP_SLACK:
            return dict(r, loop_lmi=False)
    r2 = step(pb, lin, phase, mu, objective, free_multipliers)
    for k in ("solve_time", "wall_time", "clarabel_time"):      # the step's cost is both solves'
        if isinstance(r.get(k), (int, float)) and isinstance(r2.get(k), (int, float)):
            r2[k] += r[k]
    return dict(r2, loop_lmi=True)


def _worst(checks: dict) -> float:
    return float(max((c["margin"] for c in checks.values()), default=float("nan")))


def _rec(purpose: str, k: int, r: dict, mu: float) -> dict:
    return {"purpose": f"{purpose} step {k}", "status": r["status"], "iterations": r["iterations"],
            "solve_time": r["solve_time"], "wall_time": r["wall_time"], "mu": mu, "sigma": r["sigma"],
            "gamma": r["gamma"], "certified": False, "reason": "no point returned", "loop_lmi": r.get("loop_lmi")}
