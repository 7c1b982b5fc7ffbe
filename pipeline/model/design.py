"""A decentralised observer-based design: per-area K_i and observer gains.

One place that knows how a design is written to and read from ``gains.csv``
(columns design, area, matrix, row, col, value; area numbered from 1), so
every later stage rebuilds a design from the table, never from memory.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from ..paper.cases import PrintedGains
from ..model.plant import Plant, block_diagonal
from .observer import L1_from_Phi, observer_from_L1

#: Matrices stored per area, in the order written to gains.csv.
MATRICES = ("K", "L1", "L", "Phi", "G", "H")
GAINS_COLUMNS = ["design", "area", "matrix", "row", "col", "value"]


@dataclass(frozen=True)
class Design:
    """Gains of Eq. (3) (observer) and (11) (controller) for every area; ``areas[i][name]`` is a 2-D array."""

    name: str
    areas: tuple[dict[str, np.ndarray], ...]

    def blk(self, matrix: str) -> np.ndarray:
        """Block-diagonal composite of one matrix (K, L1, Phi, ...) over the areas."""
        return block_diagonal([a[matrix] for a in self.areas])


def from_published(printed: tuple[PrintedGains, ...], plant: Plant, name: str = "published") -> Design:
    """The printed gains as they would be implemented: K, Phi (= N), G, H, L as
    printed; L1 recovered from the printed Phi by inverting Eq. (6)."""
    areas = []
    for i, g in enumerate(printed):
        v = g.values
        L1 = L1_from_Phi(plant.Ai[i], plant.Ci[i], plant.Fi[i], v["N"])
        areas.append({"K": v["K"], "L1": L1, "L": v["L"], "Phi": v["N"], "G": v["G"], "H": v["H"]})
    return Design(name, tuple(areas))


def from_K_L1(name: str, K: list[np.ndarray], L1: list[np.ndarray], plant: Plant) -> Design:
    """A synthesised design: Phi, G, H, L follow from L1 by Eq. (6)-(9)."""
    areas = []
    for i in range(plant.n_areas):
        ob = observer_from_L1(plant.Ai[i], plant.Bi[i], plant.Ci[i], plant.Fi[i], np.asarray(L1[i]))
        areas.append({"K": np.atleast_2d(K[i]), "L1": ob.L1, "L": ob.L, "Phi": ob.Phi, "G": ob.G, "H": ob.H})
    return Design(name, tuple(areas))


def to_frame(design: Design) -> pd.DataFrame:
    rows = []
    for i, area in enumerate(design.areas):
        for m in MATRICES:
            M = area[m]
            for (r, c), v in np.ndenumerate(M):
                rows.append((design.name, i + 1, m, r + 1, c + 1, float(v)))
    return pd.DataFrame(rows, columns=GAINS_COLUMNS)


def from_frame(frame: pd.DataFrame, name: str) -> Design:
    sub = frame[frame["design"] == name]
    if sub.empty:
        raise KeyError(f"design {name!r} not in gains table")
    areas = []
    for area in sorted(sub["area"].unique()):
        mats = {}
        for m in MATRICES:
            s = sub[(sub["area"] == area) & (sub["matrix"] == m)]
            M = np.zeros((s["row"].max(), s["col"].max()))
            M[s["row"].to_numpy() - 1, s["col"].to_numpy() - 1] = s["value"].to_numpy()
            mats[m] = M
        areas.append(mats)
    return Design(name, tuple(areas))

