"""Direct conic backend: affine arithmetic, Clarabel's svec convention, the ring's clique merge and the panic fallback."""
import dataclasses

import numpy as np
import pytest

from pipeline.lmi import affine, blockmat, clarabel_call, sdp, sparse_affine
from pipeline.lmi.conic import DELTA, _COEF_CACHE, build, solve
from pipeline.model.plant import build_plant
from pipeline.lmi.recheck import certified, recheck
from pipeline.lmi.spec import make_spec
from pipeline.lmi.variants import VARIANTS


def _affine(rng, shape, K):
    return affine.Affine(rng.standard_normal((K,) + shape))


def test_affine_matches_numpy_at_random_points():
    """Every operation evaluated at x equals the numpy arithmetic on the evaluated operands."""
    rng = np.random.default_rng(0)
    K = 4
    X, Y = _affine(rng, (3, 3), K), _affine(rng, (3, 3), K)
    A, B = rng.standard_normal((2, 3)), rng.standard_normal((3, 3))
    s = affine.Affine(rng.standard_normal(K))
    x = np.concatenate([[1.0], rng.standard_normal(K - 1)])

    def ev(e):
        return np.tensordot(x, e.data, axes=1)

    exprs = {"A X B": (A @ X @ B, A @ ev(X) @ B), "X + Y.T - 2": (X + Y.T - 2.0, ev(X) + ev(Y).T - 2.0),
             "-X / 3 + B": (-X / 3 + B, -ev(X) / 3 + B), "s I": (s * np.eye(3), ev(s) * np.eye(3)),
             "bmat": (blockmat.bmat([[X, B], [B.T, Y]]), np.block([[ev(X), B], [B.T, ev(Y)]]))}
    for name, (e, ref) in exprs.items():
        assert np.allclose(ev(e), ref, rtol=1e-14, atol=1e-14), name
    with pytest.raises(TypeError, match="not affine"):
        X @ Y


def test_psd_block_is_clarabel_svec_and_blocks_match_dense():
    """svec: upper triangle column by column, sqrt 2 off the diagonal; the block-wise path
    (``Blocks``) gives the same data as the dense one."""
    rng = np.random.default_rng(1)
    K = 3
    X = _affine(rng, (2, 2), K)
    X = X + X.T
    M = rng.standard_normal((2, 3))
    full = blockmat.bmat([[X, M], [M.T, -np.eye(3)]])
    a = blockmat.psd_block("a", full)
    b = blockmat.psd_block("b", affine.Affine(full.data))
    assert np.array_equal(a.const, b.const)
    assert abs(a.coef - b.coef).max() == 0
    S = np.tensordot(np.array([1.0, 0.3, -0.2]), full.data, axes=1)
    assert np.allclose(a.const + a.coef @ np.array([0.3, -0.2]), affine.svec(S))
    r, c = affine.triu_index(3)
    assert list(zip(r, c)) == [(0, 0), (0, 1), (1, 1), (0, 2), (1, 2), (2, 2)]
    v = affine.svec(S)
    assert v @ v == pytest.approx(np.trace(S @ S))


class PanicException(BaseException):
    """Stands in for pyo3_runtime.PanicException (matched by name, as pyo3 defines it at runtime)."""


def test_panic_retried_with_parent_child_then_one_line():
    seen = []

    def flaky(opts):
        seen.append(opts.get("chordal_decomposition_merge_method"))
        if opts.get("chordal_decomposition_merge_method") != clarabel_call.FALLBACK_MERGE:
            raise PanicException("index out of bounds\nbacktrace line")
        return "ok"

    out, used, msg = clarabel_call.run_with_fallback(flaky, {})
    assert out == "ok" and seen == [None, clarabel_call.FALLBACK_MERGE] and "\n" not in msg and "panicked" in msg

    def always(opts):
        raise PanicException("index out of bounds")

    out, used, msg = clarabel_call.run_with_fallback(always, {})
    assert out is None and "\n" not in msg and clarabel_call.FALLBACK_MERGE in msg

    def other(opts):
        raise KeyboardInterrupt
    with pytest.raises(KeyboardInterrupt):
        clarabel_call.run_with_fallback(other, {})


def _ring(case, N):
    T = np.zeros((N, N))
    t = case.system.T[0, 1]
    for i in range(N):
        T[i, (i + 1) % N] = T[(i + 1) % N, i] = t
    areas = case.system.areas
    return dataclasses.replace(case.system, name=f"ring{N}", areas=tuple(areas[i % len(areas)] for i in range(N)), T=T)


def _chain(case, N):
    T = np.zeros((N, N))
    for i in range(N - 1):
        T[i, i + 1] = T[i + 1, i] = case.system.T[0, 1]
    areas = case.system.areas
    return dataclasses.replace(case.system, name=f"chain{N}", areas=tuple(areas[i % len(areas)] for i in range(N)), T=T)


@pytest.mark.parametrize("backend", ["clarabel", "cvxpy"])
@pytest.mark.parametrize("topology", ["ring", "chain"])
def test_four_areas_solve_with_the_problems_merge_without_a_panic(case1, backend, topology):
    """Table 1 areas repeated on a ring and on a chain of 4 (both panic with clarabel 0.11.1's
    default clique merge): the merge is decided from the problem (``conic.merge_method``: none for
    a coupled LMI), the solve never panics and its point re-checks."""
    plant = build_plant((_ring if topology == "ring" else _chain)(case1, 4))
    spec = make_spec(plant, case1.gamma, case1.eps1, case1.eps2)
    b = build(spec, "interactions_as_uncertainty", "feasibility", backend=backend)
    assert b.merge == "none"
    sol = solve(b)
    assert sol.merge == "none" and "panicked" not in sol.message, sol.message
    checks = recheck(spec, VARIANTS["interactions_as_uncertainty"], b.scaling, sol.Z, sol.Q, sol.M1, sol.M2)
    assert certified(checks, DELTA)[0]


def test_default_merge_still_panics_on_the_ring_and_the_safety_net_retries(case1):
    """Why the merge is decided, and that the fallback is still there: forced to clarabel 0.11.1's
    default clique merge, the ring of 4 panics (clique_graph.rs) and the retry with parent_child
    solves it, with a one-line message."""
    plant = build_plant(_ring(case1, 4))
    spec = make_spec(plant, case1.gamma, case1.eps1, case1.eps2)
    b = build(spec, "interactions_as_uncertainty", "feasibility")
    with clarabel_call.shared_memo(None):
        clarabel_call._MEMO.clear()
        sol = solve(b, {"chordal_decomposition_merge_method": "clique_graph"})
    assert "panicked" in sol.message and "\n" not in sol.message
    assert sol.Z is not None and certified(recheck(spec, VARIANTS["interactions_as_uncertainty"], b.scaling,
                                                   sol.Z, sol.Q, sol.M1, sol.M2), DELTA)[0]


def test_direct_solve_is_deterministic_with_and_without_the_cache(case1, plant):
    """Same formulation solved with the coefficient cache empty and filled: bit-identical point."""
    spec = make_spec(plant, case1.gamma, case1.eps1, case1.eps2)
    _COEF_CACHE.clear()
    a = solve(build(spec, "decoupled", "feasibility"))
    b = solve(build(spec, "decoupled", "feasibility"))
    _COEF_CACHE.clear()
    c = solve(build(spec, "decoupled", "feasibility"))
    for x, y, z in zip(a.Z + a.M1, b.Z + b.M1, c.Z + c.M1):
        assert np.array_equal(x, y) and np.array_equal(x, z)


def test_program_lyapunov_min_t_and_cost():
    """sdp.Program: A P + P A^T <= -margin I, P >= margin I for a Hurwitz A passes numpy's check;
    min t of the same LMIs (||P||_F <= 10) is negative, and for an unstable A it is not (the check
    can fail); min tr P with a nonnegative-cone bound gives the value cvxpy gives."""
    import cvxpy as cp
    A = np.array([[-1.0, 2.0], [0.0, -3.0]])

    def prog(A, t=False):
        p = sdp.Program({"P": ((2, 2), True), **({"t": ((), False)} if t else {})})
        P = p.x["P"]
        if t:
            p.nsd(A @ P + P @ A.T - p.x["t"] * np.eye(2))
            p.nsd(-P - p.x["t"] * np.eye(2))
            p.norm_le(["P"], 10.0)
            p.minimize(p.x["t"])
        else:
            p.nsd(A @ P + P @ A.T, 1e-3)
            p.nsd(-P, 1e-3)
        return p.solve()

    r = prog(A)
    assert r.status == "optimal"
    P = r.values["P"]
    assert np.linalg.eigvalsh(A @ P + P @ A.T).max() <= -1e-3 * 0.99 and np.linalg.eigvalsh(P).min() >= 1e-3 * 0.99
    assert prog(A, t=True).values["t"] < 0
    assert prog(-A, t=True).values["t"] >= -1e-8
    p = sdp.Program({"P": ((2, 2), True), "s": ((), False)})
    P, s_ = p.x["P"], p.x["s"]
    p.nsd(A @ P + P @ A.T + np.eye(2))
    p.nonneg(s_ - 0.5)
    p.psd(P - s_ * np.eye(2))
    p.minimize(sdp.trace(P))
    r = p.solve()
    Pc, sc = cp.Variable((2, 2), symmetric=True), cp.Variable()
    q = cp.Problem(cp.Minimize(cp.trace(Pc)), [A @ Pc + Pc @ A.T + np.eye(2) << 0, sc >= 0.5, Pc - sc * np.eye(2) >> 0])
    q.solve(solver=cp.CLARABEL)
    assert r.status == "optimal" and np.trace(r.values["P"]) == pytest.approx(q.value, rel=1e-6)
    assert r.values["s"] >= 0.5 - 1e-8


def test_a_repeated_problem_is_answered_from_the_memo_with_the_same_point(case1, plant, monkeypatch):
    """sdp._MEMO: the second solve of byte-identical data makes no Clarabel call and returns the
    first solve's point bit for bit; LFC_SOLVE_MEMO=0 solves again (and gets the same point).
    Without the session's shared folder (tests/conftest.py), so that the first solve is a solve."""
    spec = make_spec(plant, case1.gamma, case1.eps1, case1.eps2)
    with clarabel_call.shared_memo(None):
        clarabel_call._MEMO.clear()
        h0 = clarabel_call.MEMO_STATS["hits"]
        a = solve(build(spec, "decoupled", "feasibility"))
        b = solve(build(spec, "decoupled", "feasibility"))
        assert clarabel_call.MEMO_STATS["hits"] == h0 + 1 and b.clarabel_time == 0.0 < a.clarabel_time
        monkeypatch.setenv("LFC_SOLVE_MEMO", "0")
        c = solve(build(spec, "decoupled", "feasibility"))
        assert clarabel_call.MEMO_STATS["hits"] == h0 + 1 and c.clarabel_time > 0
        for x, y, z in zip(a.Z + a.M1, b.Z + b.M1, c.Z + c.M1):
            assert np.array_equal(x, y) and np.array_equal(x, z)
        monkeypatch.delenv("LFC_SOLVE_MEMO")
        d = solve(build(spec, "decoupled", "feasibility"), {"max_iter": 199})   # other settings: solved
        assert clarabel_call.MEMO_STATS["hits"] == h0 + 1 and d.clarabel_time > 0


def test_shared_memo_answers_a_problem_solved_by_another_process(case1, plant, tmp_path):
    """clarabel_call.shared_memo: a solve is written to the run's folder and answers the same problem in a
    process whose own memo has never seen it (here: the in-process memo cleared), bit for bit;
    outside the block the folder is neither read nor written."""
    spec = make_spec(plant, case1.gamma, case1.eps1, case1.eps2)
    clarabel_call._MEMO.clear()
    with clarabel_call.shared_memo(str(tmp_path)):
        a = solve(build(spec, "decoupled", "feasibility"))
    assert len(list(tmp_path.glob("*.npz"))) == 1 and a.clarabel_time > 0
    clarabel_call._MEMO.clear()
    with clarabel_call.shared_memo(str(tmp_path)):
        b = solve(build(spec, "decoupled", "feasibility"))
    assert b.clarabel_time == 0.0 and b.status == a.status
    for x, y in zip(a.Z + a.M1, b.Z + b.M1):
        assert np.array_equal(x, y)
    clarabel_call._MEMO.clear()
    with clarabel_call.shared_memo(None):
        c = solve(build(spec, "decoupled", "feasibility"))    # no folder: solved again
    assert c.clarabel_time > 0 and len(list(tmp_path.glob("*.npz"))) == 1


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal bit for bit, the sign of zeros included."""
    return a.shape == b.shape and np.array_equal(a, b) and np.array_equal(np.signbit(a), np.signbit(b))


def test_sparse_affine_is_the_dense_arithmetic_bit_for_bit():
    """SparseAffine gives the coefficients Affine gives, value for value (the sign of zero constants
    too), on unit blocks (products formed term by term) and on dense coefficients (the dense
    fallback), for every operation ``omega.lmis`` and the objectives use; and ``psd_block`` of its
    ``bmat`` is that of ``Blocks``."""
    rng = np.random.default_rng(4)
    shapes, sym = [(3, 3), (3, 3), (2, 3)], [True, False, False]
    K = 1 + 6 + 9 + 6 + 1
    dense, _, _ = affine.unit_blocks(shapes, sym, K, 0)
    sparse, _, _ = sparse_affine.sparse_unit_blocks(shapes, sym, K, 0)
    d = np.zeros(K)
    d[K - 1] = 2.5
    dense.append(affine.Affine(d))
    sparse.append(sparse_affine.sparse_scalar(K - 2, K, 2.5))
    A, B, C = rng.standard_normal((3, 3)), rng.standard_normal((3, 3)), rng.standard_normal((2, 2))
    A[0, 1] = 0.0

    def exprs(Z, X, M, s, bmat, blkdiag):
        Y = A @ X @ B                    # the second product sums several terms: dense fallback
        return {"A Z B": A @ Z @ B, "Y - Y.T / 3": Y - Y.T / 3, "-Z + 2 - c Z.T": -Z + 2.0 - C[0, 0] * Z.T,
                "s I": -s * np.eye(3) + Z, "M.T C": M.T @ C, "elementwise": Z * B, "Z + Z.T": Z + Z.T,
                "bmat": -bmat([[s * np.eye(2), M], [M.T, Z]]), "blkdiag": blkdiag([Z, X.T, M @ B]),
                "bmat blocks": bmat([[Z + Z.T, np.zeros((3, 2)), A @ Z], [np.zeros((2, 3)), -np.eye(2), M],
                                     [(A @ Z).T, M.T, -Z / 7.0]])}

    de, se = exprs(*dense, blockmat.bmat, blockmat.blkdiag), exprs(*sparse, blockmat.bmat, blockmat.blkdiag)
    for name in de:
        assert isinstance(se[name], sparse_affine.SparseAffine), name
        got = se[name].to_affine().data
        # the constant term bit for bit; a zero coefficient is not stored (its sign is never read)
        assert _same(got[0], de[name].data[0]) and np.array_equal(got[1:], de[name].data[1:]), name
    for name in ("Z + Z.T", "bmat", "bmat blocks", "s I"):
        a, b = blockmat.psd_block(name, de[name]), blockmat.psd_block(name, se[name])
        assert _same(a.const, b.const), name
        oa, ob = np.lexsort((a.crow, a.ccol)), np.lexsort((b.crow, b.ccol))
        for x, y in ((a.crow, b.crow), (a.ccol, b.ccol), (a.cval, b.cval)):
            assert _same(x[oa], y[ob]), name
    assert _same(sparse_affine.linear_part(sparse[3] * 2.0 + 1.0), sparse_affine.linear_part(dense[3] * 2.0 + 1.0))
    with pytest.raises(TypeError, match="not affine"):
        sparse[0] @ sparse[1]
    with pytest.raises(TypeError, match="do not mix"):
        sparse[0] + dense[0]
