"""The data of one LMI problem of Theorem 2 (Eq. (22)) / Theorem 3 (Eqs. (27)-(29)), as plain arrays.

Built from the plant and the case's synthesis numbers (``make_spec``); below ``Spec`` nothing reads a
case object.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model.plant import Plant
from ..model.observer import decoupling_H, psi
from ..model.outputs import output_matrix


@dataclass(frozen=True)
class Spec:
    """The data of one LMI problem, as plain arrays (no case objects below this line).

    Strips are per area, (a, b) in 1/s, or None (Theorem 2).
    """

    Ai: tuple
    Bi: tuple
    Ci: tuple
    Fi: tuple
    Psii: tuple
    dA: np.ndarray
    gamma: float
    eps1: float
    eps2: float
    Cx: np.ndarray
    Ce: np.ndarray
    control_strips: tuple | None = None
    observer_strips: tuple | None = None

    @property
    def N(self) -> int:
        return len(self.Ai)

    @property
    def n(self) -> int:
        return sum(a.shape[0] for a in self.Ai)


def make_spec(plant: Plant, gamma: float, eps1: float, eps2: float, Cx="identity", Ce="identity",
              control_strip=None, observer_strip=None) -> Spec:
    """Spec from the plant; a single strip (a, b) is used for every area (Section 4.2)."""
    N = plant.n_areas
    Psii = tuple(psi(decoupling_H(plant.Ci[i], plant.Fi[i]), plant.Ci[i]) for i in range(N))
    Cxm, Cem = output_matrix(Cx, N), output_matrix(Ce, N)
    if Cxm.shape[0] != Cem.shape[0]:
        raise ValueError(f"C_x has {Cxm.shape[0]} rows but C_e has {Cem.shape[0]}: z_c = C_x x + C_e e")

    def strips(s):
        if s is None:
            return None
        a, b = (s.a, s.b) if hasattr(s, "a") else s
        return tuple((float(a), float(b)) for _ in range(N))

    return Spec(Ai=plant.Ai, Bi=plant.Bi, Ci=plant.Ci, Fi=plant.Fi, Psii=Psii, dA=plant.dA, gamma=float(gamma),
                eps1=float(eps1), eps2=float(eps2), Cx=Cxm, Ce=Cem, control_strips=strips(control_strip),
                observer_strips=strips(observer_strip))
