"""The certificate: every LMI of ``omega.lmis`` recomputed with numpy at a point, never the solver's word.

Certificates are always this re-check (``recheck``, ``certified``); the gains are recovered
from a certified point (``gains``).
"""
from __future__ import annotations

import numpy as np

from .objectives import as_objective
from .omega import lmis
from .scaling import Scaling
from .spec import Spec
from .variants import Variant


def spectral_norm_sym(eigenvalues: np.ndarray) -> float:
    """||L||_2 of a symmetric L from its eigenvalues: max |lambda| (the singular values of a
    symmetric matrix are |lambda|). Why not ``np.linalg.norm(L, 2)``: that is an SVD beside the
    eigendecomposition the re-check computes anyway; at N = 50 the SVDs were 5.7 s of a 34 s
    synthesis (cProfile). The two agree to rounding (tests/lmi/test_recheck.py).

    Parameters
    ----------
    eigenvalues : numpy.ndarray
        (k,) eigenvalues of the symmetric matrix.

    Returns
    -------
    float
        max |lambda|.
    """
    return float(max(abs(eigenvalues.min()), abs(eigenvalues.max())))


def recheck(spec: Spec, variant: Variant, scaling: Scaling, Z, Q, M1, M2, g2: float | None = None) -> dict:
    """Largest eigenvalue of every LMI at a point, recomputed with numpy.

    Returns {name: {"lmax": in the original coordinates, "lmax_scaled": of S L S,
    "norm_scaled": ||S L S||_2, "float_floor": n eps ||S L S||}}. Congruence
    preserves inertia, so the sign of lmax_scaled is the sign of L; it is the
    scaled matrix whose eigenvalues floating point resolves (the original one
    mixes blocks of size 1e-4 and 1e9, so its float floor, n eps ||L||, can
    exceed its true largest eigenvalue). The point is symmetrised first. ``g2``: the
    gamma^2 of Omega_33 when it was a decision variable (``min_gamma``).

    Parameters
    ----------
    spec : Spec
        The problem's data.
    variant : Variant
        The formulation (which parts of Delta A the LMIs keep).
    scaling : Scaling
        The congruence S of every LMI (the margin's coordinates).
    Z, Q : list of numpy.ndarray
        Per-area Z_i, Q_i (n_i x n_i).
    M1, M2 : list of numpy.ndarray
        Per-area M_1i (m_i x n_i), M_2i (n_i x p_i).
    g2 : float, optional
        gamma^2 in Omega_33 instead of spec.gamma^2.

    Returns
    -------
    dict of str to dict
        {LMI name (``omega.lmis``): ``check_entry`` record}; the values are dimensionless in the
        scaled coordinates.
    """
    Z = [(z + z.T) / 2 for z in Z]
    Q = [(x + x.T) / 2 for x in Q]
    out = {}
    for name, L in lmis(spec, variant, Z, Q, M1, M2, g2=g2).items():
        L = (L + L.T) / 2
        s = scaling.congruence(spec, variant, name)
        Ls = s[:, None] * L * s[None, :]
        out[name] = check_entry(L, Ls)
    return out


def check_entry(L: np.ndarray, Ls: np.ndarray) -> dict:
    """One LMI's re-check record (``recheck``; ``separated.recheck_area`` per area): L in the original
    coordinates, Ls = S L S symmetric; the keys ``certified`` reads.

    Parameters
    ----------
    L : numpy.ndarray
        (k x k) symmetric LMI matrix in the original coordinates.
    Ls : numpy.ndarray
        (k x k) S L S (symmetric).

    Returns
    -------
    dict of str to float
        {"lmax": lambda_max(L), "lmax_scaled": lambda_max(Ls), "norm_scaled": ||Ls||_2,
        "float_floor": k eps ||Ls||_2}.
    """
    ev = np.linalg.eigvalsh(Ls)
    nrm = spectral_norm_sym(ev)
    return {"lmax": float(np.linalg.eigvalsh(L).max()), "lmax_scaled": float(ev.max()),
            "norm_scaled": nrm, "float_floor": float(L.shape[0] * np.finfo(float).eps * nrm)}


def recheck_extra(spec: Spec, objective, scaling: Scaling, Z, Q, M1, M2, values: dict) -> dict:
    """Largest eigenvalue of each extra LMI of ``objective`` (X <= 0) at a point, with numpy.

    {name: {"lmax": of X, "lmax_scaled": of S X S}}; these bound the objective, they are not
    part of the certificate (``certified`` judges the LMIs of ``lmis``).

    Parameters
    ----------
    spec : Spec
        The problem's data.
    objective : str or Objective
        The objective whose ``extra`` LMIs are recomputed.
    scaling : Scaling
        Coordinates for the objective's ``congruence``.
    Z, Q, M1, M2 : list of numpy.ndarray
        The point's per-area blocks (as for ``recheck``).
    values : dict
        The objective's extra scalars at the point (``Solution.extra``).

    Returns
    -------
    dict of str to dict
        {name: {"lmax", "lmax_scaled"}}; {} when the objective has no extra LMIs.
    """
    obj = as_objective(objective)
    if obj.extra is None:
        return {}
    Z = [(z + z.T) / 2 for z in Z]
    Q = [(x + x.T) / 2 for x in Q]
    out = {}
    for name, X in obj.extra(spec, Z, Q, M1, M2, dict(values), np.block).items():
        X = (X + X.T) / 2
        sv = obj.congruence(spec, scaling, name) if obj.congruence else None
        Xs = X if sv is None else sv[:, None] * X * sv[None, :]
        out[name] = {"lmax": float(np.linalg.eigvalsh(X).max()), "lmax_scaled": float(np.linalg.eigvalsh(Xs).max())}
    return out


def certified(checks: dict, margin: float) -> tuple[bool, str]:
    """Every scaled LMI negative definite beyond half the margin and beyond float noise.

    Half: the solver meets S L S << -margin I only to its feasibility tolerance
    (1e-9 << margin/2), so a recomputed value above -margin/2 means the solver's
    point is not what it claimed. Returns (passed, reason of the first failure).

    Parameters
    ----------
    checks : dict
        {name: record} of ``recheck`` (keys "lmax_scaled", "float_floor").
    margin : float
        The solve's margin (dimensionless, scaled coordinates); the bound is -margin / 2.

    Returns
    -------
    passed : bool
        Every LMI below -margin / 2 and below -float_floor.
    reason : str
        The first failure ("" when passed).
    """
    for name, c in checks.items():
        if not c["lmax_scaled"] <= -margin / 2:
            return False, f"{name}: recomputed lambda_max of the scaled LMI is {c['lmax_scaled']:.3e} > -{margin / 2:.1e}"
        if not c["lmax_scaled"] < -c["float_floor"]:
            return False, (f"{name}: recomputed lambda_max {c['lmax_scaled']:.3e} is not below the float floor "
                           f"{c['float_floor']:.1e}")
    return True, ""


def gains(Z, Q, M1, M2) -> tuple[list, list, list, list]:
    """K_i = M_1i Z_i^{-1}, L_i1 = Q_i^{-1} M_2i (Theorem 2), with cond(Z_i), cond(Q_i).

    Parameters
    ----------
    Z, Q : list of numpy.ndarray
        Per-area Z_i, Q_i (n_i x n_i; symmetrised before use).
    M1, M2 : list of numpy.ndarray
        Per-area M_1i (m_i x n_i), M_2i (n_i x p_i).

    Returns
    -------
    K : list of numpy.ndarray
        K_i (m_i x n_i).
    L1 : list of numpy.ndarray
        L_i1 (n_i x p_i).
    cond_Z, cond_Q : list of float
        2-norm condition numbers of Z_i and Q_i.
    """
    K, L1, cz, cq = [], [], [], []
    for z, x, m1, m2 in zip(Z, Q, M1, M2):
        z, x = (z + z.T) / 2, (x + x.T) / 2
        K.append(np.linalg.solve(z, m1.T).T)
        L1.append(np.linalg.solve(x, m2))
        cz.append(float(np.linalg.cond(z)))
        cq.append(float(np.linalg.cond(x)))
    return K, L1, cz, cq
