"""The conic problem and its solve (pipeline.lmi.conic): both backends pose the same problem, the
coefficients are exact and cached, the sparse assembly is the dense one bit for bit."""
import numpy as np
import pytest

from lmicase import case_formulation, objective_for
from pipeline.lmi import solve as lmi
from pipeline.lmi import affine, sparse_affine
from pipeline.lmi.conic import DELTA, _COEF_CACHE, _layout, build, main_coefficients, solve
from pipeline.model.design import from_published
from pipeline.lmi.omega import lmis
from pipeline.lmi.recheck import certified, recheck
from pipeline.lmi.scaling import Scaling, default_scaling
from pipeline.lmi.variants import VARIANTS


@pytest.mark.parametrize("which", ["case1", "case2"])
def test_direct_backend_agrees_with_cvxpy(which, request, plant):
    """The case files' formulations (Case 1: interactions_as_uncertainty, C = I; Case 2:
    decoupled with the strips), both objectives, through cvxpy and through the direct
    assembly. Same status; min-t optimum t* to 5e-3 relative; feasibility points to 1e-2
    relative. Why not tighter: both backends pose the same problem, but Clarabel's
    'optimal' min-t point is itself not reproducible beyond that: on Case 1 (decoupled,
    C = frequency) equivalent configurations of the *same* cvxpy problem gave t* =
    -0.56968 (defaults), -0.57282 (equilibration off), and the direct data -0.57021,
    -0.57408 (decomposition off), every point within the radius (measured). Feasibility
    points are not unique (measured differences 1.3e-10 on Case 1, 1.7e-3 on Case 2);
    both must pass the numpy re-check."""
    case = request.getfixturevalue(which)
    spec, vname = case_formulation(case, plant)
    v = VARIANTS[vname]
    for objective in ("feasibility", "min_t"):
        a = solve(build(spec, vname, objective, backend="cvxpy"))
        b = solve(build(spec, vname, objective, backend="clarabel"))
        assert a.status == b.status == "optimal", (objective, a.status, b.status)
        sc = default_scaling(spec)
        for s in (a, b):
            assert certified(recheck(spec, v, sc, s.Z, s.Q, s.M1, s.M2), DELTA)[0] or objective == "min_t"
        if objective == "min_t":
            assert b.t == pytest.approx(a.t, rel=5e-3)
        else:
            for x, y in zip(a.Z + a.Q + a.M1 + a.M2, b.Z + b.Q + b.M1 + b.M2):
                assert np.abs(x - y).max() <= 1e-2 * np.abs(x).max()


def test_direct_backend_agrees_with_cvxpy_with_fixed_gains(case1, plant):
    """Analysis of the printed Case 1 gains (M1 = K Z, M2 = Q L1), feasibility at the scaling of
    the formulation's own design: same status through both backends, both points certified."""
    d = from_published(case1.published, plant)
    gains = ([a["K"] for a in d.areas], [a["L1"] for a in d.areas])
    spec, vname = case_formulation(case1, plant)
    sc = lmi.synthesize(spec, vname, "feasibility").scaling
    for backend in ("cvxpy", "clarabel"):
        s = solve(build(spec, vname, "feasibility", sc, fixed_gains=gains, backend=backend))
        assert s.status == "optimal", (backend, s.status)
        M1, M2 = lmi._moments(s, gains)
        assert certified(recheck(spec, VARIANTS[vname], sc, s.Z, s.Q, M1, M2), DELTA)[0], backend


def test_coefficients_are_exact_and_cached(spec1):
    """lmis() at a random point equals the assembled affine data at that point (the backend
    solves the LMIs the re-check tests), and the second build reuses the cached coefficients."""
    v = VARIANTS["interactions_as_uncertainty"]
    blocks = main_coefficients(spec1, v)
    assert main_coefficients(spec1, v) is blocks
    rng = np.random.default_rng(3)
    shapes, sym = _layout(spec1, None)
    nm = sum(s[0] * (s[0] + 1) // 2 if y else s[0] * s[1] for s, y in zip(shapes, sym))
    x = rng.standard_normal(nm)
    mats, _ = affine.unpack(x, shapes, sym, 0)
    N = spec1.N
    L = lmis(spec1, v, mats[:N], mats[N:2 * N], mats[2 * N:3 * N], mats[3 * N:])
    for name, blk in blocks.items():
        ref = affine.svec((L[name] + L[name].T) / 2)
        assert np.allclose(blk.const + blk.coef @ x, ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max()), name


def _dense_scalar(index, K, value=1.0):
    d = np.zeros(K)
    d[1 + index] = value
    return affine.Affine(d)


@pytest.mark.parametrize("which", ["case1", "case2"])
def test_sparse_assembly_gives_the_dense_assembly_clarabel_data(which, request, monkeypatch):
    """Clarabel's (P, q, A, b) built with ``sdp.SparseAffine`` (the default) and with dense
    ``sdp.Affine`` unit blocks (the evaluation before the sparse one) are bit-identical (b: the
    sign of its zeros too), for every variant, the rule's objectives, t in both coordinates,
    min_gamma (gamma^2 a variable), a linear cost and fixed gains."""
    from pipeline.synthesis import integrated
    from pipeline.lmi import rule
    from pipeline.model.plant import build_plant
    case = request.getfixturevalue(which)
    plant = build_plant(case.system)
    spec = integrated.case_spec(plant, case)
    rng = np.random.default_rng(5)
    sc = Scaling(tuple(10 ** rng.uniform(-2, -1, spec.n)), tuple(10 ** rng.uniform(1, 3, spec.n)))
    w = {"K": [1.0 + i for i in range(spec.N)], "L": [2.0 + i for i in range(spec.N)]}
    objs = [rule.objective(spec, w), rule.gamma_objective(spec), "min_t", "min_t_original", "min_gamma",
            objective_for("linear", spec)]
    d = from_published(case.published, plant)
    gains = ([a["K"] for a in d.areas], [a["L1"] for a in d.areas])
    builds = [(v, o, None) for v in VARIANTS for o in objs] + [(v, "min_t", gains) for v in VARIANTS]

    def data():
        _COEF_CACHE.clear()
        out = []
        for v, o, g in builds:
            c = build(spec, v, o, sc, fixed_gains=g).conic
            A = c["A"].tocsc()
            out.append((A.indptr, A.indices, A.data, c["b"], c["q"], c["P"].nnz))
        return out

    sparse = data()
    monkeypatch.setattr(sparse_affine, "sparse_unit_blocks", affine.unit_blocks)
    monkeypatch.setattr(sparse_affine, "sparse_scalar", _dense_scalar)
    dense = data()
    _COEF_CACHE.clear()
    for (v, o, g), a, b in zip(builds, sparse, dense):
        label = (v, getattr(o, "name", o), g is not None)
        for x, y in zip(a[:5], b[:5]):
            assert x.dtype == y.dtype and np.array_equal(x, y) and np.array_equal(np.signbit(x), np.signbit(y)), label
        assert a[5] == b[5] == 0


def test_merge_method_is_decided_by_the_variant(case1, plant):
    """No clique merge for an LMI that couples the areas (every variant keeping any of Delta A),
    Clarabel's default for the decoupled one, whatever the topology (conic.merge_method)."""
    from pipeline.lmi import conic
    from pipeline.lmi.spec import make_spec
    spec = make_spec(plant, case1.gamma, case1.eps1, case1.eps2)
    assert conic.merge_method(spec, VARIANTS["interactions_as_uncertainty"]) == "none"
    assert conic.merge_method(spec, VARIANTS["as_printed"]) == "none"
    assert conic.merge_method(spec, VARIANTS["decoupled"]) == "clique_graph"
    assert build(spec, "interactions_as_uncertainty", "feasibility").merge == "none"


def test_margin_is_held_in_its_own_coordinates_whatever_the_solver_works_in(case2, plant):
    """Case 2's rule problem solved in coordinates 3x and 1/3x those of its margin
    (``margin_scaling``): the point re-checked in the margin's coordinates meets the margin there
    (its largest scaled eigenvalue is -SOLVE_MARGIN, the optimum lies on it: measured within 1.7e-7), and the
    optimal values agree to 1e-3 (measured: 6e-7 at 3x, 1.7e-4 at 1/3x, where the solve stops on the
    slope of a flat optimum). With the margin left in the solver's coordinates (no margin_scaling)
    the same re-check is not at -SOLVE_MARGIN (measured -8.6e-5 at 3x): the margin moved with them."""
    from pipeline.synthesis import integrated
    from pipeline.lmi import rule
    spec = integrated.case_spec(plant, case2)
    v = integrated.formulation(case2)["variant"]
    pilot = lmi.synthesize(spec, v, "feasibility", t_star=False)
    ms, sol = pilot.scaling, pilot.solution
    w = rule.weights_at(sol.Z, sol.Q, sol.M1, sol.M2)
    vals, tops = [], []
    for f in (1.0, 3.0, 1 / 3):
        sc = Scaling(tuple(np.asarray(ms.z) * f), tuple(np.asarray(ms.q) * f))
        pt, _ = rule.solve_rule(spec, v, sc, w, margin_scaling=ms)
        ok, why, ch, _ = rule.recheck_point(spec, v, ms, pt)
        assert ok, why
        vals.append(rule.objective_value(pt.rho_K, pt.rho_L, w))
        tops.append(ch["Omega"]["lmax_scaled"])
    assert max(vals) / min(vals) - 1 < 1e-3, vals
    assert all(abs(t + rule.SOLVE_MARGIN) < 5e-7 for t in tops), tops
    sc = Scaling(tuple(np.asarray(ms.z) * 3.0), tuple(np.asarray(ms.q) * 3.0))
    moved, _ = rule.solve_rule(spec, v, sc, w)
    top = recheck(spec, VARIANTS[v], ms, moved.Z, moved.Q, moved.M1, moved.M2)["Omega"]["lmax_scaled"]
    assert abs(top + rule.SOLVE_MARGIN) > 2e-6, top


def test_proximal_term_is_mu_times_the_distance_in_margin_coordinates(case1, plant):
    """``Objective.prox``: Clarabel's x^T P x / 2 + q^T x equals mu sum ||Xh_m - T||_F^2 minus its
    constant (T = I for Z_i, Q_i, 0 for M_1i, M_2i), Xh_m the blocks in the margin's coordinates, at
    random points, whatever coordinates the solver works in."""
    from dataclasses import replace

    from pipeline.synthesis import integrated
    from pipeline.lmi import rule
    spec = integrated.case_spec(plant, case1)
    ms = Scaling(tuple(np.linspace(0.1, 0.3, spec.n)), tuple(np.linspace(5.0, 50.0, spec.n)))
    sc = Scaling(tuple(np.asarray(ms.z) * 2.0), tuple(np.asarray(ms.q) / 4.0))
    w = {"K": [1.0] * spec.N, "L": [1.0] * spec.N}
    mu = 1e-3
    obj = rule.objective(spec, w)
    c0 = build(spec, "decoupled", obj, sc, margin_scaling=ms).conic
    c = build(spec, "decoupled", replace(obj, prox=mu), sc, margin_scaling=ms).conic
    rng = np.random.default_rng(11)
    N, nm = spec.N, c["nm"]

    def dist(x):
        mats, _ = affine.unpack(x, c["shapes"], c["sym"], 0)
        out = 0.0
        for k, M in enumerate(mats):
            i = k % N
            if k < N:
                r = sc.zi(i) / ms.zi(i)
                Mm, T = r[:, None] * M * r[None, :], np.eye(5)
            elif k < 2 * N:
                r = sc.qi(i) / ms.qi(i)
                Mm, T = r[:, None] * M * r[None, :], np.eye(5)
            elif k < 3 * N:
                Mm, T = M * (sc.zi(i) / ms.zi(i))[None, :], 0.0
            else:
                Mm, T = M * (sc.qi(i) / ms.qi(i))[:, None], 0.0
            out += float(np.sum((Mm - T) ** 2))
        return mu * out

    x0 = np.zeros(len(c["q"]))
    for _ in range(3):
        x = rng.standard_normal(len(c["q"]))
        quad = 0.5 * x @ (c["P"] @ x) + (c["q"] - c0["q"]) @ x
        assert quad == pytest.approx(dist(x) - dist(x0), rel=1e-10)
