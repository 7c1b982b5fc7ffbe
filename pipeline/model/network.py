"""The tie-line network of the plant, Eq. (1), as a graph: what ``pipeline.synthesis.dissipative`` needs of it.

With y = (dPtie_1, ..., dPtie_N) (pu) and df = (df_1, ..., df_N) (Hz), the tie-line rows of
Eq. (1) read

    y' = 2 pi L_T df,      L_T = diag(s) - T,  s_i = sum_j T_ij   (pu/rad; L_T a weighted Laplacian),

because A_i carries 2 pi s_i at (dPtie_i, df_i) and Delta A_ij carries -2 pi T_ij there. The
conserved mode is 1^T y (1^T L_T = 0): ``model.conserved_tie_mode``. Two facts are used by
``pipeline.synthesis.dissipative``:

* Network storage. On 1^T y = 0, d/dt (y^T L_T^+ y / (4 pi)) = y^T L_T^+ L_T df = y^T df
  (L_T^+ L_T is the projector on 1-perp), a sum of per-area products y_i df_i. For the decay
  strips, y^T L_T^+ y <= |y|^2 / lambda_2 on 1-perp (``algebraic_connectivity``).
* Neighbour signal. (Delta A x)_i = -v_i e_tie with v_i = 2 pi sum_j T_ij df_j (the neighbours'
  frequencies, the observer's unknown input). By Cauchy-Schwarz with the weights T_ij >= 0,
  v_i^2 <= (2 pi)^2 s_i sum_j T_ij df_j^2, so sum_i v_i^2 <= sum_j ahat_j df_j^2 with
  ahat_j = (2 pi)^2 sum_i T_ij s_i (``neighbour_bound``): a diagonal bound of
  (2 pi)^2 T^T T, which is what makes the certificate split into one LMI per area.
"""
from __future__ import annotations

import numpy as np


def laplacian(T: np.ndarray) -> np.ndarray:
    """L_T = diag(sum_j T_ij) - T (pu/rad) of a symmetric tie-line matrix with zero diagonal.

    Parameters
    ----------
    T : array_like
        (N x N) tie-line synchronising coefficients T_ij (pu/rad), symmetric, zero diagonal.

    Returns
    -------
    numpy.ndarray
        (N x N) weighted Laplacian L_T (pu/rad).
    """
    T = np.asarray(T, dtype=float)
    return np.diag(T.sum(axis=1)) - T


def algebraic_connectivity(T: np.ndarray) -> float:
    """lambda_2(L_T) (pu/rad), the second smallest eigenvalue: positive iff the network is connected.

    Parameters
    ----------
    T : array_like
        (N x N) tie-line table (pu/rad).

    Returns
    -------
    float
        lambda_2(L_T) (pu/rad); 0.0 for a single area.
    """
    ev = np.linalg.eigvalsh(laplacian(T))
    return float(ev[1]) if len(ev) > 1 else 0.0


def neighbour_bound(T: np.ndarray) -> np.ndarray:
    """ahat_j = (2 pi)^2 sum_i T_ij s_i, s_i = sum_k T_ik ((pu/rad)^2 rad^2 = pu^2).

    sum_i v_i^2 <= sum_j ahat_j df_j^2 for v = 2 pi T df (module docstring): the diagonal
    majorant of (2 pi)^2 T^T T by Cauchy-Schwarz. ``bound_gap`` says how tight it is.

    Parameters
    ----------
    T : array_like
        (N x N) tie-line table (pu/rad).

    Returns
    -------
    numpy.ndarray
        (N,) ahat_j ((pu/rad)^2 rad^2 = pu^2, as above).
    """
    T = np.asarray(T, dtype=float)
    return (2 * np.pi) ** 2 * (T.T @ T.sum(axis=1))


def bound_gap(T: np.ndarray) -> float:
    """max_j ahat_j / lambda_max((2 pi)^2 T^T T) >= 1: the price of the diagonal bound (1 = exact).

    Parameters
    ----------
    T : array_like
        (N x N) tie-line table (pu/rad).

    Returns
    -------
    float
        The ratio (dimensionless); 1.0 when T = 0.
    """
    T = np.asarray(T, dtype=float)
    lam = float(np.linalg.eigvalsh((2 * np.pi) ** 2 * T.T @ T).max())
    return float(neighbour_bound(T).max() / lam) if lam > 0 else 1.0


def connected(T: np.ndarray) -> bool:
    """Whether the tie-line graph is connected (lambda_2 > 0 up to round-off).

    Parameters
    ----------
    T : array_like
        (N x N) tie-line table (pu/rad).

    Returns
    -------
    bool
        True for one area, else lambda_2(L_T) > 1e-12 max(1, max |T_ij|).
    """
    T = np.asarray(T, dtype=float)
    if T.shape[0] == 1:
        return True
    return algebraic_connectivity(T) > 1e-12 * max(1.0, float(np.abs(T).max()))


def reduced_basis(W: np.ndarray) -> np.ndarray:
    """Orthonormal V with V^T W = 0 and [V W] square: coordinates of the invariant subspace
    {x : W^T x = 0} on which the trajectories of Eq. (14) from rest stay (W the conserved
    left null vectors, ``model.conserved_tie_mode``).

    Parameters
    ----------
    W : array_like
        (n x k) conserved left null vectors (orthonormal columns).

    Returns
    -------
    numpy.ndarray
        (n x (n - k)) orthonormal basis V of {x : W^T x = 0}.
    """
    from scipy.linalg import null_space

    return null_space(np.asarray(W, dtype=float).T)
