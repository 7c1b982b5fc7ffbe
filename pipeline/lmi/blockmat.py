"""Block matrices of affine expressions (``bmat``, ``blkdiag``: dense ``Affine`` or ``SparseAffine``
blocks alike) and the svec data of an LMI (``psd_block``), what the LMI code and ``sdp.Program`` build with."""
from __future__ import annotations

import numpy as np

from .affine import SQRT2, Affine, PSDBlock, concat, triu_index
from .sparse_affine import SparseAffine, placed, shape2, sparse_grid, sparse_psd_block


class Blocks(Affine):
    """A block matrix of Affine and constant blocks, kept as blocks (``bmat``'s result).

    ``psd_block`` reads it block by block, so the large LMI is never formed as one dense
    (K, n, n) tensor; any other operation forms it (``data``) on first use.
    """

    def __init__(self, grid, K: int):
        self.grid = grid
        self._K = K
        self.rsz = [next(shape2(b)[0] for b in row) for row in grid]
        self.csz = [shape2(b)[1] for b in grid[0]]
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


def bmat(rows) -> Affine:
    """Block matrix of Affine and constant blocks (the ``bmat`` argument of ``omega.lmis``); of
    SparseAffine and constant blocks, one SparseAffine."""
    if any(isinstance(b, SparseAffine) for row in rows for b in row):
        return sparse_grid(rows, from_bmat=True)
    K = next(b.K for row in rows for b in row if isinstance(b, Affine))
    grid = [[b if isinstance(b, Affine) else np.atleast_2d(np.asarray(b, dtype=float)) for b in row] for row in rows]
    return Blocks(grid, K)


def blkdiag(mats) -> Affine:
    """Block-diagonal of Affine (and constant) blocks as one dense Affine, placed in one array
    (``omega._blkdiag`` with ``bmat`` = ``bmat``: N^2 zero blocks and their concatenation cost 14 s
    of an N = 50 synthesis, profile of issue 9). Of SparseAffine blocks, one SparseAffine."""
    if any(isinstance(m, SparseAffine) for m in mats):
        sz = [shape2(m) for m in mats]
        ro, co = np.cumsum([0] + [r for r, _ in sz]), np.cumsum([0] + [c for _, c in sz])
        return placed([(ro[k], co[k], m) for k, m in enumerate(mats)], (int(ro[-1]), int(co[-1])), False)
    K = next(m.K for m in mats if isinstance(m, Affine))
    shapes = [shape2(m) for m in mats]
    out = np.zeros((K, sum(r for r, _ in shapes), sum(c for _, c in shapes)))
    r0 = c0 = 0
    for m, (r, c) in zip(mats, shapes):
        if isinstance(m, Affine):
            out[:, r0:r0 + r, c0:c0 + c] = m.data if m.data.ndim == 3 else m.data[:, None, None]
        else:
            out[0, r0:r0 + r, c0:c0 + c] = m
        r0, c0 = r0 + r, c0 + c
    return Affine(out)


def psd_block(name: str, X: Affine) -> PSDBlock:
    """svec data of the symmetric part of X (``Affine`` or ``SparseAffine``, K = 1 + number of variables)."""
    if isinstance(X, SparseAffine):
        return sparse_psd_block(name, X)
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
    return PSDBlock(name, n, const, concat(pos_l, np.int64), concat(var_l, np.int64), concat(val_l, float), X.K - 1, r, c)
