"""A sound certificate of the true loop, Eq. (14) with Delta A in both equations, one LMI per area.

Why. As printed, Theorem 2's LMI (22) and Theorem 3's LMIs (27)-(29) are infeasible for this plant: the sum of the tie-line deviations is conserved (``model.conserved_tie_mode``), so no
Lyapunov function on the whole state can decrease. The variants of ``pipeline.lmi.variants`` that are
feasible certify simplified loops (Delta A dropped from the state equation, or altogether). This
module certifies Eq. (14) itself, on the invariant subspace S = {(x, e) : w^T x = 0} on which every
trajectory from rest stays (w^T x' = 0 identically: w^T (A + Delta A) = 0, w^T B = 0, w^T F = 0).

Derivation. Per area i, zeta_i = (x_i, e_i) (10 states) obeys Eq. (14) restricted to the area:

    zeta_i' = A_cl,i zeta_i + G_i v_i + F_cl,i d_i,    z_i = Cx_i x_i + Ce_i e_i,
    A_cl,i = [[A_i - B_i K_i, B_i K_i], [0, Psi_i A_i - L_i1 C_i]],   G_i = [-e_tie; -Psi_i e_tie],
    F_cl,i = [F_i; Psi_i F_i],     v_i = 2 pi sum_j T_ij df_j,

since (Delta A x)_i = -v_i e_tie enters x_i' and, through Psi_i, e_i' (Eq. (10)); A_i keeps its own
2 pi s_i df_i in the tie-line row. (C_x, C_e must be block diagonal: the case file's named
choices are.) Storage, with y = (dPtie_i)_i and L_T the network Laplacian (``pipeline.model.network``):

    V = sum_i zeta_i^T P_i zeta_i + (c / 4 pi) y^T L_T^+ y,    P_i > 0, c >= 0.

On S, d/dt (c/4pi) y^T L_T^+ y = c sum_i y_i df_i (network storage: lossless, per-area products),
and sum_i beta v_i^2 <= sum_i beta ahat_i df_i^2 (Cauchy-Schwarz, ``network.neighbour_bound``).
So if for every area (rows zeta_i, v_i, d_i)

    Lambda_i = [[He(P_i A_cl,i) + Cc_i^T Cc_i + (c/2) He(E_df E_tie^T) + beta ahat_i E_df E_df^T,
                 P_i G_i, P_i F_cl,i],
                [*, -beta, 0],
                [*, *, -gamma^2 I]]  <=  -delta N_i,    N_i = diag(P_i, beta, gamma^2 I),

(E_df, E_tie the unit vectors of df_i, dPtie_i in zeta_i; Cc_i = [Cx_i, Ce_i]) then summing the
quadratic forms of Lambda_i over the areas gives, on S,

    V' + |z_c|^2 - gamma^2 |d|^2 <= sum_i (beta v_i^2 - beta ahat_i df_i^2) - delta (V_areas ...) <= -delta V_areas,

so the reduced loop is exponentially stable and ||G_{z_c d}||_inf < gamma: every non-conserved
eigenvalue of Eq. (14) lies in the open left half-plane (V > 0 on S). The areas are coupled only
through the two scalars c (network storage) and beta (the neighbour signal's weight); with them
fixed, the certificate is N independent one-area LMIs. The margin delta is in the certificate's
own coordinates (a decay margin in 1/s: V' <= -delta V at d = 0), so it means the same whatever
coordinates a solver uses; ``recheck_certificate`` measures it as the largest generalized eigenvalue of
(Lambda_i, N_i).

Theorem 3's strips (Section 3.3, the implied reading: the control system matrix A - BK + Delta A
of Eq. (13) without the conserved mode, and the observer matrices Phi_i):
* control, right half Re < b: R > 0 on S's x-part with He(R A_r) - 2 b R <= -delta R, where
  A_r = V^T (A + Delta A - B K) V (V an orthonormal basis of w-perp, ``network.reduced_basis``);
  left half Re > a: -He(S A_r) + 2 a S <= -delta S. One Lyapunov matrix per half (each half alone
  proves its bound, Lemma 1 of the paper with two matrices instead of one: a relaxation, not a
  change of the claim). These couple the areas (R is n-1 x n-1), so a case with strips is solved
  jointly; without strips the certificate is per area.
* observer, per area (Phi is block diagonal, so per area is global): He(O_i Phi_i) - 2 b_2 O_i
  <= -delta O_i and -He(U_i Phi_i) + 2 a_2 U_i <= -delta U_i.
A decay bound on the observers alone (Re lambda(Phi_i) < -alpha) is the right half with b_2 = -alpha.

The two readings above are of the blocks. The true loop Eq. (14) is not block triangular (Delta A enters
the error equation as Psi Delta A x), so its eigenvalues are not the blocks' (measured on main 52e2b91:
nine Case 2 front designs with both block readings met had a true-loop eigenvalue at Re = -0.92). So a
Theorem 3 case carries two more readings, each one more region of the same kind:
* per area, the control strip on A_i - B_i K_i (the per-area reading of Eq. (13)): Y_i right, Yl_i left;
* the true loop: every non-conserved eigenvalue of Eq. (14) in the union of the two strips,
  min(a_1, a_2) < Re < max(b_1, b_2) (Case 2: -40 < Re < -1), on the invariant subspace w^T x = 0,
  i.e. A_l = V_l^T A_cl V_l with V_l = diag(V, I_n) (``true_loop_reduced``): X right, Xl left. The union
  is the reading adopted because the true loop's eigenvalues no longer split into a controller and an
  observer set; the stricter reading that tracks each eigenvalue from its block as Delta A is scaled
  from 0 to 1 is not implemented.
The right halves are LMIs of the synthesis; the left halves, like the block readings' left halves, are
certified per point by a Lyapunov equation (``ica_certify.left_halves``).

Everything is written with the arithmetic common to numpy arrays and ``affine.Affine``
(pipeline.lmi.affine; +, -, scalar *, constant @, .T, ``bmat``: ``blockmat.bmat``), so the
same functions build a solver's constraints and the numpy re-check. The products
P_i A_cl,i(K_i, L_i1), R A_r(K), O_i Phi_i(L_i1) are bilinear; ``ica`` replaces each by an inner
convex approximation (Young's inequality), which implies the exact LMI.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

N_AREA = 5
I_DF, I_TIE = 0, 3


@dataclass(frozen=True)
class AreaData:
    """One area's matrices of Eq. (1) and (10) and its output blocks; ``ahat`` = ``network.neighbour_bound``.

    Parameters
    ----------
    A, B, C, F : numpy.ndarray
        A_i (5 x 5), B_i (5 x 1), C_i (3 x 5), F_i (5 x 1).
    Psi : numpy.ndarray
        (5 x 5) I - H_i C_i.
    Cx, Ce : numpy.ndarray
        (5 x 5) area i's diagonal blocks of C_x and C_e.
    ahat : float
        ahat_i of the neighbour bound (pu^2, ``network.neighbour_bound``).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    F: np.ndarray
    Psi: np.ndarray
    Cx: np.ndarray
    Ce: np.ndarray
    ahat: float

    @property
    def A0(self) -> np.ndarray:
        """A_cl,i with K_i = 0, L_i1 = 0: diag(A_i, Psi_i A_i)."""
        return _bd(self.A, self.Psi @ self.A)

    @property
    def W(self) -> np.ndarray:
        """A_cl,i = A0 + W Theta(K_i, L_i1) (``theta``): W = diag(B_i, I)."""
        return _bd(self.B, np.eye(N_AREA))

    @property
    def G(self) -> np.ndarray:
        e = np.zeros((N_AREA, 1))
        e[I_TIE] = 1.0
        return np.vstack([-e, -self.Psi @ e])

    @property
    def Fcl(self) -> np.ndarray:
        return np.vstack([self.F, self.Psi @ self.F])

    @property
    def Cc(self) -> np.ndarray:
        return np.hstack([self.Cx, self.Ce])

    @property
    def q(self) -> int:
        return self.F.shape[1]


def _bd(*mats) -> np.ndarray:
    r = sum(m.shape[0] for m in mats)
    c = sum(m.shape[1] for m in mats)
    out = np.zeros((r, c))
    i = j = 0
    for m in mats:
        out[i:i + m.shape[0], j:j + m.shape[1]] = m
        i, j = i + m.shape[0], j + m.shape[1]
    return out


def unit(n: int, k: int) -> np.ndarray:
    e = np.zeros((n, 1))
    e[k] = 1.0
    return e


E_DF, E_TIE = unit(2 * N_AREA, I_DF), unit(2 * N_AREA, I_TIE)


def theta(ad: AreaData, K, L1, bmat=np.block):
    """Theta(K_i, L_i1) = [[-K_i, K_i], [0, -L_i1 C_i]] (6 x 10), affine in the gains: A_cl,i = A0 + W Theta.

    Parameters
    ----------
    ad : AreaData
        The area.
    K, L1 : matrix expression
        K_i (1 x 5), L_i1 (5 x 3).
    bmat : callable, optional
        Block assembler (default ``np.block``).

    Returns
    -------
    matrix expression or None
        (6 x 10) Theta; None for an area without inputs.
    """
    m = ad.B.shape[1]
    return bmat([[-K, K], [np.zeros((N_AREA, N_AREA)), -(L1 @ ad.C)]]) if m else None


def a_cl(ad: AreaData, K, L1) -> np.ndarray:
    """A_cl,i of the module docstring (numpy).

    Parameters
    ----------
    ad : AreaData
        The area.
    K, L1 : array_like
        K_i (1 x 5), L_i1 (5 x 3).

    Returns
    -------
    numpy.ndarray
        (10 x 10) A_cl,i, states (x_i, e_i) (eigenvalues in 1/s).
    """
    return ad.A0 + ad.W @ theta(ad, np.asarray(K), np.asarray(L1))


def hinf_lambda(ad: AreaData, P, PA, c: float, beta, g2, bmat=np.block):
    """(Lambda_i, N_i) of the module docstring with He(P_i A_cl,i) = He(PA): PA the exact product
    (the re-check) or its linearisation (``ica``). Written for numpy and ``affine.Affine`` alike.

    Parameters
    ----------
    ad : AreaData
        The area.
    P : matrix expression
        (10 x 10) P_i.
    PA : matrix expression
        (10 x 10) P_i A_cl,i or its linearisation.
    c : scalar
        Network-storage multiplier.
    beta : scalar
        Weight of the neighbour signal v_i^2.
    g2 : scalar
        gamma^2.
    bmat : callable, optional
        Block assembler (default ``np.block``).

    Returns
    -------
    Lam : matrix expression
        (11 + q_i) square Lambda_i, rows (zeta_i, v_i, d_i).
    N : matrix expression
        diag(P_i, beta, gamma^2 I), the same size.
    """
    q = ad.q
    n2 = 2 * N_AREA
    top = (PA + PA.T + ad.Cc.T @ ad.Cc + (c / 2.0) * (E_DF @ E_TIE.T + E_TIE @ E_DF.T)
           + (beta * ad.ahat) * (E_DF @ E_DF.T))
    PG, PF = P @ ad.G, P @ ad.Fcl
    Lam = bmat([[top, PG, PF], [PG.T, -beta * np.eye(1), np.zeros((1, q))],
                [PF.T, np.zeros((q, 1)), -(g2 * np.eye(q))]])
    N = bmat([[P, np.zeros((n2, 1)), np.zeros((n2, q))],
              [np.zeros((1, n2)), beta * np.eye(1), np.zeros((1, q))],
              [np.zeros((q, n2)), np.zeros((q, 1)), g2 * np.eye(q)]])
    return Lam, N


def hinf_pencil(ad: AreaData, P, K, L1, c: float, beta: float, g2: float) -> tuple[np.ndarray, np.ndarray]:
    """(Lambda_i, N_i) at a point, numpy: the certificate holds with margin mu when Lambda_i <= mu N_i.

    Parameters
    ----------
    ad : AreaData
        The area.
    P : numpy.ndarray
        (10 x 10) P_i.
    K, L1 : numpy.ndarray
        K_i (1 x 5), L_i1 (5 x 3).
    c, beta : float
        The multipliers.
    g2 : float
        gamma^2.

    Returns
    -------
    Lam, N : numpy.ndarray
        (11 + q_i) square each (``hinf_lambda``).
    """
    return hinf_lambda(ad, P, P @ a_cl(ad, K, L1), c, beta, g2)


def strip_half(X, XA, bound: float, right: bool):
    """One half of Lemma 1 with He(X M) = He(XA): right He(XA) - 2 b X (Re < b), left -He(XA) + 2 a X
    (Re > a); its N is X itself.

    Parameters
    ----------
    X : matrix expression
        (k x k) Lyapunov matrix.
    XA : matrix expression
        (k x k) X M (or its linearisation).
    bound : float
        b (right half) or a (left half), 1/s.
    right : bool
        Which half.

    Returns
    -------
    matrix expression
        (k x k) the half, <= -delta X required.
    """
    return ((XA + XA.T) - 2 * bound * X) if right else (-(XA + XA.T) + 2 * bound * X)


def strip_pencils(M: np.ndarray, R, S, a, b) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """Both halves of Lemma 1 for a matrix M, each with its own Lyapunov matrix (None: that half is
    not imposed): [(name, L, N)].

    Parameters
    ----------
    M : numpy.ndarray
        (k x k) the matrix (Phi_i or A_r).
    R, S : numpy.ndarray or None
        Lyapunov matrices of the right and left halves.
    a, b : float
        The strip's edges (1/s).

    Returns
    -------
    list of tuple
        ("right" / "left", L, N), with N = R or S.
    """
    out = []
    if R is not None:
        out.append(("right", strip_half(R, R @ M, b, True), R))
    if S is not None:
        out.append(("left", strip_half(S, S @ M, a, False), S))
    return out


def global_controller_reduced(plant, K: list, V: np.ndarray) -> np.ndarray:
    """A_r = V^T (A + Delta A - B K) V: the control system matrix of Eq. (13) on w-perp.

    Parameters
    ----------
    plant : Plant
        The plant.
    K : list of numpy.ndarray
        K_i (1 x 5).
    V : numpy.ndarray
        (n x (n - 1)) orthonormal basis of w-perp.

    Returns
    -------
    numpy.ndarray
        ((n - 1) x (n - 1)) A_r.
    """
    from ..model.plant import block_diagonal

    return V.T @ (plant.A + plant.dA - plant.B @ block_diagonal([np.atleast_2d(k) for k in K])) @ V


def true_loop_affine(plant, areas: list[AreaData], V: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The true loop Eq. (14) on its invariant subspace w^T x = 0, affine in the gains:
    A_l(K, L1) = A_f + G Theta F with Theta = diag(K_1, ..., K_N, L_11, ..., L_N1).

    A_cl = [[A + Delta A - B K, B K], [Psi Delta A, Psi A - L1 C]] (``closedloop.composite``) is
    [[A + Delta A, 0], [Psi Delta A, Psi A]] + [[-B, 0], [0, -I]] diag(K, L1) [[I, -I], [0, C]]; w^T x is
    conserved ([w; 0] is a left eigenvector for the eigenvalue 0: w^T (A + Delta A) = 0, w^T B = 0), so
    range(V_l), V_l = diag(V, I_n), is invariant and A_l = V_l^T A_cl V_l carries every other eigenvalue.

    Parameters
    ----------
    plant : Plant
        The plant (A, Delta A, B, C block by area).
    areas : list of AreaData
        The areas (their Psi_i).
    V : numpy.ndarray
        (n x (n - 1)) orthonormal basis of w-perp (``network.reduced_basis``).

    Returns
    -------
    A_f : numpy.ndarray
        ((2 n - 1) x (2 n - 1)), 1/s.
    G : numpy.ndarray
        ((2 n - 1) x (N + n)).
    F : numpy.ndarray
        ((n + n_y) x (2 n - 1)), n_y the number of measurements.
    """
    n = plant.A.shape[0]
    Psi = _bd(*[ad.Psi for ad in areas])
    ny = plant.C.shape[0]
    Af = np.block([[plant.A + plant.dA, np.zeros((n, n))], [Psi @ plant.dA, Psi @ plant.A]])
    E = _bd(-plant.B, -np.eye(n))
    F = np.block([[np.eye(n), -np.eye(n)], [np.zeros((ny, n)), plant.C]])
    Vl = _bd(V, np.eye(n))
    return Vl.T @ Af @ Vl, Vl.T @ E, F @ Vl


def theta_loop(K: list, L1: list) -> np.ndarray:
    """Theta = diag(K_1, ..., K_N, L_11, ..., L_N1) of ``true_loop_affine`` (numpy)."""
    return _bd(*[np.atleast_2d(np.asarray(k, dtype=float)) for k in K], *[np.asarray(m, dtype=float) for m in L1])


def true_loop_reduced(plant, areas: list[AreaData], K: list, L1: list, V: np.ndarray) -> np.ndarray:
    """A_l = V_l^T A_cl V_l: the true loop Eq. (14) less its conserved mode (``true_loop_affine``).

    Parameters
    ----------
    plant : Plant
        The plant.
    areas : list of AreaData
        The areas (Psi_i).
    K, L1 : list of numpy.ndarray
        K_i (1 x 5), L_i1 (5 x 3).
    V : numpy.ndarray
        (n x (n - 1)) orthonormal basis of w-perp.

    Returns
    -------
    numpy.ndarray
        ((2 n - 1) x (2 n - 1)), 1/s.
    """
    Af, G, F = true_loop_affine(plant, areas, V)
    return Af + G @ theta_loop(K, L1) @ F


def _cond(N) -> float:
    return float(np.linalg.cond((np.asarray(N) + np.asarray(N).T) / 2))


def margin(L: np.ndarray, N: np.ndarray) -> float:
    """Largest generalized eigenvalue mu of (L, N), N > 0: L <= mu N, the margin in the certificate's
    own coordinates. +inf when N is not positive definite (no certificate).

    Parameters
    ----------
    L : numpy.ndarray
        (k x k) the LMI (symmetrised here).
    N : numpy.ndarray
        (k x k) its normalisation (symmetrised here).

    Returns
    -------
    float
        mu (1/s for the decay margin of the H-infinity LMIs, see the module docstring), or inf.
    """
    L = (L + L.T) / 2
    N = (N + N.T) / 2
    try:
        R = np.linalg.cholesky(N)
    except np.linalg.LinAlgError:
        return float("inf")
    Ri = np.linalg.solve(R, np.eye(len(R)))
    return float(np.linalg.eigvalsh(Ri @ L @ Ri.T).max())


@dataclass(frozen=True)
class Certificate:
    """A point of the certificate: per-area P_i (10 x 10) and observer O_i / U_i, the global R / S,
    the scalars; gains K_i, L_i1. Every array is numpy.

    Parameters
    ----------
    K, L1 : tuple of numpy.ndarray
        K_i (1 x 5), L_i1 (5 x 3).
    P : tuple of numpy.ndarray
        (10 x 10) P_i.
    c, beta : float
        Network-storage multiplier and neighbour weight.
    gamma : float
        The H-infinity bound certified.
    O, U : tuple of numpy.ndarray, optional
        (5 x 5) per area: observer right / left strip halves.
    R, S : numpy.ndarray, optional
        ((n - 1) x (n - 1)) control strip right / left halves, on w-perp.
    Y, Yl : tuple of numpy.ndarray, optional
        (5 x 5) per area: the control strip's right / left halves on A_i - B_i K_i.
    X, Xl : numpy.ndarray, optional
        ((2 n - 1) x (2 n - 1)) the true loop's region, right / left halves (``true_loop_reduced``).
    """

    K: tuple
    L1: tuple
    P: tuple
    c: float
    beta: float
    gamma: float
    O: tuple | None = None       # observer right half (decay / strip), per area
    U: tuple | None = None       # observer left half, per area
    R: np.ndarray | None = None  # control right half, on w-perp
    S: np.ndarray | None = None  # control left half, on w-perp
    Y: tuple | None = None       # per-area control right half (A_i - B_i K_i), per area
    Yl: tuple | None = None      # per-area control left half, per area
    X: np.ndarray | None = None  # true-loop right half, on w-perp x R^n
    Xl: np.ndarray | None = None  # true-loop left half


def recheck_certificate(areas: list[AreaData], cert: Certificate, plant=None, V=None, control=None, observer=None,
                        area_control=None, loop=None) -> dict:
    """Every LMI of the certificate recomputed with numpy: {name: {"margin": mu, "size": n}}.

    mu is the largest generalized eigenvalue of (Lambda, N) (``margin``): the certificate proves
    Eq. (14) on S with ||G_zd|| < gamma when every mu < 0 (``certified``). ``control`` (a, b) and
    ``observer`` (a, b) are the strips (None: none), ``plant`` and ``V`` for the control strip.

    Parameters
    ----------
    areas : list of AreaData
        The areas.
    cert : Certificate
        The point.
    plant : Plant, optional
        The plant (control strip only).
    V : numpy.ndarray, optional
        (n x (n - 1)) basis of w-perp (``network.reduced_basis``; control strip only).
    control : tuple, optional
        (a, b) of the control strip (1/s; a or b None: that half is not checked).
    observer : tuple, optional
        (a, b) of the observer strip (1/s).
    area_control : tuple, optional
        (a, b) of the control strip on each A_i - B_i K_i (1/s).
    loop : tuple, optional
        (a, b) of the true loop's region (1/s; ``true_loop_reduced``, ``plant`` and ``V`` needed).

    Returns
    -------
    dict of str to dict
        {"hinf_<i>": {"margin", "size", "cond_P"}, "observer_right_<i>", "observer_left_<i>",
        "control_right", "control_left", "area_control_right_<i>", "area_control_left_<i>",
        "loop_right", "loop_left": {"margin", "size", "cond"}, "scalars": {"margin", "size"}};
        i numbered from 1.
    """
    out = {}
    g2 = cert.gamma ** 2
    for i, ad in enumerate(areas):
        L, N = hinf_pencil(ad, cert.P[i], cert.K[i], cert.L1[i], cert.c, cert.beta, g2)
        out[f"hinf_{i + 1}"] = {"margin": margin(L, N), "size": L.shape[0],
                                "cond_P": float(np.linalg.cond(cert.P[i]))}
        if observer is not None:
            Phi = ad.Psi @ ad.A - np.asarray(cert.L1[i]) @ ad.C
            for name, Lh, Nh in strip_pencils(Phi, None if cert.O is None else cert.O[i],
                                              None if cert.U is None else cert.U[i], *observer):
                out[f"observer_{name}_{i + 1}"] = {"margin": margin(Lh, Nh), "size": Lh.shape[0]}
    if control is not None:
        A_r = global_controller_reduced(plant, list(cert.K), V)
        for name, Lh, Nh in strip_pencils(A_r, cert.R, cert.S, *control):
            out[f"control_{name}"] = {"margin": margin(Lh, Nh), "size": Lh.shape[0], "cond": _cond(Nh)}
    if area_control is not None:
        for i, ad in enumerate(areas):
            M = ad.A - ad.B @ np.atleast_2d(cert.K[i])
            for name, Lh, Nh in strip_pencils(M, None if cert.Y is None else cert.Y[i],
                                              None if cert.Yl is None else cert.Yl[i], *area_control):
                out[f"area_control_{name}_{i + 1}"] = {"margin": margin(Lh, Nh), "size": Lh.shape[0],
                                                       "cond": _cond(Nh)}
    if loop is not None:
        A_l = true_loop_reduced(plant, areas, list(cert.K), list(cert.L1), V)
        for name, Lh, Nh in strip_pencils(A_l, cert.X, cert.Xl, *loop):
            out[f"loop_{name}"] = {"margin": margin(Lh, Nh), "size": Lh.shape[0], "cond": _cond(Nh)}
    out["scalars"] = {"margin": -min(cert.c, cert.beta) if min(cert.c, cert.beta) < 0 else -1.0, "size": 0}
    return out


def certified(checks: dict, delta: float) -> tuple[bool, str]:
    """Every margin mu <= -delta / 2 (half the margin the solve imposed, as ``lmi.certified``: the
    solver meets its constraints only to its tolerance). Returns (passed, first failure).

    Parameters
    ----------
    checks : dict
        ``recheck_certificate``'s records.
    delta : float
        The solve's margin.

    Returns
    -------
    passed : bool
    reason : str
        The first failure ("" when passed).
    """
    for name, c in checks.items():
        if not c["margin"] <= -delta / 2:
            return False, f"{name}: recomputed margin {c['margin']:.3e} > -{delta / 2:.1e}"
    return True, ""


def area_data(plant, case_Cx: np.ndarray, case_Ce: np.ndarray, T: np.ndarray) -> list[AreaData]:
    """AreaData of every area from the plant and the full C_x, C_e (which must be block diagonal).

    Parameters
    ----------
    plant : Plant
        The plant.
    case_Cx, case_Ce : numpy.ndarray
        (5 N x 5 N) block-diagonal output matrices.
    T : numpy.ndarray
        (N x N) tie-line table (pu/rad).

    Returns
    -------
    list of AreaData

    Raises
    ------
    ValueError
        If C_x or C_e has another number of rows or is not block diagonal.
    """
    from ..model.network import neighbour_bound
    from ..model.observer import decoupling_H, psi

    n = N_AREA
    N = plant.n_areas
    for name, M in (("C_x", case_Cx), ("C_e", case_Ce)):
        if M.shape[0] != n * N:
            raise ValueError(f"{name} has {M.shape[0]} rows: the per-area certificate needs one row block per area "
                             f"({n * N} rows, block diagonal)")
        off = M.copy()
        for i in range(N):
            off[n * i:n * (i + 1), n * i:n * (i + 1)] = 0.0
        if np.any(off):
            raise ValueError(f"{name} is not block diagonal: z_c would couple the areas, and the per-area "
                             f"certificate needs z_c = (Cx_i x_i + Ce_i e_i)_i")
    ahat = neighbour_bound(T)
    out = []
    for i in range(N):
        sl = slice(n * i, n * (i + 1))
        A, B, C, F = plant.Ai[i], plant.Bi[i], plant.Ci[i], plant.Fi[i]
        out.append(AreaData(A=A, B=B, C=C, F=F, Psi=psi(decoupling_H(C, F), C), Cx=case_Cx[sl, sl],
                            Ce=case_Ce[sl, sl], ahat=float(ahat[i])))
    return out
