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
    """A_i - B_i K_i, the per-area 'control system matrix' of Theorem 3."""
    return plant.Ai[i] - plant.Bi[i] @ design.areas[i]["K"]


def area_observer(design: Design, i: int) -> np.ndarray:
    """Phi_i = Psi_i A_i - L_i1 C_i, the per-area observer matrix."""
    return design.areas[i]["Phi"]


def global_controller(plant: Plant, design: Design) -> np.ndarray:
    """A - B K + Delta A: the interconnected state-feedback loop (e = 0)."""
    return plant.A - plant.B @ design.blk("K") + plant.dA


def global_observer(design: Design) -> np.ndarray:
    """diag(Phi_i)."""
    return design.blk("Phi")


def composite(plant: Plant, design: Design, Cx: np.ndarray | None = None, Ce: np.ndarray | None = None):
    """Eq. (14): (A_cl, B_cl, C_cl) from d to z_c = C_x x + C_e e, state (x, e).

    A_cl = [[A - BK + dA, BK], [Psi dA, Psi A - L1 C]], B_cl = [F; Psi F].
    C_x and C_e default to identity (the paper never states them).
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
