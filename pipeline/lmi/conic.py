"""The LMIs of one formulation as a conic problem, and its solve with Clarabel.

``build`` poses every LMI of ``omega.lmis`` in the scaled coordinates of ``scaling.Scaling``
with an ``objectives.Objective``; ``solve`` returns the point unscaled whenever Clarabel returns
one (status ``optimal`` or ``optimal_inaccurate``). The status is advice: a point is a design or a
certificate only when the numpy re-check (``recheck``) passes, whatever the status word says.

Margin coordinates. ``build(..., margin_scaling=)`` holds the margin (and t) in fixed
coordinates while the solver works in ``scaling``: S_m L S_m << -margin I is, in the solver's
congruence S, S L S << -margin diag(S / S_m)^2 (both diagonal). So a re-centred solve of the same
problem in other coordinates solves the same problem, not one whose margin moved with them.

Backends (``build(..., backend=)``, default ``BACKEND = "clarabel"``): Clarabel's
conic data assembled directly from the LMIs' affine coefficients (``pipeline.lmi.sparse_affine``,
``pipeline.lmi.blockmat``, solved through ``pipeline.lmi.clarabel_call``;
``lmis`` evaluated on ``sparse_affine.SparseAffine`` blocks, coefficients cached per formulation in
the unscaled variables, so a new scaling only rescales rows and columns), or cvxpy,
kept as the cross-check in the tests. Both pose the same problem. Measured
(``bench/bench_synthesis.py``): everything but Clarabel's own setup + solve is
2-25 % of a solve's wall time directly against 53-83 % through cvxpy. The
min-t optimum is ill-conditioned (it lies on the radius bound): Clarabel's
"optimal" t* moves by ~0.6 % between equivalent settings of one and the same
cvxpy problem, and the min-t design point (so K, L1 and the closed-loop
eigenvalues) moves with it; the verdicts (certified or not) do not.
"""
from __future__ import annotations

import hashlib
import time
import warnings
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from . import affine, blockmat, clarabel_call, sparse_affine
from .objectives import Objective, as_objective
from .omega import lmis
from .scaling import Scaling, default_scaling
from .spec import Spec
from .variants import VARIANTS, Variant

#: Solve statuses, cvxpy's own strings (cvxpy is imported only by its backend: ~1.4 s a process).
OPTIMAL, OPTIMAL_INACCURATE = "optimal", "optimal_inaccurate"


#: Clarabel settings, explicit. Chordal decomposition is on: with it off, one min-t solve
#: of Case 2 took 34-58 s instead of 0.2-0.5 s (measured, clarabel 0.11 via cvxpy 1.9.3).
#: Tolerances 1e-9, not Clarabel's default 1e-8 (tol_ktratio 1e-6). Measured with the defaults
#: (issue 9, clarabel 0.11.1, the serial run): the run took 60.7 s instead of 65.5 s. The designs
#: moved: the Case 1 integrated polish re-solve ends optimal and is accepted, L1 moves by 2.2 %
#: (relative Frobenius), and the Case 1 design at the separated gamma moves by 11 % (K) and 20 %
#: (L1). No claim verdict changed (96 ledger rows). These are not tolerance-level changes for
#: 7 % of the run time, so the settings stay.
CLARABEL_SETTINGS = dict(tol_gap_abs=1e-9, tol_gap_rel=1e-9, tol_feas=1e-9, tol_ktratio=1e-7,
                         max_iter=200, chordal_decomposition_enable=True, presolve_enable=True,
                         equilibrate_enable=True)

#: Clarabel's clique merge, decided from the problem (``merge_method``). Measured with clarabel 0.11.1
#: (the design rule of Case 1's interactions_as_uncertainty on bench/bench_scaling.py's systems):
#: its default, ``clique_graph``, panics (clique_graph.rs, index out of bounds) on every coupled
#: solve of the chain of 4 and of the rings of 4, 6, 7, 8, 9, 10, 15, 20 areas (not the chains of 3, 5,
#: 6, 7, 8, 10, 15, 20, nor the rings of 3, 5); ``parent_child`` never panics but leaves the rule's first solve
#: ``optimal_inaccurate`` on the ring of 3, the ring of 5 and the chains of 5, 10, 20 (the reason
#: an earlier version that forced it everywhere was dropped, bench/bench_scaling.py); without
#: merging (``none``) no system panics and the rule's first solve ends ``optimal`` on all eleven
#: systems measured (chains and rings of 3, 4, 5, 10, 20, the ring of 6). The panic fallback of
#: ``clarabel_call.run_with_fallback`` stays as a safety net only.
MERGE_DEFAULT, MERGE_COUPLED = "clique_graph", "none"


def merge_method(spec: Spec, variant: Variant) -> str:
    """``MERGE_COUPLED`` when the LMI couples the areas (a variant that keeps any of Delta A), else
    Clarabel's default (the decoupled LMI is block-diagonal after a permutation: nothing to merge
    across areas, and it never panicked). Why not decide by topology: the chain of 4, a tree, panics
    like the rings do (measured), so no graph property tried separates the panicking systems; the
    variant does, and it is the same on every machine and for every solve of one formulation."""
    if variant.delta_a_in_omega11 or variant.interaction_bound:
        return MERGE_COUPLED
    return MERGE_DEFAULT


#: Strictness margin in the scaled coordinates: S L S << -DELTA I.
DELTA = 1e-6
#: Feasibility radius of the min-t problem on the scaled decision vector (feasp's options(3)).
RADIUS = 1e4

#: The backend ``build`` uses by default: "clarabel" assembles Clarabel's conic data directly
#: (``pipeline.lmi.sparse_affine``, ``pipeline.lmi.blockmat``), "cvxpy" goes through cvxpy
#: (kept as the cross-check in the tests). Measured per solve by ``bench/bench_synthesis.py``.
BACKEND = "clarabel"


@dataclass
class Built:
    spec: Spec
    variant: Variant
    objective: str                 # the objective's name
    scaling: Scaling
    margin: float
    radius: float
    problem: cp.Problem | None     # cvxpy backend only
    Z: list
    Q: list
    M1: list
    M2: list
    t: object | None
    build_time: float
    fixed: tuple | None = None
    backend: str = "cvxpy"
    obj: Objective | None = None
    scalars: dict | None = None    # cvxpy backend: {name: cp.Variable}
    conic: dict | None = None      # clarabel backend: P, q, A, b, cones and the variable layout
    #: the coordinates of the margin and of t (``build``'s margin_scaling; ``scaling`` when not given)
    margin_scaling: Scaling | None = None
    #: Clarabel's clique merge for this problem (``merge_method``)
    merge: str = MERGE_DEFAULT


def _layout(spec: Spec, fixed_gains) -> tuple[list, list]:
    """Shapes and symmetry of the scaled matrix variables, in the order of the radius vector."""
    N = spec.N
    shapes = [(a.shape[0], a.shape[0]) for a in spec.Ai] * 2
    sym = [True] * (2 * N)
    if fixed_gains is None:
        shapes += [(spec.Bi[i].shape[1], spec.Ai[i].shape[0]) for i in range(N)]
        shapes += [(spec.Ai[i].shape[0], spec.Ci[i].shape[0]) for i in range(N)]
        sym += [False] * (2 * N)
    return shapes, sym


def _unscale(spec: Spec, scaling: Scaling, Zh, Qh, M1h, M2h, fixed_gains):
    """Z = D_z Zh D_z, Q = D_q Qh D_q, M1 = M1h D_z (or K Z), M2 = D_q M2h (or Q L1)."""
    N = spec.N
    Dz = [np.diag(scaling.zi(i)) for i in range(N)]
    Dq = [np.diag(scaling.qi(i)) for i in range(N)]
    Z = [Dz[i] @ Zh[i] @ Dz[i] for i in range(N)]
    Q = [Dq[i] @ Qh[i] @ Dq[i] for i in range(N)]
    if fixed_gains is None:
        M1 = [M1h[i] @ Dz[i] for i in range(N)]
        M2 = [Dq[i] @ M2h[i] for i in range(N)]
    else:
        K, L1 = fixed_gains
        M1 = [np.asarray(K[i]) @ Z[i] for i in range(N)]
        M2 = [Q[i] @ np.asarray(L1[i]) for i in range(N)]
    return Z, Q, M1, M2


def _colscale(spec: Spec, scaling: Scaling, fixed_gains) -> np.ndarray:
    """Factor between each unscaled and scaled scalar (Z_kl = z_k z_l Zh_kl etc.), in ``affine.unit_blocks`` order
    (``sparse_affine.sparse_unit_blocks``: the same order)."""
    N = spec.N
    out = []

    def sym(d):
        for j in range(len(d)):
            for i in range(j + 1):
                out.append(d[i] * d[j])

    for i in range(N):
        sym(scaling.zi(i))
    for i in range(N):
        sym(scaling.qi(i))
    if fixed_gains is None:
        for i in range(N):
            z = scaling.zi(i)
            out += [z[j] for j in range(len(z)) for _ in range(spec.Bi[i].shape[1])]
        for i in range(N):
            q = scaling.qi(i)
            out += [q[r] for _ in range(spec.Ci[i].shape[0]) for r in range(len(q))]
    return np.asarray(out)


def _fingerprint(spec: Spec, variant: Variant, fixed_gains, g2: bool) -> str:
    h = hashlib.sha256()
    arrays = [*spec.Ai, *spec.Bi, *spec.Ci, *spec.Fi, *spec.Psii, spec.dA, spec.Cx, spec.Ce]
    if fixed_gains is not None:
        arrays += [np.asarray(x, dtype=float) for x in (*fixed_gains[0], *fixed_gains[1])]
    for a in arrays:
        a = np.ascontiguousarray(a, dtype=float)
        h.update(repr(a.shape).encode())
        h.update(a.tobytes())
    h.update(repr((spec.gamma, spec.eps1, spec.eps2, spec.control_strips, spec.observer_strips, variant.name,
                   fixed_gains is None, g2)).encode())
    return h.hexdigest()


#: Coefficients of the main LMIs in the unscaled variables, by ``_fingerprint`` (least recently
#: used first). They depend on neither the scaling, the margin nor the objective, so the pilots,
#: the design solve and t* of one formulation share one evaluation.
_COEF_CACHE: "OrderedDict[str, dict]" = OrderedDict()
_COEF_CACHE_SIZE = 64


def main_coefficients(spec: Spec, variant: Variant, fixed_gains=None, g2: bool = False) -> dict:
    """{name: affine.PSDBlock} of every LMI of ``lmis`` in the unscaled variables.

    Columns: the scalars of ``_layout`` (``affine.unit_blocks`` order, unscaled: the unit
    matrices are Z_i, Q_i, M_1i, M_2i themselves), then gamma^2 when ``g2``. Evaluated by
    running ``lmis`` once on ``sparse_affine.SparseAffine`` unit blocks: the same numbers as on dense
    ``affine.Affine`` blocks (tests/lmi/test_conic.py: bit-identical Clarabel data), without the dense
    (K, n, n) tensors whose evaluation, in 200 chunks of variables, took 52 of an N = 50
    synthesis' 84 s (profile).
    """
    key = _fingerprint(spec, variant, fixed_gains, g2)
    if key in _COEF_CACHE:
        _COEF_CACHE.move_to_end(key)
        return _COEF_CACHE[key]
    out = {name: blockmat.psd_block(name, X) for name, X in _unit_lmis(spec, variant, fixed_gains, g2).items()}
    _COEF_CACHE[key] = out
    if len(_COEF_CACHE) > _COEF_CACHE_SIZE:
        _COEF_CACHE.popitem(last=False)
    return out


def _unit_lmis(spec: Spec, variant: Variant, fixed_gains, g2: bool) -> dict:
    """``lmis`` on ``sparse_affine.SparseAffine`` unit blocks of every unscaled scalar (and gamma^2 when ``g2``)."""
    shapes, sym = _layout(spec, fixed_gains)
    nm = sum(s[0] * (s[0] + 1) // 2 if y else s[0] * s[1] for s, y in zip(shapes, sym))
    K = 1 + nm + (1 if g2 else 0)
    blocks, _, _ = sparse_affine.sparse_unit_blocks(shapes, sym, K, 0)
    g2expr = sparse_affine.sparse_scalar(nm, K) if g2 else None
    N = spec.N
    Z, Q = blocks[:N], blocks[N:2 * N]
    if fixed_gains is None:
        M1, M2 = blocks[2 * N:3 * N], blocks[3 * N:]
    else:
        M1 = [np.asarray(fixed_gains[0][i]) @ Z[i] for i in range(N)]
        M2 = [Q[i] @ np.asarray(fixed_gains[1][i]) for i in range(N)]
    return lmis(spec, variant, Z, Q, M1, M2, bmat=blockmat.bmat, g2=g2expr)


def build(spec: Spec, variant: Variant | str, objective="min_t", scaling: Scaling | None = None,
          margin: float = DELTA, radius: float = RADIUS, fixed_gains: tuple | None = None,
          backend: str | None = None, margin_scaling: Scaling | None = None) -> Built:
    """One formulation as a conic problem (``backend`` "clarabel", the default, or "cvxpy").

    objective (a name of ``OBJECTIVES`` or an ``Objective``):
    * ``feasibility``: find any point with S L S << -margin I for every LMI
      (Clarabel returns a well-centred point, not feasp's first t < 0).
    * ``min_t``: feasp's auxiliary problem, minimise t s.t. S L S << t I for every
      LMI and ||(Zh, Qh, M1h, M2h)||_2 <= radius. t* < -margin means strictly
      feasible with margin; t* >= 0 proves infeasibility of the scaled LMIs up
      to the radius (for ``as_printed``, t* >= 0 for any radius, by
      ``obstruction.structural_obstruction``).
    * ``min_t_original``, ``min_gamma``, ``min_gain``, ``Objective.linear``: see ``Objective``.
    Both backends pose the same problem: same variables (a symmetric block by its upper
    triangle), same cones, same radius vector (vec of the full blocks).
    ``margin_scaling``: the coordinates in which the margin, t, the radius and a linear cost on the
    scaled blocks are meant (the module docstring); ``scaling`` (the solver's) when None, as before.
    """
    if isinstance(variant, str):
        variant = VARIANTS[variant]
    obj = as_objective(objective)
    scaling = scaling or default_scaling(spec)
    ms = margin_scaling or scaling
    backend = backend or BACKEND
    if backend == "cvxpy":
        b = _build_cvxpy(spec, variant, obj, scaling, margin, radius, fixed_gains, ms)
    elif backend == "clarabel":
        b = _build_direct(spec, variant, obj, scaling, margin, radius, fixed_gains, ms)
    else:
        raise ValueError(f"unknown backend {backend!r}")
    b.margin_scaling, b.merge = ms, merge_method(spec, variant)
    return b


def _margin_ratio(spec: Spec, variant: Variant, scaling: Scaling, ms: Scaling, name: str) -> np.ndarray:
    """(S / S_m)^2 on the diagonal of LMI ``name``: the margin of S_m L S_m << -margin I seen in S."""
    return (scaling.congruence(spec, variant, name) / ms.congruence(spec, variant, name)) ** 2


def _radius_ratio(spec: Spec, scaling: Scaling, ms: Scaling, fixed_gains) -> np.ndarray:
    """Scaled scalar in margin coordinates per scaled scalar in the solver's (``_colscale`` ratio)."""
    return _colscale(spec, scaling, fixed_gains) / _colscale(spec, ms, fixed_gains)


def _to_margin_blocks(spec: Spec, scaling: Scaling, ms: Scaling, Zh, Qh, M1h, M2h, fixed_gains):
    """The solver's scaled blocks expressed in margin coordinates (Zh_m = D_m^-1 D Zh D D_m^-1, ...)."""
    if ms is scaling or ms == scaling:
        return Zh, Qh, M1h, M2h
    rz = [np.diag(scaling.zi(i) / ms.zi(i)) for i in range(spec.N)]
    rq = [np.diag(scaling.qi(i) / ms.qi(i)) for i in range(spec.N)]
    Z = [rz[i] @ Zh[i] @ rz[i] for i in range(spec.N)]
    Q = [rq[i] @ Qh[i] @ rq[i] for i in range(spec.N)]
    if fixed_gains is not None or M1h is None:
        return Z, Q, None, None
    return Z, Q, [M1h[i] @ rz[i] for i in range(spec.N)], [rq[i] @ M2h[i] for i in range(spec.N)]


def _build_cvxpy(spec, variant, obj, scaling, margin, radius, fixed_gains, ms) -> Built:
    import cvxpy as cp   # the cross-check backend only: importing cvxpy costs ~1.4 s a process
    t0 = time.perf_counter()
    N = spec.N
    Zh = [cp.Variable((a.shape[0], a.shape[0]), symmetric=True, name=f"Zh{i + 1}") for i, a in enumerate(spec.Ai)]
    Qh = [cp.Variable((a.shape[0], a.shape[0]), symmetric=True, name=f"Qh{i + 1}") for i, a in enumerate(spec.Ai)]
    if fixed_gains is None:
        M1h = [cp.Variable((spec.Bi[i].shape[1], spec.Ai[i].shape[0]), name=f"M1h{i + 1}") for i in range(N)]
        M2h = [cp.Variable((spec.Ai[i].shape[0], spec.Ci[i].shape[0]), name=f"M2h{i + 1}") for i in range(N)]
    else:
        M1h = M2h = None
    Z, Q, M1, M2 = _unscale(spec, scaling, Zh, Qh, M1h, M2h, fixed_gains)
    if fixed_gains is not None:
        # analysis of given gains: M_1i = K_i Z_i, M_2i = Q_i L_i1 (linear in Z, Q)
        M1h, M2h = M1, M2
    fac = obj.scalar_scale(spec, scaling) if obj.scalar_scale else {}
    sv_ = {name: cp.Variable(name=name) for name in obj.scalars}
    s = {name: float(fac.get(name, 1.0)) * v for name, v in sv_.items()}
    t = None
    if obj.main != "margin":
        t = s["t"] = cp.Variable(name="t")
    L = lmis(spec, variant, Z, Q, M1, M2, bmat=cp.bmat, g2=s[obj.gamma2] if obj.gamma2 else None)
    cons = []
    for name, expr in L.items():
        sv = scaling.congruence(spec, variant, name)
        X = cp.multiply(np.outer(sv, sv), expr)
        X = (X + X.T) / 2         # symmetric by construction; cvxpy wants it explicit
        k = X.shape[0]
        mr = _margin_ratio(spec, variant, scaling, ms, name)
        if obj.main == "margin":
            cons.append(X << -margin * np.diag(mr))
        elif obj.main == "t":
            cons.append(X << t * np.diag(mr))
        else:
            # L << t I in the paper's own coordinates (feasp's t), imposed as S L S << t S^2
            cons.append(X << t * np.diag(sv ** 2))
    for name, expr in (obj.extra(spec, Z, Q, M1, M2, s, cp.bmat) if obj.extra else {}).items():
        sv = obj.congruence(spec, scaling, name) if obj.congruence else None
        X = expr if sv is None else cp.multiply(np.outer(sv, sv), expr)
        X = (X + X.T) / 2
        cons.append(X << 0)
    mZh, mQh, mM1h, mM2h = _to_margin_blocks(spec, scaling, ms, Zh, Qh, M1h if fixed_gains is None else None,
                                             M2h if fixed_gains is None else None, fixed_gains)
    if obj.radius:
        free = mZh + mQh + (mM1h + mM2h if fixed_gains is None else [])
        vec = cp.hstack([cp.vec(v, order="F") for v in free])
        cons.append(cp.norm(vec, 2) <= radius)
    cost = 0
    if obj.cost is not None:
        args = (mZh, mQh, mM1h, mM2h) if obj.cost_scaled else (Z, Q, M1, M2)
        cost = cp.sum(obj.cost(*args, s))
    prob = cp.Problem(cp.Minimize(cost), cons)
    return Built(spec, variant, obj.name, scaling, margin, radius, prob, Zh, Qh, M1h, M2h, t,
                 time.perf_counter() - t0, fixed_gains, backend="cvxpy", obj=obj, scalars=s)


def _build_direct(spec, variant, obj, scaling, margin, radius, fixed_gains, ms) -> Built:
    """Clarabel's data from ``main_coefficients`` (cached) and the objective's own terms.

    Decision vector: the scaled matrix scalars (``_layout``), then ``obj.scalars``, then t.
    Main LMI: S L S <= -margin I is -margin I - S L S in PSD, so with the unscaled svec data
    (c0, G) and r = s_i s_j per svec entry, c = column scale (``_colscale``):
    b = -margin svec(I) - r c0, A = diag(r) G diag(c); with t the margin goes and
    A[:, t] = -svec(I) (``t_original``: -r svec(I), i.e. t S^2). With margin coordinates S_m other
    than S, svec(I) becomes svec(diag(S / S_m)^2) (``_margin_ratio``) and the radius weights and a
    cost on the scaled blocks are taken in S_m's scaled scalars (``_radius_ratio``).
    """
    t0 = time.perf_counter()
    N = spec.N
    shapes, sym = _layout(spec, fixed_gains)
    names = list(obj.scalars) + (["t"] if obj.main != "margin" else [])
    nm = sum(s[0] * (s[0] + 1) // 2 if y else s[0] * s[1] for s, y in zip(shapes, sym))
    nx = nm + len(names)
    fac = obj.scalar_scale(spec, scaling) if obj.scalar_scale else {}
    cs = np.concatenate([_colscale(spec, scaling, fixed_gains), [float(fac.get(n, 1.0)) for n in names]])
    g2_col = nm + names.index(obj.gamma2) if obj.gamma2 else None
    t_col = nm + names.index("t") if "t" in names else None
    main = main_coefficients(spec, variant, fixed_gains, g2=obj.gamma2 is not None)
    A_blocks, b_blocks, cones = [], [], []
    psd_names = []
    for name, blk in main.items():
        sv = scaling.congruence(spec, variant, name)
        r = sv[blk.rows] * sv[blk.cols]
        diag = (blk.rows == blk.cols).astype(float)
        crow, ccol, cval = blk.coo()
        col = ccol if g2_col is None else np.where(ccol == nm, g2_col, ccol)
        rows_, cols_, vals = [crow], [col], [cval * r[crow] * cs[col]]
        b = -r * blk.const
        mdiag = diag * _margin_ratio(spec, variant, scaling, ms, name)[blk.rows]
        if obj.main == "margin":
            b = b - margin * mdiag
        else:
            tv = -(diag * r if obj.main == "t_original" else mdiag)
            nz = np.flatnonzero(tv)
            rows_.append(nz)
            cols_.append(np.full(nz.size, t_col))
            vals.append(tv[nz])
        A_blocks.append((np.concatenate(rows_), np.concatenate(cols_), np.concatenate(vals), len(b)))
        b_blocks.append(b)
        cones.append(("psd", blk.n))
        psd_names.append(name)
    # the objective's own terms, evaluated directly in the scaled decision vector
    if obj.extra is not None or obj.cost is not None:
        K = 1 + nx
        blocks, _, _ = sparse_affine.sparse_unit_blocks(shapes, sym, K, 0)
        Zh, Qh = blocks[:N], blocks[N:2 * N]
        M1h, M2h = (blocks[2 * N:3 * N], blocks[3 * N:]) if fixed_gains is None else (None, None)
        s = {name: sparse_affine.sparse_scalar(nm + k, K, cs[nm + k]) for k, name in enumerate(names)}
        Z, Q, M1, M2 = _unscale(spec, scaling, Zh, Qh, M1h, M2h, fixed_gains)
        for name, X in (obj.extra(spec, Z, Q, M1, M2, s, blockmat.bmat) if obj.extra else {}).items():
            blk = blockmat.psd_block(name, X)
            sv = obj.congruence(spec, scaling, name) if obj.congruence else None
            r = np.ones(len(blk.const)) if sv is None else sv[blk.rows] * sv[blk.cols]
            crow, ccol, cval = blk.coo()
            A_blocks.append((crow, ccol, cval * r[crow], len(blk.const)))
            b_blocks.append(-r * blk.const)
            cones.append(("psd", blk.n))
            psd_names.append(name)
        q = np.zeros(nx)
        if obj.cost is not None:
            args = _to_margin_blocks(spec, scaling, ms, Zh, Qh, M1h, M2h, fixed_gains) if obj.cost_scaled \
                else (Z, Q, M1, M2)
            cost = obj.cost(*args, s)
            if isinstance(cost, (affine.Affine, sparse_affine.SparseAffine)):
                q = sparse_affine.linear_part(cost)
    else:
        q = np.zeros(nx)
    if obj.radius:
        w = _radius_weights(shapes, sym) * _radius_ratio(spec, scaling, ms, fixed_gains)
        A_blocks.insert(0, (np.arange(1, nm + 1), np.arange(nm), -w, nm + 1))
        b_blocks.insert(0, np.concatenate([[radius], np.zeros(nm)]))
        cones.insert(0, ("soc", nm + 1))
    offsets = np.concatenate([[0], np.cumsum([blk[3] for blk in A_blocks])])
    A = sp.csc_matrix((np.concatenate([blk[2] for blk in A_blocks]),
                       (np.concatenate([blk[0] + o for blk, o in zip(A_blocks, offsets)]),
                        np.concatenate([blk[1] for blk in A_blocks]))), shape=(int(offsets[-1]), nx))
    b = np.concatenate(b_blocks)
    P = sp.csc_matrix((nx, nx))
    if obj.prox:
        # mu sum ||Xh_m - T||_F^2 over the matrix blocks in margin coordinates (T = I for Z_i, Q_i,
        # 0 for M_1i, M_2i): Xh_m = ratio Xh, so P_kk = 2 mu w_k^2 ratio_k^2, q_k = -2 mu w_k^2 ratio_k T_k
        w = _radius_weights(shapes, sym)
        ratio = _radius_ratio(spec, scaling, ms, fixed_gains)
        target = _identity_target(shapes, sym, 2 * N)
        pd = np.zeros(nx)
        pd[:nm] = 2 * obj.prox * w ** 2 * ratio ** 2
        q = q.copy()
        q[:nm] += -2 * obj.prox * w ** 2 * ratio * target
        P = sp.diags(pd, format="csc")
    conic = {"P": P, "q": q, "A": A, "b": b, "cones": cones, "nm": nm, "names": names, "scalar_factor": cs[nm:],
             "shapes": shapes,
             "sym": sym, "psd_names": psd_names}
    return Built(spec, variant, obj.name, scaling, margin, radius, None, None, None, None, None, None,
                 time.perf_counter() - t0, fixed_gains, backend="clarabel", obj=obj, conic=conic)


def _identity_target(shapes, sym, n_identity: int) -> np.ndarray:
    """1 on the diagonal of the first ``n_identity`` (symmetric) blocks, 0 elsewhere, per scalar."""
    t = []
    for k, (shp, y) in enumerate(zip(shapes, sym)):
        if y:
            t += [1.0 if (i == j and k < n_identity) else 0.0 for j in range(shp[0]) for i in range(j + 1)]
        else:
            t += [0.0] * (shp[0] * shp[1])
    return np.asarray(t)


def _radius_weights(shapes, sym) -> np.ndarray:
    """Weight of each scalar in vec(blocks) (sqrt 2 off the diagonal of a symmetric block)."""
    w = []
    for shp, y in zip(shapes, sym):
        if y:
            w += [1.0 if i == j else affine.SQRT2 for j in range(shp[0]) for i in range(j + 1)]
        else:
            w += [1.0] * (shp[0] * shp[1])
    return np.asarray(w)


@dataclass
class Solution:
    """What a solve returned, unscaled, plus the solver's own account.

    Z, Q, M1, M2 (and ``extra``, t) are the returned point whenever Clarabel returned one: status
    ``optimal`` or ``optimal_inaccurate``. The status is advice, never the certificate: every
    caller re-checks the point with numpy (``recheck``) and accepts it only then, and records both.
    """

    status: str
    solver: str
    solver_version: str
    iterations: int | None
    solve_time: float
    wall_time: float
    t: float | None
    Z: list | None
    Q: list | None
    M1: list | None
    M2: list | None
    message: str = ""
    #: values of the objective's extra scalars (and t), whenever there is a point
    extra: dict | None = None
    #: wall time of Clarabel's own setup + solve (direct backend; NaN through cvxpy)
    clarabel_time: float = float("nan")
    backend: str = "cvxpy"
    #: Clarabel's clique merge asked for (``merge_method``; a panic retry is in ``message``)
    merge: str = MERGE_DEFAULT


def solve(built: Built, settings: dict | None = None) -> Solution:
    """Solve with Clarabel; the point is returned for ``optimal`` and ``optimal_inaccurate`` alike
    (``Solution``: the caller's numpy re-check decides).

    The clique merge is the problem's own (``built.merge``, ``merge_method``); ``settings`` may
    override it. A Rust panic inside Clarabel (``pyo3_runtime.PanicException``) is still caught and
    the solve retried with ``parent_child`` (``clarabel_call.run_with_fallback``), as a safety net: with the
    merge decided from the problem no measured system reaches it. A solve that still fails has
    status ``solver_error`` and a one-line ``message``.
    """
    opts = dict(CLARABEL_SETTINGS, chordal_decomposition_merge_method=built.merge)
    opts.update(settings or {})
    sol = _solve_direct(built, opts) if built.backend == "clarabel" else _solve_cvxpy(built, opts)
    sol.merge = opts["chordal_decomposition_merge_method"]
    return sol


def _solve_direct(built: Built, opts: dict) -> Solution:
    import clarabel

    t0 = time.perf_counter()
    c = built.conic
    cones = [clarabel.SecondOrderConeT(n) if kind == "soc" else clarabel.PSDTriangleConeT(n) for kind, n in c["cones"]]
    res = clarabel_call.solve_conic(c["P"], c["q"], c["A"], c["b"], cones, opts)
    status = res.status
    spec, N = built.spec, built.spec.N
    point = extra = None
    if res.x is not None:       # clarabel_call.solve_conic: a point for optimal and optimal_inaccurate
        mats, k = affine.unpack(res.x, c["shapes"], c["sym"], 0)
        Zh, Qh = mats[:N], mats[N:2 * N]
        M1h, M2h = (mats[2 * N:3 * N], mats[3 * N:]) if built.fixed is None else (None, None)
        point = _unscale(spec, built.scaling, Zh, Qh, M1h, M2h, built.fixed)
        extra = {name: float(res.x[c["nm"] + j] * c["scalar_factor"][j]) for j, name in enumerate(c["names"])}
    Z, Q, M1, M2 = point if point is not None else (None, None, None, None)
    return Solution(status=status, solver="CLARABEL", solver_version=clarabel.__version__,
                    iterations=res.iterations, solve_time=res.solve_time, wall_time=time.perf_counter() - t0,
                    t=extra.get("t") if extra else None, Z=Z, Q=Q, M1=M1, M2=M2, message=res.message,
                    extra=extra, clarabel_time=res.solver_time, backend="clarabel")


def _solve_cvxpy(built: Built, opts: dict) -> Solution:
    import cvxpy as cp
    import clarabel

    t0 = time.perf_counter()
    msg = ""

    def call(o):
        with warnings.catch_warnings():
            # cvxpy warns on optimal_inaccurate; the status is recorded and the caller's re-check decides
            warnings.simplefilter("ignore", UserWarning)
            built.problem.solve(solver=cp.CLARABEL, **o)
        return built.problem.status

    try:
        status, _, msg = clarabel_call.run_with_fallback(call, opts)
        if msg and status is not None:
            msg += f"; retried with {clarabel_call.FALLBACK_MERGE}: {status}"
        status = status or "solver_error"
    except cp.error.SolverError as err:
        status, msg = "solver_error", str(err).splitlines()[0]
    wall = time.perf_counter() - t0
    st = built.problem.solver_stats
    iters = getattr(st, "num_iters", None) if st is not None else None
    stime = getattr(st, "solve_time", None) if st is not None else None
    ok = status in (OPTIMAL, OPTIMAL_INACCURATE) and all(v.value is not None for v in built.Z + built.Q)
    sc, N = built.scaling, built.spec.N
    Dz = [np.diag(sc.zi(i)) for i in range(N)]
    Dq = [np.diag(sc.qi(i)) for i in range(N)]

    def point():
        return ([Dz[i] @ built.Z[i].value @ Dz[i] for i in range(N)],
                [Dq[i] @ built.Q[i].value @ Dq[i] for i in range(N)],
                [_val(built.M1[i]) @ Dz[i] if built.fixed is None else _val(built.M1[i]) for i in range(N)],
                [Dq[i] @ _val(built.M2[i]) if built.fixed is None else _val(built.M2[i]) for i in range(N)])

    Z, Q, M1, M2 = point() if ok else (None, None, None, None)
    extra = ({name: float(np.asarray(v.value).reshape(-1)[0]) for name, v in built.scalars.items()}
             if ok and built.scalars is not None else None)
    return Solution(status=status, solver="CLARABEL", solver_version=clarabel.__version__,
                    iterations=None if iters is None else int(iters),
                    solve_time=float(stime) if stime is not None else float("nan"), wall_time=wall,
                    t=float(built.t.value) if ok and built.t is not None else None,
                    Z=Z, Q=Q, M1=M1, M2=M2, message=msg, extra=extra, backend="cvxpy")


def _val(x):
    return x.value if hasattr(x, "value") else np.asarray(x)
