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

import contextlib
import functools
import os
import sys
import tempfile
import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

SQRT2 = float(np.sqrt(2.0))


class Affine:
    """An affine matrix expression data[0] + sum_k x_k data[k + 1]; shape (r, c), or () for a scalar."""

    __array_ufunc__ = None       # ndarray @ Affine and ndarray + Affine defer to the reflected methods

    def __init__(self, data: np.ndarray):
        self.data = data

    @property
    def shape(self):
        return self.data.shape[1:]

    @property
    def K(self) -> int:
        return self.data.shape[0]

    @property
    def T(self) -> "Affine":
        return self if self.data.ndim == 1 else Affine(np.swapaxes(self.data, -1, -2))

    def _const(self, c) -> np.ndarray:
        c = np.asarray(c, dtype=float)
        out = np.zeros((self.K,) + np.broadcast_shapes(self.shape, c.shape))
        out[0] = c
        return out

    def __add__(self, o):
        if isinstance(o, Affine):
            return Affine(self.data + o.data)
        d = self.data.copy()
        d[0] = d[0] + o
        return Affine(d)

    __radd__ = __add__

    def __neg__(self):
        return Affine(-self.data)

    def __sub__(self, o):
        return self + (-o)

    def __rsub__(self, o):
        return (-self) + o

    def __mul__(self, o):
        if isinstance(o, Affine):
            raise TypeError("product of two decision-dependent expressions is not affine")
        o = np.asarray(o, dtype=float)
        if o.ndim == 0:
            return Affine(self.data * float(o))
        if self.data.ndim == 1:              # scalar expression times a constant matrix
            return Affine(self.data[:, None, None] * o[None])
        return Affine(self.data * o[None])   # elementwise

    __rmul__ = __mul__

    def __truediv__(self, o):
        return Affine(self.data / float(o))

    def __matmul__(self, o):
        if isinstance(o, Affine):
            raise TypeError("product of two decision-dependent expressions is not affine")
        return Affine(np.matmul(self.data, np.asarray(o, dtype=float)))

    def __rmatmul__(self, o):
        return Affine(np.matmul(np.asarray(o, dtype=float), self.data))


class Blocks(Affine):
    """A block matrix of Affine and constant blocks, kept as blocks (``bmat``'s result).

    ``psd_block`` reads it block by block, so the large LMI is never formed as one dense
    (K, n, n) tensor; any other operation forms it (``data``) on first use.
    """

    def __init__(self, grid, K: int):
        self.grid = grid
        self._K = K
        self.rsz = [next(_shape2(b)[0] for b in row) for row in grid]
        self.csz = [_shape2(b)[1] for b in grid[0]]
        self._data = None

    @property
    def K(self) -> int:
        return self._K

    @property
    def shape(self):
        return (sum(self.rsz), sum(self.csz))

    @property
    def data(self) -> np.ndarray:
        if self._data is None:
            full = []
            for row in self.grid:
                out = []
                for b in row:
                    if isinstance(b, Affine):
                        out.append(b.data if b.data.ndim == 3 else b.data[:, None, None])
                    else:
                        d = np.zeros((self._K,) + b.shape)
                        d[0] = b
                        out.append(d)
                full.append(np.concatenate(out, axis=2))
            self._data = np.concatenate(full, axis=1)
        return self._data


def _shape2(b):
    if isinstance(b, SparseAffine):
        return b._rc()
    if isinstance(b, Affine):
        return (1, 1) if b.data.ndim == 1 else b.shape
    return b.shape


def bmat(rows) -> Affine:
    """Block matrix of Affine and constant blocks (the ``bmat`` argument of ``omega.lmis``); of
    SparseAffine and constant blocks, one SparseAffine."""
    if any(isinstance(b, SparseAffine) for row in rows for b in row):
        return _sparse_grid(rows, from_bmat=True)
    K = next(b.K for row in rows for b in row if isinstance(b, Affine))
    grid = [[b if isinstance(b, Affine) else np.atleast_2d(np.asarray(b, dtype=float)) for b in row] for row in rows]
    return Blocks(grid, K)


def unit_blocks(shapes: list[tuple], symmetric: list[bool], K: int, offset: int) -> tuple[list, np.ndarray, int]:
    """Affine blocks for decision matrices whose free entries are x[offset:offset + k].

    A symmetric block has one scalar per upper-triangle entry (E_ij + E_ji off the
    diagonal); ``weights`` is the Frobenius weight of each scalar in vec(block) (1 on
    the diagonal and for general blocks, sqrt 2 off the diagonal of a symmetric one),
    so that ||vec(all blocks)||_2 = ||weights * x||_2. Returns (blocks, weights, next offset).
    """
    blocks, weights = [], []
    k = offset
    for shp, sym in zip(shapes, symmetric):
        d = np.zeros((K,) + tuple(shp))
        if sym:
            n = shp[0]
            for j in range(n):
                for i in range(j + 1):
                    d[1 + k, i, j] = 1.0
                    d[1 + k, j, i] = 1.0
                    weights.append(1.0 if i == j else SQRT2)
                    k += 1
        else:
            for j in range(shp[1]):
                for i in range(shp[0]):
                    d[1 + k, i, j] = 1.0
                    weights.append(1.0)
                    k += 1
        blocks.append(Affine(d))
    return blocks, np.asarray(weights), k


def unpack(x: np.ndarray, shapes: list[tuple], symmetric: list[bool], offset: int) -> tuple[list, int]:
    """Inverse of ``unit_blocks``: the matrices at a point x."""
    out = []
    k = offset
    for shp, sym in zip(shapes, symmetric):
        M = np.zeros(shp)
        if sym:
            n = shp[0]
            for j in range(n):
                for i in range(j + 1):
                    M[i, j] = M[j, i] = x[k]
                    k += 1
        else:
            for j in range(shp[1]):
                for i in range(shp[0]):
                    M[i, j] = x[k]
                    k += 1
        out.append(M)
    return out, k


@functools.lru_cache(maxsize=256)
def triu_index(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Row and column indices of Clarabel's svec order (upper triangle, column by column).

    Cached (read-only arrays): an N = 50 synthesis asked for them 41,200 times, 11.6 s of its 131 s
    (profile, issue 9)."""
    cols = np.concatenate([np.full(j + 1, j) for j in range(n)])
    rows = np.concatenate([np.arange(j + 1) for j in range(n)])
    rows.flags.writeable = False
    cols.flags.writeable = False
    return rows, cols


def blkdiag(mats) -> Affine:
    """Block-diagonal of Affine (and constant) blocks as one dense Affine, placed in one array
    (``omega._blkdiag`` with ``bmat`` = ``bmat``: N^2 zero blocks and their concatenation cost 14 s
    of an N = 50 synthesis, profile of issue 9). Of SparseAffine blocks, one SparseAffine."""
    if any(isinstance(m, SparseAffine) for m in mats):
        sz = [_shape2(m) for m in mats]
        ro, co = np.cumsum([0] + [r for r, _ in sz]), np.cumsum([0] + [c for _, c in sz])
        return _placed([(ro[k], co[k], m) for k, m in enumerate(mats)], (int(ro[-1]), int(co[-1])), False)
    K = next(m.K for m in mats if isinstance(m, Affine))
    shapes = [_shape2(m) for m in mats]
    out = np.zeros((K, sum(r for r, _ in shapes), sum(c for _, c in shapes)))
    r0 = c0 = 0
    for m, (r, c) in zip(mats, shapes):
        if isinstance(m, Affine):
            out[:, r0:r0 + r, c0:c0 + c] = m.data if m.data.ndim == 3 else m.data[:, None, None]
        else:
            out[0, r0:r0 + r, c0:c0 + c] = m
        r0, c0 = r0 + r, c0 + c
    return Affine(out)


def svec(M: np.ndarray) -> np.ndarray:
    """svec of a symmetric matrix (``triu_index`` order, sqrt 2 on the off-diagonal)."""
    r, c = triu_index(M.shape[0])
    return np.where(r == c, 1.0, SQRT2) * M[r, c]


@dataclass
class PSDBlock:
    """One matrix inequality X(x) <= 0 in svec form, in unscaled coordinates.

    ``const`` = svec(X_0) (length n(n+1)/2); the coefficients as triplets ``crow``,
    ``ccol``, ``cval``: entry ``crow`` of svec(X_k), k = ``ccol`` (the symmetric part of
    each coefficient: the LMIs are symmetric by construction and are symmetrised, as
    cvxpy's ``(X + X.T) / 2``); ``coef`` the same as a sparse matrix (n(n+1)/2 x nx).
    ``rows``, ``cols`` the matrix indices of each svec entry (for the congruence).
    """

    name: str
    n: int
    const: np.ndarray
    crow: np.ndarray
    ccol: np.ndarray
    cval: np.ndarray
    nx: int
    rows: np.ndarray
    cols: np.ndarray

    @property
    def coef(self) -> sp.csr_matrix:
        return sp.csr_matrix((self.cval, (self.crow, self.ccol)), shape=(len(self.const), self.nx))

    def coo(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.crow, self.ccol, self.cval


def _concat(parts: list, dtype) -> np.ndarray:
    """np.concatenate of the parts, an empty array of ``dtype`` when there are none."""
    return np.concatenate(parts) if parts else np.zeros(0, dtype=dtype)


def psd_block(name: str, X: Affine) -> PSDBlock:
    """svec data of the symmetric part of X (``Affine`` or ``SparseAffine``, K = 1 + number of variables)."""
    if isinstance(X, SparseAffine):
        return _sparse_psd_block(name, X)
    n = X.shape[0]
    r, c = triu_index(n)
    if not isinstance(X, Blocks):
        w = np.where(r == c, 1.0, SQRT2)
        D = X.data
        vals = 0.5 * (D[:, r, c] + D[:, c, r]) * w[None, :]     # (K, ntri)
        k, e = np.nonzero(vals[1:])
        return PSDBlock(name, n, vals[0].copy(), e, k, vals[1:][k, e], X.K - 1, r, c)
    ro = np.concatenate([[0], np.cumsum(X.rsz)])
    const = np.zeros(len(r))
    pos_l, var_l, val_l = [], [], []
    nb = len(X.rsz)
    for bi in range(nb):
        for bj in range(bi, nb):
            U, Lw = X.grid[bi][bj], X.grid[bj][bi]
            parts = []
            for B, tr in ((U, False), (Lw, True)):
                if isinstance(B, Affine):
                    d = B.data if B.data.ndim == 3 else B.data[:, None, None]
                    parts.append(np.swapaxes(d, 1, 2) if tr else d)
                elif np.any(B):
                    parts.append((B.T if tr else B)[None])
            if not parts:
                continue
            Kp = max(p.shape[0] for p in parts)
            V = np.zeros((Kp,) + parts[0].shape[1:])
            for p in parts:
                V[:p.shape[0]] += 0.5 * p
            shape = V.shape[1:]
            ii, jj = np.nonzero(np.ones(shape, dtype=bool) if bi != bj else np.triu(np.ones(shape, bool)))
            gr, gc = ro[bi] + ii, ro[bj] + jj
            pos = gc * (gc + 1) // 2 + gr
            w = np.where(gr == gc, 1.0, SQRT2)
            E = V[:, ii, jj] * w[None, :]
            const[pos] += E[0]
            if Kp > 1:
                k, e = np.nonzero(E[1:])
                pos_l.append(pos[e])
                var_l.append(k)
                val_l.append(E[1:][k, e])
    return PSDBlock(name, n, const, _concat(pos_l, np.int64), _concat(var_l, np.int64), _concat(val_l, float), X.K - 1, r, c)


# --------------------------------------------------------------------------- sparse coefficients


class SparseAffine:
    """An affine matrix expression const + sum_k x_k C_k with the coefficients C_k stored sparsely.

    Why: ``Affine`` holds one dense (r, c) slice per decision variable, so an N = 50 synthesis
    (2,500 scalars, Omega of order 1,800) evaluated every LMI 200 times in chunks of variables,
    52 of its 84 s (profile: ``psd_block`` 22 s tottime, ``nonzero`` 12 s, matmul 7 s). Each
    scalar of the decentralised Z_i, Q_i, M_1i, M_2i enters a few dozen entries of the LMIs, so
    the coefficients are sparse. ``const``: the constant term, a dense array of the expression's
    shape (() for a scalar); ``k``, ``f``, ``v``: the nonzero coefficients as triplets (variable,
    row-major flat index into the shape, value), sorted by (k, f), each (k, f) once. Plain numpy
    arrays, not scipy matrices: a scipy constructor costs more than these small operations
    (measured: 3.9 s against 0.2 s for the 96 builds of the paper cases' formulations).

    The arithmetic is that of ``Affine``, value for value, so the solver's data do not change
    (tests/lmi/test_sdp.py, tests/lmi/test_conic.py: bit-identical): the constant term goes through the
    same numpy operations; a sum or a negation is one floating-point operation per entry either
    way; a product with a constant matrix is formed term by term only when every entry of the
    result is a single product (each row of each C_k has at most one nonzero for X @ C, each
    column for C @ X: true of the unit matrices and of their products with constants), which any
    order of summation gives exactly; otherwise the slices that are not zero are multiplied as
    ``Affine`` multiplies them (numpy's matmul, slice by slice). ``bmat`` and ``blkdiag`` of
    SparseAffine blocks return one.
    """

    __array_ufunc__ = None       # ndarray @ SparseAffine and ndarray + SparseAffine defer to the reflected methods

    def __init__(self, const: np.ndarray, nv: int, k: np.ndarray, f: np.ndarray, v: np.ndarray,
                 from_bmat: bool = False):
        self.const = np.asarray(const, dtype=float)
        self.nv = int(nv)
        self.k, self.f, self.v = k, f, v
        #: assembled by ``bmat``: ``psd_block`` then reads its constant as the block-by-block
        #: reading of ``Blocks`` did (a zero of either sign becomes +0)
        self.from_bmat = from_bmat

    @property
    def shape(self):
        return self.const.shape

    @property
    def K(self) -> int:
        return self.nv + 1

    def _rc(self) -> tuple[int, int]:
        return self.shape if len(self.shape) == 2 else (1, 1)

    def _new(self, const, k, f, v, shape=None, dup: bool = False) -> "SparseAffine":
        """Same variables, new terms (sorted; duplicates summed when ``dup``: at most two per entry)."""
        nf = int(np.prod(self._rc() if shape is None else shape))
        return SparseAffine(const, self.nv, *_canon(k, f, v, nf, dup))

    @property
    def coef(self) -> sp.csr_matrix:
        """The coefficients as an (nv x r*c) sparse matrix, row k = vec(C_k) row-major."""
        return sp.csr_matrix((self.v, (self.k, self.f)), shape=(self.nv, int(np.prod(self._rc()))))

    def to_affine(self) -> Affine:
        """The dense ``Affine`` of the same expression (tests; small problems only)."""
        r, c = self._rc()
        d = np.zeros((self.K, r * c))
        d[0] = self.const.reshape(-1)
        d[1 + self.k, self.f] = self.v
        return Affine(d.reshape((self.K,) + self.shape))

    def __add__(self, o):
        if isinstance(o, SparseAffine):
            if o.shape != self.shape or o.nv != self.nv:
                raise ValueError(f"shapes {self.shape}, {o.shape} or variables {self.nv}, {o.nv} do not match")
            return self._new(self.const + o.const, np.concatenate([self.k, o.k]), np.concatenate([self.f, o.f]),
                             np.concatenate([self.v, o.v]), dup=True)
        if isinstance(o, Affine):
            raise TypeError("SparseAffine and Affine do not mix")
        const = self.const + o
        if const.shape != self.shape:
            raise ValueError(f"adding a constant of shape {np.shape(o)} to an expression of shape {self.shape}")
        return SparseAffine(const, self.nv, self.k, self.f, self.v)

    __radd__ = __add__

    def __neg__(self):
        return SparseAffine(-self.const, self.nv, self.k, self.f, -self.v)

    def __sub__(self, o):
        return self + (-o)

    def __rsub__(self, o):
        return (-self) + o

    def _scaled(self, const, v) -> "SparseAffine":
        nz = v != 0
        return SparseAffine(const, self.nv, self.k[nz], self.f[nz], v[nz])

    def __mul__(self, o):
        if isinstance(o, (Affine, SparseAffine)):
            raise TypeError("product of two decision-dependent expressions is not affine")
        o = np.asarray(o, dtype=float)
        if o.ndim == 0:
            f = float(o)
            return self._scaled(self.const * f, self.v * f)
        if self.const.ndim == 0:             # scalar expression times a constant matrix
            flat = o.reshape(-1)
            nzo = np.flatnonzero(flat)
            t = np.repeat(np.arange(self.v.size), nzo.size)
            f = np.tile(nzo, self.v.size)
            return self._new(self.const * o, self.k[t], f, self.v[t] * flat[f], shape=o.shape)
        if o.shape != self.shape:
            raise ValueError(f"elementwise product of shapes {self.shape} and {o.shape}")
        return self._scaled(self.const * o, self.v * o.reshape(-1)[self.f])

    __rmul__ = __mul__

    def __truediv__(self, o):
        f = float(o)
        return self._scaled(self.const / f, self.v / f)

    @property
    def T(self) -> "SparseAffine":
        if self.const.ndim == 0:
            return self
        r, c = self.shape
        i, j = np.divmod(self.f, c)
        return self._new(self.const.T, self.k, j * r + i, self.v, shape=(c, r))

    def __matmul__(self, o):
        if isinstance(o, (Affine, SparseAffine)):
            raise TypeError("product of two decision-dependent expressions is not affine")
        C = _matrix(o)
        return _product(self, np.matmul(self.const, C), C, right=True)

    def __rmatmul__(self, o):
        C = _matrix(o)
        return _product(self, np.matmul(C, self.const), C, right=False)


def _canon(k, f, v, nf: int, dup: bool):
    """Triplets sorted by (k, f), zeros dropped; with ``dup`` the repeated entries summed (pairs:
    a + b, the one floating-point sum the dense arithmetic makes)."""
    key = k * nf + f
    o = np.argsort(key, kind="stable")
    key, v = key[o], v[o]
    if dup and key.size > 1:
        first = np.empty(key.size, dtype=bool)
        first[0] = True
        np.not_equal(key[1:], key[:-1], out=first[1:])
        if not first.all():
            idx = np.flatnonzero(first)
            v = np.add.reduceat(v, idx)
            key = key[idx]
    nz = v != 0
    key, v = key[nz], v[nz]
    return key // nf, key % nf, v


def _matrix(o) -> np.ndarray:
    C = np.asarray(o, dtype=float)
    if C.ndim != 2:
        raise ValueError(f"SparseAffine products take 2-D constants, not shape {C.shape}")
    return C


def _product(X: SparseAffine, const: np.ndarray, C: np.ndarray, right: bool) -> SparseAffine:
    """X @ C (``right``) or C @ X: term by term when every result entry is one product, else dense.

    X @ C: entry (k, i, l) = sum_j C_k[i, j] C[j, l] is one product when row i of C_k has one
    nonzero (then each term (k, i, j, v) gives (k, i, l, v C[j, l]) for the nonzeros of row j of
    C); C @ X likewise with the columns of C_k and of C."""
    if X.const.ndim != 2:
        raise ValueError("a scalar expression times a matrix is *, not @")
    r, c = X.shape
    out = (r, C.shape[1]) if right else (C.shape[0], c)
    i, j = np.divmod(X.f, c)
    key = X.k * (r if right else c) + (i if right else j)
    if np.unique(key).size == key.size:
        inner = j if right else i                       # the summed index of each term
        a, b = np.nonzero(C if right else C.T)          # nonzeros of C by the summed index
        cnt = np.bincount(a, minlength=c if right else r)
        start = np.concatenate([[0], np.cumsum(cnt)[:-1]])
        n_t = cnt[inner]
        t = np.repeat(np.arange(X.v.size), n_t)
        e = start[inner][t] + np.arange(t.size) - np.repeat(np.cumsum(n_t) - n_t, n_t)
        other = b[e]                                    # l: the free index of C
        if right:
            vals, f = X.v[t] * C[inner[t], other], i[t] * out[1] + other
        else:
            vals, f = C[other, inner[t]] * X.v[t], other * c + j[t]
        return X._new(const, X.k[t], f, vals, shape=out)
    act = np.unique(X.k)
    D = np.zeros((act.size, r * c))
    D[np.searchsorted(act, X.k), X.f] = X.v
    D = D.reshape(-1, r, c)
    R = (np.matmul(D, C) if right else np.matmul(C, D)).reshape(act.size, -1)
    a, f = np.nonzero(R)
    return X._new(const, act[a], f, R[a, f], shape=out)


def sparse_unit_blocks(shapes: list[tuple], symmetric: list[bool], K: int, offset: int) -> tuple[list, np.ndarray, int]:
    """``unit_blocks`` as ``SparseAffine`` (the same variables, order and weights)."""
    blocks, weights = [], []
    k = offset
    for shp, sym in zip(shapes, symmetric):
        rows, cols, var = [], [], []
        if sym:
            n = shp[0]
            for j in range(n):
                for i in range(j + 1):
                    rows += [i, j] if i != j else [i]
                    cols += [j, i] if i != j else [j]
                    var += [k, k] if i != j else [k]
                    weights.append(1.0 if i == j else SQRT2)
                    k += 1
        else:
            for j in range(shp[1]):
                for i in range(shp[0]):
                    rows.append(i)
                    cols.append(j)
                    var.append(k)
                    weights.append(1.0)
                    k += 1
        rows, cols = np.asarray(rows, dtype=np.int64), np.asarray(cols, dtype=np.int64)
        kv, fv, vv = _canon(np.asarray(var, dtype=np.int64), rows * shp[1] + cols, np.ones(len(var)),
                            shp[0] * shp[1], False)
        blocks.append(SparseAffine(np.zeros(shp), K - 1, kv, fv, vv))
    return blocks, np.asarray(weights), k


def sparse_scalar(index: int, K: int, value: float = 1.0) -> SparseAffine:
    """The scalar expression value * x_index (``K`` = 1 + number of variables)."""
    return SparseAffine(np.zeros(()), K - 1, np.array([index], dtype=np.int64), np.zeros(1, dtype=np.int64),
                        np.array([float(value)]))


def linear_part(e) -> np.ndarray:
    """The coefficient vector of a scalar (or 1 x 1) ``Affine`` or ``SparseAffine`` (a cost)."""
    if isinstance(e, SparseAffine):
        q = np.zeros(e.nv)
        q[e.k] = e.v
        return q
    return np.asarray(e.data, dtype=float).reshape(e.K, -1)[1:, 0].copy()


def _sparse_grid(rows, from_bmat: bool) -> SparseAffine:
    """Block matrix of SparseAffine and constant blocks as one SparseAffine."""
    grid = [[b if isinstance(b, SparseAffine) else np.atleast_2d(np.asarray(b, dtype=float)) for b in row]
            for row in rows]
    rsz = [_shape2(row[0])[0] for row in grid]
    csz = [_shape2(b)[1] for b in grid[0]]
    ro, co = np.cumsum([0] + rsz), np.cumsum([0] + csz)
    items = [(ro[bi], co[bj], b) for bi, row in enumerate(grid) for bj, b in enumerate(row)]
    return _placed(items, (int(ro[-1]), int(co[-1])), from_bmat)


def _placed(items, shape: tuple, from_bmat: bool) -> SparseAffine:
    """SparseAffine of the given shape with blocks (row offset, column offset, block) placed, zero
    elsewhere: the constant term placed as ``Blocks.data`` and ``blkdiag`` place it, the
    coefficients re-indexed."""
    if any(isinstance(b, Affine) for _, _, b in items):
        raise TypeError("SparseAffine and Affine do not mix")
    nv = next(b.nv for _, _, b in items if isinstance(b, SparseAffine))
    R, C = shape
    const = np.zeros((R, C))
    ks, fs, vs = [], [], []
    for r0, c0, b in items:
        h, w = _shape2(b)
        if isinstance(b, SparseAffine):
            const[r0:r0 + h, c0:c0 + w] = b.const.reshape(h, w)
            i, j = np.divmod(b.f, w)
            ks.append(b.k)
            fs.append((r0 + i) * C + c0 + j)
            vs.append(b.v)
        else:
            const[r0:r0 + h, c0:c0 + w] = b
    return SparseAffine(const, nv, *_canon(_concat(ks, np.int64), _concat(fs, np.int64), _concat(vs, float), R * C, False),
                        from_bmat=from_bmat)


def _sparse_psd_block(name: str, X: SparseAffine) -> "PSDBlock":
    """``psd_block`` of a SparseAffine: svec of the symmetric part, 0.5 (X_ij + X_ji) w_ij, entry by entry."""
    n = X.shape[0]
    r, c = triu_index(n)
    w = np.where(r == c, 1.0, SQRT2)
    C = X.const
    const = 0.5 * (C[r, c] + C[c, r]) * w
    if X.from_bmat:
        const = const + 0.0          # the block-wise reading summed into +0
    i, j = np.divmod(X.f, n)
    lo, hi = np.minimum(i, j), np.maximum(i, j)
    pos = hi * (hi + 1) // 2 + lo
    d = i == j                       # X_ii + X_ii: the diagonal counts twice
    k, pos, v = _canon(np.concatenate([X.k, X.k[d]]), np.concatenate([pos, pos[d]]), np.concatenate([X.v, X.v[d]]),
                       len(r), True)
    v = 0.5 * v * w[pos]
    nz = v != 0
    return PSDBlock(name, n, const, pos[nz], k[nz], v[nz], X.nv, r, c)


# --------------------------------------------------------------------------- Clarabel call

#: Clarabel status -> the cvxpy status string the rest of the project speaks (as cvxpy 1.9's
#: clarabel interface maps them, so that both backends report the same words).
STATUS = {"Solved": "optimal", "PrimalInfeasible": "infeasible", "DualInfeasible": "unbounded",
          "AlmostSolved": "optimal_inaccurate", "AlmostPrimalInfeasible": "infeasible_inaccurate",
          "AlmostDualInfeasible": "unbounded_inaccurate", "MaxIterations": "user_limit", "MaxTime": "user_limit",
          "NumericalError": "solver_error", "InsufficientProgress": "solver_error", "Unsolved": "solver_error"}

#: Merge method tried when Clarabel panics with its default clique merge (clarabel 0.11.1,
#: ``clique_graph.rs`` index out of bounds on rings of 4, 6, 7, 8, 10, 15, 20 areas, measured).
FALLBACK_MERGE = "parent_child"


def is_panic(err: BaseException) -> bool:
    """A Rust panic surfaced by pyo3 (``pyo3_runtime.PanicException``, a BaseException)."""
    return type(err).__name__ == "PanicException"


@dataclass
class ConicResult:
    status: str
    x: np.ndarray | None
    iterations: int | None
    solver_time: float          # wall time of Clarabel's own setup + solve (s)
    solve_time: float           # Clarabel's reported solve time (s)
    message: str = ""


def _settings(opts: dict):
    import clarabel

    s = clarabel.DefaultSettings()
    s.verbose = False
    for k, v in opts.items():
        setattr(s, k, v)
    return s


#: The file that holds fd 2 during a solve, created once per process and emptied before each use
#: (a TemporaryFile per solve cost about 0.15 ms of a 4 ms solve's overhead: profile, issue 9).
_HOLD = {"file": None, "pid": None, "busy": False}


@contextlib.contextmanager
def _stderr_held():
    """Hold what is written to file descriptor 2 (Rust's panic hook writes there, with a
    backtrace when RUST_BACKTRACE is set); ``held.release()`` writes it out, else it is dropped."""
    class Held:
        def __init__(self):
            self.keep = False

        def release(self):
            self.keep = True

    own = None
    if _HOLD["busy"]:                   # nested use: a file of its own
        own = tempfile.TemporaryFile()
        f = own
    else:
        if _HOLD["file"] is None or _HOLD["pid"] != os.getpid():
            _HOLD["file"], _HOLD["pid"] = tempfile.TemporaryFile(), os.getpid()
        f = _HOLD["file"]
        _HOLD["busy"] = True
    fd = f.fileno()
    os.ftruncate(fd, 0)
    os.lseek(fd, 0, os.SEEK_SET)
    sys.stderr.flush()
    saved = os.dup(2)
    os.dup2(fd, 2)
    held = Held()
    try:
        yield held
    finally:
        sys.stderr.flush()
        os.dup2(saved, 2)
        os.close(saved)
        if own is None:
            _HOLD["busy"] = False
        if held.keep:
            os.lseek(fd, 0, os.SEEK_SET)
            chunks = []
            while True:
                b = os.read(fd, 65536)
                if not b:
                    break
                chunks.append(b)
            if chunks:
                os.write(2, b"".join(chunks))
        if own is not None:
            own.close()


def run_with_fallback(call, opts: dict):
    """call(opts) -> result; on a Rust panic retry once with ``FALLBACK_MERGE``.

    Returns (result or None, opts used, one-line message). Only the panic is caught
    (KeyboardInterrupt and SystemExit pass through); the panic's own stderr output is
    dropped (the message says what happened in one line), any other output is kept.
    """
    msg = ""
    for attempt in (opts, dict(opts, chordal_decomposition_merge_method=FALLBACK_MERGE)):
        try:
            with _stderr_held() as held:
                try:
                    out = call(attempt)
                except BaseException as err:  # noqa: BLE001 - pyo3 panics are BaseException
                    if not is_panic(err):
                        held.release()
                    raise
                held.release()
            return out, attempt, msg
        except BaseException as err:      # noqa: BLE001 - pyo3 panics are BaseException
            if not is_panic(err):
                raise
            line = (str(err).splitlines() or ["panic"])[0]
            msg = (f"clarabel panicked ({line}) with merge method "
                   f"{attempt.get('chordal_decomposition_merge_method', 'default')}")
            if attempt.get("chordal_decomposition_merge_method") == FALLBACK_MERGE:
                break
    return None, attempt, msg


#: In-process memo of solves: the same (P, q, A, b, cones, settings), byte for byte, is solved once
#: per process. Why: a cold reproduce solved 402 conic problems directly, 79 of them repeats of an
#: earlier one (the decoupled pilot and the design of each formulation recur in synthesize, the
#: sweep, the feasible set and the sensitivity grid's centre; measured, issue 9). Clarabel is
#: deterministic (tests/lmi/test_sdp.py: bit-identical points), so a repeat returns what its solve
#: would return. ``LFC_SOLVE_MEMO=0`` turns it off (the benchmarks that time solves do).
MEMO_MAX = 4096
_MEMO: dict = {}
MEMO_STATS = {"hits": 0, "misses": 0}


def _memo_key(P, q, A, b, cones, opts) -> str:
    import hashlib

    h = hashlib.sha256()
    for M in (P, A):
        M = sp.csc_matrix(M)
        h.update(repr(M.shape).encode())
        for arr in (M.indptr, M.indices, M.data):
            h.update(np.ascontiguousarray(arr).tobytes())
    for arr in (q, b):
        h.update(np.ascontiguousarray(np.asarray(arr, dtype=float)).tobytes())
    h.update(repr([repr(c) for c in cones]).encode())
    h.update(repr(sorted(opts.items())).encode())
    return h.hexdigest()


#: Folder shared by the processes of one run (``shared_memo``): a solve of one worker answers the
#: same problem in another. Why: the stage graph runs synthesize, the sweep and the sensitivity
#: grid in different workers, and they share the decoupled pilots and designs (measured: 157 of 845
#: solve calls of a cold run are repeats, most across stages).
_SHARED: dict = {"dir": None}
#: A run uses this folder instead of a temporary one of its own, and keeps it (``stages``): for a
#: caller that shares one memo between processes, as the test session does with its end-to-end run.
MEMO_DIR_ENV = "LFC_SOLVE_MEMO_DIR"


@contextlib.contextmanager
def shared_memo(folder: str | None):
    """Within the block, the memo also reads and writes ``folder`` (one .npz per problem, written
    atomically: two workers that solve the same problem write the same bytes)."""
    saved = _SHARED["dir"]
    _SHARED["dir"] = folder
    try:
        yield
    finally:
        _SHARED["dir"] = saved


def _shared_get(key: str) -> ConicResult | None:
    folder = _SHARED["dir"]
    if folder is None:
        return None
    try:
        with np.load(os.path.join(folder, key + ".npz"), allow_pickle=False) as z:
            x = z["x"] if z["has_x"] else None
            return ConicResult(str(z["status"]), None if x is None else np.array(x), int(z["iterations"]),
                               0.0, float(z["solve_time"]), str(z["message"]))
    except (OSError, KeyError, ValueError):
        return None


def _shared_put(key: str, res: ConicResult) -> None:
    folder = _SHARED["dir"]
    if folder is None:
        return
    fd, tmp = tempfile.mkstemp(dir=folder, suffix=".npz")
    with os.fdopen(fd, "wb") as fh:
        np.savez(fh, status=res.status, has_x=res.x is not None,
                 x=res.x if res.x is not None else np.zeros(0), iterations=res.iterations or 0,
                 solve_time=res.solve_time, message=res.message)
    os.replace(tmp, os.path.join(folder, key + ".npz"))


#: Clarabel's linear solver for every solve of the process (``faer`` by default, ``qdldl`` the other
#: direct one): a numerical path of its own, like another BLAS core type, for the spread study
#: (bench/spread.py) and the cross-path test. In the memo key, so paths never share answers.
DIRECT_SOLVE_ENV = "LFC_DIRECT_SOLVE_METHOD"


def solve_conic(P, q, A, b, cones, opts: dict) -> ConicResult:
    """Clarabel on (P, q, A, b, cones), panics caught and retried (``run_with_fallback``); a repeat
    of an earlier problem of this process (or of the run, ``shared_memo``) is answered from the memo."""
    method = os.environ.get(DIRECT_SOLVE_ENV, "").strip()
    if method:
        opts = dict(opts, direct_solve_method=method)
    memo = os.environ.get("LFC_SOLVE_MEMO", "1") != "0"
    if memo:
        key = _memo_key(P, q, A, b, cones, opts)
        hit = _MEMO.get(key) or _shared_get(key)
        if hit is not None:
            MEMO_STATS["hits"] += 1
            _MEMO.setdefault(key, hit)
            return ConicResult(hit.status, None if hit.x is None else hit.x.copy(), hit.iterations,
                               0.0, hit.solve_time, hit.message)
        MEMO_STATS["misses"] += 1
    res = _solve_conic(P, q, A, b, cones, opts)
    if memo:
        if len(_MEMO) >= MEMO_MAX:
            _MEMO.pop(next(iter(_MEMO)))
        _MEMO[key] = ConicResult(res.status, None if res.x is None else res.x.copy(), res.iterations,
                                 res.solver_time, res.solve_time, res.message)
        _shared_put(key, res)
    return res


def _solve_conic(P, q, A, b, cones, opts: dict) -> ConicResult:
    import clarabel

    def call(o):
        t0 = time.perf_counter()
        solver = clarabel.DefaultSolver(P, q, A, b, cones, _settings(o))
        r = solver.solve()
        return r, time.perf_counter() - t0

    t0 = time.perf_counter()
    res, used, msg = run_with_fallback(call, opts)
    wall = time.perf_counter() - t0      # every Clarabel call, a panicked one included
    if res is None:
        return ConicResult("solver_error", None, None, wall, float("nan"), msg)
    r, _ = res
    status = STATUS.get(str(r.status), "solver_error")
    x = np.asarray(r.x, dtype=float) if status in ("optimal", "optimal_inaccurate") else None
    if msg:
        msg += f"; retried with {FALLBACK_MERGE}: {r.status}"
    return ConicResult(status, x, int(r.iterations), wall, float(r.solve_time), msg)


# --------------------------------------------------------------------------- a small generic conic program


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
