"""Unknown-input observer algebra of Section 3.1, Eq. (3)-(9).

Everything is per area (or, equally, for the block-diagonal composite),
since the observers are decentralised.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def decoupling_H(C: np.ndarray, F: np.ndarray) -> np.ndarray:
    """H = F [(CF)^T CF]^{-1} (CF)^T, the solution of Psi F = 0 (Eq. (9)).

    Parameters
    ----------
    C : numpy.ndarray
        (p x n) output matrix (one area: 3 x 5; or the block-diagonal composite).
    F : numpy.ndarray
        (n x q) load-disturbance matrix (one area: 5 x 1).

    Returns
    -------
    numpy.ndarray
        (n x p) decoupling gain H with (I - H C) F = 0.

    Raises
    ------
    ValueError
        If rank(C F) < rank(F) (columns of F): the load cannot be decoupled.
    """
    CF = C @ F
    if np.linalg.matrix_rank(CF) < F.shape[1]:
        raise ValueError("rank(CF) < rank(F): the load disturbance cannot be decoupled")
    return F @ np.linalg.solve(CF.T @ CF, CF.T)


def psi(H: np.ndarray, C: np.ndarray) -> np.ndarray:
    """Psi = I - H C (Eq. (5)).

    Parameters
    ----------
    H : numpy.ndarray
        (n x p) observer gain H (``decoupling_H``).
    C : numpy.ndarray
        (p x n) output matrix.

    Returns
    -------
    numpy.ndarray
        (n x n) Psi = I_n - H C.
    """
    return np.eye(C.shape[1]) - H @ C


@dataclass(frozen=True)
class ObserverGains:
    """Gains of Eq. (3) for one area, plus the L1 they were built from.

    Shapes for one area (n_i = 5 states, m_i = 1 input, p_i = 3 outputs).

    Parameters
    ----------
    H : numpy.ndarray
        (5 x 3) decoupling gain of Eq. (9) (``decoupling_H``).
    Psi : numpy.ndarray
        (5 x 5) I - H C.
    L1 : numpy.ndarray
        (5 x 3) the designed part of L (Eq. (5)).
    Phi : numpy.ndarray
        (5 x 5) observer matrix Psi A - L1 C (Eq. (6)); the paper's printed N_i.
    G : numpy.ndarray
        (5 x 1) input gain Psi B (Eq. (7)).
    L2 : numpy.ndarray
        (5 x 3) Phi H (Eq. (8)).
    L : numpy.ndarray
        (5 x 3) output-injection gain L1 + L2 of Eq. (3).
    """

    H: np.ndarray
    Psi: np.ndarray
    L1: np.ndarray
    Phi: np.ndarray
    G: np.ndarray
    L2: np.ndarray
    L: np.ndarray


def observer_from_L1(A: np.ndarray, B: np.ndarray, C: np.ndarray, F: np.ndarray, L1: np.ndarray) -> ObserverGains:
    """Given L1: Phi = Psi A - L1 C (6), G = Psi B (7), L2 = Phi H (8), L = L1 + L2.

    Parameters
    ----------
    A, B, C, F : numpy.ndarray
        One area's A_i (n x n), B_i (n x m), C_i (p x n), F_i (n x q) of Eq. (1).
    L1 : numpy.ndarray
        (n x p) gain L_i1 (from Theorem 2: L_i1 = Q_i^{-1} M_2i).

    Returns
    -------
    ObserverGains
        H, Psi, L1, Phi, G, L2, L of the area, so that cond1-cond4, Eqs. (6)-(9), hold exactly.
    """
    H = decoupling_H(C, F)
    P = psi(H, C)
    Phi = P @ A - L1 @ C
    L2 = Phi @ H
    return ObserverGains(H=H, Psi=P, L1=L1, Phi=Phi, G=P @ B, L2=L2, L=L1 + L2)


def L1_from_Phi(A: np.ndarray, C: np.ndarray, F: np.ndarray, Phi: np.ndarray) -> np.ndarray:
    """Invert Eq. (6): the least-squares L1 with L1 C = Psi A - Phi.

    C has full row rank, so L1 = (Psi A - Phi) C^T (C C^T)^{-1}. Eq. (6) holds
    exactly only if Psi A - Phi vanishes on the null space of C; that residual
    is what ``condition_residuals`` reports as cond1.

    Parameters
    ----------
    A, C, F : numpy.ndarray
        One area's A_i (n x n), C_i (p x n), F_i (n x q); Psi is built from H = ``decoupling_H(C, F)``.
    Phi : numpy.ndarray
        (n x n) observer matrix (e.g. a printed N_i).

    Returns
    -------
    numpy.ndarray
        (n x p) least-squares L1.
    """
    P = psi(decoupling_H(C, F), C)
    return (P @ A - Phi) @ C.T @ np.linalg.inv(C @ C.T)


def condition_residuals(A, B, C, F, Phi, G, H, L, L1) -> dict[str, np.ndarray]:
    """Entrywise residuals of Eq. (6)-(9) (cond1-cond4) for printed matrices.

    cond1: Psi A - L1 C - Phi;  cond2: Psi B - G;
    cond3: (Psi A - L1 C) H - L2, with L2 = L - L1;  cond4: Psi F.
    Psi is built from the given H, so cond4 tests the printed H itself.

    Parameters
    ----------
    A, B, C, F : numpy.ndarray
        One area's A_i (n x n), B_i (n x m), C_i (p x n), F_i (n x q).
    Phi, G, H, L, L1 : numpy.ndarray
        The observer's Phi (n x n), G (n x m), H (n x p), L (n x p) and L1 (n x p).

    Returns
    -------
    dict of str to numpy.ndarray
        {"cond1": (n x n), "cond2": (n x m), "cond3": (n x p), "cond4": (n x q)} residuals, in
        the units of the entries they compare.
    """
    P = psi(H, C)
    return {
        "cond1": P @ A - L1 @ C - Phi,
        "cond2": P @ B - G,
        "cond3": (P @ A - L1 @ C) @ H - (L - L1),
        "cond4": P @ F,
    }


def condition_tolerances(C, F, H, prec_Phi, prec_G, prec_L, prec_H) -> dict[str, np.ndarray]:
    """Entrywise bound on each residual of ``condition_residuals`` from rounding.

    Each residual is linear in the printed matrices and the plant is exact, so
    the bound is |J| applied to the half-units of the printed entries, with J
    the exact coefficient of each printed matrix (L1 itself is recovered from
    the printed Phi as (Psi A - Phi) C^+):
    cond1 = (Psi A - Phi)(I - C^+ C)     -> prec_Phi |I - C^+ C|
    cond2 = Psi B - G                    -> prec_G
    cond3 = Phi (C^+ C H - C^+) + ... - L -> prec_Phi |C^+ C H - C^+| + prec_L
    cond4 = (I - H C) F                  -> prec_H |C F|

    Parameters
    ----------
    C : numpy.ndarray
        (p x n) output matrix of the area.
    F : numpy.ndarray
        (n x q) load-disturbance matrix of the area.
    H : numpy.ndarray
        (n x p) the printed H.
    prec_Phi, prec_G, prec_L, prec_H : numpy.ndarray
        Half a unit of the last printed digit of each entry of Phi (n x n), G (n x m), L (n x p),
        H (n x p) (``paper.cases.PrintedGains.precision``).

    Returns
    -------
    dict of str to numpy.ndarray
        {"cond1", "cond2", "cond3", "cond4"}: entrywise bounds of the shapes of
        ``condition_residuals``'s residuals.
    """
    Cp = C.T @ np.linalg.inv(C @ C.T)
    n = C.shape[1]
    return {
        "cond1": prec_Phi @ np.abs(np.eye(n) - Cp @ C),
        "cond2": prec_G,
        "cond3": prec_Phi @ np.abs(Cp @ C @ H - Cp) + prec_L,
        "cond4": prec_H @ np.abs(C @ F),
    }
