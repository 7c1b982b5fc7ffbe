"""The certificate's analysis with the gains fixed: the smallest gamma it proves for given gains, one
convex SDP over (P_i, c, beta), with its fallbacks (``ica``: the linearisation point of the iteration)."""
from __future__ import annotations

import hashlib
import time

import numpy as np
import scipy.linalg as sla

from ..lmi import blockmat, sdp
from .dissipative import AreaData, hinf_lambda, hinf_pencil, margin, theta
from .ica_lmis import floor
from .ica_problem import DELTA, KAPPA_LADDER, SETTINGS, symm
from .ica_step import frame


#: Bound on tr(P_i) of the analysis (P -> infinity proves nothing more and is unbounded otherwise).
TRACE_MAX = 1e12
#: Passes of the analysis, each in the coordinates of the previous pass's point.
ANALYSIS_PASSES = 3
#: Relative steps of gamma^2 above the last pass's at which the analysis asks for any certified
#: point when no pass (and no fixed-multiplier pass) certified one (``analyse``).
CENTRE_BACKOFF = (1e-3, 1e-2, 5e-2, 2e-1)
#: Factors on the first pass's scalar start (c, beta at the size of the Lyapunov P_i) tried when that
#: pass ends without any point (a solver error), before the analysis gives up (``analyse``).
FIRST_PASS_RETRY = (0.1, 10.0)


def analyse(areas: list[AreaData], K, L1, delta: float = DELTA, passes: int = ANALYSIS_PASSES,
            multipliers: tuple | None = None, kappa: float = KAPPA_LADDER[-1]) -> dict:
    """The smallest gamma the H-inf part of the certificate proves for fixed gains: min gamma^2 over
    (P_1, ..., P_N, c, beta), one SDP (the gains are data, nothing is bilinear), solved ``passes``
    times, each pass in the coordinates of the previous one's point (P_i = T_i Ph_i T_i^T, T_i the
    Cholesky factor of the previous P_i with its eigenvalues floored at 1e-9 of the largest; scalars
    by their previous value; each LMI congruence-scaled by its diagonal there), because P_i spans
    many decades at the optimum (measured: 3e-6 to 3e4 in Case 1) and the first, unscaled pass ends
    inaccurate. Returns the pass with the smallest certified gamma: {"gamma", "P", "c", "beta",
    "status", "margins", "passes"}; gamma is None when no pass's point passes the numpy re-check at
    gamma^2 (1 + 1e-6) (the solve meets its optimum only to its tolerance). Identical areas are
    solved once (``distinct``). ``multipliers`` (c, beta): held fixed (the areas are then independent).
    """
    K = [np.atleast_2d(np.asarray(k, dtype=float)) for k in K]
    L1 = [np.asarray(m, dtype=float) for m in L1]
    _, rep = distinct(areas, K, L1)
    uniq = sorted(set(rep))
    # first pass: the coordinates of each area's Lyapunov equation (A_cl^T P + P A_cl = -I), which
    # already spans the decades of the optimum; the scalars at the size of those P
    cur = _lyapunov_coordinates(areas, K, L1, uniq)
    if multipliers is not None:
        cur["c"], cur["beta"] = multipliers
    best, last, log = None, None, []
    for k in range(passes):
        r = _analyse_once(areas, K, L1, uniq, rep, cur, delta, multipliers is not None, kappa)
        log.append(_pass_record(k + 1, r))
        if r["P"] is None and k == 0 and multipliers is None:
            # No point at all from the first pass: its scalar start is a guess (the size of the P_i), and
            # the solve is marginal there. Measured: Case 2's integrated design made with Clarabel's
            # qdldl solver (gains within 2e-7 of the default path's) ends the first pass in a solver
            # error after 20 iterations, on either linear solver, so every later pass and fallback was
            # skipped and true_loop_certified_gamma was inf; with c, beta x 0.1 or x 10 the same pass
            # certifies 0.094225 (0.094225 on the default path). The retry changes only the start.
            for f in FIRST_PASS_RETRY:
                r = _analyse_once(areas, K, L1, uniq, rep, dict(cur, c=cur["c"] * f, beta=cur["beta"] * f),
                                  delta, False, kappa)
                log.append(_pass_record(k + 1, r, f"first pass's scalar start x {f:g}"))
                if r["P"] is not None:
                    break
        if r["P"] is None:
            break
        if r["gamma"] is not None and (best is None or r["gamma"] < best["gamma"]):
            best = r
        cur = {"P": {j: _floored(r["P"][j]) for j in uniq},
               "c": r["c"] if multipliers is not None else max(r["c"], 1e-9),
               "beta": r["beta"] if multipliers is not None else max(r["beta"], 1e-9), "g2": max(r["g2"], 1e-12)}
        last = r
    joint = len(log)
    if best is None and multipliers is None and last is not None and last.get("c") is not None:
        # No pass's point re-checked. With the multipliers fixed at the last pass's values the areas are
        # independent problems, each solved in its own coordinates, and the certificate is the same
        # kind (any c, beta >= 0 will do). Measured: Case 1's printed gains under
        # OPENBLAS_CORETYPE=Sandybridge, all three joint passes left area 2 at margin +0.60 (the default
        # path: 2.6254898); with (c, beta) fixed, 2.6255020. Without this, true_loop_certified_gamma
        # was 2.63 on one path and inf on another for the same gains.
        fb = analyse(areas, K, L1, delta, passes, multipliers=(last["c"], last["beta"]), kappa=kappa)
        if fb["gamma"] is not None:
            best = {k: v for k, v in fb.items() if k != "passes"}
        log += [dict(r, fallback="multipliers fixed at the last pass's" + (f"; {r['fallback']}" if r.get("fallback") else ""))
                for r in fb["passes"]]
    if best is None and last is not None and last.get("g2") is not None and last.get("P") is not None:
        # Still none: the optimum is on the boundary and the solves stop a hair outside it. Back off
        # from the last joint pass's gamma^2 and ask for any point there (no objective: the solver
        # returns an interior one), in that pass's coordinates. The gamma then reported is certified
        # by the re-check and is an upper bound on the smallest one. Measured: the separated Case 1
        # design under OPENBLAS_CORETYPE=Prescott, margins +3.9e-5 and +6.9e-4 at every pass and a
        # solver error with the multipliers fixed: inf; at g2 (1 + 0.05), 4.766 (4.682 on the
        # default path, where a pass certifies).
        cur = _coordinates(last, uniq, last["g2"])
        for back in CENTRE_BACKOFF:
            r = _analyse_once(areas, K, L1, uniq, rep, cur, delta, multipliers is not None, kappa,
                              centre=last["g2"] * (1 + back))
            log.append(_pass_record(len(log) + 1, r, f"gamma^2 fixed {back:g} above the last pass's"))
            if r["gamma"] is not None:
                best = r
                break
    # without a certified pass: the last joint pass's point (its margins say why), unless it ended in
    # a solver error; the fallback's own failure does not replace it
    out = best if best is not None else (last if joint and log[joint - 1]["status"] != "solver_error"
                                         and last is not None
                                         else {"gamma": None, "P": None, "c": None, "beta": None, "margins": None,
                                               "status": log[-1]["status"] if log else "not run"})
    out = dict(out)
    out["passes"] = log
    return out


#: Relative width hi/lo - 1 at which ``gamma_interval`` stops (issue 28: <= 1e-3).
GAMMA_REL_WIDTH = 1e-3
#: Largest gamma ``gamma_interval`` probes before it reports no certificate (the printed gains' and every
#: design's certified gamma is below 100; a loop the certificate cannot prove is not proved at 1e6 either).
GAMMA_MAX = 1e6
#: Largest factor of one bracketing step (the step doubles in log gamma from 1 + GAMMA_REL_WIDTH up to it).
GAMMA_GROWTH = 4.0
#: Smallest gamma probed: below it the lower end is reported as 0.
GAMMA_MIN = 1e-6
#: Times the bracket is searched again after a minimising SDP found a lower certificate.
POLISH_ROUNDS = 3


def gamma_interval(areas: list[AreaData], K, L1, delta: float = DELTA, rel_width: float = GAMMA_REL_WIDTH,
                   kappa: float = KAPPA_LADDER[-1]) -> dict:
    """The smallest gamma the H-infinity part of the true-loop certificate proves for fixed gains, as
    an interval found by one bracketing search, the same on every floating-point path.

    Every probe is a feasibility SDP at a fixed gamma (``_analyse_once`` with ``centre``: any point
    (P_i, c, beta) at that gamma, margin ``delta``) whose point is accepted only by the numpy
    re-check of every area's pencil (largest generalized eigenvalue <= -delta/2). The upper end is
    the smallest probed gamma with a re-checked point (a certificate: Eq. (14), Delta A in both
    equations); the lower end the largest probed gamma below it without one (the solver found no
    point there: advice, not a proof). The search brackets from a seed (``analyse``'s minimising
    passes; when its point re-checks, it is the first certified upper end, and the search only goes
    down from it, so a rung that stopped high is corrected and none can stop low), grows the
    upper end (or lowers the lower one) by a step that doubles in log gamma until the bracket holds a
    certified and an uncertified probe (up to GAMMA_MAX), then bisects in log gamma
    until hi / lo - 1 <= ``rel_width``; then one minimising SDP in the certified point's coordinates,
    and when it certifies below the bracket, the bracket is searched again from there (at most
    POLISH_ROUNDS times), so a probe that failed near the boundary does not fix the answer.

    Returns {"gamma": hi (None: no certificate up to GAMMA_MAX), "gamma_lo", "gamma_hi", "c", "beta",
    "P" (per distinct area), "status" (of the certifying probe), "probes": [{"gamma", "certified",
    "status"}], "seed_gamma"}. Why not ``analyse`` alone: its fallbacks (first-pass retry, fixed
    multipliers, back-off from the boundary) are per-path rungs; measured, the separated Case 1 design
    gave 4.682 on the default path and 4.766 under OPENBLAS_CORETYPE=Prescott (2 %), by which rung
    caught it.
    """
    K = [np.atleast_2d(np.asarray(k, dtype=float)) for k in K]
    L1 = [np.asarray(m, dtype=float) for m in L1]
    _, rep = distinct(areas, K, L1)
    uniq = sorted(set(rep))
    seed = analyse(areas, K, L1, delta, kappa=kappa)
    if seed.get("P") is not None and seed.get("c") is not None:
        cur = _coordinates(seed, uniq, max(seed.get("g2") or 1.0, 1e-12))
    else:
        cur = _lyapunov_coordinates(areas, K, L1, uniq)
    start = seed.get("gamma") or (np.sqrt(seed["g2"]) if seed.get("g2") else 1.0)
    probes = []

    def probe(g: float) -> dict | None:
        nonlocal cur
        r = _analyse_once(areas, K, L1, uniq, rep, cur, delta, False, kappa, centre=g * g)
        ok = r["gamma"] is not None
        probes.append({"gamma": float(g), "certified": ok, "status": r["status"]})
        if ok:
            # the next probe starts from this certified point's coordinates
            cur = _coordinates(r, uniq, g * g)
        return r if ok else None

    # bracket: the first probe a half-width above the seed; a step that doubles (in log gamma) each
    # time it fails to change the answer, upwards until a probe certifies, downwards until one does not
    f = 1 + rel_width
    lo = 0.0
    if seed.get("gamma") is not None and _rechecks(areas, K, L1, rep, seed, float(seed["gamma"]), delta):
        # the seed's point passes the same re-check here: a certificate, so the search only goes down
        hi, best = float(seed["gamma"]), seed
    else:
        hi = start * np.sqrt(f)
        best = probe(hi)
    while best is None:
        lo = hi
        if hi >= GAMMA_MAX:
            return {"gamma": None, "gamma_lo": lo, "gamma_hi": None, "c": None, "beta": None, "P": None,
                    "status": probes[-1]["status"], "probes": probes, "seed_gamma": seed.get("gamma")}
        f = min(f * f, GAMMA_GROWTH)
        hi = min(lo * f, GAMMA_MAX)
        best = probe(hi)
    for _ in range(POLISH_ROUNDS + 1):
        if lo == 0.0 or lo >= hi:
            # down from the certified end until a probe fails (the lower end of the bracket)
            lo, step = 0.0, 1 + rel_width
            while hi / step >= GAMMA_MIN:
                r = probe(hi / step)
                if r is None:
                    lo = hi / step
                    break
                best, hi = r, hi / step
                step = min(step * step, GAMMA_GROWTH)
        # bisect in log gamma; lo = 0 only when every probe down to GAMMA_MIN certified
        while lo > 0 and hi / lo - 1 > rel_width:
            mid = float(np.sqrt(lo * hi))
            r = probe(mid)
            if r is None:
                lo = mid
            else:
                best, hi = r, mid
        # a feasibility probe near the boundary can fail where a point exists (measured: 0.1 % above a
        # gamma another path certified); the minimising SDP in the certified point's coordinates says
        # whether one does: a lower certificate moves the upper end, and the bracket is searched again
        r = _analyse_once(areas, K, L1, uniq, rep, cur, delta, False, kappa)
        probes.append({"gamma": r["gamma"], "certified": r["gamma"] is not None, "status": r["status"],
                       "minimising": True})
        if r["gamma"] is None or r["gamma"] >= hi * (1 - 1e-9):
            break
        best, hi = r, float(r["gamma"])
        cur = _coordinates(r, uniq, hi * hi)
    return {"gamma": float(hi), "gamma_lo": float(lo), "gamma_hi": float(hi), "c": best["c"],
            "beta": best["beta"], "P": best["P"], "status": best["status"], "probes": probes,
            "seed_gamma": seed.get("gamma")}


def _rechecks(areas, K, L1, rep, point: dict, gamma: float, delta: float) -> bool:
    """Every area's pencil at ``point`` (P per distinct area, c, beta) and gamma has its largest
    generalized eigenvalue <= -delta/2: the certificate's numpy re-check."""
    if point.get("P") is None or point.get("c") is None or point.get("beta") is None:
        return False
    P = [point["P"][rep[i]] for i in range(len(areas))]
    return max(area_margins(areas, K, L1, P, point["c"], point["beta"], gamma * gamma)) <= -delta / 2


def area_margins(areas, K, L1, P, c: float, beta: float, g2: float) -> list[float]:
    """Per area, the largest generalized eigenvalue of the H-infinity pencil of the certificate at
    (P_i, c, beta) and gamma^2 = ``g2`` (``dissipative.hinf_pencil``, ``margin``): the re-check that
    accepts a point when every one is <= -delta/2."""
    return [margin(*hinf_pencil(ad, P[i], K[i], L1[i], c, beta, g2)) for i, ad in enumerate(areas)]


def _coordinates(point: dict, uniq, g2: float) -> dict:
    """The next solve's coordinates at a point: each distinct area's P_i floored (``_floored``), the
    multipliers kept off zero, and gamma^2 = ``g2``."""
    return {"P": {j: _floored(point["P"][j]) for j in uniq}, "c": max(point["c"], 1e-9),
            "beta": max(point["beta"], 1e-9), "g2": g2}


def _lyapunov_coordinates(areas, K, L1, uniq) -> dict:
    """The first coordinates: each distinct area's Lyapunov P_i (A_cl^T P + P A_cl = -I), which already
    spans the decades of the optimum, and the multipliers at the size of those P (gamma^2 = 1)."""
    P0 = {j: _lyap_start(areas[j], K[j], L1[j]) for j in uniq}
    size = float(np.exp(np.mean([np.log(np.linalg.norm(p, 2)) for p in P0.values()])))
    return {"P": P0, "c": size, "beta": size, "g2": 1.0}


def _pass_record(n: int, r: dict, fallback: str | None = None) -> dict:
    """One line of ``analyse``'s pass log: what the n-th solve ended with (and which fallback it was)."""
    rec = {"pass": n, "status": r["status"], "gamma": r["gamma"], "iterations": r["iterations"],
           "wall_time": r["wall_time"]}
    return rec if fallback is None else dict(rec, fallback=fallback)


def _lyap_start(ad: AreaData, K, L1) -> np.ndarray:
    """P with A_cl^T P + P A_cl = -I for a Hurwitz A_cl,i, else I."""
    Acl = ad.A0 + ad.W @ theta(ad, K, L1)
    if np.linalg.eigvals(Acl).real.max() >= 0:
        return np.eye(10)
    return _floored(sla.solve_continuous_lyapunov(Acl.T, -np.eye(10)))


def positive_definite(P: np.ndarray) -> np.ndarray:
    """P itself when positive definite (so a certified point stays certified), else floored."""
    try:
        np.linalg.cholesky(symm(P))
        return symm(P)
    except np.linalg.LinAlgError:
        return _floored(P)


def _floored(P: np.ndarray) -> np.ndarray:
    w, U = np.linalg.eigh(symm(P))
    w = np.maximum(w, 1e-9 * max(float(w.max()), 1e-300))
    return (U * w) @ U.T


def _analyse_once(areas, K, L1, uniq, rep, cur, delta, fixed: bool, kappa: float, centre: float | None = None) -> dict:
    """One analysis SDP in the coordinates ``cur``: min gamma^2, or with ``centre`` (a gamma^2) any
    point at that gamma^2 (no objective)."""
    t0 = time.perf_counter()
    names = {"g2": ((), False)} if fixed else {"c": ((), False), "beta": ((), False), "g2": ((), False)}
    if centre is not None:
        names.pop("g2")
    names.update({f"P{j}": ((10, 10), True) for j in uniq})
    prog = sdp.Program(names)
    x = prog.x
    c, beta = (cur["c"], cur["beta"]) if fixed else (x["c"] * cur["c"], x["beta"] * cur["beta"])
    g2 = x["g2"] * cur["g2"] if centre is None else centre
    T = {j: frame(cur["P"][j]) for j in uniq}
    for j in uniq:
        ad = areas[j]
        Acl = ad.A0 + ad.W @ theta(ad, K[j], L1[j])
        P = T[j] @ x[f"P{j}"] @ T[j].T
        Lam, N = hinf_lambda(ad, P, P @ Acl, c, beta, g2, blockmat.bmat)
        L0, N0 = hinf_lambda(ad, cur["P"][j], cur["P"][j] @ Acl, cur["c"], cur["beta"], cur["g2"])
        dg = np.abs(np.diag(L0 + delta * N0))
        s = 1.0 / np.sqrt(np.maximum(dg, 1e-12 * max(1.0, float(dg.max()))))
        prog.nsd((Lam + delta * N) * np.outer(s, s))
        Ti = np.linalg.inv(T[j])
        prog.psd(Ti @ floor(P, 10, kappa) @ Ti.T)
        prog.nonneg(1.0 - sdp.trace(P) * (1.0 / TRACE_MAX))
    if not fixed:
        prog.nonneg(x["c"])
        prog.nonneg(x["beta"])
    prog.minimize(x["g2"] if centre is None else None)
    res = prog.solve(SETTINGS, t0)
    out = {"status": res.status, "iterations": res.iterations, "wall_time": res.wall_time, "gamma": None,
           "P": None, "c": None, "beta": None, "g2": None, "margins": None}
    if res.values is None:
        return out
    v = res.values
    Pj = {j: symm(T[j] @ v[f"P{j}"] @ T[j].T) for j in uniq}
    if fixed:
        cv, bv = cur["c"], cur["beta"]
    else:
        cv, bv = max(float(v["c"]) * cur["c"], 0.0), max(float(v["beta"]) * cur["beta"], 0.0)
    g2v = max(float(v["g2"]) * cur["g2"], 1e-300) if centre is None else centre
    g2c = g2v * (1 + 1e-6) if centre is None else centre
    P = [Pj[rep[i]] for i in range(len(areas))]
    mus = area_margins(areas, K, L1, P, cv, bv, g2c)
    out.update(P=P, c=cv, beta=bv, g2=g2v, margins=mus)
    out["P"] = Pj
    out["P_list"] = P
    if max(mus) <= -delta / 2:
        out["gamma"] = float(np.sqrt(g2c))
    return out


def distinct(areas: list[AreaData], K, L1) -> tuple[list[str], list[int]]:
    """(key per area, index of the first area with the same key): areas with the same matrices and
    gains, byte for byte, have the same LMIs."""
    keys, first, rep = [], {}, []
    for i, ad in enumerate(areas):
        h = hashlib.sha256()
        for a in (ad.A, ad.B, ad.C, ad.F, ad.Psi, ad.Cx, ad.Ce, np.array([ad.ahat]), np.asarray(K[i], dtype=float),
                  np.asarray(L1[i], dtype=float)):
            a = np.ascontiguousarray(a, dtype=float)
            h.update(repr(a.shape).encode())
            h.update(a.tobytes())
        k = h.hexdigest()
        keys.append(k)
        rep.append(first.setdefault(k, i))
    return keys, rep
