"""Theorem 2/3 LMIs: structural infeasibility as printed, certified variants, re-checks that can fail."""
import numpy as np
import pytest

from pipeline import lmi
from pipeline.cases import load_case
from pipeline.design import from_published
from pipeline.errors import InputError


@pytest.fixture(scope="module")
def spec1(case1, plant):
    return lmi.make_spec(plant, case1.gamma, case1.eps1, case1.eps2, "frequency", "frequency")


def test_as_printed_quadratic_form_vanishes_on_the_conserved_mode(spec1, case2, plant):
    """w^T Omega_11 w = 0 for every Z, M1 (the reason Omega < 0 is impossible); the variant
    without Delta A Z does not have it, so the check can fail."""
    ob = lmi.structural_obstruction(spec1, lmi.VARIANTS["as_printed"], plant)
    assert ob["max_rel_wT_Omega11_w"] < 1e-13
    other = lmi.structural_obstruction(spec1, lmi.VARIANTS["interactions_as_uncertainty"], plant)
    assert other["max_rel_wT_Omega11_w"] > 1e-3
    # Theorem 3: with b_1 = -1, w^T (Omega_11 - 2 b_1 Z) w = 2 w^T Z w > 0
    spec2 = lmi.make_spec(plant, case2.gamma, case2.eps1, case2.eps2, control_strip=case2.control_strip,
                          observer_strip=case2.observer_strip)
    assert lmi.structural_obstruction(spec2, lmi.VARIANTS["as_printed"], plant)["min_wT_strip_right_w"] > 0


def test_as_printed_is_not_certified_and_its_margin_is_not_negative(spec1):
    out = lmi.synthesize(spec1, "as_printed", "min_t")
    assert not out.certified
    assert out.reason
    # t* >= 0 structurally; the solver meets it to ~1e-9, far inside the 1e-6 margin
    assert out.t_status == "optimal" and out.t_star > -lmi.DELTA


def test_variant_is_certified_and_recheck_reproduces_it(spec1):
    out = lmi.synthesize(spec1, "interactions_as_uncertainty", "min_t")
    assert out.certified, out.reason
    assert out.t_star < -lmi.DELTA
    sol = out.solution
    checks = lmi.recheck(spec1, lmi.VARIANTS[out.variant], out.scaling, sol.Z, sol.Q, sol.M1, sol.M2)
    assert lmi.certified(checks, lmi.DELTA)[0]
    assert all(np.linalg.eigvalsh(z).min() > 0 for z in sol.Z + sol.Q)
    for K, z, m in zip(out.K, sol.Z, sol.M1):
        assert np.allclose(K @ z, m, rtol=1e-9, atol=1e-12)
    assert out.total_time < 5.0
    # a tampered point must fail the same re-check (the check can fail)
    bad = lmi.recheck(spec1, lmi.VARIANTS[out.variant], out.scaling, [-z for z in sol.Z], sol.Q, sol.M1, sol.M2)
    ok, why = lmi.certified(bad, lmi.DELTA)
    assert not ok and why


def test_omega_size_and_symmetry(spec1):
    rng = np.random.default_rng(1)
    Z = [np.eye(5) * 1e-3 for _ in range(3)]
    Q = [np.eye(5) * 1e2 for _ in range(3)]
    M1 = [rng.standard_normal((1, 5)) for _ in range(3)]
    M2 = [rng.standard_normal((5, 3)) for _ in range(3)]
    for name, v in lmi.VARIANTS.items():
        L = lmi.lmis(spec1, v, Z, Q, M1, M2)["Omega"]
        assert np.allclose(L, L.T)
        assert L.shape[0] == (15 * 7 + 3 if v.interaction_bound else 15 * 5 + 3)


def test_published_case1_gains_satisfy_the_variant_not_the_printed_lmi(case1, plant):
    """With K, L1 fixed to the printed Case 1 gains, the interactions-as-uncertainty LMI
    (C_x = C_e = I) has a certified (Z, Q); as printed it cannot (structural)."""
    d = from_published(case1.published, plant)
    gains = ([a["K"] for a in d.areas], [a["L1"] for a in d.areas])
    spec = lmi.make_spec(plant, case1.gamma, case1.eps1, case1.eps2)
    ok = lmi.synthesize(spec, "interactions_as_uncertainty", "feasibility", fixed_gains=gains)
    assert ok.certified, ok.reason
    bad = lmi.synthesize(spec, "as_printed", "feasibility", fixed_gains=gains)
    assert not bad.certified and bad.t_star > -lmi.DELTA


def _case_with(tmp_path, extra: str):
    src = (load_case.__globals__["Path"](__file__).resolve().parents[1] / "paper_cases")
    for f in ("three_area.toml", "published_case1.toml"):
        (tmp_path / f).write_text((src / f).read_text())
    text = (src / "case1.toml").read_text()
    text = text.replace('objective = "min_gain"\n', extra)
    p = tmp_path / "case1.toml"
    p.write_text(text)
    return p


def test_case_file_rejects_unknown_objective(tmp_path):
    p = _case_with(tmp_path, 'objective = "fastest"\n')
    with pytest.raises(InputError, match="synthesis.objective"):
        load_case(p)


def test_case_file_rejects_cx_ce_row_mismatch(tmp_path):
    rows = "[" + ", ".join(["[" + ", ".join(["0.0"] * 15) + "]"] * 2) + "]"
    p = _case_with(tmp_path, f'objective = "min_gain"\n').read_text()
    p2 = tmp_path / "case1.toml"
    p2.write_text(p.replace('Cx = "identity"', f"Cx = {rows}"))
    # every C choice is n x n since issue 21 (the separated baseline assumes it), so rows cannot differ
    with pytest.raises(InputError, match="must be 15x15"):
        load_case(p2)


def _case_formulation(case, plant):
    from pipeline import synthesis
    return synthesis.case_spec(plant, case), synthesis.formulation(case)["variant"]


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
    spec, vname = _case_formulation(case, plant)
    v = lmi.VARIANTS[vname]
    for objective in ("feasibility", "min_t"):
        a = lmi.solve(lmi.build(spec, vname, objective, backend="cvxpy"))
        b = lmi.solve(lmi.build(spec, vname, objective, backend="clarabel"))
        assert a.status == b.status == "optimal", (objective, a.status, b.status)
        sc = lmi.default_scaling(spec)
        for s in (a, b):
            assert lmi.certified(lmi.recheck(spec, v, sc, s.Z, s.Q, s.M1, s.M2), lmi.DELTA)[0] or objective == "min_t"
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
    spec, vname = _case_formulation(case1, plant)
    sc = lmi.synthesize(spec, vname, "feasibility").scaling
    for backend in ("cvxpy", "clarabel"):
        s = lmi.solve(lmi.build(spec, vname, "feasibility", sc, fixed_gains=gains, backend=backend))
        assert s.status == "optimal", (backend, s.status)
        M1, M2 = lmi._moments(s, gains)
        assert lmi.certified(lmi.recheck(spec, lmi.VARIANTS[vname], sc, s.Z, s.Q, M1, M2), lmi.DELTA)[0], backend


def test_coefficients_are_exact_and_cached(spec1):
    """lmis() at a random point equals the assembled affine data at that point (the backend
    solves the LMIs the re-check tests), and the second build reuses the cached coefficients."""
    v = lmi.VARIANTS["interactions_as_uncertainty"]
    blocks = lmi.main_coefficients(spec1, v)
    assert lmi.main_coefficients(spec1, v) is blocks
    rng = np.random.default_rng(3)
    shapes, sym = lmi._layout(spec1, None)
    nm = sum(s[0] * (s[0] + 1) // 2 if y else s[0] * s[1] for s, y in zip(shapes, sym))
    x = rng.standard_normal(nm)
    mats, _ = lmi.sdp.unpack(x, shapes, sym, 0)
    N = spec1.N
    L = lmi.lmis(spec1, v, mats[:N], mats[N:2 * N], mats[2 * N:3 * N], mats[3 * N:])
    for name, blk in blocks.items():
        ref = lmi.sdp.svec((L[name] + L[name].T) / 2)
        assert np.allclose(blk.const + blk.coef @ x, ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max()), name


def _random_C(spec, seed):
    rng = np.random.default_rng(seed)
    N = spec.N
    return ([rng.standard_normal((5, 5)) for _ in range(N)], [rng.standard_normal((5, 5)) for _ in range(N)],
            [rng.standard_normal((1, 5)) for _ in range(N)], [rng.standard_normal((5, 3)) for _ in range(N)])


def _objective(name, spec):
    return lmi.Objective.linear(_random_C(spec, 7)) if name == "linear" else name


@pytest.mark.parametrize("which,oname", [
    ("case1", "min_gamma"), ("case1", "min_gain"), ("case1", "linear"),
    ("case2", "min_gamma"),
    pytest.param("case2", "min_gain", marks=pytest.mark.xfail(strict=True, reason=(
        "measured: Clarabel ends NumericalError/InsufficientProgress (solver_error) on Case 2 decoupled with "
        "the strips, through cvxpy and the direct backend alike, for kappa 1e4..1e12, with and without the "
        "radius; the driver then falls back to the pilot point. Split: the L-part (gain_L, min rho_L) alone "
        "fails; the K-part alone solves (rho_K = 8.55) but with cond(Z_i) <= 1e4 ends infeasible_inaccurate "
        "(the pilot's cond(Z_i) is 5e4..9e4)"))),
    ("case2", "linear")])
def test_builtin_objectives_solve_and_the_recheck_certifies(which, oname, request, plant):
    case = request.getfixturevalue(which)
    spec, vname = _case_formulation(case, plant)
    out = lmi.synthesize(spec, vname, _objective(oname, spec))
    assert out.certified, out.reason
    assert out.attempts[-1]["status"] == "optimal" or out.attempts[-2]["status"] == "optimal"
    design = [a for a in out.attempts if a["purpose"].startswith("design")][0]
    assert design["status"] == "optimal", design     # the objective's own solve, not the pilot fallback
    sol, v = out.solution, lmi.VARIANTS[vname]
    g2 = out.extra.get("gamma2") if out.extra else None
    ok, why = lmi.certified(lmi.recheck(spec, v, out.scaling, sol.Z, sol.Q, sol.M1, sol.M2, g2=g2), lmi.DELTA)
    assert ok, why
    if oname == "min_gamma":
        assert 0 < out.extra["gamma2"] < spec.gamma ** 2
        # at gamma slightly below the optimum the same point fails the re-check (the check can fail)
        bad = lmi.recheck(spec, v, out.scaling, sol.Z, sol.Q, sol.M1, sol.M2, g2=0.5 * g2)
        assert not lmi.certified(bad, lmi.DELTA)[0]
    if oname == "min_gain":
        assert max(c["lmax_scaled"] for c in out.extra_checks.values()) <= 1e-7
        kappa = dict(lmi.OBJECTIVES["min_gain"].params)["kappa"]
        for i, (K, z, q) in enumerate(zip(out.K, sol.Z, sol.Q)):
            assert np.linalg.cond(z) <= kappa * (1 + 1e-6) and np.linalg.cond(q) <= kappa * (1 + 1e-6)
            # what the objective bounds: ||K_i||^2 <= rho_K / z (up to the solver tolerance)
            assert np.linalg.norm(K, 2) ** 2 <= out.extra["rho_K"] / out.extra["z"] * (1 + 1e-6)
            assert K @ z @ K.T <= out.extra["rho_K"] * (1 + 1e-6)


def test_objectives_agree_across_backends(case1, plant):
    """min_gamma and a linear functional, one design solve each through both backends."""
    spec, vname = _case_formulation(case1, plant)
    sc = lmi.synthesize(spec, vname, "feasibility").scaling
    for obj in ("min_gamma", lmi.Objective.linear(_random_C(spec, 7))):
        a = lmi.solve(lmi.build(spec, vname, obj, sc, backend="cvxpy"))
        b = lmi.solve(lmi.build(spec, vname, obj, sc, backend="clarabel"))
        assert a.status == b.status == "optimal"
        if obj == "min_gamma":
            assert b.extra["gamma2"] == pytest.approx(a.extra["gamma2"], rel=1e-4)


def test_objective_validation():
    with pytest.raises(ValueError, match="unknown objective"):
        lmi.as_objective("fastest")
    with pytest.raises(ValueError, match="gamma2"):
        lmi.Objective("bad", scalars=("a",), gamma2="b")
    assert lmi.as_objective("min_t").radius and not lmi.as_objective("min_gamma").radius


def _dense_scalar(index, K, value=1.0):
    d = np.zeros(K)
    d[1 + index] = value
    return lmi.sdp.Affine(d)


@pytest.mark.parametrize("which", ["case1", "case2"])
def test_sparse_assembly_gives_the_dense_assembly_clarabel_data(which, request, monkeypatch):
    """Clarabel's (P, q, A, b) built with ``sdp.SparseAffine`` (the default) and with dense
    ``sdp.Affine`` unit blocks (the evaluation before the sparse one) are bit-identical (b: the
    sign of its zeros too), for every variant, the rule's objectives, t in both coordinates,
    min_gamma (gamma^2 a variable), a linear cost and fixed gains."""
    from pipeline import integrated, rule
    from pipeline.model import build_plant
    case = request.getfixturevalue(which)
    plant = build_plant(case.system)
    spec = integrated.case_spec(plant, case)
    rng = np.random.default_rng(5)
    sc = lmi.Scaling(tuple(10 ** rng.uniform(-2, -1, spec.n)), tuple(10 ** rng.uniform(1, 3, spec.n)))
    w = {"K": [1.0 + i for i in range(spec.N)], "L": [2.0 + i for i in range(spec.N)]}
    objs = [rule.objective(spec, w), rule.gamma_objective(spec), "min_t", "min_t_original", "min_gamma",
            _objective("linear", spec)]
    d = from_published(case.published, plant)
    gains = ([a["K"] for a in d.areas], [a["L1"] for a in d.areas])
    builds = [(v, o, None) for v in lmi.VARIANTS for o in objs] + [(v, "min_t", gains) for v in lmi.VARIANTS]

    def data():
        lmi._COEF_CACHE.clear()
        out = []
        for v, o, g in builds:
            c = lmi.build(spec, v, o, sc, fixed_gains=g).conic
            A = c["A"].tocsc()
            out.append((A.indptr, A.indices, A.data, c["b"], c["q"], c["P"].nnz))
        return out

    sparse = data()
    monkeypatch.setattr(lmi.sdp, "sparse_unit_blocks", lmi.sdp.unit_blocks)
    monkeypatch.setattr(lmi.sdp, "sparse_scalar", _dense_scalar)
    dense = data()
    lmi._COEF_CACHE.clear()
    for (v, o, g), a, b in zip(builds, sparse, dense):
        label = (v, getattr(o, "name", o), g is not None)
        for x, y in zip(a[:5], b[:5]):
            assert x.dtype == y.dtype and np.array_equal(x, y) and np.array_equal(np.signbit(x), np.signbit(y)), label
        assert a[5] == b[5] == 0


def test_spectral_norm_of_a_symmetric_matrix_from_its_eigenvalues():
    """lmi.spectral_norm_sym (the re-check's ||S L S||_2) is numpy's 2-norm to rounding, for
    indefinite, negative definite and badly scaled symmetric matrices."""
    import numpy as np

    rng = np.random.default_rng(3)
    for n, scale in ((5, 1.0), (40, 1e-6), (78, 1e8)):
        A = rng.normal(size=(n, n)) * scale
        for L in ((A + A.T) / 2, -(A @ A.T) - np.eye(n) * scale):
            ref = np.linalg.norm(L, 2)
            assert abs(lmi.spectral_norm_sym(np.linalg.eigvalsh(L)) - ref) <= 1e-12 * ref
