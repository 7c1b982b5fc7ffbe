"""Direct conic backend: Clarabel's (P, q, A, b, cones) assembled from affine matrix expressions.

Why: cvxpy's canonicalisation of one LMI problem of this project (one PSD cone of
order 78 or 108, 92 to 152 scalars) took 80 to 210 ms, more than Clarabel's own
setup and solve (issue 9; profile in the commit message). The LMIs are affine
in the decision vector x, so ``L(x) = L_0 + sum_k x_k L_k`` exactly, and the
coefficients L_k are what the numpy arithmetic of ``omega.lmis`` computes when
it is fed ``Affine`` blocks instead of arrays: the same code builds the
solver's data, cvxpy's constraints (cross-check, tests) and the numpy re-check.

``Affine`` holds the constant term and every coefficient as one dense tensor
``data[k]`` (k = 0 the constant, k >= 1 the coefficient of x_{k-1}); only the
operations the LMIs use are defined (+, -, scalar *, constant @, .T, ``bmat``),
and a product of two decision-dependent expressions raises TypeError, so an
expression that is not affine cannot be built by mistake. Nothing is obtained
by subtracting evaluations, so the coefficients carry no cancellation error.
``SparseAffine`` is the same arithmetic, value for value, with the coefficients stored as
sparse triplets; ``conic`` builds every LMI with it (the dense tensor is (K, n, n), too large
at N = 50 areas); ``Affine`` remains for ``Program`` and as the tests' reference.

Clarabel's conventions (clarabel 0.11): minimise x^T P x / 2 + q^T x subject to
A x + s = b, s in K. For a PSD cone of order n, s is the upper triangle of a
symmetric matrix S, column by column, with the off-diagonal entries scaled by
sqrt(2) (``svec``, so that <svec X, svec Y> = trace(X Y)). A constraint
``X(x) <= 0`` (negative semidefinite) is ``-X(x) in PSD``, i.e.
``b = -svec(X_0)``, ``A[:, k] = svec(X_k)``. A second-order cone (s_0, s_1)
requires s_0 >= ||s_1||_2.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .affine import Affine, triu_index, unit_blocks, unpack
from .blockmat import psd_block
from .clarabel_call import solve_conic
# Kept reachable as ``sdp.X`` for ``run.stages`` and the tests that select the memo or the linear solver.


def trace(X: Affine) -> Affine:
    """tr X of a square Affine (a scalar Affine)."""
    return Affine(np.trace(X.data, axis1=1, axis2=2))


@dataclass
class ProgramResult:
    status: str
    values: dict | None        # name -> the decision matrix (or float) at the solution (status optimal only)
    iterations: int | None
    solver_time: float         # Clarabel's own setup + solve, wall (s)
    wall_time: float           # everything: building the data and the solve (s)
    message: str = ""
    solve_time: float = float("nan")    # Clarabel's reported solve time (s)


class Program:
    """A small conic program over named decision matrices, written with numpy arithmetic.

    ``Program({"X": ((5, 5), True), "M": ((1, 5), False), "t": ((), False)})`` declares the
    decision matrices (symmetric ones by their upper triangle; shape () a scalar); ``p.x[name]`` is
    each as an ``Affine``. Constraints: ``psd(X)`` (sym X >= 0), ``nsd(X, margin)`` (sym X <=
    -margin I), ``nonneg(e)`` (scalar e >= 0), ``norm_le(names, r)`` (||vec of those matrices||_2
    <= r, the Frobenius norm of each); ``minimize(e)``; ``solve(opts)``. The data go to Clarabel
    directly (``solve_conic``: the panic fallback included); a cvxpy problem with the same
    constraints is the cross-check in the tests. For the per-area problems of the separated
    baseline, where cvxpy's canonicalisation cost more than Clarabel's solve (issue 9).
    """

    def __init__(self, variables: dict):
        self.names = list(variables)
        shapes = [tuple(shp) if len(shp) else (1, 1) for shp, _ in variables.values()]
        sym = [bool(y) for _, y in variables.values()]
        self._shapes, self._sym = shapes, sym
        sizes = [s[0] * (s[0] + 1) // 2 if y else s[0] * s[1] for s, y in zip(shapes, sym)]
        starts = np.concatenate([[0], np.cumsum(sizes)]).astype(int)
        nx = int(starts[-1])
        blocks, self._w, _ = unit_blocks(shapes, sym, 1 + nx, 0)
        self.nx = nx
        self._scalar = [len(v[0]) == 0 for v in variables.values()]
        self.x = {n: (Affine(b.data[:, 0, 0]) if sc else b) for n, b, sc in zip(self.names, blocks, self._scalar)}
        self._slices = {n: slice(int(a), int(z)) for n, a, z in zip(self.names, starts[:-1], starts[1:])}
        self._rows: list = []          # (A triplets rows, cols, vals, b, cone)
        self._cost = np.zeros(nx)
        self._quad = np.zeros(nx)      # diagonal of Clarabel's P (``prox``)

    # constraints are s = b - A x in a cone
    def psd(self, X: Affine, name: str = "") -> None:
        import clarabel

        blk = psd_block(name, X)
        self._rows.append((blk.crow, blk.ccol, -blk.cval, blk.const.copy(), clarabel.PSDTriangleConeT(blk.n)))

    def nsd(self, X: Affine, margin: float = 0.0, name: str = "") -> None:
        import clarabel

        blk = psd_block(name, X)
        b = -blk.const - margin * (blk.rows == blk.cols)
        self._rows.append((blk.crow, blk.ccol, blk.cval, b, clarabel.PSDTriangleConeT(blk.n)))

    def nonneg(self, e: Affine) -> None:
        import clarabel

        nz = np.flatnonzero(e.data[1:])
        self._rows.append((np.zeros(nz.size, dtype=np.int64), nz, -e.data[1:][nz], np.array([e.data[0]]),
                           clarabel.NonnegativeConeT(1)))

    def norm_le(self, names: list[str], radius: float) -> None:
        import clarabel

        idx = np.concatenate([np.arange(self.nx)[self._slices[n]] for n in names])
        self._rows.append((np.arange(1, idx.size + 1), idx, -self._w[idx], np.concatenate([[radius], np.zeros(idx.size)]),
                           clarabel.SecondOrderConeT(idx.size + 1)))

    def minimize(self, e: Affine | None) -> None:
        self._cost = np.zeros(self.nx) if e is None else np.asarray(e.data[1:], dtype=float).copy()

    def prox(self, name: str, center, weight: float) -> None:
        """Add weight * ||X - center||_F^2 to the cost (X the decision matrix ``name``; a quadratic
        term, Clarabel's P): each scalar counts with its Frobenius weight squared (2 off the
        diagonal of a symmetric matrix), so the term is the Frobenius distance itself."""
        sl = self._slices[name]
        shp, sym = self._shapes[self.names.index(name)], self._sym[self.names.index(name)]
        c = np.atleast_2d(np.asarray(center, dtype=float)).reshape(shp)
        if sym:
            r, cc = triu_index(shp[0])
            x0 = c[r, cc]
        else:
            x0 = c.reshape(-1, order="F")
        w = weight * self._w[sl] ** 2
        self._quad[sl] += 2.0 * w
        self._cost[sl] += -2.0 * w * x0

    def data(self):
        """Clarabel's (P, q, A, b, cones)."""
        sizes = [len(r[3]) for r in self._rows]
        off = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
        A = sp.csc_matrix((np.concatenate([r[2] for r in self._rows]),
                           (np.concatenate([r[0] + o for r, o in zip(self._rows, off)]),
                            np.concatenate([r[1] for r in self._rows]))), shape=(int(off[-1]), self.nx))
        return sp.diags(self._quad, format="csc"), self._cost, A, np.concatenate([r[3] for r in self._rows]), \
            [r[4] for r in self._rows]

    def value(self, x: np.ndarray) -> dict:
        mats, _ = unpack(x, self._shapes, self._sym, 0)
        return {n: (float(m[0, 0]) if sc else m) for n, m, sc in zip(self.names, mats, self._scalar)}

    def solve(self, opts: dict | None = None, t0: float | None = None) -> ProgramResult:
        t0 = time.perf_counter() if t0 is None else t0
        P, q, A, b, cones = self.data()
        res = solve_conic(P, q, A, b, cones, dict(opts or {}))
        values = self.value(res.x) if res.status in ("optimal", "optimal_inaccurate") and res.x is not None else None
        return ProgramResult(res.status, values, res.iterations, res.solver_time, time.perf_counter() - t0, res.message,
                             res.solve_time)
