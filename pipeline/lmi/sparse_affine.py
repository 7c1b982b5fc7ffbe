"""``SparseAffine``: the arithmetic of ``affine.Affine`` with the coefficients stored as sparse
triplets, value for value (``sdp``'s module docstring), and its blocks and svec data."""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .affine import SQRT2, Affine, PSDBlock, concat, triu_index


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


def shape2(b):
    if isinstance(b, SparseAffine):
        return b._rc()
    if isinstance(b, Affine):
        return (1, 1) if b.data.ndim == 1 else b.shape
    return b.shape


def sparse_grid(rows, from_bmat: bool) -> SparseAffine:
    """Block matrix of SparseAffine and constant blocks as one SparseAffine."""
    grid = [[b if isinstance(b, SparseAffine) else np.atleast_2d(np.asarray(b, dtype=float)) for b in row]
            for row in rows]
    rsz = [shape2(row[0])[0] for row in grid]
    csz = [shape2(b)[1] for b in grid[0]]
    ro, co = np.cumsum([0] + rsz), np.cumsum([0] + csz)
    items = [(ro[bi], co[bj], b) for bi, row in enumerate(grid) for bj, b in enumerate(row)]
    return placed(items, (int(ro[-1]), int(co[-1])), from_bmat)


def placed(items, shape: tuple, from_bmat: bool) -> SparseAffine:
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
        h, w = shape2(b)
        if isinstance(b, SparseAffine):
            const[r0:r0 + h, c0:c0 + w] = b.const.reshape(h, w)
            i, j = np.divmod(b.f, w)
            ks.append(b.k)
            fs.append((r0 + i) * C + c0 + j)
            vs.append(b.v)
        else:
            const[r0:r0 + h, c0:c0 + w] = b
    return SparseAffine(const, nv, *_canon(concat(ks, np.int64), concat(fs, np.int64), concat(vs, float), R * C, False),
                        from_bmat=from_bmat)


def sparse_psd_block(name: str, X: SparseAffine) -> "PSDBlock":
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
