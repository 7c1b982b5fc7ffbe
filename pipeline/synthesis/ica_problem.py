"""The ICA's problem, its iterate and its settings (the method: ``ica``'s module docstring)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


#: Clarabel settings of every ICA subproblem (tolerances as the project's other solves).
SETTINGS = dict(tol_gap_abs=1e-9, tol_gap_rel=1e-9, tol_feas=1e-9, tol_ktratio=1e-7, max_iter=200,
                chordal_decomposition_enable=True, presolve_enable=True, equilibrate_enable=True)
#: Margin of every LMI in the certificate's own coordinates (1/s: V' <= -DELTA V at d = 0).
DELTA = 1e-4
#: Conditioning floor of every Lyapunov matrix: X >= tr(X) / (kappa n) I (``Problem.kappa``), tried in this
#: order (``sound.start``: the first that certifies the start). Why bound it at all, and low: the
#: solver's error in a Lyapunov matrix grows with its condition number, and the iteration carries it
#: on. Measured (Case 1, the same run under OPENBLAS_CORETYPE=Sandybridge, 15 rule steps): cond <= 1e10
#: gave gains 23 % (K) and 37 % (L1) apart, 1e5 gave 0.27 % and 2.3 %, 1e4 2.4e-5 and 2.8e-4. Case 2's
#: start (LQR gains ~1200, needed to put A - BK + Delta A in the strip) has no certificate with cond <= 1e4.
KAPPA_LADDER = (1e4, 1e5, 1e6, 1e8, 1e10)
KAPPA = KAPPA_LADDER[0]
#: Proximal weight (scaled coordinates) and its factor on a rejected step. 1e-2, not 1e-3: measured
#: with cond <= 1e4, the gains' spread across floating-point paths 1.1e-3 -> 2.4e-5 (K).
MU = 1e-2
MU_RETRY = 10.0


@dataclass
class Point:
    """An iterate: gains, certificate matrices and multipliers (numpy), per area; global strip matrices."""

    K: list
    L1: list
    P: list
    c: float
    beta: float
    O: list | None = None
    U: list | None = None
    R: np.ndarray | None = None
    S: np.ndarray | None = None
    Y: list | None = None                 # per-area control right half (A_i - B_i K_i), per area
    Yl: list | None = None                # per-area control left half, per area
    X: np.ndarray | None = None           # true-loop right half (Eq. (14) on w-perp x R^n)
    Xl: np.ndarray | None = None          # true-loop left half


@dataclass
class Problem:
    """What is designed: the areas (``dissipative.AreaData``) and the targets."""

    areas: list
    gamma: float | None                   # None: gamma^2 is a decision variable (objective min_gamma)
    observer: tuple | None = None         # (a or None, b) of the observers' strip (b = -alpha: a decay bound)
    control: tuple | None = None          # (a, b) of the control strip (global, on w-perp)
    area_control: tuple | None = None     # (a, b) of the control strip per area (A_i - B_i K_i)
    loop: tuple | None = None             # (a, b) of the true loop's region (Eq. (14) on w-perp x R^n)
    plant: object = None                  # for the control strip
    V: np.ndarray | None = None
    delta: float = DELTA
    observer_weight: float = 1e-3
    caps: tuple | None = None             # per area: upper bound of rho_K,i (None: none)
    kappa: float = KAPPA                  # conditioning floor of every Lyapunov matrix (``ica_lmis.floor``)


def symm(X):
    return (X + X.T) / 2
