"""Eigenvalues against vertical strips (Lemma 1, Theorem 3) and the conserved mode.

The interconnected plant conserves sum_i dPtie_i (Eq. (1): the tie-line rows
of A + Delta A add up to zero and B has no entry there), so any matrix of the
form A - B K + Delta A (and the composite of Eq. (14)) has an eigenvalue at 0
whatever K is. It is found here numerically, from the left null space of
[A + Delta A, B], never assumed, and reported as its own kind of eigenvalue.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from ..paper.cases import Strip

EIG_COLUMNS = ["design", "scope", "system", "real", "imag", "strip_low", "strip_high", "inside", "mode"]


@dataclass(frozen=True)
class EigenCheck:
    """The eigenvalues of one matrix, which are the conserved mode, and which lie in a strip.

    Parameters
    ----------
    values : numpy.ndarray
        (n,) complex eigenvalues (1/s), sorted by real part.
    conserved : numpy.ndarray
        (n,) bool: the conserved tie-line mode.
    inside : numpy.ndarray or None
        (n,) bool: inside the strip; None without a strip.
    """

    values: np.ndarray          # complex eigenvalues, sorted by real part
    conserved: np.ndarray       # bool per eigenvalue: the conserved tie-line mode
    inside: np.ndarray | None   # bool per eigenvalue, None without a strip

    def all_inside(self, include_conserved: bool = True) -> bool | None:
        """Whether every eigenvalue lies in the strip.

        Parameters
        ----------
        include_conserved : bool, optional
            Count the conserved mode too (default True).

        Returns
        -------
        bool or None
            None without a strip.
        """
        if self.inside is None:
            return None
        mask = np.ones_like(self.inside) if include_conserved else ~self.conserved
        return bool(np.all(self.inside[mask]))


def in_strip(values: np.ndarray, strip: Strip) -> np.ndarray:
    """a < Re(lambda) < b, elementwise.

    Parameters
    ----------
    values : numpy.ndarray
        Complex eigenvalues (1/s).
    strip : Strip
        a < b (1/s).

    Returns
    -------
    numpy.ndarray
        bool array of the shape of ``values``.
    """
    return (values.real > strip.a) & (values.real < strip.b)


def conserved_mask(M: np.ndarray, W: np.ndarray | None, tol: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues of M and which of them belong to the left invariant space span(W).

    An eigenvalue is flagged when W^T M = 0 holds (||W^T M|| <= tol ||M||), the
    eigenvalue is ~0 (|lambda| <= tol ||M||) and its left eigenvector lies in
    span(W). ||M|| ~ 1e4 for Case 2's gains, so the bound is ~1e-2 in absolute
    terms, while the mode itself comes out at ~1e-15 and every other
    eigenvalue is at least 0.03 away from 0 with a left eigenvector not in span(W).

    Parameters
    ----------
    M : numpy.ndarray
        (n x n) matrix.
    W : numpy.ndarray or None
        (n x k) orthonormal basis of the conserved left space; None or empty: nothing flagged.
    tol : float, optional
        Relative tolerance (to max(||M||_2, 1)).

    Returns
    -------
    values : numpy.ndarray
        (n,) eigenvalues, sorted by real then imaginary part.
    flag : numpy.ndarray
        (n,) bool, True for the conserved mode.
    """
    vals, left = sla.eig(M, left=True, right=False)
    order = np.lexsort((vals.imag, vals.real))
    vals, left = vals[order], left[:, order]
    flag = np.zeros(vals.shape, dtype=bool)
    if W is not None and W.size:
        scale = max(np.linalg.norm(M, 2), 1.0)
        if np.linalg.norm(W.T @ M) <= tol * scale:
            proj = W @ (W.T @ left)
            align = np.linalg.norm(proj, axis=0) / np.linalg.norm(left, axis=0)
            flag = (np.abs(vals) <= tol * scale) & (align > 1 - 1e-6)
    return vals, flag


def check(M: np.ndarray, strip: Strip | None, W: np.ndarray | None = None) -> EigenCheck:
    """Eigenvalues of M against a strip, the conserved mode flagged (``conserved_mask``).

    Parameters
    ----------
    M : numpy.ndarray
        (n x n) matrix (e.g. A_i - B_i K_i, Phi_i, A - B K + Delta A).
    strip : Strip or None
        The strip (1/s); None: no strip test.
    W : numpy.ndarray, optional
        (n x k) conserved left space (``plant.conserved_tie_mode``).

    Returns
    -------
    EigenCheck
    """
    vals, flag = conserved_mask(M, W)
    return EigenCheck(values=vals, conserved=flag, inside=None if strip is None else in_strip(vals, strip))


def rows(design: str, scope: str, system: str, res: EigenCheck, strip: Strip | None) -> list[tuple]:
    """One row per eigenvalue, in the order of ``EIG_COLUMNS``.

    Parameters
    ----------
    design : str
        The design's name.
    scope : str
        E.g. "area1", "global", "composite".
    system : str
        E.g. "controller", "observer", "closed_loop".
    res : EigenCheck
        The eigenvalues.
    strip : Strip or None
        The strip (1/s), written as strip_low, strip_high ("" without one).

    Returns
    -------
    list of tuple
        (design, scope, system, real, imag, strip_low, strip_high, inside, mode); real and imag
        in 1/s, mode "conserved_tie_sum" or "".
    """
    out = []
    for k, lam in enumerate(res.values):
        out.append((design, scope, system, float(lam.real), float(lam.imag),
                    "" if strip is None else strip.a, "" if strip is None else strip.b,
                    "" if res.inside is None else bool(res.inside[k]),
                    "conserved_tie_sum" if res.conserved[k] else ""))
    return out
