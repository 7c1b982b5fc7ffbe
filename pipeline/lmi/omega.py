"""The LMIs of Theorem 2 (Eq. (22)) and Theorem 3 (Eqs. (27)-(29)), written once for every kind of block.

Decision variables, per area i (n_i = 5, m_i = 1, p_i = 3):
Z_i = Z_i^T (n_i x n_i), Q_i = Q_i^T (n_i x n_i), M_1i (m_i x n_i), M_2i (n_i x p_i),
stacked block-diagonally so that K_i = M_1i Z_i^{-1} and L_i1 = Q_i^{-1} M_2i are
decentralised (Theorem 2, last line). Units: Z has the units of x x^T, Q of
1/(e e^T); none of the LMIs carries a physical unit of its own.

Omega (Theorem 2), 8 x 8 blocks of sizes (n, n, q, r, n, n, n, n), with n = 15,
q = 3 (one load per area), r = rows of z_c:

    Omega_11 = He(diag(A_i Z_i - B_i M_1i) + Omega_11^2),  Omega_11^2 = Delta A Z
    Omega_13 = F,  Omega_14 = Z C_x^T,  Omega_15 = (Omega_11^2)^T,  Omega_17 = B M_1
    Omega_22 = He(diag(Q_i Psi_i A_i - M_2i C_i)),  Omega_24 = C_e^T,
    Omega_26 = diag(Q_i Psi_i),  Omega_28 = I
    Omega_33 = -gamma^2 I, Omega_44 = -I, Omega_55 = -eps1 I, Omega_66 = -eps1^{-1} I,
    Omega_77 = -eps2^{-1} Z, Omega_88 = -eps2 Z.

Theorem 3 adds the strips (Lemma 1 with P_0 -> Z, Q):
    Omega_11 - 2 b_1 Z < 0,  -Omega_11 + 2 a_1 Z < 0      (Eq. (28), block-diagonal)
    Omega_22 - 2 b_2 Q < 0,  -Omega_22 + 2 a_2 Q < 0      (Eq. (29))
with a_1 = diag(a_1i) read as diag(a_1i I_{n_i}) (the paper's a_1 is N x N while
Z is n x n: the only reading that type-checks). The two halves of each
block-diagonal matrix are imposed as separate LMIs (exactly equivalent).

Which parts of Delta A a variant keeps: ``variants``. ``lmis`` takes numpy arrays, cvxpy
expressions or ``affine.Affine`` / ``sparse_affine.SparseAffine`` blocks (pipeline.lmi.affine,
pipeline.lmi.sparse_affine), so the solver's constraints and the numpy re-check are
the same arithmetic.
"""
from __future__ import annotations

import numpy as np

from . import blockmat
from ..model.plant import block_diagonal
from .spec import Spec
from .variants import Variant


def _blkdiag(mats, bmat):
    """Block-diagonal of numpy arrays, cvxpy expressions or ``affine.Affine`` / ``sparse_affine.SparseAffine``
    blocks (the last two through ``blockmat.blkdiag``)."""
    if bmat is blockmat.bmat:
        return blockmat.blkdiag(mats)
    k = len(mats)
    rows = []
    for i in range(k):
        row = []
        for j in range(k):
            row.append(mats[i] if i == j else np.zeros((mats[i].shape[0], mats[j].shape[1])))
        rows.append(row)
    return bmat(rows)


def sym_bmat(upper: dict, sizes: list[int], bmat):
    """Symmetric block matrix from its upper-triangle blocks {(i, j): X}, i <= j; others zero.

    Parameters
    ----------
    upper : dict
        {(i, j): block} for i <= j (a block given at (j, i) is used transposed).
    sizes : list of int
        The k block sizes (rows of block row i).
    bmat : callable
        Block assembler (``np.block``, ``cp.bmat`` or ``blockmat.bmat``).

    Returns
    -------
    matrix expression
        (sum(sizes) x sum(sizes)) symmetric block matrix, of the kind ``bmat`` builds.
    """
    k = len(sizes)
    rows = []
    for i in range(k):
        row = []
        for j in range(k):
            if (i, j) in upper:
                row.append(upper[(i, j)])
            elif (j, i) in upper:
                row.append(upper[(j, i)].T)
            else:
                row.append(np.zeros((sizes[i], sizes[j])))
        rows.append(row)
    return bmat(rows)


def lmis(spec: Spec, variant: Variant, Z, Q, M1, M2, bmat=np.block, g2=None) -> dict:
    """Every LMI of the problem as {name: matrix that must be < 0}.

    Z, Q, M1, M2 are lists of per-area blocks (numpy arrays, cvxpy
    expressions or ``affine.Affine`` / ``sparse_affine.SparseAffine``); ``bmat`` assembles
    blocks (``np.block``, ``cp.bmat`` or ``blockmat.bmat``). ``g2`` replaces gamma^2 in Omega_33 (a
    decision variable of the ``min_gamma`` objective); None: spec.gamma^2.
    The same code builds the solver's constraints and the numpy re-check, so
    the certificate tests the solver's arithmetic, not a second transcription.
    Names: ``Omega`` (Eq. (22)/(27)); ``strip_control_right_i`` / ``_left_i``
    (Eq. (28), the -2 b_1 Z and +2 a_1 Z halves, per area when Omega_11 is
    block-diagonal, else ``_right``/``_left`` for the whole); likewise
    ``strip_observer_*`` (Eq. (29)); ``Z_i`` and ``Q_i`` as -Z_i < 0.

    Parameters
    ----------
    spec : Spec
        The problem's data: plant blocks, gamma, eps1, eps2, C_x, C_e (r x n), strips (1/s).
    variant : Variant
        Which parts of Delta A are kept (``delta_a_in_omega11``, ``interaction_bound``).
    Z, Q : list
        Per-area Z_i, Q_i (n_i x n_i, symmetric).
    M1, M2 : list
        Per-area M_1i (m_i x n_i), M_2i (n_i x p_i).
    bmat : callable, optional
        Block assembler (default ``np.block``).
    g2 : scalar or expression, optional
        gamma^2 of Omega_33; None: spec.gamma^2.

    Returns
    -------
    dict of str to matrix
        {name: L} with L < 0 required. Omega is (6n + q + r) square with the eps1 blocks
        (``interaction_bound``), else (4n + q + r); q = number of loads. Strip LMIs are n x n
        (whole) or n_i x n_i (per area); Z_i, Q_i are n_i x n_i.
    """
    N, n = spec.N, spec.n
    q = sum(f.shape[1] for f in spec.Fi)
    r = spec.Cx.shape[0]
    Zb = _blkdiag(Z, bmat)
    AZ = [spec.Ai[i] @ Z[i] - spec.Bi[i] @ M1[i] for i in range(N)]
    X11 = _blkdiag(AZ, bmat)
    dAZ = spec.dA @ Zb
    if variant.delta_a_in_omega11:
        X11 = X11 + dAZ
    O11 = X11 + X11.T
    X22 = [Q[i] @ spec.Psii[i] @ spec.Ai[i] - M2[i] @ spec.Ci[i] for i in range(N)]
    O22_blocks = [x + x.T for x in X22]
    O22 = _blkdiag(O22_blocks, bmat)
    I = np.eye(n)
    up = {(0, 0): O11, (0, 2): block_diagonal(spec.Fi), (0, 3): Zb @ spec.Cx.T,
          (0, 6): _blkdiag([spec.Bi[i] @ M1[i] for i in range(N)], bmat),
          (1, 1): O22, (1, 3): spec.Ce.T, (1, 7): I,
          (2, 2): -(spec.gamma ** 2 if g2 is None else g2) * np.eye(q), (3, 3): -np.eye(r),
          (6, 6): -Zb / spec.eps2, (7, 7): -spec.eps2 * Zb}
    sizes = [n, n, q, r, n, n, n, n]
    if variant.interaction_bound:
        up[(0, 4)] = dAZ.T
        up[(1, 5)] = _blkdiag([Q[i] @ spec.Psii[i] for i in range(N)], bmat)
        up[(4, 4)] = -spec.eps1 * I
        up[(5, 5)] = -I / spec.eps1
    else:
        # drop blocks 5 and 6 (re-index the upper dict)
        keep = [0, 1, 2, 3, 6, 7]
        idx = {k: j for j, k in enumerate(keep)}
        up = {(idx[a], idx[b]): v for (a, b), v in up.items()}
        sizes = [sizes[k] for k in keep]
    out = {"Omega": sym_bmat(up, sizes, bmat)}
    if spec.control_strips is not None:
        if variant.delta_a_in_omega11:
            a = block_diagonal([s[0] * np.eye(z.shape[0]) for s, z in zip(spec.control_strips, spec.Ai)])
            b = block_diagonal([s[1] * np.eye(z.shape[0]) for s, z in zip(spec.control_strips, spec.Ai)])
            out["strip_control_right"] = O11 - 2 * b @ Zb
            out["strip_control_left"] = -O11 + 2 * a @ Zb
        else:
            for i in range(N):
                a, b = spec.control_strips[i]
                Oi = AZ[i] + AZ[i].T
                out[f"strip_control_right_{i + 1}"] = Oi - 2 * b * Z[i]
                out[f"strip_control_left_{i + 1}"] = -Oi + 2 * a * Z[i]
    if spec.observer_strips is not None:
        for i in range(N):
            a, b = spec.observer_strips[i]
            out[f"strip_observer_right_{i + 1}"] = O22_blocks[i] - 2 * b * Q[i]
            out[f"strip_observer_left_{i + 1}"] = -O22_blocks[i] + 2 * a * Q[i]
    for i in range(N):
        out[f"Z_{i + 1}"] = -Z[i]
        out[f"Q_{i + 1}"] = -Q[i]
    return out
