"""Affine matrix expressions in the decision vector, dense (``Affine``), and Clarabel's svec form of an
LMI (``PSDBlock``): the arithmetic of ``sdp``'s module docstring."""
from __future__ import annotations

import functools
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


def concat(parts: list, dtype) -> np.ndarray:
    """np.concatenate of the parts, an empty array of ``dtype`` when there are none."""
    return np.concatenate(parts) if parts else np.zeros(0, dtype=dtype)
