"""Closed-loop matrices of Section 3: Eq. (11)-(14) and the implemented loop.

Two views of the same loop:
* ``composite``: Eq. (14) in (x, e) coordinates, which holds when cond1-cond4
  hold exactly (a synthesised design; the printed gains up to rounding);
* ``implemented``: plant (1) + observers (3) + u = -K xhat in (x, z)
  coordinates, built from the gains as given. The simulation uses this one.
"""
from __future__ import annotations

import numpy as np

from .design import Design
from ..model.plant import Plant


def area_controller(plant: Plant, design: Design, i: int) -> np.ndarray:
    """A_i - B_i K_i, the per-area 'control system matrix' of Theorem 3.

    Parameters
    ----------
    plant : Plant
        The plant (its per-area A_i, B_i).
    design : Design
        The gains (``design.areas[i]["K"]``, 1 x 5).
    i : int
        Zero-based area index.

    Returns
    -------
    numpy.ndarray
        (5 x 5) A_i - B_i K_i (eigenvalues in 1/s).
    """
    return plant.Ai[i] - plant.Bi[i] @ design.areas[i]["K"]


def area_observer(design: Design, i: int) -> np.ndarray:
    """Phi_i = Psi_i A_i - L_i1 C_i, the per-area observer matrix.

    Parameters
    ----------
    design : Design
        The gains; Phi_i is read as stored (``design.areas[i]["Phi"]``), not recomputed.
    i : int
        Zero-based area index.

    Returns
    -------
    numpy.ndarray
        (5 x 5) Phi_i (eigenvalues in 1/s).
    """
    return design.areas[i]["Phi"]


def global_controller(plant: Plant, design: Design) -> np.ndarray:
    """A - B K + Delta A: the interconnected state-feedback loop (e = 0).

    Parameters
    ----------
    plant : Plant
        The plant (A, B, dA, n x n / n x m).
    design : Design
        The gains (K = diag(K_i), m x n).

    Returns
    -------
    numpy.ndarray
        (n x n) A - B K + Delta A; it keeps the conserved tie-line eigenvalue at 0
        (``plant.conserved_tie_mode``).
    """
    return plant.A - plant.B @ design.blk("K") + plant.dA


def global_observer(design: Design) -> np.ndarray:
    """diag(Phi_i).

    Parameters
    ----------
    design : Design
        The gains.

    Returns
    -------
    numpy.ndarray
        (n x n) block-diagonal Phi = diag(Phi_1, ..., Phi_N).
    """
    return design.blk("Phi")


def composite(plant: Plant, design: Design, Cx: np.ndarray | None = None, Ce: np.ndarray | None = None):
    """Eq. (14): (A_cl, B_cl, C_cl) from d to z_c = C_x x + C_e e, state (x, e).

    A_cl = [[A - BK + dA, BK], [Psi dA, Psi A - L1 C]], B_cl = [F; Psi F].
    C_x and C_e default to identity (the paper never states them).

    Parameters
    ----------
    plant : Plant
        The plant of Eq. (2) (n = 5 N states, q = N loads).
    design : Design
        The gains; K, H and L1 are used (Psi = I - H C), so the loop is Eq. (14) only when
        cond1-cond4 hold.
    Cx, Ce : numpy.ndarray, optional
        (r x n) output matrices of z_c (``outputs.output_matrix``); None: I_n.

    Returns
    -------
    Acl : numpy.ndarray
        (2n x 2n) state matrix of (x, e); time in s.
    Bcl : numpy.ndarray
        (2n x q) input matrix of the load d (pu).
    Ccl : numpy.ndarray
        (r x 2n) [C_x, C_e].
    """
    n = plant.A.shape[0]
    K, H, L1 = design.blk("K"), design.blk("H"), design.blk("L1")
    Psi = np.eye(n) - H @ plant.C
    BK = plant.B @ K
    Acl = np.block([[plant.A - BK + plant.dA, BK],
                    [Psi @ plant.dA, Psi @ plant.A - L1 @ plant.C]])
    Bcl = np.vstack([plant.F, Psi @ plant.F])
    Cx = np.eye(n) if Cx is None else Cx
    Ce = np.eye(n) if Ce is None else Ce
    return Acl, Bcl, np.hstack([Cx, Ce])


def implemented(plant: Plant, design: Design):
    """Plant + observers + controllers in (x, z) coordinates, input d.

    x' = (A + dA) x + B u + F d,  z' = Phi z + G u + L C x,
    xhat = z + H C x,  u = -K xhat.
    Returns (A_xz, B_xz, HC): the loop matrices and the map xhat = HC x + z.

    Parameters
    ----------
    plant : Plant
        The plant of Eq. (2) (n = 5 N states, q = N loads).
    design : Design
        The gains as given: K, H, Phi, G, L (no condition is assumed to hold).

    Returns
    -------
    A_xz : numpy.ndarray
        (2n x 2n) state matrix of s = (x, z); time in s.
    B_xz : numpy.ndarray
        (2n x q) input matrix of the load d (pu): [F; 0].
    HC : numpy.ndarray
        (n x n) H C, so that xhat = HC x + z.
    """
    K, H, Phi, G, L = (design.blk(m) for m in ("K", "H", "Phi", "G", "L"))
    C = plant.C
    HC = H @ C
    # u = -K (z + H C x)
    Ux, Uz = -K @ HC, -K
    Axx = plant.A + plant.dA + plant.B @ Ux
    Axz = plant.B @ Uz
    Azx = L @ C + G @ Ux
    Azz = Phi + G @ Uz
    A_xz = np.block([[Axx, Axz], [Azx, Azz]])
    B_xz = np.vstack([plant.F, np.zeros_like(plant.F)])
    return A_xz, B_xz, HC
