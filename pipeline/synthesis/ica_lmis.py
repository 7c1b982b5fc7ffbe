"""The certificate's LMIs as their inner convex approximation around a point (``ica``'s module
docstring), the conditioning floor of the Lyapunov matrices, and the design rule's gain bound and value."""
from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from ..lmi import sdp
from .dissipative import N_AREA, hinf_lambda, strip_half, theta, theta_loop, true_loop_affine
from .ica_problem import KAPPA_LADDER, Point, Problem, symm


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
    Young blocks. ``th`` holds the decision expressions (``affine.Affine``, from ``sdp.Program``) or,
    for the numbers at ``lin`` itself, ``lin``'s arrays (``_at``)."""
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
    if pb.area_control is not None:
        b1 = pb.area_control[1]
        for i, ad in enumerate(pb.areas):
            X, X0 = th["Y"][i], lin.Y[i]
            Th, Th0 = -th["K"][i], -np.atleast_2d(lin.K[i])
            XA = X @ ad.A + (X0 @ ad.B) @ Th + (X @ ad.B) @ Th0 - (X0 @ ad.B) @ Th0
            M = strip_half(X, XA, b1, True) + d * X
            out.append((f"area_control_right_{i + 1}",
                        _young(M, N_AREA, X @ ad.B - X0 @ ad.B, Th - Th0, _eta(X0 @ ad.B, Th0), bmat), N_AREA))
    if pb.loop is not None:
        # A_l = A_f + G Theta F (``dissipative.true_loop_affine``): the same linearisation as the control strip's
        Af, G, F = true_loop_affine(pb.plant, pb.areas, pb.V)
        nl = Af.shape[0]
        X, X0 = th["X"], lin.X
        Th = _blk(list(th["K"]) + list(th["L1"]), bmat) @ F
        Th0 = theta_loop(lin.K, lin.L1) @ F
        XA = X @ Af + (X0 @ G) @ Th + (X @ G) @ Th0 - (X0 @ G) @ Th0
        M = strip_half(X, XA, pb.loop[1], True) + d * X
        out.append(("loop_right", _young(M, nl, X @ G - X0 @ G, Th - Th0, _eta(X0 @ G, Th0), bmat), nl))
    return out


def kappa_for(X0: np.ndarray, kappa: float) -> float:
    """The conditioning floor of a strip's Lyapunov matrix in a step: the first rung of ``KAPPA_LADDER``
    at or above ``kappa`` that the linearisation point's matrix meets with a factor 2 to spare
    (lambda_min >= 2 tr / (rung n)). Why not ``kappa`` itself: the strip matrices come from Lyapunov
    equations (``ica_start.lyap``) and the physics may force them to be ill-conditioned; measured, Case 2's
    control-strip R at the start has cond 1.9e7 (A - BK + Delta A's slowest mode 0.008 inside the strip's
    edge), above kappa n = 1.4e6, so every rule step was infeasible and the design stayed at its start.
    The Lyapunov matrix of the H-inf part (P) keeps ``kappa``: the analysis that makes it meets it."""
    X0 = symm(np.asarray(X0, dtype=float))
    n = X0.shape[0]
    lo, tr = float(np.linalg.eigvalsh(X0).min()), float(np.trace(X0))
    for r in KAPPA_LADDER:
        if r >= kappa and lo >= 2.0 * tr / (r * n):
            return r
    return KAPPA_LADDER[-1]


def floor(X, n: int, kappa: float):
    """X - tr(X) / (kappa n) I >= 0: positive definite with cond(X) <= kappa n (numpy or ``Affine``)."""
    tr = np.trace(X) if isinstance(X, np.ndarray) else sdp.trace(X)
    return X - (tr * (1.0 / (kappa * n))) * np.eye(n)


def gain_bound(K, P) -> float:
    """rho_K,i = [K, -K] P^-1 [K, -K]^T: area i's controller gain measured in its Lyapunov
    metric P (the per-area gain bound the ICA caps; dimensionless for a scalar input)."""
    KK = np.hstack([K, -K])
    return float((KK @ np.linalg.solve(P, KK.T)).item())


def objective_value(pb: Problem, pt: Point) -> float:
    """The rule's value at a point: sum_i [K,-K] P^-1 [K,-K]^T + w_L sum_i ||L_i1||_F^2."""
    return float(sum(gain_bound(pt.K[i], pt.P[i]) + pb.observer_weight * float(np.sum(pt.L1[i] ** 2))
                     for i in range(len(pb.areas))))
