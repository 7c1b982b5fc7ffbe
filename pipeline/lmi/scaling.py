"""The scaled coordinates every LMI is solved in: a diagonal change of variables and a congruence per LMI.

Why: Z ~ 1e-3 and Q ~ 1e2 at solutions, so the raw problem spans ~10
orders of magnitude and Clarabel fails on it, measured. Variables are
substituted Z = s_z Zh, M_1 = s_z M1h, Q = s_q Qh, M_2 = s_q M2h and every LMI L
is imposed as S^T L S << -delta I with a fixed diagonal congruence S that makes
its diagonal blocks O(1) (``Scaling``). Congruence preserves inertia, so the
sign of every LMI is unchanged; only the meaning of the margin delta and of
t (``objective="min_t"``) is in the scaled coordinates, and both are recorded.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model.plant import N_STATES
from .spec import Spec
from .variants import Variant


def _nearest_powers_of_two(values) -> tuple[float, ...]:
    """Each value rounded to the nearest power of two in log scale."""
    return tuple(float(2.0 ** np.round(np.log2(x))) for x in values)


@dataclass(frozen=True)
class Scaling:
    """Diagonal variable substitution and per-block congruence (see the module docstring).

    Z = D_z Zh D_z, M_1i = M1h_i D_zi, Q = D_q Qh D_q, M_2i = D_qi M2h_i with
    D_z = diag(z), D_q = diag(q) (z, q > 0, one entry per state; a state
    coordinate change, so K_i and L_i1 are recovered unchanged). Each LMI L is
    imposed as S L S with S diagonal: for Omega, per block,
    [1/z, 1/q, 1/gamma, 1, eps1^-1/2, eps1^1/2, eps2^1/2 / z, eps2^-1/2 / z]
    (blocks 5, 6 only when present), which turns every constant diagonal
    block into -I and Z, Q into Zh, Qh; strips and Z_i get 1/z, observer
    strips and Q_i get 1/q. With z_k^2 ~ Z_kk and q_k^2 ~ Q_kk at a solution,
    every scaled LMI is O(1) there.
    """

    z: tuple
    q: tuple

    @classmethod
    def uniform(cls, s_z: float, s_q: float, n: int) -> "Scaling":
        return cls(tuple([s_z ** 0.5] * n), tuple([s_q ** 0.5] * n))

    @classmethod
    def from_point(cls, Z, Q) -> "Scaling":
        """z_k = sqrt(Z_kk), q_k = sqrt(Q_kk) of a (positive definite) solution."""
        z = np.concatenate([np.sqrt(np.diag(x)) for x in Z])
        q = np.concatenate([np.sqrt(np.diag(x)) for x in Q])
        return cls(tuple(float(v) for v in z), tuple(float(v) for v in q))

    def rounded(self) -> "Scaling":
        """Every z_k, q_k rounded to the nearest power of two (in log2): coordinates that are a
        function of the problem, not of the last digits of the point they were read from.

        Why: the margin of every LMI is imposed in the coordinates of a pilot point (``lmi``,
        ``rule``); read off an interior point as it is, they carry that point's floating-point
        path (the pilot's diagonal agrees to ~2e-5 across paths, measured), rounded they are the
        same numbers wherever the point differs by less than the distance to a rounding boundary.
        Within a factor sqrt 2 of the point's own diagonal, so the scaled LMIs stay O(1) there."""
        return Scaling(_nearest_powers_of_two(self.z), _nearest_powers_of_two(self.q))

    def zi(self, i: int) -> np.ndarray:
        return np.asarray(self.z[N_STATES * i:N_STATES * (i + 1)])

    def qi(self, i: int) -> np.ndarray:
        return np.asarray(self.q[N_STATES * i:N_STATES * (i + 1)])

    def congruence(self, spec: Spec, variant: Variant, name: str) -> np.ndarray:
        """Diagonal of S (a vector) with S L S the scaled LMI ``name``."""
        z, q = np.asarray(self.z), np.asarray(self.q)
        if name == "Omega":
            nq = sum(f.shape[1] for f in spec.Fi)
            r, n = spec.Cx.shape[0], spec.n
            parts = [1 / z, 1 / q, np.full(nq, 1 / spec.gamma), np.ones(r)]
            if variant.interaction_bound:
                parts += [np.full(n, spec.eps1 ** -0.5), np.full(n, spec.eps1 ** 0.5)]
            parts += [spec.eps2 ** 0.5 / z, spec.eps2 ** -0.5 / z]
            return np.concatenate(parts)
        if name in ("strip_control_right", "strip_control_left"):
            return 1 / z
        i = int(name.rsplit("_", 1)[1]) - 1
        if name.startswith("strip_control") or name.startswith("Z_"):
            return 1 / self.zi(i)
        if name.startswith("strip_observer") or name.startswith("Q_"):
            return 1 / self.qi(i)
        raise KeyError(name)

    def as_dict(self) -> dict:
        return {"z": list(self.z), "q": list(self.q)}


#: Uniform starting scales (Z ~ s_z I, Q ~ s_q I), tried in this order until a
#: pilot solve succeeds; measured solutions of the paper cases have Z ~ 1e-4..1e2
#: and Q ~ 1e2..1e9. A scale changes only the conditioning, never the feasible set.
SCALING_LADDER = ((1e-3, 1e2), (1e-3, 1e4), (1e-4, 1e6), (1e-2, 1e4))


def default_scaling(spec: Spec) -> Scaling:
    return Scaling.uniform(*SCALING_LADDER[0], spec.n)
