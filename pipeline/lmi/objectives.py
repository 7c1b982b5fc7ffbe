"""What a solve of the LMIs minimises, and how it imposes them (the extension point of the builders).

``Objective`` and the built-in objectives by name (``OBJECTIVES``): ``feasibility``, ``min_t``,
``min_t_original`` (feasp), ``min_gamma`` (gamma^2 a decision variable),
``min_gain(kappa)`` (a gain-size bound with a conditioning bound) and
``Objective.linear(C)`` (a linear functional, for sampling the certified set);
each says whether the main LMIs are imposed at the fixed margin or with t, and
whether the radius bound applies.
"""
from __future__ import annotations

import hashlib
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial

import numpy as np


@dataclass(frozen=True)
class Objective:
    """What a solve minimises and how the main LMIs are imposed (the extension point).

    * ``name``: recorded in every attempt, outcome and certificate.
    * ``main``: ``"margin"``: S L S <= -margin I for every LMI of ``lmis``;
      ``"t"``: S L S <= t I with t a decision variable (s["t"] in ``cost``);
      ``"t_original"``: L <= t I in the paper's coordinates (S L S <= t S^2).
    * ``scalars``: names of extra scalar decision variables (unscaled).
    * ``extra(spec, Z, Q, M1, M2, s, bmat) -> {name: X}``: extra matrix inequalities
      X <= 0 (semidefinite, no margin), written with the arithmetic of ``lmis`` (it is
      called with numpy arrays, cvxpy expressions and ``affine.Affine`` /
      ``sparse_affine.SparseAffine``); Z, Q, M1, M2 the unscaled per-area blocks (M1 = K Z,
      M2 = Q L1 when the gains are fixed), s the dict of scalars.
    * ``congruence(spec, scaling, name) -> vector | None``: diagonal of S for the extra
      LMI ``name`` (imposed as S X S <= 0; congruence keeps its sign); None: S = I.
    * ``cost(Z, Q, M1, M2, s) -> affine scalar`` to minimise (None: 0); with
      ``cost_scaled`` it receives the scaled blocks (Zh, Qh, M1h, M2h) instead,
      the coordinates of the radius bound.
    * ``radius``: impose ||(Zh, Qh, M1h, M2h)||_2 <= radius (feasp's options(3)).
    * ``gamma2``: the scalar of ``scalars`` that replaces gamma^2 in Omega_33, or None.
    * ``params``: hashable (key, value) pairs, recorded.
    * ``scalar_scale(spec, scaling) -> {name: factor}``: each scalar is solved for as
      factor * (an O(1) unknown), for conditioning only (None: factor 1).
    """

    name: str
    main: str = "margin"
    scalars: tuple = ()
    extra: Callable | None = None
    congruence: Callable | None = None
    cost: Callable | None = None
    cost_scaled: bool = False
    radius: bool = False
    gamma2: str | None = None
    params: tuple = ()
    doc: str = ""
    scalar_scale: Callable | None = None
    #: weight mu of a proximal term mu sum ||Xh - T||_F^2 over the scaled matrix blocks in the
    #: margin's coordinates (T = I for Z_i, Q_i, 0 for M_1i, M_2i), which makes the problem strictly
    #: convex in them; 0: none. Direct backend only (``conic._build_direct``).
    prox: float = 0.0

    def __post_init__(self):
        if self.main not in ("margin", "t", "t_original"):
            raise ValueError(f"objective {self.name!r}: main must be margin, t or t_original, not {self.main!r}")
        if self.gamma2 is not None and self.gamma2 not in self.scalars:
            raise ValueError(f"objective {self.name!r}: gamma2 {self.gamma2!r} is not one of its scalars")
        if "t" in self.scalars:
            raise ValueError(f"objective {self.name!r}: the scalar name 't' is reserved")

    @staticmethod
    def linear(C, name: str = "linear", coordinates: str = "scaled") -> "Objective":
        """Minimise <C, (Zh, Qh, M1h, M2h)> = sum of trace(C_X^T X) at the fixed margin, within the radius.

        C = (CZ, CQ, CM1, CM2), lists of per-area arrays shaped like Z_i, Q_i, M_1i, M_2i
        (CM1, CM2 may be omitted or None: zero; they must be with fixed gains). With
        ``coordinates="scaled"`` (default) the functional acts on the scaled blocks, where
        every entry is O(1) at a solution and the radius bound lives (random directions then
        explore the set evenly); ``"original"`` on Z, Q, M1, M2 themselves.
        """
        if coordinates not in ("scaled", "original"):
            raise ValueError(f"coordinates must be scaled or original, not {coordinates!r}")
        C = tuple(None if c is None else tuple(np.asarray(x, dtype=float) for x in c) for c in C)
        C = C + (None,) * (4 - len(C))
        digest = hashlib.sha256(b"".join(x.tobytes() for c in C if c is not None for x in c)).hexdigest()[:12]
        return Objective(name, cost=partial(_linear_cost, C), cost_scaled=coordinates == "scaled", radius=True,
                         params=(("C_sha256", digest), ("coordinates", coordinates)),
                         doc=f"min <C, (Z, Q, M1, M2)> ({coordinates} coordinates) at the fixed margin, within the radius")

    def as_dict(self) -> dict:
        return {"name": self.name, "main": self.main, "scalars": list(self.scalars), "radius": self.radius,
                "gamma2": self.gamma2, "params": dict(self.params), "doc": self.doc}


def inner_product(C, X):
    """<C, X> = sum_ij C_ij X_ij as a 1 x 1 expression, with ``@`` only (works for every backend)."""
    I = np.eye(C.shape[1])
    return sum(C[:, j:j + 1].T @ X @ I[:, j:j + 1] for j in range(C.shape[1]))


def _linear_cost(C, Z, Q, M1, M2, s):
    terms = []
    for Cs, Xs in zip(C, (Z, Q, M1, M2)):
        if Cs is None:
            continue
        if Xs is None:
            raise ValueError("a linear objective on M1/M2 needs them as decision variables (no fixed gains)")
        terms += [inner_product(c, x) for c, x in zip(Cs, Xs) if np.any(c)]
    return sum(terms) if terms else 0.0


def _cost_t(Z, Q, M1, M2, s):
    return s["t"]


def _cost_gamma2(Z, Q, M1, M2, s):
    return s["gamma2"]


def _cost_gain(Z, Q, M1, M2, s):
    return s["rho_K"] + s["rho_L"]


def _gain_extra(spec, Z, Q, M1, M2, s, bmat, kappa: float):
    """Per area: [[rho_K I, M1_i], [M1_i^T, Z_i]] >= 0, [[rho_L I, M2_i^T], [M2_i, Q_i]] >= 0,
    z I <= Z_i <= kappa z I, q I <= Q_i <= kappa q I (as X <= 0)."""
    out = {}
    for i in range(spec.N):
        n, m, p = Z[i].shape[0], M1[i].shape[0], M2[i].shape[1]
        In = np.eye(n)
        out[f"gain_K_{i + 1}"] = -bmat([[s["rho_K"] * np.eye(m), M1[i]], [M1[i].T, Z[i]]])
        out[f"gain_L_{i + 1}"] = -bmat([[s["rho_L"] * np.eye(p), M2[i].T], [M2[i], Q[i]]])
        out[f"cond_Z_low_{i + 1}"] = s["z"] * In - Z[i]
        out[f"cond_Z_high_{i + 1}"] = Z[i] - kappa * s["z"] * In
        out[f"cond_Q_low_{i + 1}"] = s["q"] * In - Q[i]
        out[f"cond_Q_high_{i + 1}"] = Q[i] - kappa * s["q"] * In
    return out


def _gain_congruence(spec, scaling, name):
    """1 on the rho blocks, 1/z (1/q) on Z_i (Q_i) rows, so that Z_i, Q_i become Zh_i, Qh_i."""
    i = int(name.rsplit("_", 1)[1]) - 1
    if name.startswith("gain_K"):
        return np.concatenate([np.ones(spec.Bi[i].shape[1]), 1 / scaling.zi(i)])
    if name.startswith("gain_L"):
        return np.concatenate([np.ones(spec.Ci[i].shape[0]), 1 / scaling.qi(i)])
    return 1 / (scaling.zi(i) if name.startswith("cond_Z") else scaling.qi(i))


#: Default conditioning bound of ``min_gain``: cond(Z_i), cond(Q_i) <= KAPPA.
KAPPA = 1e4


def _gain_scalar_scale(spec, scaling):
    """z ~ Z_kk and q ~ Q_kk (geometric means of the scaling's z_k^2, q_k^2)."""
    gz = float(np.exp(np.mean(2 * np.log(np.asarray(scaling.z)))))
    gq = float(np.exp(np.mean(2 * np.log(np.asarray(scaling.q)))))
    return {"z": gz, "q": gq, "rho_L": gq}


def min_gain(kappa: float = KAPPA) -> Objective:
    """Minimise rho_K + rho_L at the fixed margin (no radius), subject to, per area i,

        [[rho_K I, M1_i], [M1_i^T, Z_i]] >= 0  <=>  K_i Z_i K_i^T <= rho_K I  (Schur, Z_i > 0, M1_i = K_i Z_i)
        [[rho_L I, M2_i^T], [M2_i, Q_i]] >= 0  <=>  L_i1^T Q_i L_i1 <= rho_L I  (M2_i = Q_i L_i1)
        z I <= Z_i <= kappa z I,  q I <= Q_i <= kappa q I  (so cond(Z_i), cond(Q_i) <= kappa).

    What it bounds: with Z_i >= z I, K_i K_i^T <= K_i Z_i K_i^T / z, so ||K_i||_2^2 <= rho_K / z,
    and likewise ||L_i1||_2^2 <= rho_L / q. It does not minimise ||K_i|| itself (that is not
    convex in these variables); the conditioning bound is what stops Z_i from growing along a
    direction K_i does not see.
    """
    return Objective("min_gain", scalars=("rho_K", "rho_L", "z", "q"), extra=partial(_gain_extra, kappa=float(kappa)),
                     congruence=_gain_congruence, cost=_cost_gain, params=(("kappa", float(kappa)),),
                     scalar_scale=_gain_scalar_scale,
                     doc=f"min rho_K + rho_L (K_i Z_i K_i^T <= rho_K I, L_i1^T Q_i L_i1 <= rho_L I, cond <= {kappa:g})"
                         " at the fixed margin")


FEASIBILITY = Objective("feasibility", doc="any point with S L S <= -margin I")
MIN_T = Objective("min_t", main="t", cost=_cost_t, radius=True, doc="feasp: min t, S L S <= t I, within the radius")
MIN_T_ORIGINAL = Objective("min_t_original", main="t_original", cost=_cost_t, radius=True,
                           doc="feasp in the paper's coordinates: min t, L <= t I, within the radius")
MIN_GAMMA = Objective("min_gamma", scalars=("gamma2",), cost=_cost_gamma2, gamma2="gamma2",
                      doc="min gamma^2 (Omega_33 = -gamma^2 I a decision variable) at the fixed margin")

#: Objectives by name (a string passed to ``build``/``synthesize`` is looked up here).
OBJECTIVES = {o.name: o for o in (FEASIBILITY, MIN_T, MIN_T_ORIGINAL, MIN_GAMMA, min_gain())}


def as_objective(objective) -> Objective:
    if isinstance(objective, Objective):
        return objective
    try:
        return OBJECTIVES[objective]
    except (KeyError, TypeError):
        raise ValueError(f"unknown objective {objective!r} (known: {', '.join(OBJECTIVES)})") from None
