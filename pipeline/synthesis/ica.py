"""Inner convex approximation: synthesis with the certificate of ``pipeline.dissipative``.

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

import hashlib
import time
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from ..lmi import sdp
from .dissipative import (N_AREA, AreaData, Certificate, certified, global_controller_reduced, hinf_lambda,
                          hinf_pencil, margin, recheck_certificate, strip_half, theta)

#: Clarabel settings of every ICA subproblem (tolerances as the project's other solves).
SETTINGS = dict(tol_gap_abs=1e-9, tol_gap_rel=1e-9, tol_feas=1e-9, tol_ktratio=1e-7, max_iter=200,
                chordal_decomposition_enable=True, presolve_enable=True, equilibrate_enable=True)
#: Margin of every LMI in the certificate's own coordinates (1/s: V' <= -DELTA V at d = 0).
DELTA = 1e-4
#: Conditioning floor of every Lyapunov matrix: X >= tr(X) / (kappa n) I (``Problem.kappa``), tried in this
#: order (``sound.start``: the first that certifies the start). Why bound it at all, and low: the
#: solver's error in a Lyapunov matrix grows with its condition number, and the iteration carries it
#: on. Measured (Case 1, the same run under OPENBLAS_CORETYPE=Sandybridge, 15 rule steps): cond <= 1e10
#: gave gains 23 % (K) and 37 % (L1) apart, 1e5 gave 0.27 % and 2.3 %, 1e4 2.4e-5 and 2.8e-4. Case 2's
#: start (LQR gains ~1200, needed to put A - BK + Delta A in the strip) has no certificate with cond <= 1e4.
KAPPA_LADDER = (1e4, 1e5, 1e6, 1e8, 1e10)
KAPPA = KAPPA_LADDER[0]
#: Proximal weight (scaled coordinates) and its factor on a rejected step. 1e-2, not 1e-3: measured
#: with cond <= 1e4, the gains' spread across floating-point paths 1.1e-3 -> 2.4e-5 (K).
MU = 1e-2
MU_RETRY = 10.0
#: Where the iterates are recorded when not None (a list): the tests and the spread study read it.
TRACE: list | None = None
#: Bound on tr(P_i) of the analysis (P -> infinity proves nothing more and is unbounded otherwise).
TRACE_MAX = 1e12


@dataclass
class Point:
    """An iterate: gains, certificate matrices and multipliers (numpy), per area; global strip matrices."""

    K: list
    L1: list
    P: list
    c: float
    beta: float
    O: list | None = None
    U: list | None = None
    R: np.ndarray | None = None
    S: np.ndarray | None = None


@dataclass
class Problem:
    """What is designed: the areas (``dissipative.AreaData``) and the targets."""

    areas: list
    gamma: float | None                   # None: gamma^2 is a decision variable (objective min_gamma)
    observer: tuple | None = None         # (a or None, b) of the observers' strip (b = -alpha: a decay bound)
    control: tuple | None = None          # (a, b) of the control strip (global, on w-perp)
    plant: object = None                  # for the control strip
    V: np.ndarray | None = None
    delta: float = DELTA
    observer_weight: float = 1e-3
    caps: tuple | None = None             # per area: upper bound of rho_K,i (None: none)
    kappa: float = KAPPA                  # conditioning floor of every Lyapunov matrix (``_floor``)


# --------------------------------------------------------------------------- start


def start_gains(areas: list[AreaData], qx, qo) -> tuple[list, list]:
    """Per-area LQR: K_i = B_i^T X_i (CARE of (A_i, B_i, diag(qx), I)) and its dual for the observer,
    L_i1 = Y_i C_i^T (CARE of ((Psi_i A_i)^T, C_i^T, diag(qo), I)). Deterministic functions of the
    plant and the case file's weights."""
    K, L1 = [], []
    for ad in areas:
        X = sla.solve_continuous_are(ad.A, ad.B, np.diag(np.asarray(qx, dtype=float)), np.eye(ad.B.shape[1]))
        K.append(ad.B.T @ X)
        Ao = ad.Psi @ ad.A
        Y = sla.solve_continuous_are(Ao.T, ad.C.T, np.diag(np.asarray(qo, dtype=float)), np.eye(ad.C.shape[0]))
        L1.append(Y @ ad.C.T)
    return K, L1


def _lyap(M: np.ndarray, right: bool, bound: float) -> np.ndarray:
    """A Lyapunov matrix for one half of a strip at the matrix M, positive definite: X solving
    (M - sI)^T X + X (M - sI) = -I with s between M's rightmost eigenvalue and the bound b (right half;
    then He(X M) - 2 b X = -I - 2 (b - s) X <= -(b - hi) X: a margin of half the distance to the bound,
    whatever M's non-normality), or the mirror problem for the left half. When M's spectrum is not
    inside the bound, s lies just beyond it: a linearisation point for phase 1, not a certificate."""
    ev = np.linalg.eigvals(M).real
    n = len(M)
    if right:
        hi = float(ev.max())
        s = 0.5 * (hi + bound) if hi < bound else (0.5 * hi if hi < 0 else hi + 1.0)
        return _symm(sla.solve_continuous_lyapunov((M - s * np.eye(n)).T, -np.eye(n)))
    lo = float(ev.min())
    s = 0.5 * (lo + bound) if lo > bound else lo - 0.5 * abs(lo) - 1.0
    return _symm(sla.solve_continuous_lyapunov(-(M - s * np.eye(n)).T, -np.eye(n)))


# --------------------------------------------------------------------------- the LMIs


def _young(L, n_lead: int, dX, dTh, eta: float, bmat):
    """[[L, dX~, dTh~^T], [., -eta I, 0], [., 0, -I/eta]] with dX, dTh^T placed in L's first ``n_lead`` rows."""
    n = L.shape[0]
    k1, k2 = dX.shape[1], dTh.shape[0]
    pad = n - n_lead
    dXp = bmat([[dX], [np.zeros((pad, k1))]]) if pad else dX
    dTp = bmat([[dTh.T], [np.zeros((pad, k2))]]) if pad else dTh.T
    return bmat([[L, dXp, dTp], [dXp.T, -eta * np.eye(k1), np.zeros((k1, k2))],
                 [dTp.T, np.zeros((k2, k1)), -(1.0 / eta) * np.eye(k2)]])


def _eta(X0: np.ndarray, Th0: np.ndarray) -> float:
    nx, nt = float(np.linalg.norm(X0)), float(np.linalg.norm(Th0))
    return nx / nt if nx > 0 and nt > 0 else 1.0


def _blk(mats, bmat):
    """Block diagonal of per-area gain expressions."""
    n = len(mats)
    return bmat([[mats[i] if i == j else np.zeros((mats[i].shape[0], mats[j].shape[1])) for j in range(n)]
                 for i in range(n)])


def lmis(pb: Problem, th: dict, lin: Point, bmat) -> list[tuple[str, object, int]]:
    """Every LMI of the certificate as its inner approximation around ``lin``: [(name, M, n_lead)], M <= 0
    required (the margin delta N included), its first ``n_lead`` rows the original LMI's and the rest
    Young blocks. ``th`` holds the decision expressions (``sdp.Affine``) or, for the numbers at
    ``lin`` itself, ``lin``'s arrays (``_at``)."""
    out = []
    g2, c, beta = th["g2"], th["c"], th["beta"]
    d = pb.delta
    for i, ad in enumerate(pb.areas):
        P, K, L1 = th["P"][i], th["K"][i], th["L1"][i]
        Th, Th0 = theta(ad, K, L1, bmat), theta(ad, lin.K[i], lin.L1[i])
        X0 = lin.P[i] @ ad.W
        PA = P @ ad.A0 + X0 @ Th + (P @ ad.W) @ Th0 - X0 @ Th0
        Lam, Nm = hinf_lambda(ad, P, PA, c, beta, g2, bmat)
        M = Lam + d * Nm
        out.append((f"hinf_{i + 1}", _young(M, 2 * N_AREA, P @ ad.W - X0, Th - Th0, _eta(X0, Th0), bmat),
                    M.shape[0]))
        if pb.observer is not None:
            a2, b2 = pb.observer
            Ao = ad.Psi @ ad.A
            for half, key, bound, right in (("right", "O", b2, True),):
                X = th[key][i]
                X0 = getattr(lin, key)[i]
                Th, Th0 = -(L1 @ ad.C), -(lin.L1[i] @ ad.C)
                XA = X @ Ao + X0 @ Th + X @ Th0 - X0 @ Th0
                M = strip_half(X, XA, bound, right) + d * X
                out.append((f"observer_{half}_{i + 1}", _young(M, N_AREA, X - X0, Th - Th0, _eta(X0, Th0), bmat),
                            N_AREA))
    if pb.control is not None:
        a1, b1 = pb.control
        V, plant = pb.V, pb.plant
        Acp = V.T @ (plant.A + plant.dA) @ V
        VB = V.T @ plant.B
        n1 = V.shape[1]
        Kd = _blk(list(th["K"]), bmat)
        Kd0 = sla.block_diag(*[np.atleast_2d(k) for k in lin.K])
        for half, key, bound, right in (("right", "R", b1, True),):
            X = th[key]
            X0 = getattr(lin, key)
            Th, Th0 = -(Kd @ V), -(Kd0 @ V)
            XA = X @ Acp + (X0 @ VB) @ Th + (X @ VB) @ Th0 - (X0 @ VB) @ Th0
            M = strip_half(X, XA, bound, right) + d * X
            out.append((f"control_{half}", _young(M, n1, X @ VB - X0 @ VB, Th - Th0, _eta(X0 @ VB, Th0), bmat), n1))
    return out


def _kappa_for(X0: np.ndarray, kappa: float) -> float:
    """The conditioning floor of a strip's Lyapunov matrix in a step: the first rung of ``KAPPA_LADDER``
    at or above ``kappa`` that the linearisation point's matrix meets with a factor 2 to spare
    (lambda_min >= 2 tr / (rung n)). Why not ``kappa`` itself: the strip matrices come from Lyapunov
    equations (``_lyap``) and the physics may force them to be ill-conditioned; measured, Case 2's
    control-strip R at the start has cond 1.9e7 (A - BK + Delta A's slowest mode 0.008 inside the strip's
    edge), above kappa n = 1.4e6, so every rule step was infeasible and the design stayed at its start.
    The Lyapunov matrix of the H-inf part (P) keeps ``kappa``: the analysis that makes it meets it."""
    X0 = _symm(np.asarray(X0, dtype=float))
    n = X0.shape[0]
    lo, tr = float(np.linalg.eigvalsh(X0).min()), float(np.trace(X0))
    for r in KAPPA_LADDER:
        if r >= kappa and lo >= 2.0 * tr / (r * n):
            return r
    return KAPPA_LADDER[-1]


def _floor(X, n: int, kappa: float):
    """X - tr(X) / (kappa n) I >= 0: positive definite with cond(X) <= kappa n (numpy or ``Affine``)."""
    tr = np.trace(X) if isinstance(X, np.ndarray) else sdp.trace(X)
    return X - (tr * (1.0 / (kappa * n))) * np.eye(n)


def _at(pb: Problem, lin: Point, g2: float) -> dict:
    N = len(pb.areas)
    return {"P": lin.P, "K": lin.K, "L1": lin.L1, "O": lin.O, "U": lin.U, "R": lin.R, "S": lin.S,
            "c": lin.c, "beta": lin.beta, "g2": g2, "N": N}


def gain_bound(K, P) -> float:
    """rho_K,i = [K, -K] P^-1 [K, -K]^T: area i's controller gain measured in its Lyapunov
    metric P (the per-area gain bound the ICA caps; dimensionless for a scalar input)."""
    KK = np.hstack([K, -K])
    return float((KK @ np.linalg.solve(P, KK.T)).item())


# --------------------------------------------------------------------------- one step


def _chol(X: np.ndarray) -> np.ndarray:
    return np.linalg.cholesky(_symm(X))


def _frame(X0: np.ndarray) -> np.ndarray:
    """Coordinates of a Lyapunov matrix around X0: X = T Xh T^T with T = diag(sqrt(diag(X0))), so that
    Xh has a unit diagonal at X0. Diagonal, not X0's Cholesky factor (with which Xh = I): a full T
    makes every entry of X depend on every scalar of Xh, so the conic data are dense (measured: one
    area step 263 ms with Cholesky coordinates)."""
    return np.diag(np.sqrt(np.maximum(np.diag(_symm(X0)), 1e-300)))


def _centre(T: np.ndarray, X0: np.ndarray) -> np.ndarray:
    Ti = np.linalg.inv(T)
    return _symm(Ti @ X0 @ Ti.T)


def _symm(X):
    return (X + X.T) / 2


def _lin_matrix(lin: Point, name: str) -> np.ndarray:
    if name in ("R", "S"):
        return getattr(lin, name)
    return getattr(lin, name[0])[int(name[1:])]


def _gain_scale(G: np.ndarray) -> np.ndarray:
    G = np.atleast_2d(np.asarray(G, dtype=float))
    m = float(np.abs(G).max()) if G.size else 1.0
    return np.maximum(np.abs(G), max(1e-2 * m, 1e-6))


def step(pb: Problem, lin: Point, phase: int, mu: float = MU, objective: str = "rule",
         free_multipliers: bool = False, coords: Point | None = None) -> dict:
    """One convex subproblem around ``lin``: phase 1 minimises sigma (every LMI's leading block shifted
    by sigma I, scaled coordinates), phase 2 the rule (``objective`` "rule") or gamma^2 ("min_gamma").
    ``coords``: the point whose coordinates the solve uses (frames, gain scales, the LMIs' congruence);
    default ``lin``. The problem itself (linearisation, proximal centre) is ``lin``'s whatever
    ``coords`` is: a second pass in the coordinates of the first pass's solution (``polished_step``)
    solves the same problem better centred.
    Returns {"status", "point" (or None), "sigma", "rho", "gamma", "iterations", "solve_time", ...}."""
    co = lin if coords is None else coords
    t0 = time.perf_counter()
    N = len(pb.areas)
    obs_left = False      # left halves: certified per iterate by a Lyapunov equation (``left_halves``)
    names = {"c": ((), False), "beta": ((), False)} if free_multipliers else {}
    for i in range(N):
        names[f"P{i}"] = ((10, 10), True)
        names[f"K{i}"] = ((1, N_AREA), False)
        names[f"L{i}"] = ((N_AREA, pb.areas[i].C.shape[0]), False)
        names[f"rho{i}"] = ((), False)
        if pb.observer is not None:
            names[f"O{i}"] = ((N_AREA, N_AREA), True)
            if obs_left:
                names[f"U{i}"] = ((N_AREA, N_AREA), True)
    if pb.control is not None:
        n1 = pb.V.shape[1]
        names["R"] = ((n1, n1), True)
    if pb.gamma is None:
        names["g2"] = ((), False)
    if phase == 1:
        names["sigma"] = ((), False)
    prog = sdp.Program(names)
    x = prog.x
    T = {}
    th = {"P": [], "K": [], "L1": [], "O": [None] * N if pb.observer is not None else None,
          "U": [None] * N if obs_left else None, "R": None, "S": None}
    KS = [_gain_scale(k) for k in co.K]
    LS = [_gain_scale(m) for m in co.L1]
    for i in range(N):
        T[f"P{i}"] = _frame(co.P[i])
        th["P"].append(T[f"P{i}"] @ x[f"P{i}"] @ T[f"P{i}"].T)
        th["K"].append(x[f"K{i}"] * KS[i])
        th["L1"].append(x[f"L{i}"] * LS[i])
        for key in ("O", "U"):
            if f"{key}{i}" in names:
                T[f"{key}{i}"] = _frame(getattr(co, key)[i])
                th[key][i] = T[f"{key}{i}"] @ x[f"{key}{i}"] @ T[f"{key}{i}"].T
    for key in ("R", "S"):
        if key in names:
            T[key] = _frame(getattr(co, key))
            th[key] = T[key] @ x[key] @ T[key].T
    if free_multipliers:
        cs, bs = max(co.c, 1e-12), max(co.beta, 1e-12)
        th["c"], th["beta"] = x["c"] * cs, x["beta"] * bs
        prog.nonneg(x["c"])
        prog.nonneg(x["beta"])
    else:
        th["c"], th["beta"] = lin.c, lin.beta
    g2_0 = pb.gamma ** 2 if pb.gamma is not None else lin_gamma2(pb, lin)
    th["g2"] = x["g2"] * g2_0 if pb.gamma is None else pb.gamma ** 2
    num = {name: M for name, M, _ in lmis(pb, _at(pb, co, g2_0), lin, np.block)}
    for name, M, n_lead in lmis(pb, th, lin, sdp.bmat):
        dg = np.abs(np.diag(num[name]))
        s = 1.0 / np.sqrt(np.maximum(dg, 1e-12 * max(1.0, float(dg.max()))))
        Ms = M * np.outer(s, s)
        if phase == 1:
            shift = np.zeros(M.shape[0])
            shift[:n_lead] = 1.0
            Ms = Ms - x["sigma"] * np.diag(shift)
        prog.nsd(Ms)
    strip_kappa = {}
    for key, X in [(f"P{i}", th["P"][i]) for i in range(N)] + \
            [(f"{k}{i}", th[k][i]) for k in ("O", "U") if th[k] is not None for i in range(N)] + \
            [(k, th[k]) for k in ("R", "S") if th[k] is not None]:
        Ti = np.linalg.inv(T[key])
        kap = pb.kappa if key.startswith("P") else strip_kappa.setdefault(key, _kappa_for(_lin_matrix(lin, key), pb.kappa))
        prog.psd(Ti @ _floor(X, X.shape[0], kap) @ Ti.T)
    rho0 = []
    for i in range(N):
        r0 = max(gain_bound(lin.K[i], lin.P[i]), 1e-12)
        rho0.append(r0)
        KK0 = np.hstack([lin.K[i], -lin.K[i]])
        KK = sdp.bmat([[th["K"][i], -th["K"][i]]])
        rho = x[f"rho{i}"] * r0
        G = sdp.bmat([[rho * np.eye(1), KK], [KK.T, th["P"][i]]])
        G0 = np.block([[r0 * np.eye(1), KK0], [KK0.T, lin.P[i]]])
        s = 1.0 / np.sqrt(np.maximum(np.abs(np.diag(G0)), 1e-300))
        prog.psd(G * np.outer(s, s))
        if pb.caps is not None and pb.caps[i] is not None:
            prog.nonneg(float(pb.caps[i]) - rho)
    if phase == 1:
        cost = x["sigma"]
    elif objective == "rule":
        # in the unit of the rule's value at lin, so that the proximal weight means the same at every
        # step (measured: unnormalised, Case 2's value ~1.5e3 left Clarabel's dual residual at 1e-6
        # after 43 iterations, NumericalError)
        v0 = objective_value(pb, lin)
        cost = sum(x[f"rho{i}"] * (rho0[i] / v0) for i in range(N))
        for i in range(N):       # w_L ||L_i1||_F^2 = w_L ||Lh * LS||^2: a diagonal of Clarabel's P
            sl = prog._slices[f"L{i}"]
            prog._quad[sl] += 2.0 * (pb.observer_weight / v0) * (LS[i].reshape(-1, order="F") ** 2)
    elif objective == "min_gamma":
        cost = x["g2"] * 1.0          # gamma^2 in the unit of its value at lin
    else:
        raise ValueError(f"unknown objective {objective!r}")
    prog.minimize(cost)
    for name, (shp, sym) in names.items():      # proximal term towards lin, in scaled coordinates
        if name in ("sigma",) or name.startswith("rho") or name == "g2":
            continue
        if sym:
            centre = _centre(T[name], _lin_matrix(lin, name))
        elif name.startswith("K"):
            centre = np.asarray(lin.K[int(name[1:])]) / KS[int(name[1:])]
        elif name in ("c", "beta"):
            centre = np.ones((1, 1))
        else:
            centre = np.asarray(lin.L1[int(name[1:])]) / LS[int(name[1:])]
        prog.prox(name, centre, mu)
    res = prog.solve(SETTINGS, t0)
    out = {"status": res.status, "iterations": res.iterations, "solve_time": res.solve_time,
           "wall_time": res.wall_time, "clarabel_time": res.solver_time, "point": None, "sigma": None,
           "rho": None, "gamma": pb.gamma}
    if res.values is None:
        return out
    v = res.values
    def back(key):
        """The Lyapunov-type variable ``key`` in the original coordinates (the solve's were T^-1 X T^-T)."""
        return _symm(T[key] @ v[key] @ T[key].T)

    pt = Point(K=[v[f"K{i}"] * KS[i] for i in range(N)], L1=[v[f"L{i}"] * LS[i] for i in range(N)],
               P=[back(f"P{i}") for i in range(N)],
               c=float(v["c"]) * cs if free_multipliers else lin.c,
               beta=float(v["beta"]) * bs if free_multipliers else lin.beta)
    if pb.observer is not None:
        pt.O = [back(f"O{i}") for i in range(N)]
        if obs_left:
            pt.U = [back(f"U{i}") for i in range(N)]
    for key in ("R", "S"):
        if key in names:
            setattr(pt, key, back(key))
    out.update(point=pt, sigma=v.get("sigma"), rho=[v[f"rho{i}"] * rho0[i] for i in range(N)])
    if pb.gamma is None:
        out["gamma"] = float(np.sqrt(max(v["g2"] * g2_0, 0.0)))
    return out


def lin_gamma2(pb: Problem, lin: Point) -> float:
    """The smallest gamma^2 the H-inf LMIs prove at ``lin`` with everything but gamma fixed (bisection
    on the generalized eigenvalue, at the re-check's margin delta / 2), the scale of the min-gamma
    objective and the gamma a min-gamma iteration starts certified at."""
    best = 0.0
    for i, ad in enumerate(pb.areas):
        lo, hi = 1e-12, 1e12
        while hi / lo > 1 + 1e-9:
            mid = np.sqrt(lo * hi)
            L, N = hinf_pencil(ad, lin.P[i], lin.K[i], lin.L1[i], lin.c, lin.beta, mid)
            if margin(L, N) <= -pb.delta / 2:       # the re-check's criterion (``dissipative.certified``)
                hi = mid
            else:
                lo = mid
        best = max(best, hi)
    return best


# --------------------------------------------------------------------------- certify a point


def cert_of(pt: Point, gamma: float) -> Certificate:
    return Certificate(K=tuple(pt.K), L1=tuple(pt.L1), P=tuple(pt.P), c=pt.c, beta=pt.beta, gamma=gamma,
                       O=None if pt.O is None else tuple(pt.O), U=None if pt.U is None else tuple(pt.U),
                       R=pt.R, S=pt.S)


def left_halves(pb: Problem, pt: Point) -> None:
    """The left halves of the strips (Re > a) for the point's own gains, by Lyapunov equations: with
    M = A - a I anti-stable, S solving M^T S + S M = I is positive definite and -He(S A) + 2 a S = -I,
    an exact certificate of that half (``dissipative.strip_pencils`` re-checks it), with the shift of
    ``_left_lyap``; when an eigenvalue lies left of a the re-check fails. Why not in the synthesis step: the rule lowers
    the gains, which moves eigenvalues right, and the two left halves (Case 2: a = -30, -40, the
    eigenvalues at -14 to -17) cost a third of a step's solve (measured: 1.76 -> 1.21 s)."""
    if pb.control is not None and pb.control[0] is not None:
        A_r = global_controller_reduced(pb.plant, pt.K, pb.V)
        pt.S = _left_lyap(A_r, pb.control[0])
    if pb.observer is not None and pb.observer[0] is not None:
        pt.U = [_left_lyap(ad.Psi @ ad.A - pt.L1[i] @ ad.C, pb.observer[0]) for i, ad in enumerate(pb.areas)]


def _left_lyap(A: np.ndarray, a: float) -> np.ndarray:
    """``_lyap``'s left half: with lo = min Re lambda(A) > a and s = (lo + a) / 2, S solving
    (A - sI)^T S + S (A - sI) = I gives -He(S A) + 2 a S = -I - 2 (s - a) S <= -(lo - a) S."""
    return _lyap(A, False, a)


def check(pb: Problem, pt: Point, gamma: float) -> tuple[bool, str, dict]:
    left_halves(pb, pt)
    checks = recheck_certificate(pb.areas, cert_of(pt, gamma), pb.plant, pb.V, pb.control, pb.observer)
    ok, why = certified(checks, pb.delta)
    return ok, why, checks


# --------------------------------------------------------------------------- analysis: the gains fixed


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
    P0 = {j: _lyap_start(areas[j], K[j], L1[j]) for j in uniq}
    size = float(np.exp(np.mean([np.log(np.linalg.norm(p, 2)) for p in P0.values()])))
    cur = {"P": P0, "c": size, "beta": size, "g2": 1.0}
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
        cur = {"P": {j: _floored(last["P"][j]) for j in uniq}, "c": max(last["c"], 1e-9),
               "beta": max(last["beta"], 1e-9), "g2": last["g2"]}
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


def _pd(P: np.ndarray) -> np.ndarray:
    """P itself when positive definite (so a certified point stays certified), else floored."""
    try:
        np.linalg.cholesky(_symm(P))
        return _symm(P)
    except np.linalg.LinAlgError:
        return _floored(P)


def _floored(P: np.ndarray) -> np.ndarray:
    w, U = np.linalg.eigh(_symm(P))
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
    T = {j: _frame(cur["P"][j]) for j in uniq}
    for j in uniq:
        ad = areas[j]
        Acl = ad.A0 + ad.W @ theta(ad, K[j], L1[j])
        P = T[j] @ x[f"P{j}"] @ T[j].T
        Lam, N = hinf_lambda(ad, P, P @ Acl, c, beta, g2, sdp.bmat)
        L0, N0 = hinf_lambda(ad, cur["P"][j], cur["P"][j] @ Acl, cur["c"], cur["beta"], cur["g2"])
        dg = np.abs(np.diag(L0 + delta * N0))
        s = 1.0 / np.sqrt(np.maximum(dg, 1e-12 * max(1.0, float(dg.max()))))
        prog.nsd((Lam + delta * N) * np.outer(s, s))
        Ti = np.linalg.inv(T[j])
        prog.psd(Ti @ _floor(P, 10, kappa) @ Ti.T)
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
    Pj = {j: _symm(T[j] @ v[f"P{j}"] @ T[j].T) for j in uniq}
    if fixed:
        cv, bv = cur["c"], cur["beta"]
    else:
        cv, bv = max(float(v["c"]) * cur["c"], 0.0), max(float(v["beta"]) * cur["beta"], 0.0)
    g2v = max(float(v["g2"]) * cur["g2"], 1e-300) if centre is None else centre
    g2c = g2v * (1 + 1e-6) if centre is None else centre
    P = [Pj[rep[i]] for i in range(len(areas))]
    mus = [margin(*hinf_pencil(ad, P[i], K[i], L1[i], cv, bv, g2c)) for i, ad in enumerate(areas)]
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


# --------------------------------------------------------------------------- the iteration


def initial_point(pb: Problem, K, L1) -> tuple[Point, dict]:
    """Linearisation point at given gains: (P_i, c, beta) of ``analyse`` and Lyapunov equations for the
    strips (``_lyap``). Returns (point, the analysis record)."""
    K = [np.atleast_2d(np.asarray(k, dtype=float)) for k in K]
    L1 = [np.asarray(m, dtype=float) for m in L1]
    joint = analyse(pb.areas, K, L1, pb.delta, kappa=pb.kappa)
    if joint.get("c") is None:
        c, beta = 1.0, 1.0
    else:
        c, beta = _round(max(joint["c"], 1e-9)), _round(max(joint["beta"], 1e-9))
    an = analyse(pb.areas, K, L1, pb.delta, multipliers=(c, beta), kappa=pb.kappa)
    an["joint"] = {k: joint.get(k) for k in ("gamma", "c", "beta", "status", "passes")}
    P = [np.eye(10) for _ in pb.areas] if an.get("P_list") is None else [_pd(p) for p in an["P_list"]]
    pt = Point(K=K, L1=L1, P=P, c=c, beta=beta)
    if pb.observer is not None:
        a2, b2 = pb.observer
        Phis = [ad.Psi @ ad.A - pt.L1[i] @ ad.C for i, ad in enumerate(pb.areas)]
        pt.O = [_lyap(Ph, True, b2) for Ph in Phis]
    if pb.control is not None:
        A_r = global_controller_reduced(pb.plant, pt.K, pb.V)
        pt.R = _lyap(A_r, True, pb.control[1])
    return pt, an


#: Significant digits of the multipliers c, beta, fixed after the start's analysis. Why fixed: with
#: them free every step couples the areas (one SDP for all), and Clarabel's time grew with N
#: (measured: chain of 10 areas 70 s, of 20 areas 189 s); fixed, the areas are independent problems.
#: Why rounded: the analysis' optimum is flat in (c, beta) (any point of a face is optimal), so
#: their last digits depend on the solver's path; two digits of the optimum are stable.
MULTIPLIER_DIGITS = 2


def _round(x: float) -> float:
    return float(f"{x:.{MULTIPLIER_DIGITS - 1}e}")


def objective_value(pb: Problem, pt: Point) -> float:
    """The rule's value at a point: sum_i [K,-K] P^-1 [K,-K]^T + w_L sum_i ||L_i1||_F^2."""
    return float(sum(gain_bound(pt.K[i], pt.P[i]) + pb.observer_weight * float(np.sum(pt.L1[i] ** 2))
                     for i in range(len(pb.areas))))


def iterate(pb: Problem, start: Point, n_feasibility: int, n_rule: int, objective: str = "rule",
            map_fn=map) -> dict:
    """``_iterate`` on the whole problem, or, without a control strip (the only LMI that couples the
    areas once c and beta are fixed), on each distinct area alone (``distinct``: one solve per kind of
    area), through ``map_fn`` (``studies.runner.map_tasks`` spreads them over a pool or a cluster).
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
                 beta=(1 - t) * a.beta + t * b.beta, O=mix(a.O, b.O), U=None, R=one(a.R, b.R), S=None)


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
    T = {j: _frame(pt.P[j]) for j in uniq}
    rho0 = {j: max(gain_bound(pt.K[j], pt.P[j]), 1e-12) for j in uniq}
    for j in uniq:
        ad = pb.areas[j]
        Acl = ad.A0 + ad.W @ theta(ad, np.asarray(pt.K[j]), np.asarray(pt.L1[j]))
        P = T[j] @ x[f"P{j}"] @ T[j].T
        Lam, N = hinf_lambda(ad, P, P @ Acl, c, beta, g2, sdp.bmat)
        L0, N0 = hinf_lambda(ad, pt.P[j], pt.P[j] @ Acl, pt.c, pt.beta, gamma ** 2)
        dg = np.abs(np.diag(L0 + pb.delta * N0))
        sc = 1.0 / np.sqrt(np.maximum(dg, 1e-12 * max(1.0, float(dg.max()))))
        prog.nsd((Lam + pb.delta * N) * np.outer(sc, sc))
        Ti = np.linalg.inv(T[j])
        prog.psd(Ti @ _floor(P, 10, pb.kappa) @ Ti.T)
        KK0 = np.hstack([pt.K[j], -pt.K[j]])
        G = sdp.bmat([[(x[f"rho{j}"] * rho0[j]) * np.eye(1), KK0], [KK0.T, P]])
        G0 = np.block([[rho0[j] * np.eye(1), KK0], [KK0.T, pt.P[j]]])
        sg = 1.0 / np.sqrt(np.maximum(np.abs(np.diag(G0)), 1e-300))
        prog.psd(G * np.outer(sg, sg))
        if pb.caps is not None and pb.caps[j] is not None:     # the caps bind P too (rho depends on it)
            prog.nonneg(float(pb.caps[j]) - x[f"rho{j}"] * rho0[j])
        prog.prox(f"P{j}", _centre(T[j], pt.P[j]), mu)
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
    Pj = {j: _symm(T[j] @ v[f"P{j}"] @ T[j].T) for j in uniq}
    new = Point(K=list(pt.K), L1=list(pt.L1), P=[Pj[rep[i]] for i in range(len(pb.areas))],
                c=max(float(v["c"]) * cs, 0.0), beta=max(float(v["beta"]) * bs, 0.0), O=pt.O, U=pt.U, R=pt.R)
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
        r = step(pb, pt, 1, free_multipliers=free)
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
            r = step(pb, pt, 2, mu, objective, free_multipliers=free)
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


def _worst(checks: dict) -> float:
    return float(max((c["margin"] for c in checks.values()), default=float("nan")))


def _rec(purpose: str, k: int, r: dict, mu: float) -> dict:
    return {"purpose": f"{purpose} step {k}", "status": r["status"], "iterations": r["iterations"],
            "solve_time": r["solve_time"], "wall_time": r["wall_time"], "mu": mu, "sigma": r["sigma"],
            "gamma": r["gamma"], "certified": False, "reason": "no point returned"}
