"""The separated baseline of Section 4, per area, by the same design rule as the integrated design.

Section 4: "all the local observers and controllers are designed separately and the
area-interactions are treated as disturbances ... the two design strategies are solved by
H-infinity optimization using the same performance indices." Derivation, per area i, with
w_i = (x_j)_{j != i} the neighbours' states and E_i = [Delta A_ij]_{j != i} (n_i x sum n_j),
so that Eq. (1) reads x_i' = A_i x_i + E_i w_i + B_i u_i + F_i d_i:

Controller (designed alone: the observer is absent, u_i = -K_i x_i, e_i = 0):
  (S1) x_i' = (A_i - B_i K_i) x_i + F_i d_i + E_i w_i,  z_x,i = C_xi x_i
       (C_xi: area i's diagonal block of C_x; the disturbance is (d_i, w_i)).
  (S2) V_i = x_i^T P_i x_i; ||(d_i, w_i) -> z_x,i||_inf < gamma iff (bounded real lemma)
       He(P_i (A_i - B_i K_i)) + C_xi^T C_xi + gamma^-2 P_i [F_i E_i][F_i E_i]^T P_i < 0,
       the analogue of Eq. (21) with Eq. (16) for V_x and no e.
  (S3) Congruence by Z_i = P_i^{-1}, M_1i = K_i Z_i, Schur complement (as from Eq. (15) to (22)):
       [[He(A_i Z_i - B_i M_1i), F_i, E_i, Z_i C_xi^T],
        [*, -gamma^2 I, 0, 0], [*, *, -gamma^2 I, 0], [*, *, *, -I]] < 0,
       plus, in Case 2, Lemma 1 on A_i - B_i K_i: He(A_i Z_i - B_i M_1i) - 2 b_1i Z_i < 0 and
       -He(...) + 2 a_1i Z_i < 0 (the halves of Eq. (28) for one area).
Observer (designed alone: the controller is absent, so no B K e; the unknown-input observer
of Eq. (3) with H_i from Eq. (9), so Psi_i F_i = 0 and d_i does not enter):
  (S4) e_i' = (Psi_i A_i - L_i1 C_i) e_i + Psi_i E_i w_i,  z_e,i = C_ei e_i   (Eq. (10), one area).
  (S5) V_i = e_i^T Q_i e_i, M_2i = Q_i L_i1; bounded real lemma and Schur complement:
       [[He(Q_i Psi_i A_i - M_2i C_i), Q_i Psi_i E_i, C_ei^T], [*, -gamma^2 I, 0], [*, *, -I]] < 0,
       plus, in Case 2, the observer strip (Eq. (29) for one area).
The same gamma, C_x, C_e (area blocks) and strips as the integrated design ("the same performance
indices"). eps1 and eps2 are recorded in the certificate but enter no LMI: in Theorems 1-2 they
are the Young's-inequality weights of the couplings Psi Delta A x (Eq. (18)) and B K e (the
eps2 Z blocks of Eq. (22)); in (S1)-(S5) those couplings are not bounded but absent (w_i is an
exogenous disturbance weighted by gamma, B K e is left out by the separation itself).

Design point, per problem: the rule of ``pipeline.lmi.rule`` on the one block: minimise
tr R / w s.t. the LMIs above (scaled) << -SOLVE_MARGIN I, [[R, M],[M^T, X]] >= 0 (controller)
or [[R, M^T],[M, X]] >= 0 (observer), z I <= X <= kappa z I; w = the gain bound at the feasibility
point that follows the pilot (the feasp-like min-t problem over ``SEPARATED_LADDER``), rounded to a
power of two (``rule.unit``). The margin is held in that point's diagonal coordinates, rounded to
powers of two (``margin_coordinates``), for every solve of the rule and its re-centred passes; a
point is accepted when the numpy re-check passes (``recheck_area``, (R1)-(R3) included), whatever the
solver's status word (both recorded).

gamma: if any area problem has no certified point at the case gamma, ``smallest_gamma`` finds,
per failing problem, min gamma with the same constraints (gamma^2 a variable: one solve), and
the baseline is designed at gamma_sep = (1 + GAMMA_TOL) x their largest, rounded up to 4 significant
digits (``integrated.gamma_above``), recorded beside the case gamma.
"""
from __future__ import annotations

import time
import warnings
from dataclasses import replace

import numpy as np

from ..lmi import solve as lmi
from ..lmi import rule
from ..lmi import blockmat, sdp
from ..paper.cases import Case
from ..lmi.conic import CLARABEL_SETTINGS, DELTA, OPTIMAL, OPTIMAL_INACCURATE, RADIUS
from ..model.design import Design, from_K_L1
from ..infra.errors import SynthesisError
from .integrated import GAMMA_TOL, case_spec, formulation, gamma_above
from ..lmi.variants import CERTIFIED_LOOPS
from ..model.plant import N_STATES, Plant, block_diagonal
from ..lmi.omega import sym_bmat
from ..model.outputs import choice_label
from ..lmi.recheck import certified, check_entry
from ..lmi.spec import Spec

PARTS = ("controller", "observer")


def separated_lmis(spec: Spec, i: int, part: str, X, M, bmat=np.block) -> dict:
    """The per-area LMIs (S3) or (S5) of the module docstring, as {name: matrix < 0}.

    part="controller": X = Z_i, M = M_1i; part="observer": X = Q_i, M = M_2i. Names:
    ``Hinf_controller`` / ``Hinf_observer``, ``strip_*_right`` / ``_left``, ``Z`` / ``Q`` (-X < 0).

    Parameters
    ----------
    spec : Spec
        The problem's data (gamma, area blocks of C_x and C_e, strips in 1/s).
    i : int
        Zero-based area index.
    part : str
        "controller" or "observer".
    X : matrix expression
        (5 x 5) Z_i or Q_i.
    M : matrix expression
        M_1i (1 x 5) or M_2i (5 x 3).
    bmat : callable, optional
        Block assembler (default ``np.block``).

    Returns
    -------
    dict of str to matrix
        {name: L}, L < 0 required; Hinf_controller is (5 + q_i + 5 (N - 1) + r_i) square,
        Hinf_observer (5 + 5 (N - 1) + r_i), the strips and -X 5 x 5.

    Raises
    ------
    ValueError
        For another ``part``.
    """
    sl = slice(N_STATES * i, N_STATES * (i + 1))
    others = [j for j in range(spec.N) if j != i]
    E = np.hstack([spec.dA[sl, N_STATES * j:N_STATES * (j + 1)] for j in others])
    g2 = spec.gamma ** 2
    out = {}
    if part == "controller":
        A, B, F, Cx = spec.Ai[i], spec.Bi[i], spec.Fi[i], spec.Cx[sl, sl]
        XA = A @ X - B @ M
        H = XA + XA.T
        up = {(0, 0): H, (0, 1): F, (0, 2): E, (0, 3): X @ Cx.T, (1, 1): -g2 * np.eye(F.shape[1]),
              (2, 2): -g2 * np.eye(E.shape[1]), (3, 3): -np.eye(Cx.shape[0])}
        out["Hinf_controller"] = sym_bmat(up, [N_STATES, F.shape[1], E.shape[1], Cx.shape[0]], bmat)
        strips, key, pos = spec.control_strips, "strip_control", "Z"
    elif part == "observer":
        A, C, P, Ce = spec.Ai[i], spec.Ci[i], spec.Psii[i], spec.Ce[sl, sl]
        XA = X @ P @ A - M @ C
        H = XA + XA.T
        up = {(0, 0): H, (0, 1): X @ P @ E, (0, 2): Ce.T, (1, 1): -g2 * np.eye(E.shape[1]),
              (2, 2): -np.eye(Ce.shape[0])}
        out["Hinf_observer"] = sym_bmat(up, [N_STATES, E.shape[1], Ce.shape[0]], bmat)
        strips, key, pos = spec.observer_strips, "strip_observer", "Q"
    else:
        raise ValueError(part)
    if strips is not None:
        a, b = strips[i]
        out[f"{key}_right"] = H - 2 * b * X
        out[f"{key}_left"] = -H + 2 * a * X
    out[pos] = -X
    return out


def _congruence(spec: Spec, i: int, part: str, name: str, T: np.ndarray) -> np.ndarray:
    """S (a matrix) for the scaled LMIs S L S^T: T^{-1} on the state rows, 1/gamma on
    disturbances, 1 on outputs. T is the change of coordinates X = T Xh T^T."""
    Ti = np.linalg.inv(T)
    if not name.startswith("Hinf"):
        return Ti
    q = spec.Fi[i].shape[1]
    w = N_STATES * (spec.N - 1)
    rest = (np.concatenate([np.full(q, 1 / spec.gamma), np.full(w, 1 / spec.gamma), np.ones(N_STATES)])
            if part == "controller" else np.concatenate([np.full(w, 1 / spec.gamma), np.ones(N_STATES)]))
    return block_diagonal([Ti, np.diag(rest)])


#: Uniform starting scales for the separated area problems (Z_i or Q_i ~ s I).
SEPARATED_LADDER = (1e-2, 1e0, 1e-4, 1e2, 1e4)


#: How an area problem reaches Clarabel: "clarabel" builds the conic data directly
#: (``sdp.Program``), "cvxpy" through cvxpy (the cross-check in the tests). Why: cvxpy's
#: canonicalisation of these problems cost 58 ms per solve, against 21 to 70 ms for Clarabel's
#: own solve (profile of a cold ``make reproduce``: 304 area solves, 17.6 s of 21.0 s in
#: ``get_problem_data``; issue 9).
BACKEND = "clarabel"


def margin_coordinates(X: np.ndarray) -> np.ndarray:
    """The diagonal coordinates of an area problem's margin from a point X: sqrt(diag X), each
    rounded to a power of two (as ``scaling.Scaling.rounded``, and for the same reason).

    Parameters
    ----------
    X : numpy.ndarray
        (n x n) positive definite point.

    Returns
    -------
    numpy.ndarray
        (n,) powers of two.
    """
    return 2.0 ** np.round(np.log2(np.sqrt(np.diag(X))))


def _area_problem(spec, i, part, objective, d, X, Mh, t, g2, R, floor, margin, kappa, w, cap, bmat, trace, eye,
                  dm=None):
    """The constraints and cost of one area problem, in the arithmetic of either backend.

    Returns (constraints, cost, rho): constraints are ("nsd", Y, margin) for sym Y <= -margin I,
    ("psd", G) for sym G >= 0, ("nonneg", e) for e >= 0; cost None for a feasibility problem.
    ``dm``: the margin's coordinates (default ``d``, the solver's): S_m L S_m^T <= -margin I is
    imposed in the solver's congruence S as S L S^T + margin G G^T <= 0, G = S S_m^-1."""
    D = d if d.ndim == 2 else np.diag(d)
    Dm = None if dm is None else (dm if np.ndim(dm) == 2 else np.diag(dm))
    Xs = D @ X @ D.T
    Ms = Mh @ D.T if part == "controller" else D @ Mh
    cons = []
    for name, expr in separated_lmis(spec, i, part, Xs, Ms, bmat=bmat).items():
        S = _congruence(spec, i, part, name, D)
        Y = S @ expr @ S.T
        k = Y.shape[0]
        if g2 is not None and name.startswith("Hinf"):
            E = np.zeros((k, k))
            nd = k - 2 * N_STATES
            E[N_STATES:N_STATES + nd, N_STATES:N_STATES + nd] = np.eye(nd)
            Y = Y + E - g2 * (E / spec.gamma ** 2)
        if t is not None:
            cons.append(("nsd", Y - t * eye(k), 0.0))
        elif Dm is None:
            cons.append(("nsd", Y, margin))
        else:
            G = S @ np.linalg.inv(_congruence(spec, i, part, name, Dm))
            cons.append(("nsd", Y + margin * (G @ G.T), 0.0))
    rho = None
    if objective == "feasibility":
        cost = None
    elif t is not None:
        cost = t
    else:
        # the floor of (R3) in units of its value where the bound binds at the scaling's largest
        # entry (as rule._scalar_scale, for the same reason: kappa z D^-2 otherwise spreads the data)
        floor = floor * (np.linalg.norm(D, 2) ** 2 / kappa)
        bl = rule.bound_lmis(X, Mh, R, floor, d, kappa, part, w, bmat=bmat)
        if objective == "min_gain":
            cons += [("psd", G) for G in bl]
            rho = trace(R)
            cost = rho
            if cap is not None:
                cons.append(("nonneg", (cap / w) - rho))
        else:
            cons += [("psd", G) for G in bl[1:]]      # (R3) only
            if cap is not None:                      # min gamma under a cap on the gain bound (the fronts)
                cons.append(("psd", bl[0]))
                rho = trace(R)
                cons.append(("nonneg", (cap / w) - rho))
            cons.append(("nonneg", g2))
            cost = g2
    return cons, cost, rho


def _solve_once(spec, i, part, objective, d, margin=rule.SOLVE_MARGIN, radius=RADIUS, kappa=rule.KAPPA,
                w=1.0, cap=None, settings=None, backend=None, dm=None):
    """One solve of area i's ``part``: objective "min_t" (pilot), "min_gain" (the rule), "min_gamma",
    "feasibility". ``backend``: ``BACKEND`` by default. ``d``: the solver's coordinates; ``dm``: the
    margin's (default ``d``). Returns (record, X, M): the point whenever the solver returned one
    (``optimal`` or ``optimal_inaccurate``; the caller's ``recheck_area`` accepts it), else (record, None, None)."""
    t0 = time.perf_counter()
    n = N_STATES
    mshape = (spec.Bi[i].shape[1], n) if part == "controller" else (n, spec.Ci[i].shape[0])
    k = mshape[0] if part == "controller" else mshape[1]
    names = {"X": ((n, n), True), "M": (mshape, False)}
    if objective == "min_t":
        names["t"] = ((), False)
    if objective == "min_gamma":
        names["g2"] = ((), False)
    if objective in ("min_gain", "min_gamma"):
        names["floor"] = ((), False)
    if objective == "min_gain" or (objective == "min_gamma" and cap is not None):
        names["R"] = ((k, k), True)
    opts = dict(CLARABEL_SETTINGS, **(settings or {}))
    if (backend or BACKEND) == "clarabel":
        prog = sdp.Program(names)
        v = prog.x
        cons, cost, rho = _area_problem(spec, i, part, objective, d, v["X"], v["M"], v.get("t"), v.get("g2"),
                                        v.get("R"), v.get("floor"), margin, kappa, w, cap,
                                        bmat=blockmat.bmat, trace=sdp.trace, eye=np.eye, dm=dm)
        for c in cons:
            if c[0] == "nsd":
                prog.nsd(c[1], c[2])
            elif c[0] == "psd":
                prog.psd(c[1])
            else:
                prog.nonneg(c[1])
        if objective == "min_t":
            prog.norm_le(["X", "M"], radius)
        prog.minimize(cost)
        res = prog.solve(opts, t0)
        status, vals = res.status, res.values
        iters, stime, wall = res.iterations, res.solve_time, res.wall_time
        clarabel_time = res.solver_time
        get = (lambda name: vals[name]) if vals is not None else None
    else:
        import cvxpy as cp   # the cross-check backend only (tests): importing cvxpy costs ~1.4 s a process
        vv = {nm: (cp.Variable() if len(shp) == 0 else cp.Variable(shp, symmetric=sym)) for nm, (shp, sym) in names.items()}
        cons, cost, rho = _area_problem(spec, i, part, objective, d, vv["X"], vv["M"], vv.get("t"), vv.get("g2"),
                                        vv.get("R"), vv.get("floor"), margin, kappa, w, cap,
                                        bmat=cp.bmat, trace=cp.trace, eye=np.eye, dm=dm)
        cc = []
        for c in cons:
            if c[0] == "nsd":
                cc.append((c[1] + c[1].T) / 2 << -c[2] * np.eye(c[1].shape[0]))
            elif c[0] == "psd":
                cc.append((c[1] + c[1].T) / 2 >> 0)
            else:
                cc.append(c[1] >= 0)
        if objective == "min_t":
            cc.append(cp.norm(cp.hstack([cp.vec(vv["X"], order="F"), cp.vec(vv["M"], order="F")]), 2) <= radius)
        prob = cp.Problem(cp.Minimize(cost if cost is not None else cp.Constant(0.0)), cc)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)
                prob.solve(solver=cp.CLARABEL, **opts)
            status = prob.status
        except cp.error.SolverError:
            status = "solver_error"
        st = prob.solver_stats
        iters = None if st is None or st.num_iters is None else int(st.num_iters)
        stime = None if st is None or st.solve_time is None else float(st.solve_time)
        wall = time.perf_counter() - t0
        clarabel_time = float("nan")        # inside cvxpy's solve, not separable here
        get = (lambda name: (float(vv[name].value) if vv[name].ndim == 0 else vv[name].value)) \
            if status in (OPTIMAL, OPTIMAL_INACCURATE) and vv["X"].value is not None else None
    ok = get is not None
    rec = {"purpose": f"{part} area {i + 1}: {objective}", "objective": objective, "status": status,
           "iterations": iters, "solve_time": stime, "wall_time": wall, "clarabel_time": clarabel_time,
           "t": float(get("t")) if objective == "min_t" and ok else None,
           "gamma": float(np.sqrt(max(get("g2"), 0.0))) if objective == "min_gamma" and ok else None,
           "rho": float(np.trace(get("R"))) * w if objective == "min_gain" and ok else None}
    if not ok:
        return rec, None, None
    D = d if d.ndim == 2 else np.diag(d)
    Xv = D @ get("X") @ D.T
    Mv = get("M") @ D.T if part == "controller" else D @ get("M")
    return rec, (Xv + Xv.T) / 2, Mv


def _pilot(spec, i, part):
    """The feasp-like min-t problem over SEPARATED_LADDER: (attempts, best (X, M, d, t) or None).

    t is the margin numpy recomputes at the returned point (the largest eigenvalue of the scaled
    LMIs, recorded beside the solver's t and status), not the solver's word. Stops at the first
    scale whose t is below -SOLVE_MARGIN (a point with the rule's margin)."""
    attempts, best = [], None
    for s_ in SEPARATED_LADDER:
        d = np.full(N_STATES, s_ ** 0.5)
        rec, Xv, Mv = _solve_once(spec, i, part, "min_t", d)
        attempts.append(rec)
        if Xv is not None:
            t_rec = max(c["lmax_scaled"] for c in recheck_area(spec, i, part, Xv, Mv, d)[2].values())
            rec["t_recomputed"] = t_rec
            if best is None or t_rec < best[3]:
                best = (Xv, Mv, d, t_rec)
        if best is not None and best[3] < -rule.SOLVE_MARGIN:
            break
    return attempts, best


def recheck_area(spec, i, part, X, M, d, margin=DELTA):
    """Area i's separated LMIs (S1)-(S5) at (X, M) recomputed with numpy, in the congruence ``d``:
    (certified, reason, {name: check_entry record}).

    Parameters
    ----------
    spec : Spec
        The problem's data.
    i : int
        Zero-based area index.
    part : str
        "controller" or "observer".
    X, M : numpy.ndarray
        The point: Z_i or Q_i (5 x 5), M_1i (1 x 5) or M_2i (5 x 3).
    d : numpy.ndarray
        Coordinates: a vector (diag) or a matrix T, X = T Xh T^T.
    margin : float, optional
        The certificate's margin (default ``conic.DELTA``).

    Returns
    -------
    certified : bool
    reason : str
    checks : dict
        {name: ``recheck.check_entry`` record}.
    """
    checks = {}
    for name, Lm in separated_lmis(spec, i, part, X, M).items():
        Lm = (Lm + Lm.T) / 2
        S = _congruence(spec, i, part, name, d if d.ndim == 2 else np.diag(d))
        Ls = S @ Lm @ S.T
        Ls = (Ls + Ls.T) / 2
        checks[name] = check_entry(Lm, Ls)
    ok, why = certified(checks, margin)
    return ok, why, checks


#: Settings of the rule's solve and its retries when it ends other than optimal (measured: Case 1's
#: controllers of areas 2, 3 end optimal_inaccurate with Clarabel's equilibration on).
RULE_RETRIES = ({}, {"equilibrate_enable": False})
KAPPA_FALLBACKS = (1e4, 1e3)


def separated_area(spec: Spec, i: int, part: str, kappa: float = rule.KAPPA, cap: float | None = None) -> dict:
    """One area problem: pilot, feasibility point, then the rule with the margin in that point's
    coordinates (``margin_coordinates``), re-checked with numpy, in re-centred passes (``rule.polish``).

    ``cap``: an upper bound on the gain bound rho (matched effort). Returns {"certified", "reason",
    "gain", "X", "M", "checks", "bound", "t_star", "attempts", "cond", "min_eig", "scale", "margin_scale"}.

    Parameters
    ----------
    spec : Spec
        The problem's data.
    i : int
        Zero-based area index.
    part : str
        "controller" or "observer".
    kappa : float, optional
        Conditioning bound of (R3) (default ``rule.KAPPA``).
    cap : float, optional
        Upper bound of the gain bound rho (absolute).

    Returns
    -------
    dict
        The keys above (and "weight", "pilot"); "gain" is K_i (1 x 5) or L_i1 (5 x 3). Without
        a point only "certified" (False), "reason", "attempts", "t_star", "gain" (None), "pilot".
    """
    attempts, best = _pilot(spec, i, part)
    pilot = (list(attempts), best)
    t_star = best[3] if best is not None else None
    fail = {"certified": False, "attempts": attempts, "t_star": t_star, "gain": None, "pilot": pilot}
    if best is None or best[3] >= -rule.SOLVE_MARGIN:
        return dict(fail, reason=f"{part} area {i + 1}: no point with the margin (feasp-like t* = {lmi.format_or_na(t_star)})")
    Xp, Mp = best[0], best[1]
    # the min-t point lies on the radius; a feasibility point (well centred, no radius) gives the
    # coordinates of the margin and the bound's unit, as lmi.synthesize does for the integrated design
    df = np.sqrt(np.diag(Xp))
    rec, Xf, Mf = _solve_once(spec, i, part, "feasibility", df)
    attempts.append(rec)
    if Xf is not None:
        rec["accepted"] = recheck_area(spec, i, part, Xf, Mf, df)[0]
        if rec["accepted"]:
            Xp, Mp = Xf, Mf
    dm = margin_coordinates(Xp)
    d = np.linalg.cholesky(Xp)      # the solver's coordinates: Xh = I at the feasibility point
    w = rule.unit(rule.bound_check(Xp, Mp, 1.0, 1.0, part)["gain_bound"])

    def acceptable(X, M, rho, k2):
        """The point re-checks in the margin's coordinates, its gain bound is what rho says
        (``rule.RHO_RTOL``) and (R3) holds (to 1 %, or strictly inside a tighter fallback bound)."""
        ok_, why_, _ = recheck_area(spec, i, part, X, M, dm)
        b_ = rule.bound_check(X, M, rho, k2, part)
        c = b_["cond"]
        if ok_ and not (c <= 1.01 * kappa if k2 == kappa else c < k2 / 1.01):
            ok_, why_ = False, f"cond = {c:.3g} > kappa = {k2:g}"
        if ok_ and b_["gain_bound"] > rho * (1 + rule.RHO_RTOL) + 1e-12:
            ok_, why_ = False, f"recomputed gain bound {b_['gain_bound']:.6g} > rho {rho:.6g}"
        return ok_, why_

    plan = [(d, kappa, st) for st in RULE_RETRIES]
    # Clarabel fails on some of these problems at kappa = 1e5 and solves them at a tighter bound or
    # another scaling (measured: Case 1 controllers near gamma_sep); an optimum of the tighter
    # problem at which the tighter bound is inactive is an optimum of the original convex problem
    # too, so it is accepted only then (cond < kappa' / 1.01). Every attempt is recorded.
    plan += [(d, kappa, {"equilibrate_enable": False, "static_regularization_constant": 1e-7})]
    plan += [(dd, k2, st) for dd in [np.diag(np.sqrt(np.diag(Xp))), np.linalg.cholesky(best[0])]
             for k2 in (kappa,) for st in RULE_RETRIES]
    plan += [(dd, k2, {}) for dd in [d, np.diag(np.sqrt(np.diag(Xp)))] for k2 in KAPPA_FALLBACKS]
    Xv = None
    for dd, k2, st in plan:
        rec, Xv, Mv = _solve_once(spec, i, part, "min_gain", dd, kappa=k2, w=w, cap=cap, settings=st, dm=dm)
        if k2 != kappa:
            rec["purpose"] += f" (fallback: kappa {k2:g})"
        attempts.append(rec)
        if Xv is not None:
            rec["accepted"], rec["reason"] = acceptable(Xv, Mv, rec["rho"], k2)
            if rec["accepted"]:
                d = dd
                break
        Xv = None
    if Xv is None:
        return dict(fail, reason=f"{part} area {i + 1}: rule {rule.NAME}: no accepted point (last status "
                                 f"{rec['status']}: {rec.get('reason', 'no point')})")

    def resolve(pt):
        # Xh = I at the current point, else unit diagonal (measured: the first alone stalls with
        # optimal_inaccurate from 2 of 3 starts, the pair reaches the same minimum to 0.13 %)
        for dd in (np.linalg.cholesky(pt[1]), np.diag(np.sqrt(np.diag(pt[1])))):
            r2, X2, M2 = _solve_once(spec, i, part, "min_gain", dd, kappa=k2, w=w, cap=cap, settings=st, dm=dm)
            r2["purpose"] += " (polish)"
            attempts.append(r2)
            if X2 is not None:
                r2["accepted"], r2["reason"] = acceptable(X2, M2, r2["rho"], k2)
                if r2["accepted"]:
                    return (r2, X2, M2, dd), r2["rho"]
        return None

    (rec, Xv, Mv, d), _, _ = rule.polish((rec, Xv, Mv, d), rec["rho"], resolve)
    ok, why, checks = recheck_area(spec, i, part, Xv, Mv, dm)
    b = rule.bound_check(Xv, Mv, rec["rho"], kappa, part)
    if ok and b["cond"] > 1.01 * kappa:
        ok, why = False, f"cond = {b['cond']:.3g} > kappa"
    gain = np.linalg.solve(Xv, Mv.T).T if part == "controller" else np.linalg.solve(Xv, Mv)
    return {"certified": ok, "reason": "" if ok else f"{part} area {i + 1}: {why}", "attempts": attempts,
            "t_star": t_star, "gain": gain, "X": Xv, "M": Mv, "checks": checks, "bound": b, "weight": w,
            "cond": b["cond"], "min_eig": float(np.linalg.eigvalsh(Xv).min()), "scale": d,
            "margin_scale": [float(x) for x in dm]}


def smallest_gamma(spec: Spec, i: int, part: str, kappa: float = rule.KAPPA, pilot=None) -> dict:
    """min gamma of one area problem with the rule's margin and (R3) (gamma^2 a variable: one
    solve, at the pilot's scaling, or the ladder's when the pilot has no point). ``pilot``:
    (attempts, best) of ``_pilot`` at the same spec, reused. A solve's gamma is accepted when its
    point re-checks at that gamma (every LMI at the margin, cond <= kappa to 1 %), whatever the
    status (both recorded): gamma_min is then a gamma with a certified point, an upper bound of
    the optimum equal to it to the solve's gap.

    Parameters
    ----------
    spec : Spec
        The problem's data.
    i : int
        Zero-based area index.
    part : str
        "controller" or "observer".
    kappa : float, optional
        Conditioning bound of (R3).
    pilot : tuple, optional
        (attempts, best) of ``_pilot``.

    Returns
    -------
    dict
        {"gamma_min": float or None, "attempts": list}.
    """
    attempts, best = pilot if pilot is not None else _pilot(spec, i, part)
    attempts = list(attempts)
    scales = ([np.sqrt(np.diag(best[0]))] if best is not None and np.linalg.eigvalsh(best[0]).min() > 0 else [])
    scales += [np.full(N_STATES, s ** 0.5) for s in SEPARATED_LADDER]
    for d in scales:
        rec, Xv, Mv = _solve_once(spec, i, part, "min_gamma", d, kappa=kappa)
        attempts.append(rec)
        if Xv is not None and rec["gamma"] is not None and rec["gamma"] > 0:
            at = replace(spec, gamma=rec["gamma"])
            ok, why, _ = recheck_area(at, i, part, Xv, Mv, d)
            if ok and np.linalg.cond(Xv) > 1.01 * kappa:
                ok, why = False, f"cond = {np.linalg.cond(Xv):.3g} > kappa"
            rec["accepted"], rec["reason"] = ok, why
            if ok:
                return {"gamma_min": rec["gamma"], "attempts": attempts}
    return {"gamma_min": None, "attempts": attempts}


def min_gamma_area(spec: Spec, i: int, part: str, cap: float | None = None, w: float = 1.0,
                   kappa: float = rule.KAPPA) -> dict:
    """One area problem at its smallest gamma with the rule's margin and (R3), and, for a controller, its
    gain bound capped (``cap``, absolute; ``w`` the bound's unit for conditioning): the separated
    method's point of a trade-off front (``studies.fronts``). Solved at the pilot's scaling, else the
    ladder's. Returns {"gamma", "gain", "X", "M", "certified", "reason", "attempts"}.

    Parameters
    ----------
    spec : Spec
        The problem's data.
    i : int
        Zero-based area index.
    part : str
        "controller" or "observer".
    cap : float, optional
        Cap of the controller's gain bound (absolute).
    w : float, optional
        The bound's unit.
    kappa : float, optional
        Conditioning bound of (R3).

    Returns
    -------
    dict
        The keys above; "gamma" is None (and "X", "M" absent) without any point.
    """
    attempts, best = _pilot(spec, i, part)
    scales = ([np.sqrt(np.diag(best[0]))] if best is not None and np.linalg.eigvalsh(best[0]).min() > 0 else [])
    scales += [np.full(N_STATES, s ** 0.5) for s in SEPARATED_LADDER]
    for d in scales:
        rec, Xv, Mv = _solve_once(spec, i, part, "min_gamma", d, kappa=kappa, w=w,
                                  cap=cap if part == "controller" else None)
        attempts.append(rec)
        if Xv is None:
            continue
        g = rec["gamma"] * (1 + 1e-6)
        sp = replace(spec, gamma=g)
        ok, why, checks = recheck_area(sp, i, part, Xv, Mv, d)
        gain = np.linalg.solve(Xv, Mv.T).T if part == "controller" else np.linalg.solve(Xv, Mv)
        return {"gamma": g, "gain": gain, "X": Xv, "M": Mv, "certified": ok, "reason": why, "attempts": attempts}
    return {"gamma": None, "gain": None, "certified": False, "reason": f"{part} area {i + 1}: no min-gamma point",
            "attempts": attempts}


def problems(plant: Plant, case: Case, gamma: float, which=None, caps: dict | None = None) -> dict:
    """{(area index, part): separated_area result} at ``gamma`` (all 2N problems, or ``which``).

    Parameters
    ----------
    plant : Plant
        The case's plant.
    case : Case
        The case.
    gamma : float
        The H-infinity bound of every area problem.
    which : list of tuple, optional
        (zero-based area, part) keys to solve; None: all.
    caps : dict, optional
        {(i, part): rho cap}.

    Returns
    -------
    dict
        {(i, part): ``separated_area`` result}.
    """
    spec = case_spec(plant, case, gamma=gamma)
    keys = which if which is not None else [(i, p) for i in range(plant.n_areas) for p in PARTS]
    return {k: separated_area(spec, k[0], k[1], cap=(caps or {}).get(k)) for k in keys}


def _record(r: dict) -> dict:
    return {"certified": r["certified"], "reason": r["reason"], "t_star": r["t_star"],
            "lmi_lambda_max": {k: {kk: float(vv) for kk, vv in v.items()} for k, v in (r.get("checks") or {}).items()},
            "min_eig": r.get("min_eig"), "cond": r.get("cond"), "bound": r.get("bound"), "weight": r.get("weight"),
            "margin_coordinates": r.get("margin_scale"), "attempts": r["attempts"]}


def separated(plant: Plant, case: Case, gamma: float | None = None, caps: dict | None = None,
              name: str = "separated") -> tuple[Design, dict]:
    """The separated baseline (module docstring) at ``gamma``, or at the case gamma when every area
    problem is certified there, else at gamma_sep. ``caps``: {(i, part): rho cap} (matched effort).

    Parameters
    ----------
    plant : Plant
        The case's plant.
    case : Case
        The case (gamma, strips in 1/s, C_x and C_e choices).
    gamma : float, optional
        Design at this gamma; None: the case's, or gamma_sep.
    caps : dict, optional
        {(zero-based area, part): rho cap}.
    name : str, optional
        The design's name (default "separated").

    Returns
    -------
    design : Design
        K_i, L_i1 and the observer matrices that follow.
    certificate : dict
        Per-area records, the rule's bounds and the gamma search.

    Raises
    ------
    SynthesisError
        If an area problem has no certifiable gamma or is not certified.
    """
    f = formulation(case)
    search = None
    if gamma is not None:
        g_design, res = gamma, problems(plant, case, gamma, caps=caps)
    else:
        res = problems(plant, case, case.gamma, caps=caps)
        failing = [k for k, r in res.items() if not r["certified"]]
        g_design = case.gamma
        if failing:
            spec = case_spec(plant, case)
            per = {k: smallest_gamma(spec, k[0], k[1], pilot=res[k].get("pilot")) for k in failing}
            gmins = [v["gamma_min"] for v in per.values()]
            search = {"failing_at_case_gamma": [f"{p} area {i + 1}" for i, p in failing],
                      "reason_at_case_gamma": "; ".join(res[k]["reason"] for k in failing),
                      "gamma_min": {f"{p} area {i + 1}": v["gamma_min"] for (i, p), v in per.items()},
                      "tol": GAMMA_TOL, "case_gamma": case.gamma}
            if any(g is None for g in gmins):
                raise SynthesisError(f"{case.path}: synthesis: {name}: no certifiable gamma for "
                                     + ", ".join(k for k, v in search["gamma_min"].items() if v is None))
            g_design = max(case.gamma, gamma_above(max(gmins)))
            search["gamma_sep"] = g_design
            res.update(problems(plant, case, g_design, failing, caps=caps))
    K, L1, areas = [], [], []
    for i in range(plant.n_areas):
        rec = {}
        for part in PARTS:
            r = res[(i, part)]
            rec[part] = _record(r)
            if not r["certified"]:
                raise SynthesisError(f"{case.path}: synthesis: {name} design not certified at gamma = "
                                     f"{g_design:g}: {r['reason']}")
            (K if part == "controller" else L1).append(r["gain"])
        areas.append(rec)
    spec = case_spec(plant, case, gamma=g_design)
    import clarabel
    cert = {"design": name, "case": case.name, "theorem": case.theorem,
            "certified_loop": CERTIFIED_LOOPS["separated"][0], "certified_loop_doc": CERTIFIED_LOOPS["separated"][1],
            "formulation": {"variant": "separated", "doc": "pipeline.synthesis.separated docstring, (S1)-(S5)",
                            "Cx": choice_label(f["Cx"]), "Ce": choice_label(f["Ce"]), "objective": rule.NAME,
                            "objective_doc": rule.DOC},
            "parameters": {"gamma": spec.gamma, "case_gamma": case.gamma, "eps1": spec.eps1, "eps2": spec.eps2,
                           "eps_role": "recorded, enter no LMI: the couplings they weight are absent by separation",
                           "control_strips": spec.control_strips, "observer_strips": spec.observer_strips},
            "rule": {"name": rule.NAME, "kappa": rule.KAPPA, "solve_margin": rule.SOLVE_MARGIN,
                     "rho_K": [res[(i, "controller")]["bound"]["gain_bound"] for i in range(plant.n_areas)],
                     "rho_L": [res[(i, "observer")]["bound"]["gain_bound"] for i in range(plant.n_areas)],
                     "caps": None if caps is None else {f"{p} area {i + 1}": v for (i, p), v in caps.items()},
                     "radius": None},
            "solver": "CLARABEL", "solver_version": clarabel.__version__, "solver_settings": CLARABEL_SETTINGS,
            "margin": DELTA, "certified": True, "areas": areas, "gamma_search": search}
    return from_K_L1(name, K, L1, plant), cert


def matched(plant: Plant, case: Case, reference: dict, gamma: float, own: dict | None = None,
            name: str = "separated_matched"):
    """The baseline re-designed under a reference design's controller gain bounds rho_K,i
    (``reference``: its certificate's rule.rho_K) at ``gamma``: (design or None, record).

    ``own``: the baseline's certificate at the same gamma. Its rho_K,i is, by the rule, the
    smallest gain bound any certified controller of area i has (the rule minimises exactly that
    quantity, area by area), so a cap below it is infeasible by that optimum: no solve is run
    and the record says so with both numbers (to the solver's tolerance, 1e-6 relative).

    Parameters
    ----------
    plant : Plant
        The case's plant.
    case : Case
        The case.
    reference : dict
        The reference design's certificate (its ``["rule"]["rho_K"]``).
    gamma : float
        The design gamma.
    own : dict, optional
        The baseline's certificate.
    name : str, optional
        The design's name (default "separated_matched").

    Returns
    -------
    design : Design or None
        None when no separated controller meets the caps.
    record : dict
        The certificate, or {"design", "certified": False, "reason", "caps", ...}.
    """
    caps = {(i, "controller"): float(r) for i, r in enumerate(reference["rule"]["rho_K"])}
    if own is not None and own["parameters"]["gamma"] == gamma:
        below = [(i, c, own["rule"]["rho_K"][i]) for (i, _), c in caps.items()
                 if c < own["rule"]["rho_K"][i] * (1 - 1e-6)]
        if below:
            return None, {"design": name, "certified": False, "gamma": gamma,
                          "caps": {f"controller area {i + 1}": c for (i, _), c in caps.items()},
                          "reason": "no separated controller meets the integrated design's gain bound: "
                          + "; ".join(f"area {i + 1}: cap rho_K = {c:.3g} < the baseline's minimum {m:.3g}"
                                      for i, c, m in below)}
    try:
        d, cert = separated(plant, case, gamma=gamma, caps=caps, name=name)
    except SynthesisError as err:
        return None, {"design": name, "certified": False, "reason": str(err), "caps": {str(k): v for k, v in caps.items()}}
    return d, cert
