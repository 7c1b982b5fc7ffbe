"""Why Theorem 2 (Eq. (22)) and Theorem 3 (Eqs. (27)-(28)) as printed cannot hold, from the plant's arrays.

w = sum_i dPtie_i satisfies w^T (A + Delta A) = 0 and w^T B = 0 (the conserved tie-line mode,
``model.conserved_tie_mode``). With Delta A Z in Omega_11 (the variant ``as_printed``), for
every Z and M_1 (and so for M_1 = K Z with any fixed K)

    w^T Omega_11 w = w^T He((A + Delta A) Z - B M_1) w = 2 w^T (A + Delta A) Z w - 2 w^T B M_1 w = 0,

so (w, 0, ..., 0)^T Omega (w, 0, ..., 0) = 0 and Omega < 0 is impossible; with b_1 < 0 the right
strip of Eq. (28) is impossible too: w^T (Omega_11 - 2 b_1 Z) w = -2 b_1 w^T Z w > 0. Only
Omega_11 takes part, and it needs A + Delta A and B alone, so this module computes it from the
plant's blocks (``omega11``) instead of building the whole Omega through the LMI code; it sits
beside the plant so that the verification and the synthesis both read it from below.
"""
from __future__ import annotations

import numpy as np

from ..model.plant import Plant, block_diagonal, conserved_tie_mode


def omega11(Ai, Bi, Z, M1, dA=None) -> np.ndarray:
    """Omega_11 of Eq. (22): He(diag(A_i Z_i - B_i M_1i) + Delta A Z), or without Delta A Z for ``dA=None``.

    Z, M1: per-area blocks. The sums and products are those of ``omega.lmis`` on numpy blocks, in
    the same order, so the two give the same bits (and the written obstruction the same digits).

    Parameters
    ----------
    Ai, Bi : sequence of numpy.ndarray
        Per-area A_i (n_i x n_i) and B_i (n_i x m_i) of Eq. (1).
    Z : sequence of numpy.ndarray
        Per-area Z_i (n_i x n_i, symmetric).
    M1 : sequence of numpy.ndarray
        Per-area M_1i (m_i x n_i).
    dA : numpy.ndarray, optional
        (n x n) Delta A; None leaves Delta A Z out.

    Returns
    -------
    numpy.ndarray
        (n x n) symmetric Omega_11.
    """
    X = block_diagonal([Ai[i] @ Z[i] - Bi[i] @ M1[i] for i in range(len(Ai))])
    if dA is not None:
        X = X + dA @ block_diagonal(Z)
    return X + X.T


def structural_obstruction(plant: Plant, b1=None, delta_a: bool = True, rng_seed: int = 0, draws: int = 5) -> dict:
    """w^T Omega_11 w and w^T (Omega_11 - 2 b_1 Z) w at random Z > 0, M_1 (as printed: 0 and > 0).

    w is the conserved mode from the left null space of [A + Delta A, B]
    (computed, not assumed). Returns the largest |w^T Omega_11 w| / (||Omega_11|| ||w||^2)
    over the draws and, for Theorem 3 (``b1``: the right edge b_1i of each area's control
    strip), the smallest w^T (Omega_11 - 2 b_1 Z) w.
    Omega < 0 needs w_e^T Omega w_e < 0 for w_e = (w, 0, ..., 0), so a zero
    quadratic form for every draw is the reason the LMI cannot be feasible
    (it is an identity in Z, M_1; the draws only confirm the algebra numerically).
    ``delta_a=False``: Omega_11 without Delta A Z (the other variants), where the form is not
    zero, so the measurement can fail; the strip is then not measured (None).

    Parameters
    ----------
    plant : Plant
        The plant (A_i, B_i, dA).
    b1 : sequence of float, optional
        Right edge b_1i (1/s) of each area's control strip (Theorem 3); None: Theorem 2, no strip.
    delta_a : bool, optional
        Keep Delta A Z in Omega_11 (the ``as_printed`` variant; default True).
    rng_seed : int, optional
        Seed of the random draws of Z_i and M_1i.
    draws : int, optional
        Number of random (Z, M_1) draws.

    Returns
    -------
    dict
        {"w": the conserved vector (list of n floats), "max_rel_wT_Omega11_w": float,
        "min_wT_strip_right_w": float or None, "draws": int}.
    """
    W = conserved_tie_mode(plant)
    w = W[:, 0]
    rng = np.random.default_rng(rng_seed)
    rel, strip = [], []
    for _ in range(draws):
        Z = []
        for a in plant.Ai:
            G = rng.standard_normal((a.shape[0], a.shape[0]))
            Z.append(G @ G.T + 0.1 * np.eye(a.shape[0]))
        M1 = [rng.standard_normal((b.shape[1], b.shape[0])) for b in plant.Bi]
        O11 = omega11(plant.Ai, plant.Bi, Z, M1, plant.dA if delta_a else None)
        rel.append(abs(w @ O11 @ w) / (np.linalg.norm(O11, 2) * (w @ w)))
        if b1 is not None and delta_a:
            b = block_diagonal([float(bi) * np.eye(a.shape[0]) for bi, a in zip(b1, plant.Ai)])
            strip.append(float(w @ (O11 - 2 * b @ block_diagonal(Z)) @ w))
    return {"w": w.tolist(), "max_rel_wT_Omega11_w": float(max(rel)),
            "min_wT_strip_right_w": float(min(strip)) if strip else None, "draws": draws}


def structural_infeasibility(A: np.ndarray, B: np.ndarray, tol: float = 1e-12) -> dict | None:
    """w != 0 with w^T [A, B] = 0, the algebraic reason Omega < 0 cannot hold, or None.

    A is the drift of Omega_11 = He(A Z - B M_1): A + Delta A when Omega_11 keeps Delta A Z
    (``as_printed``). If w^T [A + Delta A, B] = 0 for some w != 0 (the conserved sum of
    tie-line deviations), then w^T Omega_11 w = 0 for *every* Z, M_1 (module docstring),
    and Omega < 0 is impossible. w is computed as the left null space of [A, B] (relative
    residual <= tol), not assumed. Returns {"w", "residual"} or None (no such w).

    Parameters
    ----------
    A : numpy.ndarray
        (n x n) drift of Omega_11 (A + Delta A for ``as_printed``).
    B : numpy.ndarray
        (n x m) input matrix.
    tol : float, optional
        Largest accepted ||w^T [A, B]|| / ||[A, B]||.

    Returns
    -------
    dict or None
        {"w": list of n floats (unit norm), "residual": float}, or None when [A, B] has no left
        null vector within ``tol``.
    """
    from scipy.linalg import null_space

    M = np.hstack([A, B])
    W = null_space(M.T, rcond=1e-10)
    if W.shape[1] == 0:
        return None
    w = W[:, 0]
    res = float(np.linalg.norm(w @ M) / np.linalg.norm(M))
    if res > tol:
        return None
    return {"w": w.tolist(), "residual": res}
