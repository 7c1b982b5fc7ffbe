"""The ICA's start: per-area LQR gains, and Lyapunov matrices for the strips (``ica``)."""
from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from .dissipative import AreaData
from .ica_problem import symm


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


def lyap(M: np.ndarray, right: bool, bound: float) -> np.ndarray:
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
        return symm(sla.solve_continuous_lyapunov((M - s * np.eye(n)).T, -np.eye(n)))
    lo = float(ev.min())
    s = 0.5 * (lo + bound) if lo > bound else lo - 0.5 * abs(lo) - 1.0
    return symm(sla.solve_continuous_lyapunov(-(M - s * np.eye(n)).T, -np.eye(n)))
