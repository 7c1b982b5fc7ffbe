"""The N-area LFC plant of Section 2, Eq. (1)-(2).

State of area i (n_i = 5): x_i = [df_i, dPm_i, dPv_i, dPtie_i, int ACE_i]
(Hz, pu, pu, pu, pu s); input u_i (pu, governor set-point); disturbance
d_i = dP_Li (pu); measured output y_i = [df_i, dPtie_i, int ACE_i].
Time in seconds.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from ..paper.cases import Area, System

N_STATES = 5
N_INPUTS = 1
N_OUTPUTS = 3
N_DIST = 1
STATE_NAMES = ("df", "dPm", "dPv", "dPtie", "intACE")
#: Index of the tie-line power deviation and frequency deviation in x_i.
I_DF, I_DPTIE = 0, 3


def block_diagonal(mats) -> np.ndarray:
    """diag(M_1, ..., M_N) of 2-D float blocks: ``scipy.linalg.block_diag``'s result, placed in one
    array (scipy's costs ~50 us a call; the robustness study builds ~5,000 plants a case).

    Parameters
    ----------
    mats : iterable of array_like
        The blocks M_k, each (r_k x c_k); a scalar or a 1-D array is taken as a 2-D block
        (``numpy.atleast_2d``: a 1-D array of length c is one row, 1 x c). Units are the blocks' own.

    Returns
    -------
    numpy.ndarray
        (sum_k r_k) x (sum_k c_k) float array with M_k on the block diagonal and zeros elsewhere.
    """
    mats = [np.atleast_2d(np.asarray(m, dtype=float)) for m in mats]
    out = np.zeros((sum(m.shape[0] for m in mats), sum(m.shape[1] for m in mats)))
    r = c = 0
    for m in mats:
        out[r:r + m.shape[0], c:c + m.shape[1]] = m
        r, c = r + m.shape[0], c + m.shape[1]
    return out


def area_matrices(area: Area, tie_sum: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A_i, B_i, F_i, C_i of Eq. (1) for one area.

    ``tie_sum`` is sum_{j != i} T_ij (pu/rad).

    Parameters
    ----------
    area : Area
        One row of Table 1: T_ch, T_g (s), R (Hz/pu), D (pu/Hz), M (pu s), beta (pu/Hz), in the
        units of the system file (``paper.cases.AREA_RANGES``).
    tie_sum : float
        sum_{j != i} T_ij (pu/rad), entered as 2 pi tie_sum at (dPtie_i, df_i).

    Returns
    -------
    A : numpy.ndarray
        (5 x 5) state matrix, x_i = [df_i (Hz), dPm_i (pu), dPv_i (pu), dPtie_i (pu), int ACE_i (pu s)].
    B : numpy.ndarray
        (5 x 1) input matrix (1 / T_g in the dPv_i row).
    F : numpy.ndarray
        (5 x 1) load-disturbance matrix (-1 / M in the df_i row).
    C : numpy.ndarray
        (3 x 5) output matrix, y_i = [df_i, dPtie_i, int ACE_i].
    """
    M, D, Tch, Tg, R, beta = area.M, area.D, area.T_ch, area.T_g, area.R, area.beta
    A = np.array([
        [-D / M, 1 / M, 0.0, -1 / M, 0.0],
        [0.0, -1 / Tch, 1 / Tch, 0.0, 0.0],
        [-1 / (R * Tg), 0.0, -1 / Tg, 0.0, 0.0],
        [2 * np.pi * tie_sum, 0.0, 0.0, 0.0, 0.0],
        [beta, 0.0, 0.0, 1.0, 0.0],
    ])
    B = np.array([[0.0], [0.0], [1 / Tg], [0.0], [0.0]])
    F = np.array([[-1 / M], [0.0], [0.0], [0.0], [0.0]])
    C = np.zeros((N_OUTPUTS, N_STATES))
    C[0, 0] = C[1, 3] = C[2, 4] = 1.0
    return A, B, F, C


def interaction(T_ij: float) -> np.ndarray:
    """Delta A_ij of Eq. (1): only dPtie_i feels df_j, through -2 pi T_ij.

    Parameters
    ----------
    T_ij : float
        Tie-line synchronising coefficient between areas i and j (pu/rad).

    Returns
    -------
    numpy.ndarray
        (5 x 5) block, zero except -2 pi T_ij at (dPtie_i, df_j) (``I_DPTIE``, ``I_DF``).
    """
    dA = np.zeros((N_STATES, N_STATES))
    dA[I_DPTIE, I_DF] = -2 * np.pi * T_ij
    return dA


@dataclass(frozen=True)
class Plant:
    """Per-area blocks and the composite matrices of Eq. (2).

    n = 5 N states (``N_STATES`` per area), m = N inputs, q = N loads, p = 3 N outputs.
    States in the units of the module docstring (Hz, pu, pu, pu, pu s); time in s.

    Parameters
    ----------
    Ai, Bi, Fi, Ci : tuple of numpy.ndarray
        Per-area blocks of Eq. (1), one per area: A_i (5 x 5), B_i (5 x 1), F_i (5 x 1), C_i (3 x 5)
        (``area_matrices``).
    A : numpy.ndarray
        (n x n) diag(A_i).
    dA : numpy.ndarray
        (n x n) Delta A, the off-diagonal blocks Delta A_ij (``interaction``), zero diagonal blocks.
    B : numpy.ndarray
        (n x m) diag(B_i).
    F : numpy.ndarray
        (n x q) diag(F_i).
    C : numpy.ndarray
        (p x n) diag(C_i).
    beta : numpy.ndarray
        (N,) frequency bias factor beta_i of each area (pu/Hz).
    """

    Ai: tuple[np.ndarray, ...]
    Bi: tuple[np.ndarray, ...]
    Fi: tuple[np.ndarray, ...]
    Ci: tuple[np.ndarray, ...]
    A: np.ndarray        # diag(A_i)
    dA: np.ndarray       # Delta A, off-diagonal blocks Delta A_ij
    B: np.ndarray
    F: np.ndarray
    C: np.ndarray
    beta: np.ndarray     # frequency bias per area (pu/Hz)

    @property
    def n_areas(self) -> int:
        """Number of control areas N.

        Returns
        -------
        int
            N, the length of ``Ai``.
        """
        return len(self.Ai)

    def area_slice(self, i: int) -> slice:
        """The rows (or columns) of area i in the composite state x.

        Parameters
        ----------
        i : int
            Zero-based area index.

        Returns
        -------
        slice
            ``slice(5 i, 5 (i + 1))``: x_i = x[area_slice(i)].
        """
        return slice(N_STATES * i, N_STATES * (i + 1))


def build_plant(system: System) -> Plant:
    """Eq. (1)-(2) for any number of areas from a parameter table.

    Parameters
    ----------
    system : System
        The N areas' parameters (``paper.cases.Area``, Table 1 units) and the symmetric tie-line
        table ``system.T`` (N x N, pu/rad; its diagonal is ignored).

    Returns
    -------
    Plant
        Per-area blocks and composite matrices, n = 5 N states.
    """
    N = system.n_areas
    T = system.T
    blocks = [area_matrices(a, float(T[i].sum() - T[i, i])) for i, a in enumerate(system.areas)]
    Ai, Bi, Fi, Ci = (tuple(b[k] for b in blocks) for k in range(4))
    dA = np.zeros((N_STATES * N, N_STATES * N))
    for i in range(N):
        for j in range(N):
            if i != j:
                dA[N_STATES * i:N_STATES * (i + 1), N_STATES * j:N_STATES * (j + 1)] = interaction(T[i, j])
    return Plant(Ai=Ai, Bi=Bi, Fi=Fi, Ci=Ci, A=block_diagonal(Ai), dA=dA, B=block_diagonal(Bi),
                 F=block_diagonal(Fi), C=block_diagonal(Ci), beta=np.array([a.beta for a in system.areas]))


def conserved_tie_mode(plant: Plant) -> np.ndarray:
    """Left vector w with w^T (A + Delta A) = 0 and w^T B = 0: sum_i dPtie_i.

    Not assumed but computed as the left null space of [A + Delta A, B];
    returns an (n, k) orthonormal basis (k = 1 for a connected tie-line graph).

    Parameters
    ----------
    plant : Plant
        The interconnected plant of Eq. (2) (its A, dA and B are used).

    Returns
    -------
    numpy.ndarray
        (n x k) orthonormal basis W of the left null space of [A + Delta A, B] (relative rcond
        1e-10); for a connected network k = 1 and the column is +-1/sqrt(N) at every dPtie_i
        entry (dimensionless).
    """
    from scipy.linalg import null_space

    M = np.hstack([plant.A + plant.dA, plant.B])
    return null_space(M.T, rcond=1e-10)
