"""The design rule every synthesised design follows: the smallest gain bound at a fixed margin.

Why a rule at all. feasp's auxiliary problem (min t s.t. every LMI << t I, inside a ball
||x|| <= R) has its optimum on the ball: measured in Case 1, raising R from 1e4 to 1e6
barely changed t* but moved K's largest entrywise error from 90 % to 108 %. A design must
be fixed by a stated objective whose optimum does not sit on a solver bound.

The rule (objective ``min_gain``), for the integrated LMIs of Theorems 2/3 (Eq. (22), and
(27)-(29)) and for every per-area problem of the separated baseline alike:

    minimise  sum_i (tr R_K,i / w_K,i + tr R_L,i / w_L,i)
    s.t.      every LMI of the formulation, scaled, << -SOLVE_MARGIN I
              [[R_K,i, M_1i], [M_1i^T, Z_i]] >= 0                      (R1)
              [[R_L,i, M_2i^T], [M_2i, Q_i]] >= 0                      (R2)
              z_i I <= Z_i <= kappa z_i I,  q_i I <= Q_i <= kappa q_i I  (R3), kappa = KAPPA

with z_i, q_i scalars and R symmetric matrix variables free; rho_K,i = tr R_K,i and
rho_L,i = tr R_L,i are the gain bounds; w the units of ``weights_at``. No radius bound: (R1)-(R3) bound M_1, M_2 by Z, Q, and the
objective bounds the rest, so the optimum is attained without one (tested: R = 1e4, 1e6 and
none give the same K to 1e-5).

What the numbers mean. (R1) <=> K_i Z_i K_i^T <= R_K,i (Schur, Z_i > 0, M_1i = K_i Z_i). In
Theorem 1's proof V = x^T P x + e^T Q e with P = Z^{-1} and Eq. (21) gives dV/dt < gamma^2
d^T d - z_c^T z_c, so from rest V(t) < gamma^2 ||d||_2^2 and x_i^T Z_i^{-1} x_i < gamma^2 ||d||_2^2;
Cauchy-Schwarz then gives |K_i x_i(t)|^2 <= (K_i Z_i K_i^T)(x_i^T Z_i^{-1} x_i) < gamma^2 rho_K,i
||d||_2^2: rho_K,i bounds the peak state-feedback signal per unit load energy (energy-to-peak).
(R2) <=> L_i1^T Q_i L_i1 <= R_L,i: the observer gain in the metric of the error's
Lyapunov function. Trace, not largest eigenvalue: L_i1 is 5 x 3 and a bound on lambda_max
pins only its top direction (measured: ||L_i1|| moved from 19 to 60 with R); tr pins all
three columns (to 0.3 % between R = 1e4, 1e6 and none). For K_i (one input) they coincide. (R3) keeps Z_i and Q_i away from singular: without it the gain bound is
smallest where Z_i flattens along K_i^T, and K = M_1 Z^{-1} is then read off a nearly
singular matrix (measured: the bound binds at kappa in every area). One scalar per area
(not one for all areas): with shared scalars only the binding area is pinned and the
others move with R (measured: 16 % in K_1 between R = 1e4 and 1e6).

Why this rule and not "minimise gamma". Measured with the same margin and (R3): min gamma is
1.65 in Case 1 (paper: 7.5) and 0.064 in Case 2 (paper: 1); at that point cond(Z_i) = kappa in
every area (the design sits on the conditioning bound, the boundary of the set) and
||K_i|| = 552-1084 (Case 1) and 485-787 (Case 2), against 1.1-1.4 and 35-57 for this rule at the
paper's gamma. It also changes gamma away from the paper's, which the comparison of Section 4
holds fixed ("the same performance indices"). ``min_gamma`` is used for one thing only: the
smallest certifiable gamma (``integrated.smallest_gamma``, ``separated.smallest_gamma``: one
solve each, the same margin and (R3)), where a design does not exist at the paper's gamma.

Passes. The solve is repeated ``POLISH_MAX`` times, each in the coordinates of the previous point
(``polish``), with the margin held in the fixed coordinates of the formulation's pilot point
(``conic.build``'s margin_scaling), so every pass solves the same problem: Clarabel's "Solved" can
be far from the minimum in poorly centred coordinates (measured: 19.3 against 1.03, Case 1's
separated observers), and the same passes are made for every design. The status word decides
nothing: a pass's point is accepted when ``recheck_point`` passes, ``optimal`` or ``optimal_inaccurate``.

Units. The weights w are powers of two (``weights_at``): the gain bounds at the pilot point,
rounded in log2, so that the objective is a function of the problem, not of the last digits of
whichever interior point the pilot's solve returned; they are recorded in every certificate.

Everything is imposed in the scaled coordinates of ``scaling.Scaling`` (Z = D_z Zh D_z,
M_1 = M1h D_z, ...): (R1) is congruent to [[rho I, M1h], [M1h^T, Zh]] >= 0 by diag(I, D_z),
(R3) becomes Zh - z D_z^{-2} >= 0, so rho, z, q mean the same in both coordinates.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .conic import DELTA, RADIUS, build, solve
from .objectives import Objective
from .recheck import certified, recheck     # recheck_point below adds the rule's bounds
from .scaling import Scaling
from .spec import Spec
from .variants import VARIANTS

#: Conditioning bound of Z_i and Q_i (R3). 1e5, not the solver's default 1e4: Case 2's integrated
#: problem has no point with cond <= 1e4 (measured: infeasible_inaccurate), and one bound serves
#: every design of both cases. In Case 1 the bound on Z does not bind at 1e5 (K identical to 1e-3
#: at kappa = 1e4 and 1e5, measured); in Case 2 it binds (cond(Z_i) = 1e5 at the optimum).
KAPPA = 1e5
#: Margin of the rule's solve, in the scaled coordinates: ten times the certificate's (conic.DELTA).
#: The rule's optimum lies on the margin; Clarabel meets it only to ~1e-7 on Case 2's scaled
#: Omega (measured: recomputed -2.3e-7 where -1e-6 was imposed), so the solve asks for 10 DELTA
#: and the certificate checks DELTA / 2 (``recheck.certified``), as for every other design.
SOLVE_MARGIN = 10 * DELTA
#: Name of the rule, recorded in every certificate.
NAME = "min_gain"
DOC = ("minimise sum_i (rho_K,i / w_K,i + rho_L,i / w_L,i), rho_K,i >= tr K_i Z_i K_i^T, rho_L,i >= "
       "tr L_i1^T Q_i L_i1 (Schur LMIs), s.t. the LMIs at the margin and z_i I <= Z_i <= kappa z_i I, "
       "q_i I <= Q_i <= kappa q_i I; w = the bounds at the formulation's feasibility point rounded to powers of "
       "two; the margin in that point's coordinates (rounded to powers of two) for every solve; re-solved 3 times, "
       "each in the coordinates of the previous pass's point, a pass replacing the design when lower by more than "
       "1e-3; a point is accepted when the numpy re-check passes, whatever the solver's status")


def bound_lmis(Xh, Mh, R, floor, d: np.ndarray, kappa: float, part: str, w: float = 1.0, bmat=np.block):
    """(R1) or (R2) and (R3) of one block, in scaled coordinates: ([G, X_low, X_high], each >= 0).

    part "controller": Xh = Zh_i, Mh = M1h_i (m x n); "observer": Xh = Qh_i, Mh = M2h_i (n x p).
    R (k x k, symmetric) and ``floor`` (scalar) are decision variables: rho = tr R is the gain
    bound in the unit w, (R3) is floor I <= X <= kappa floor I.
    d: the block's scaling (X = T Xh T^T, T = diag(d) or d). w: the bound's unit (``weights``);
    [[rho I, M], [M^T, X]] >= 0 is imposed as its congruent [[rho / w I, M / sqrt(w)], [., X]].
    Written with the arithmetic common to cvxpy and ``affine.Affine`` (``bmat`` of either: ``cp.bmat``
    or ``blockmat.bmat``).

    Parameters
    ----------
    Xh : matrix expression
        (n x n) scaled Zh_i or Qh_i.
    Mh : matrix expression
        Scaled M1h_i (m x n) or M2h_i (n x p).
    R : matrix expression
        (k x k) symmetric bound variable (k = m for the controller, p for the observer).
    floor : scalar expression
        The floor of (R3).
    d : numpy.ndarray
        The block's scaling: a vector (T = diag(d)) or a matrix T.
    kappa : float
        Conditioning bound of (R3).
    part : str
        "controller" or "observer".
    w : float, optional
        The bound's unit (default 1).
    bmat : callable, optional
        Block assembler (default ``np.block``).

    Returns
    -------
    list
        [G, Xh - floor T^-1 T^-T, kappa floor T^-1 T^-T - Xh], each to be >= 0.
    """
    Mh = Mh * (1.0 / np.sqrt(w))
    G = bmat([[R, Mh], [Mh.T, Xh]]) if part == "controller" else bmat([[R, Mh.T], [Mh, Xh]])
    d = np.asarray(d, dtype=float)
    Ti = np.linalg.inv(d) if d.ndim == 2 else np.diag(1.0 / d)
    Di = Ti @ Ti.T      # X - f I >= 0 <=> Xh - f T^-1 T^-T >= 0 for X = T Xh T^T
    return [G, Xh - floor * Di, kappa * floor * Di - Xh]


#: Passes (every design alike): after the rule's solve, re-solve it POLISH_MAX times, each in the
#: coordinates of the previous pass's point (the scaling that makes its Z_i, Q_i, or the area's X,
#: the identity or unit-diagonal), the margin fixed (the module docstring), so each pass is the same
#: problem better centred; the accepted point of lowest objective is the design. A fixed number of
#: passes, not "while the objective falls by POLISH_RTOL": a stopping test on the objective's last
#: digits takes a different branch on another floating-point path (issue 20). Why: Clarabel reports "Solved" at points
#: far from the rule's minimum when the solve's coordinates are poorly centred. Measured (Case 1,
#: separated baseline, observer of area 3 at gamma = 7.5, clarabel 0.11.1): "Solved" with
#: tr L^T Q L = 19.285 in the coordinates of the feasibility point, while a point of the same
#: problem solved in other coordinates (d = 10 I) has 1.024 and satisfies the first problem's
#: constraints (scaled lambda_max -1.85e-4 < -1e-5); with tolerances 1e-11 the solve stops at
#: max_iter. Re-centred solves from three different starts reach 1.0298-1.0299 (separated
#: observers of Case 1: 20.3, 17.3, 19.3 before, about 1.03, 0.99, 1.01 after). The integrated
#: designs move by less than 1e-3 (Case 2: objective 0.131244 at the pilot's scaling, 0.131291
#: re-centred, so the first point is kept; Case 1: the re-centred solve ends optimal_inaccurate,
#: and solves at the pilot's scaling x 0.3, 3, 10 give 0.06456, 0.06418, 0.06552 against the
#: design's 0.06415: none lower, a spread of 2 %, tests/lmi/test_rule.py). (Those integrated numbers
#: are from before the margin was fixed, when each re-centred solve was a problem of its own.)
POLISH_MAX = 3
#: A pass replaces the design only when lower by more than this (``polish``).
POLISH_RTOL = 1e-3
#: How far above rho a recomputed gain bound may be at an accepted point: (R1)/(R2) are tight at
#: the optimum, met by the solver to its tolerance (1e-9); an ``optimal_inaccurate`` point whose
#: bound exceeds its rho by more would report a gain bound it does not have.
RHO_RTOL = 1e-4
#: Weight of the rule's optional proximal tie-breaker (``objectives.Objective.prox``: mu sum
#: ||Xh - T||_F^2 in the margin's coordinates, T = I for Z_i, Q_i and 0 for M_1i, M_2i), which makes
#: the rule's problem strictly convex. Off (0): it changes the designs, not only their last digits.
#: Measured (bench/bench_paths.py, the sweep's rule designs on three floating-point paths): without
#: it the largest cross-path spread is 0.95 (K_i) and 1.1 (L_i1), on the designs whose K_i is near
#: 0 (C_x = 0 or frequency outputs in Case 1: ||K_i|| 1e-5 to 4e-3), else up to 6e-4 (K_i) and 8.5e-2
#: (L_i1); with mu = 1e-7 at most 2.0e-3 (K_i) and 2.1e-3 (L_i1), but the rule's objective rises by
#: 17 % (Case 1, interactions_as_uncertainty, C = I: 0.0768 against 0.0656) and the gains move from
#: the design without it by 0.05 to 3e3 relative (L_i1 by 0.47 to 1.2e2); with mu = 1e-9 at most
#: 1.3e-3 (K_i) and 1.5e-2 (L_i1), objective +1.1 %.
PROX = 0.0


def objective_value(rho_K, rho_L, weights: dict) -> float:
    """The rule's objective sum_i rho_K,i / w_K,i + rho_L,i / w_L,i.

    Parameters
    ----------
    rho_K, rho_L : sequence of float
        Per-area gain bounds rho_K,i and rho_L,i.
    weights : dict
        {"K": [w_K,i], "L": [w_L,i]} (``weights_at``).

    Returns
    -------
    float
        The objective (dimensionless).
    """
    return float(sum(r / w for r, w in zip(rho_K, weights["K"])) + sum(r / w for r, w in zip(rho_L, weights["L"])))


def polish(first, value: float, resolve, max_steps: int = POLISH_MAX, rtol: float = POLISH_RTOL):
    """The re-centred passes (``POLISH_MAX``), shared by every design.

    ``first``: the accepted design point and ``value`` its objective; ``resolve(point)`` re-solves
    the same problem in that point's own coordinates and returns (point, objective) of an accepted
    point, or None. Each pass starts from the previous pass's point; a failed pass ends them (the
    next would repeat it). A pass replaces the design only when its objective is lower by more than
    ``rtol``: on a flat optimum the passes' objectives differ in their last digits (Case 1's
    separated controllers: 2.2243707749 to 2.2243708335 over four passes, measured), and a choice
    made on those digits is a choice made by the floating-point path. Returns (the design, its
    objective, number of re-solves made).

    Parameters
    ----------
    first : object
        The accepted design point (opaque to this function).
    value : float
        Its objective.
    resolve : callable
        ``resolve(point) -> (point, objective) or None``.
    max_steps : int, optional
        Re-solves to make (default ``POLISH_MAX``).
    rtol : float, optional
        Relative decrease a pass needs to replace the design (default ``POLISH_RTOL``).

    Returns
    -------
    best : object
        The design point.
    best_value : float
        Its objective.
    steps : int
        Re-solves made.
    """
    best, best_v, cur, steps = first, value, first, 0
    while steps < max_steps:
        steps += 1
        out = resolve(cur)
        if out is None:
            break
        cur, v = out
        if v < best_v * (1 - rtol):
            best, best_v = cur, v
    return best, best_v, steps


def unit(x: float) -> float:
    """x rounded to the nearest power of two (in log2): a unit, not a measurement.

    Why a power of two: a unit taken from a solver's point carries that point's last digits
    (the Case 2 weights differed by 1.9e-3 between two machines, issue 20), and the design moves
    with its units; rounded in log2 the unit is the same number wherever the point differs by less
    than the distance to a rounding boundary (the pilot's gain bounds agree to 2.4e-5 across
    floating-point paths, measured, so a boundary is crossed with probability ~3.5e-5 per unit).

    Parameters
    ----------
    x : float
        A positive value.

    Returns
    -------
    float
        2^round(log2 x).
    """
    return float(2.0 ** np.round(np.log2(x)))


def weights_at(Z, Q, M1, M2) -> dict:
    """The units of the gain bounds: K_i Z_i K_i^T and L_i1^T Q_i L_i1 (traces) at a point, each
    rounded to a power of two (``unit``).

    The two bounds differ by up to ten orders of magnitude (Case 2: L_i1^T Q_i L_i1 ~ 1e10,
    K_i Z_i K_i^T ~ 1e1), so their plain sum is the observer's alone and is too badly scaled for
    the solver (measured: Clarabel stops with InsufficientProgress). The rule sums each bound in
    the unit of its value at the formulation's own feasibility point (``lmi.synthesize``, objective
    feasibility, no radius), to a factor of sqrt 2: every area's controller and observer count
    equally, and each term is dimensionless.

    Parameters
    ----------
    Z, Q : list of numpy.ndarray
        Per-area Z_i, Q_i (n_i x n_i) of the feasibility point.
    M1, M2 : list of numpy.ndarray
        Per-area M_1i (m_i x n_i), M_2i (n_i x p_i).

    Returns
    -------
    dict
        {"K": [w_K,i], "L": [w_L,i]}, powers of two.
    """
    wK = [unit(bound_check(z, m, 1.0, 1.0, "controller")["gain_bound"]) for z, m in zip(Z, M1)]
    wL = [unit(bound_check(q, m, 1.0, 1.0, "observer")["gain_bound"]) for q, m in zip(Q, M2)]
    return {"K": wK, "L": wL}


def bound_check(X: np.ndarray, M: np.ndarray, rho: float, kappa: float, part: str) -> dict:
    """(R1)/(R2), (R3) recomputed with numpy at a point (original coordinates).

    Parameters
    ----------
    X : numpy.ndarray
        (n x n) Z_i (controller) or Q_i (observer); symmetrised first.
    M : numpy.ndarray
        M_1i (m x n) or M_2i (n x p).
    rho : float
        The point's gain bound (recorded beside the recomputed one).
    kappa : float
        The conditioning bound (recorded).
    part : str
        "controller": tr M X^-1 M^T = tr K Z K^T; "observer": tr M^T X^-1 M = tr L1^T Q L1.

    Returns
    -------
    dict
        {"gain_bound": the trace, "rho", "cond": cond(X), "kappa"}.
    """
    X = (X + X.T) / 2
    gain = M @ np.linalg.solve(X, M.T) if part == "controller" else M.T @ np.linalg.solve(X, M)
    ev = np.linalg.eigvalsh(X)
    return {"gain_bound": float(np.trace(gain)), "rho": float(rho),
            "cond": float(ev.max() / ev.min()), "kappa": float(kappa)}


@dataclass
class Point:
    """A solve of the integrated rule problem, unscaled.

    Parameters
    ----------
    status : str
        The solver's status word.
    iterations : int or None
        Solver iterations.
    solve_time, wall_time : float
        Clarabel's solve time and the whole solve's wall time (s).
    value : float or None
        The objective (not filled by ``solve_rule``).
    Z, Q, M1, M2 : list of numpy.ndarray or None
        Per-area blocks of the point (None without a point).
    rho_K, rho_L : list of float, optional
        Per-area gain bounds rho_K,i and rho_L,i (rho_L,i summed over its columns).
    gamma : float, optional
        gamma of the point, when it was a variable.
    """

    status: str
    iterations: int | None
    solve_time: float
    wall_time: float
    value: float | None
    Z: list | None
    Q: list | None
    M1: list | None
    M2: list | None
    rho_K: list | None = None
    rho_L: list | None = None
    gamma: float | None = None


def recheck_point(spec: Spec, variant, scaling: Scaling, pt: Point, kappa: float = KAPPA,
            margin: float = DELTA) -> tuple[bool, str, dict, list]:
    """Every LMI and (R1)-(R3) recomputed with numpy: (certified, reason, lmi checks, bound checks).

    ``scaling``: the coordinates of the margin (the solve's margin_scaling). (R1)/(R2) are tight at
    the optimum up to the solver's tolerance, so the recomputed gain bound may exceed rho by that
    much, and no more (``RHO_RTOL``); (R3) must hold to 1 % (the conditioning bound is a design
    choice, not a certificate; cond a little above kappa would certify the same LMIs). This, not
    the solver's status, is what accepts a point.

    Parameters
    ----------
    spec : Spec
        The problem's data.
    variant : Variant or str
        The formulation.
    scaling : Scaling
        The margin's coordinates.
    pt : Point
        The point (with rho_K, rho_L).
    kappa : float, optional
        Conditioning bound of (R3) (default ``KAPPA``).
    margin : float, optional
        The certificate's margin (default ``conic.DELTA``).

    Returns
    -------
    certified : bool
        Every LMI and (R1)-(R3) hold.
    reason : str
        The first failure ("" when certified).
    checks : dict
        ``recheck.recheck``'s records.
    bounds : list of dict
        ``bound_check``'s records per area and part (with "area", "part").
    """
    variant = VARIANTS[variant] if isinstance(variant, str) else variant
    ch = recheck(spec, variant, scaling, pt.Z, pt.Q, pt.M1, pt.M2)
    ok, why = certified(ch, margin)
    bounds = []
    for i in range(spec.N):
        for part, X, M, rho in (("controller", pt.Z[i], pt.M1[i], pt.rho_K[i] if pt.rho_K else np.nan),
                                ("observer", pt.Q[i], pt.M2[i], pt.rho_L[i] if pt.rho_L else np.nan)):
            b = bound_check(X, M, rho, kappa, part)
            b.update(area=i + 1, part=part)
            bounds.append(b)
            if ok and b["cond"] > 1.01 * kappa:
                ok, why = False, f"{part} area {i + 1}: cond = {b['cond']:.3g} > kappa = {kappa:g}"
            if ok and b["gain_bound"] > rho * (1 + RHO_RTOL) + 1e-12:
                ok, why = False, (f"{part} area {i + 1}: recomputed gain bound {b['gain_bound']:.6g} > rho "
                                  f"{rho:.6g} (1 + {RHO_RTOL:g})")
    return ok, why, ch, bounds


# --------------------------------------------------------------------------- as objectives.Objective (direct backend)


def _names(N: int, p: list[int]):
    rk = [f"rho_K_{i + 1}" for i in range(N)]
    rl = [[f"rho_L_{i + 1}_{k + 1}" for k in range(p[i])] for i in range(N)]
    return rk, rl, [f"z_{i + 1}" for i in range(N)], [f"q_{i + 1}" for i in range(N)]


def _extra(spec, Z, Q, M1, M2, s, bmat, kappa: float, bounds: bool):
    """(R1) per area; (R2) column by column (sum_k of the column bounds = tr L_i1^T Q_i L_i1: the
    extension point has scalars only, and column k's bound is e_k^T M_2i^T Q_i^-1 M_2i e_k); (R3)."""
    N = spec.N
    p = [spec.Ci[i].shape[0] for i in range(N)]
    rk, rl, zn, qn = _names(N, p)
    out = {}
    for i in range(N):
        n = Z[i].shape[0]
        In = np.eye(n)
        if bounds:
            m = M1[i].shape[0]
            out[f"gain_K_{i + 1}"] = -bmat([[s[rk[i]] * np.eye(m), M1[i]], [M1[i].T, Z[i]]])
            for k in range(p[i]):
                col = M2[i] @ np.eye(p[i])[:, k:k + 1]
                out[f"gain_L_{i + 1}_{k + 1}"] = -bmat([[s[rl[i][k]] * np.eye(1), col.T], [col, Q[i]]])
        out[f"cond_Z_low_{i + 1}"] = s[zn[i]] * In - Z[i]
        out[f"cond_Z_high_{i + 1}"] = Z[i] - kappa * s[zn[i]] * In
        out[f"cond_Q_low_{i + 1}"] = s[qn[i]] * In - Q[i]
        out[f"cond_Q_high_{i + 1}"] = Q[i] - kappa * s[qn[i]] * In
    return out


def _congruence(spec, scaling, name, weights):
    """1/sqrt(w) on the rho rows, 1/z (1/q) on Z_i (Q_i) rows: every block O(1) at the pilot point."""
    parts = name.split("_")
    i = int(parts[2]) - 1 if name.startswith("gain") else int(parts[-1]) - 1
    if name.startswith("gain_K"):
        return np.concatenate([np.full(spec.Bi[i].shape[1], weights["K"][i] ** -0.5), 1 / scaling.zi(i)])
    if name.startswith("gain_L"):
        return np.concatenate([[(weights["L"][i] / spec.Ci[i].shape[0]) ** -0.5], 1 / scaling.qi(i)])
    return 1 / (scaling.zi(i) if name.startswith("cond_Z") else scaling.qi(i))


def _scalar_scale(spec, scaling, weights, kappa: float = KAPPA):
    """Each scalar solved for as factor x an O(1) unknown. The floors z_i, q_i of (R3): factor
    max_k z_k^2 / kappa, the floor's value when the conditioning bound binds and Z_i's largest
    eigenvalue is its largest diagonal entry in these coordinates. Why: with the old factor, the
    geometric mean of z_k^2, the columns of z_i in the rows Z_i - kappa z_i I carried
    kappa z_i D^-2 and spread Clarabel's data over eight decades (column maxima 2.2e-2 to 3.7e6 in
    Case 1, 1.4e-3 to 1.6e6 in Case 2, measured); with this one their largest entry is
    max z^2 / min z^2, no larger than the spread of the scaling itself (column maxima 2.2e-2 to
    2.6e2 and 1.4e-3 to 1.0e3, those of Omega's own variables)."""
    N = spec.N
    p = [spec.Ci[i].shape[0] for i in range(N)]
    rk, rl, zn, qn = _names(N, p)
    out = {}
    for i in range(N):
        out[rk[i]] = weights["K"][i] if weights else 1.0
        for k in range(p[i]):
            out[rl[i][k]] = weights["L"][i] / p[i] if weights else 1.0
        out[zn[i]] = float(np.max(scaling.zi(i)) ** 2 / kappa)
        out[qn[i]] = float(np.max(scaling.qi(i)) ** 2 / kappa)
    return out


def _cost_rule(Z, Q, M1, M2, s, weights, N, p):
    rk, rl, _, _ = _names(N, p)
    return (sum(s[rk[i]] * (1.0 / weights["K"][i]) for i in range(N))
            + sum(s[rl[i][k]] * (1.0 / weights["L"][i]) for i in range(N) for k in range(p[i])))


def _cost_g2(Z, Q, M1, M2, s):
    return s["gamma2"]


def objective(spec: Spec, weights: dict, kappa: float = KAPPA, prox: float | None = None) -> "Objective":
    """The rule as an ``objectives.Objective`` (solved by the direct Clarabel backend).

    Parameters
    ----------
    spec : Spec
        The problem's data (N areas, p_i outputs).
    weights : dict
        {"K": [w_K,i], "L": [w_L,i]} (``weights_at``).
    kappa : float, optional
        Conditioning bound of (R3) (default ``KAPPA``).
    prox : float, optional
        Weight of the proximal tie-breaker (default ``PROX``).

    Returns
    -------
    Objective
        Named ``NAME``, with scalars rho_K_i, rho_L_i_k, z_i, q_i.
    """
    from functools import partial
    N = spec.N
    p = [spec.Ci[i].shape[0] for i in range(N)]
    rk, rl, zn, qn = _names(N, p)
    w = {"K": [float(x) for x in weights["K"]], "L": [float(x) for x in weights["L"]]}
    return Objective(
        NAME, scalars=tuple(rk + [x for r in rl for x in r] + zn + qn),
        extra=partial(_extra, kappa=float(kappa), bounds=True),
        congruence=lambda sp, sc, name: _congruence(sp, sc, name, w),
        cost=partial(_cost_rule, weights=w, N=N, p=p), params=(("kappa", float(kappa)),),
        scalar_scale=lambda sp, sc: _scalar_scale(sp, sc, w, kappa), doc=DOC,
        prox=PROX if prox is None else prox)


def gamma_objective(spec: Spec, kappa: float = KAPPA) -> "Objective":
    """min gamma^2 at the rule's margin with (R3): the smallest gamma at which the rule has a point.

    Parameters
    ----------
    spec : Spec
        The problem's data.
    kappa : float, optional
        Conditioning bound of (R3) (default ``KAPPA``).

    Returns
    -------
    Objective
        "min_gamma_rule", with scalars gamma2, z_i, q_i (gamma2 replaces gamma^2 in Omega_33).
    """
    from functools import partial
    N = spec.N
    p = [spec.Ci[i].shape[0] for i in range(N)]
    _, _, zn, qn = _names(N, p)
    one = {"K": [1.0] * N, "L": [1.0] * N}
    return Objective(
        "min_gamma_rule", scalars=("gamma2",) + tuple(zn + qn), gamma2="gamma2",
        extra=partial(_extra, kappa=float(kappa), bounds=False),
        congruence=lambda sp, sc, name: _congruence(sp, sc, name, one), cost=_cost_g2,
        scalar_scale=lambda sp, sc: {k: v for k, v in _scalar_scale(sp, sc, None, kappa).items() if k in zn + qn},
        params=(("kappa", float(kappa)),), doc="min gamma^2 at the rule's margin with cond(Z_i), cond(Q_i) <= kappa")


def solve_rule(spec: Spec, variant, scaling: Scaling, weights: dict, kappa: float = KAPPA,
               radius: float | None = None, margin_scaling: Scaling | None = None, prox: float | None = None):
    """The rule's solve through conic.build/solve: (Point, built), the point whatever the status
    (``recheck_point`` accepts it). ``scaling``: the solver's coordinates; ``margin_scaling``: the
    margin's (default ``scaling``). ``prox``: ``PROX`` by default. ``radius``: tests only.

    Parameters
    ----------
    spec : Spec
        The problem's data.
    variant : Variant or str
        The formulation.
    scaling : Scaling
        The solver's coordinates.
    weights : dict
        {"K": [w_K,i], "L": [w_L,i]}.
    kappa : float, optional
        Conditioning bound of (R3).
    radius : float, optional
        Impose a radius bound (tests only).
    margin_scaling : Scaling, optional
        The margin's coordinates.
    prox : float, optional
        Proximal weight.

    Returns
    -------
    point : Point
        The unscaled point (Z etc. None without one) with rho_K, rho_L.
    built : Built
        The conic problem that was solved (``conic.build``).
    """
    obj = objective(spec, weights, kappa, prox)
    if radius is not None:
        from dataclasses import replace
        obj = replace(obj, radius=True)
    b = build(spec, variant, obj, scaling, margin=SOLVE_MARGIN, radius=radius or RADIUS, margin_scaling=margin_scaling)
    sol = solve(b)
    N = spec.N
    p = [spec.Ci[i].shape[0] for i in range(N)]
    rk, rl, _, _ = _names(N, p)
    if sol.Z is None:
        return Point(sol.status, sol.iterations, sol.solve_time, sol.wall_time, None, None, None, None, None), b
    ex = sol.extra or {}
    return Point(sol.status, sol.iterations, sol.solve_time, sol.wall_time, None, sol.Z, sol.Q, sol.M1, sol.M2,
                 [ex[rk[i]] for i in range(N)], [sum(ex[x] for x in rl[i]) for i in range(N)]), b


def solve_gamma(spec: Spec, variant, scaling: Scaling, kappa: float = KAPPA) -> dict:
    """min gamma^2 with the rule's margin and (R3), one solve; gamma_min is the point's own gamma
    when the point re-checks at that gamma (every LMI at the margin, cond <= kappa to 1 %),
    whatever the status (recorded, with the re-check), else None.

    Parameters
    ----------
    spec : Spec
        The problem's data.
    variant : Variant or str
        The formulation.
    scaling : Scaling
        The solver's (and the margin's) coordinates.
    kappa : float, optional
        Conditioning bound of (R3).

    Returns
    -------
    dict
        {"gamma_min": float or None, "status", "recheck": bool, "reason", "iterations",
        "wall_time_s"}.
    """
    b = build(spec, variant, gamma_objective(spec, kappa), scaling, margin=SOLVE_MARGIN)
    sol = solve(b)
    g2 = (sol.extra or {}).get("gamma2")
    ok, why = False, f"solver status {sol.status}: no point"
    if sol.Z is not None and g2 is not None and g2 > 0:
        v = VARIANTS[variant] if isinstance(variant, str) else variant
        ok, why = certified(recheck(spec, v, scaling, sol.Z, sol.Q, sol.M1, sol.M2, g2=g2), DELTA)
        conds = [bound_check(X, np.zeros((1, X.shape[0])), 0.0, kappa, "controller")["cond"] for X in sol.Z + sol.Q]
        if ok and max(conds) > 1.01 * kappa:
            ok, why = False, f"cond = {max(conds):.3g} > kappa = {kappa:g}"
    return {"gamma_min": float(np.sqrt(g2)) if ok else None, "status": sol.status, "recheck": ok,
            "reason": why, "iterations": sol.iterations, "wall_time_s": sol.wall_time + b.build_time}
