"""Unknown-input observer algebra of Section 3.1, Eq. (3)-(9).

Everything is per area (or, equally, for the block-diagonal composite),
since the observers are decentralised.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def decoupling_H(C: np.ndarray, F: np.ndarray) -> np.ndarray:
    """H = F [(CF)^T CF]^{-1} (CF)^T, the solution of Psi F = 0 (Eq. (9))."""
    CF = C @ F
    if np.linalg.matrix_rank(CF) < F.shape[1]:
        raise ValueError("rank(CF) < rank(F): the load disturbance cannot be decoupled")
    return F @ np.linalg.solve(CF.T @ CF, CF.T)


def psi(H: np.ndarray, C: np.ndarray) -> np.ndarray:
    """Psi = I - H C (Eq. (5))."""
    return np.eye(C.shape[1]) - H @ C


@dataclass(frozen=True)
class ObserverGains:
    """Gains of Eq. (3) for one area, plus the L1 they were built from."""

    H: np.ndarray
    Psi: np.ndarray
    L1: np.ndarray
    Phi: np.ndarray
    G: np.ndarray
    L2: np.ndarray
    L: np.ndarray


def observer_from_L1(A: np.ndarray, B: np.ndarray, C: np.ndarray, F: np.ndarray, L1: np.ndarray) -> ObserverGains:
    """Given L1: Phi = Psi A - L1 C (6), G = Psi B (7), L2 = Phi H (8), L = L1 + L2."""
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
    """
    P = psi(decoupling_H(C, F), C)
    return (P @ A - Phi) @ C.T @ np.linalg.inv(C @ C.T)


def condition_residuals(A, B, C, F, Phi, G, H, L, L1) -> dict[str, np.ndarray]:
    """Entrywise residuals of Eq. (6)-(9) (cond1-cond4) for printed matrices.

    cond1: Psi A - L1 C - Phi;  cond2: Psi B - G;
    cond3: (Psi A - L1 C) H - L2, with L2 = L - L1;  cond4: Psi F.
    Psi is built from the given H, so cond4 tests the printed H itself.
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
    """
    Cp = C.T @ np.linalg.inv(C @ C.T)
    n = C.shape[1]
    return {
        "cond1": prec_Phi @ np.abs(np.eye(n) - Cp @ C),
        "cond2": prec_G,
        "cond3": prec_Phi @ np.abs(Cp @ C @ H - Cp) + prec_L,
        "cond4": prec_H @ np.abs(C @ F),
    }
