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
    """Gains of Eq. (3) (observer) and (11) (controller) for every area; ``areas[i][name]`` is a 2-D array.

    Parameters
    ----------
    name : str
        The design's name (the ``design`` column of gains.csv: published, integrated, separated, ...).
    areas : tuple of dict of str to numpy.ndarray
        One dict per area with the matrices of ``MATRICES``: K (1 x 5), L1 (5 x 3), L (5 x 3),
        Phi (5 x 5), G (5 x 1), H (5 x 3).
    """

    name: str
    areas: tuple[dict[str, np.ndarray], ...]

    def blk(self, matrix: str) -> np.ndarray:
        """Block-diagonal composite of one matrix (K, L1, Phi, ...) over the areas.

        Parameters
        ----------
        matrix : str
            One of ``MATRICES``.

        Returns
        -------
        numpy.ndarray
            diag over the areas, e.g. K: (N x 5 N), L1: (5 N x 3 N), Phi: (5 N x 5 N).
        """
        return block_diagonal([a[matrix] for a in self.areas])


def from_published(printed: tuple[PrintedGains, ...], plant: Plant, name: str = "published") -> Design:
    """The printed gains as they would be implemented: K, Phi (= N), G, H, L as
    printed; L1 recovered from the printed Phi by inverting Eq. (6).

    Parameters
    ----------
    printed : tuple of PrintedGains
        One per area, with the values of K, N, G, H, L as printed in Section 4.
    plant : Plant
        The plant whose A_i, C_i, F_i recover L1 (``observer.L1_from_Phi``).
    name : str, optional
        The design's name (default "published").

    Returns
    -------
    Design
        K, L1, L, Phi, G, H per area; cond1-cond4 hold only up to the printed rounding.
    """
    areas = []
    for i, g in enumerate(printed):
        v = g.values
        L1 = L1_from_Phi(plant.Ai[i], plant.Ci[i], plant.Fi[i], v["N"])
        areas.append({"K": v["K"], "L1": L1, "L": v["L"], "Phi": v["N"], "G": v["G"], "H": v["H"]})
    return Design(name, tuple(areas))


def from_K_L1(name: str, K: list[np.ndarray], L1: list[np.ndarray], plant: Plant) -> Design:
    """A synthesised design: Phi, G, H, L follow from L1 by Eq. (6)-(9).

    Parameters
    ----------
    name : str
        The design's name.
    K : list of numpy.ndarray
        Per-area controller gains K_i (1 x 5).
    L1 : list of numpy.ndarray
        Per-area observer gains L_i1 (5 x 3).
    plant : Plant
        The plant whose A_i, B_i, C_i, F_i give H, Psi, Phi, G, L (``observer.observer_from_L1``).

    Returns
    -------
    Design
        K, L1, L, Phi, G, H per area, satisfying cond1-cond4 exactly.
    """
    areas = []
    for i in range(plant.n_areas):
        ob = observer_from_L1(plant.Ai[i], plant.Bi[i], plant.Ci[i], plant.Fi[i], np.asarray(L1[i]))
        areas.append({"K": np.atleast_2d(K[i]), "L1": ob.L1, "L": ob.L, "Phi": ob.Phi, "G": ob.G, "H": ob.H})
    return Design(name, tuple(areas))


def to_frame(design: Design) -> pd.DataFrame:
    """A design as rows of gains.csv.

    Parameters
    ----------
    design : Design
        The design to write.

    Returns
    -------
    pandas.DataFrame
        Columns ``GAINS_COLUMNS`` (design, area, matrix, row, col, value), one row per entry of
        every matrix of ``MATRICES``; area, row and col numbered from 1.
    """
    rows = []
    for i, area in enumerate(design.areas):
        for m in MATRICES:
            M = area[m]
            for (r, c), v in np.ndenumerate(M):
                rows.append((design.name, i + 1, m, r + 1, c + 1, float(v)))
    return pd.DataFrame(rows, columns=GAINS_COLUMNS)


def from_frame(frame: pd.DataFrame, name: str) -> Design:
    """One design rebuilt from a gains table (the inverse of ``to_frame``).

    Parameters
    ----------
    frame : pandas.DataFrame
        A gains table with columns ``GAINS_COLUMNS`` (possibly several designs).
    name : str
        The design to read.

    Returns
    -------
    Design
        The matrices of ``MATRICES`` per area, in area order; each matrix's shape is its largest
        row and col index.

    Raises
    ------
    KeyError
        If ``name`` is not in the table.
    """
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

