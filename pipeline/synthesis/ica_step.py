"""One ICA step: the convex subproblem around a linearisation point, posed in that point's coordinates
(``ica``'s module docstring: scaling)."""
from __future__ import annotations

import time

import numpy as np

from ..lmi import blockmat, sdp
from .dissipative import N_AREA, hinf_pencil, margin
from .ica_lmis import floor, gain_bound, kappa_for, lmis, objective_value
from .ica_problem import MU, SETTINGS, Point, Problem, symm


#: The Lyapunov matrices of a step that are one for the whole loop (the others are per area, ``<key><i>``).
GLOBAL_KEYS = ("R", "S", "X")


def _chol(X: np.ndarray) -> np.ndarray:
    return np.linalg.cholesky(symm(X))


def frame(X0: np.ndarray) -> np.ndarray:
    """Coordinates of a Lyapunov matrix around X0: X = T Xh T^T with T = diag(sqrt(diag(X0))), so that
    Xh has a unit diagonal at X0. Diagonal, not X0's Cholesky factor (with which Xh = I): a full T
    makes every entry of X depend on every scalar of Xh, so the conic data are dense (measured: one
    area step 263 ms with Cholesky coordinates)."""
    return np.diag(np.sqrt(np.maximum(np.diag(symm(X0)), 1e-300)))


def proximal_centre(T: np.ndarray, X0: np.ndarray) -> np.ndarray:
    Ti = np.linalg.inv(T)
    return symm(Ti @ X0 @ Ti.T)


def _lin_matrix(lin: Point, name: str) -> np.ndarray:
    if name in GLOBAL_KEYS:
        return getattr(lin, name)
    return getattr(lin, name[0])[int(name[1:])]


def _gain_scale(G: np.ndarray) -> np.ndarray:
    G = np.atleast_2d(np.asarray(G, dtype=float))
    m = float(np.abs(G).max()) if G.size else 1.0
    return np.maximum(np.abs(G), max(1e-2 * m, 1e-6))


def _at(pb: Problem, lin: Point, g2: float) -> dict:
    N = len(pb.areas)
    return {"P": lin.P, "K": lin.K, "L1": lin.L1, "O": lin.O, "U": lin.U, "R": lin.R, "S": lin.S,
            "Y": lin.Y, "X": lin.X, "c": lin.c, "beta": lin.beta, "g2": g2, "N": N}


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
        if pb.area_control is not None:
            names[f"Y{i}"] = ((N_AREA, N_AREA), True)
    if pb.control is not None:
        n1 = pb.V.shape[1]
        names["R"] = ((n1, n1), True)
    if pb.loop is not None:
        nl = pb.V.shape[1] + pb.V.shape[0]
        names["X"] = ((nl, nl), True)
    if pb.gamma is None:
        names["g2"] = ((), False)
    if phase == 1:
        names["sigma"] = ((), False)
    prog = sdp.Program(names)
    x = prog.x
    T = {}
    th = {"P": [], "K": [], "L1": [], "O": [None] * N if pb.observer is not None else None,
          "U": [None] * N if obs_left else None, "R": None, "S": None,
          "Y": [None] * N if pb.area_control is not None else None, "X": None}
    KS = [_gain_scale(k) for k in co.K]
    LS = [_gain_scale(m) for m in co.L1]
    for i in range(N):
        T[f"P{i}"] = frame(co.P[i])
        th["P"].append(T[f"P{i}"] @ x[f"P{i}"] @ T[f"P{i}"].T)
        th["K"].append(x[f"K{i}"] * KS[i])
        th["L1"].append(x[f"L{i}"] * LS[i])
        for key in ("O", "U", "Y"):
            if f"{key}{i}" in names:
                T[f"{key}{i}"] = frame(getattr(co, key)[i])
                th[key][i] = T[f"{key}{i}"] @ x[f"{key}{i}"] @ T[f"{key}{i}"].T
    for key in GLOBAL_KEYS:
        if key in names:
            T[key] = frame(getattr(co, key))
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
    for name, M, n_lead in lmis(pb, th, lin, blockmat.bmat):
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
            [(f"{k}{i}", th[k][i]) for k in ("O", "U", "Y") if th[k] is not None for i in range(N)] + \
            [(k, th[k]) for k in GLOBAL_KEYS if th[k] is not None]:
        Ti = np.linalg.inv(T[key])
        kap = pb.kappa if key.startswith("P") else strip_kappa.setdefault(key, kappa_for(_lin_matrix(lin, key), pb.kappa))
        prog.psd(Ti @ floor(X, X.shape[0], kap) @ Ti.T)
    rho0 = []
    for i in range(N):
        r0 = max(gain_bound(lin.K[i], lin.P[i]), 1e-12)
        rho0.append(r0)
        KK0 = np.hstack([lin.K[i], -lin.K[i]])
        KK = blockmat.bmat([[th["K"][i], -th["K"][i]]])
        rho = x[f"rho{i}"] * r0
        G = blockmat.bmat([[rho * np.eye(1), KK], [KK.T, th["P"][i]]])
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
            centre = proximal_centre(T[name], _lin_matrix(lin, name))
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
        return symm(T[key] @ v[key] @ T[key].T)

    pt = Point(K=[v[f"K{i}"] * KS[i] for i in range(N)], L1=[v[f"L{i}"] * LS[i] for i in range(N)],
               P=[back(f"P{i}") for i in range(N)],
               c=float(v["c"]) * cs if free_multipliers else lin.c,
               beta=float(v["beta"]) * bs if free_multipliers else lin.beta)
    if pb.observer is not None:
        pt.O = [back(f"O{i}") for i in range(N)]
        if obs_left:
            pt.U = [back(f"U{i}") for i in range(N)]
    if pb.area_control is not None:
        pt.Y = [back(f"Y{i}") for i in range(N)]
    for key in GLOBAL_KEYS:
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
