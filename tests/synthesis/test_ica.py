"""Inner convex approximation (pipeline.synthesis.ica): the bound it relies on, and the steps it takes."""
from __future__ import annotations

import numpy as np
import pytest

from conftest import CASES
from pipeline.synthesis import dissipative
from pipeline.synthesis import ica, ica_analysis, ica_lmis, ica_step
from pipeline.paper.cases import load_case
from pipeline.model.plant import build_plant


def _areas(case_file="case1.toml"):
    from pipeline.model.outputs import output_matrix

    case = load_case(CASES / case_file)
    plant = build_plant(case.system)
    N = plant.n_areas
    return case, plant, dissipative.area_data(plant, output_matrix("identity", N), output_matrix("identity", N),
                                              case.system.T)


def _rand_point(rng, N=3):
    P = []
    for _ in range(N):
        G = rng.standard_normal((10, 10))
        P.append(G @ G.T + np.eye(10))
    return ica.Point(K=[rng.standard_normal((1, 5)) for _ in range(N)],
                     L1=[rng.standard_normal((5, 3)) for _ in range(N)], P=P, c=1.3, beta=0.7)


def test_young_bound_is_an_inner_approximation():
    """At any point theta and linearisation point theta_0, the Schur complement of the ICA block is >=
    the exact LMI (so ICA <= 0 implies exact <= 0), with equality at theta = theta_0."""
    case, plant, areas = _areas()
    rng = np.random.default_rng(11)
    pb = ica.Problem(areas=areas, gamma=2.0)
    for _ in range(5):
        th, lin = _rand_point(rng), _rand_point(rng)
        th_d = {"P": th.P, "K": th.K, "L1": th.L1, "O": None, "U": None, "R": None, "S": None, "c": th.c,
                "beta": th.beta, "g2": 4.0}
        for (name, M, n), i in zip(ica_lmis.lmis(pb, th_d, lin, np.block), range(3)):
            lead, off, tail = M[:n, :n], M[:n, n:], M[n:, n:]
            schur = lead - off @ np.linalg.solve(tail, off.T)
            L, Nm = dissipative.hinf_pencil(areas[i], th.P[i], th.K[i], th.L1[i], th.c, th.beta, 4.0)
            exact = L + pb.delta * Nm
            gap = np.linalg.eigvalsh((schur - exact + (schur - exact).T) / 2).min()
            assert gap >= -1e-8 * np.abs(exact).max(), (name, gap)
        at = {"P": lin.P, "K": lin.K, "L1": lin.L1, "O": None, "U": None, "R": None, "S": None, "c": lin.c,
              "beta": lin.beta, "g2": 4.0}
        for (name, M, n), i in zip(ica_lmis.lmis(pb, at, lin, np.block), range(3)):
            L, Nm = dissipative.hinf_pencil(areas[i], lin.P[i], lin.K[i], lin.L1[i], lin.c, lin.beta, 4.0)
            np.testing.assert_allclose(M[:n, :n], L + pb.delta * Nm, rtol=1e-12, atol=1e-9)
            assert not np.any(M[:n, n:])


def test_a_rule_step_from_a_certified_point_stays_certified_and_does_not_raise_the_rule():
    """Case 1: the start's analysis certifies some gamma; at that gamma a rule step's point passes the
    numpy re-check and its rule value is at most the start's (the step keeps the start feasible)."""
    case, plant, areas = _areas()
    K, L1 = ica.start_gains(areas, [1.0] * 5, [1.0] * 5)
    pb = ica.Problem(areas=areas, gamma=None)
    pt, an = ica.initial_point(pb, K, L1)
    g = an["gamma"] * 1.05
    pb = ica.Problem(areas=areas, gamma=g)
    assert ica.check(pb, pt, g)[0]
    sub, sp = ica._sub_problem(pb, 0), ica._sub_point(pt, 0)
    r = ica_step.step(sub, sp, 2)
    ok, why, _ = ica.check(sub, r["point"], g)
    assert ok, why
    assert ica.objective_value(sub, r["point"]) <= ica.objective_value(sub, sp) * (1 + 1e-6)


def test_distinct_groups_identical_areas():
    """Areas with the same matrices and gains share one key; a changed gain separates them."""
    case, plant, areas = _areas()
    same = [areas[0], areas[0], areas[1]]
    K = [np.ones((1, 5))] * 3
    L1 = [np.zeros((5, 3))] * 3
    _, rep = ica_analysis.distinct(same, K, L1)
    assert rep == [0, 0, 2]
    _, rep = ica_analysis.distinct(same, [np.ones((1, 5)), 2 * np.ones((1, 5)), np.ones((1, 5))], L1)
    assert rep == [0, 1, 2]


def test_strip_floor_admits_the_linearisation_points_matrix():
    """A strip's Lyapunov matrix gets the first conditioning rung at or above kappa that its value at the
    linearisation point meets with room to spare, so the point itself is inside every step's floor
    (Case 2: R had cond 1.9e7 > kappa n and every rule step was infeasible)."""
    from pipeline.synthesis import ica

    X = np.diag([1.0, 1e-3, 1e-7])
    k = ica_lmis.kappa_for(X, ica.KAPPA_LADDER[0])
    assert k in ica.KAPPA_LADDER and k >= ica.KAPPA_LADDER[0]
    assert np.linalg.eigvalsh(ica_lmis.floor(X, 3, k)).min() > 0
    smaller = [r for r in ica.KAPPA_LADDER if ica.KAPPA_LADDER[0] <= r < k]
    assert all(np.linalg.eigvalsh(X).min() < 2 * np.trace(X) / (r * 3) for r in smaller)
    assert ica_lmis.kappa_for(np.eye(4), ica.KAPPA_LADDER[0]) == ica.KAPPA_LADDER[0]


def test_combine_is_the_convex_combination_of_every_matrix():
    rng = np.random.default_rng(3)
    a, b = _rand_point(rng), _rand_point(rng)
    m = ica._combine(a, b, 0.25)
    for x, y, z in zip(a.K + a.L1 + a.P, b.K + b.L1 + b.P, m.K + m.L1 + m.P):
        np.testing.assert_allclose(z, 0.75 * x + 0.25 * y, rtol=1e-15)
    assert m.c == pytest.approx(0.75 * a.c + 0.25 * b.c) and m.beta == pytest.approx(0.75 * a.beta + 0.25 * b.beta)


def test_backtrack_returns_the_first_fraction_the_recheck_certifies():
    """Case 1, area 1: a rule step's certified point r, pushed past itself to far = lin + f (r - lin), is
    rejected; pulled back, the fraction 1/f of BACKTRACK gives r again, so the answer is certified at the
    problem's gamma with the first fraction whose point passes (every larger one fails), and f = 20 (no
    fraction reaches r) is None, the step then retried as before."""
    case, plant, areas = _areas()
    K, L1 = ica.start_gains(areas, [1.0] * 5, [1.0] * 5)
    pb = ica.Problem(areas=areas, gamma=None)
    pt, an = ica.initial_point(pb, K, L1)
    g = an["gamma"] * 1.05
    sub = ica._sub_problem(ica.Problem(areas=areas, gamma=g), 0)
    lin = ica._sub_point(pt, 0)
    r = ica_step.step(sub, lin, 2)["point"]
    assert ica.check(sub, r, g)[0]
    for f, reaches in ((4.0, True), (8.0, True), (20.0, False)):
        far = ica._combine(lin, r, f)
        assert not ica.check(sub, far, g)[0]
        out = ica.backtrack(sub, lin, far, g, g)
        verdicts = [ica.check(sub, ica._combine(lin, far, t), g)[0] for t in ica.BACKTRACK]
        assert (out is not None) == reaches == any(verdicts)
        if out is None:
            continue
        point, gamma, _, rec = out
        assert gamma == g and ica.check(sub, point, gamma)[0]
        first = ica.BACKTRACK.index(rec["fraction"])
        assert rec["fraction"] <= 1 / f and verdicts[first] and not any(verdicts[:first])


def test_analysis_falls_back_to_fixed_multipliers_when_no_joint_pass_rechecks(monkeypatch):
    """Case 1's printed gains under OPENBLAS_CORETYPE=Sandybridge: every joint pass left one area's
    margin at +0.6 and the true-loop gamma was inf (2.63 on the default path). Scripted here: the joint
    passes are made to fail; the answer is the fixed-multiplier analysis at the last pass's (c, beta),
    a certificate the re-check passes at the gamma it reports."""
    from pipeline.model.design import from_published

    case, plant, areas = _areas()
    pub = from_published(case.published, plant)
    K, L1 = [a["K"] for a in pub.areas], [a["L1"] for a in pub.areas]
    real = ica_analysis._analyse_once

    def joint_fails(areas, K, L1, uniq, rep, cur, delta, fixed, kappa, **kw):
        # every keyword the analysis may pass (the back-off's centre) goes through: which rung runs
        # before the fixed-multiplier one depends on the floating-point path, the script must not
        out = real(areas, K, L1, uniq, rep, cur, delta, fixed, kappa, **kw)
        if not fixed:
            out["gamma"] = None
        return out

    monkeypatch.setattr(ica_analysis, "_analyse_once", joint_fails)
    an = ica.analyse(areas, K, L1)
    assert an["gamma"] is not None
    assert any(p.get("fallback") for p in an["passes"]) and not any(
        p["gamma"] for p in an["passes"] if not p.get("fallback"))
    P = [an["P"][j] for j in ica_analysis.distinct(areas, K, L1)[1]]
    for i, ad in enumerate(areas):
        L, N = dissipative.hinf_pencil(ad, P[i], K[i], L1[i], an["c"], an["beta"], an["gamma"] ** 2)
        assert dissipative.margin(L, N) <= -ica.DELTA / 2


def test_analysis_backs_off_from_the_boundary_when_no_pass_rechecks(monkeypatch):
    """The separated Case 1 design under OPENBLAS_CORETYPE=Prescott: every pass stopped a hair outside
    the boundary (margins +3.9e-5, +6.9e-4) and the fixed-multiplier pass ended in a solver error: inf.
    Scripted here (every minimising pass made to fail): the answer is a point at gamma^2 a step of
    CENTRE_BACKOFF above the last pass's, at least the true optimum and certified by the re-check."""
    from pipeline.model.design import from_published

    case, plant, areas = _areas()
    pub = from_published(case.published, plant)
    K, L1 = [a["K"] for a in pub.areas], [a["L1"] for a in pub.areas]
    g_true = ica.analyse(areas, K, L1)["gamma"]
    real = ica_analysis._analyse_once

    def minimising_fails(*args, centre=None, **kw):
        out = real(*args, centre=centre, **kw)
        if centre is None:
            out["gamma"] = None
        return out

    monkeypatch.setattr(ica_analysis, "_analyse_once", minimising_fails)
    an = ica.analyse(areas, K, L1)
    assert an["gamma"] is not None and an["gamma"] >= g_true * (1 - 1e-6)
    assert an["gamma"] <= g_true * np.sqrt(1 + max(ica_analysis.CENTRE_BACKOFF)) * (1 + 1e-3)
    assert any("gamma^2 fixed" in str(p.get("fallback", "")) for p in an["passes"])
    P = [an["P"][j] for j in ica_analysis.distinct(areas, K, L1)[1]]
    for i, ad in enumerate(areas):
        L, N = dissipative.hinf_pencil(ad, P[i], K[i], L1[i], an["c"], an["beta"], an["gamma"] ** 2)
        assert dissipative.margin(L, N) <= -ica.DELTA / 2


def test_analysis_retries_a_first_pass_that_ends_without_a_point(monkeypatch):
    """Scripted: the first minimising pass returns no point at all (a solver error); the analysis
    retries that pass from the scalar start scaled by FIRST_PASS_RETRY, and goes on to a certificate
    the re-check passes at the gamma it reports."""
    from pipeline.model.design import from_published

    case, plant, areas = _areas()
    pub = from_published(case.published, plant)
    K, L1 = [a["K"] for a in pub.areas], [a["L1"] for a in pub.areas]
    real = ica_analysis._analyse_once
    calls = []

    def first_fails(*args, **kw):
        out = real(*args, **kw)
        calls.append(out["status"])
        if len(calls) == 1:
            out = dict(out, status="solver_error", P=None, gamma=None, c=None, beta=None, g2=None)
        return out

    monkeypatch.setattr(ica_analysis, "_analyse_once", first_fails)
    an = ica.analyse(areas, K, L1)
    assert an["gamma"] is not None
    assert an["passes"][0]["status"] == "solver_error"
    assert "scalar start" in an["passes"][1].get("fallback", "")
    P = [an["P"][j] for j in ica_analysis.distinct(areas, K, L1)[1]]
    for i, ad in enumerate(areas):
        L, N = dissipative.hinf_pencil(ad, P[i], K[i], L1[i], an["c"], an["beta"], an["gamma"] ** 2)
        assert dissipative.margin(L, N) <= -ica.DELTA / 2


def test_true_loop_analysis_of_the_qdldl_paths_case2_design_is_certified():
    """The gains of Case 2's integrated design as Clarabel's qdldl solver made them (make spread,
    tests/data/case2_integrated_qdldl_gains.csv; refreshed from the spread of 2026-12-25, the design
    with the strips on the true loop, within 3e-8 of the default path's, normwise): for the design
    before it, the analysis's first pass ended in a solver error on either linear solver and
    true_loop_certified_gamma was inf. It must be certified, below the case gamma, and agree with the
    analysis of the committed reference's gains (the default path's design) to 1e-3."""
    import pandas as pd

    from conftest import ROOT
    from pipeline.synthesis import sound
    from pipeline.model.design import from_frame

    case = load_case(CASES / "case2.toml")
    plant = build_plant(case.system)
    d = from_frame(pd.read_csv(ROOT / "tests" / "data" / "case2_integrated_qdldl_gains.csv"), "integrated")
    ref = from_frame(pd.read_csv(ROOT / "artifacts" / "reference" / "case2" / "synthesis_gains.csv"), "integrated")
    r, r_ref = sound.true_loop_gamma(plant, case, d), sound.true_loop_gamma(plant, case, ref)
    assert r["gamma"] is not None and r["gamma"] < case.gamma
    assert r_ref["gamma"] is not None and abs(r["gamma"] / r_ref["gamma"] - 1) < 1e-3


# --------------------------------------------------------------------------- the gamma interval (issue 28 item 2)

def _published_case1():
    from pipeline.model.design import from_published

    case, plant, areas = _areas()
    pub = from_published(case.published, plant)
    return areas, [a["K"] for a in pub.areas], [a["L1"] for a in pub.areas]


def _certifies(areas, K, L1, r) -> bool:
    P = [r["P"][j] for j in ica_analysis.distinct(areas, K, L1)[1]]
    return all(dissipative.margin(*dissipative.hinf_pencil(ad, P[i], K[i], L1[i], r["c"], r["beta"],
                                                           r["gamma_hi"] ** 2)) <= -ica.DELTA / 2
               for i, ad in enumerate(areas))


def test_gamma_interval_is_narrow_and_its_upper_end_is_a_certificate():
    areas, K, L1 = _published_case1()
    r = ica_analysis.gamma_interval(areas, K, L1)
    assert 0 < r["gamma_lo"] < r["gamma_hi"] <= r["gamma_lo"] * (1 + ica_analysis.GAMMA_REL_WIDTH) * (1 + 1e-12)
    assert _certifies(areas, K, L1, r)
    assert any(not p["certified"] and p["gamma"] == r["gamma_lo"] for p in r["probes"])   # lo was probed, failed


@pytest.mark.parametrize("seed", ["2 % high (a back-off rung)", "20 % low", "no point at all"])
def test_gamma_interval_does_not_depend_on_where_the_seed_stopped(monkeypatch, seed):
    """Scripted seeds stand in for the floating-point paths whose fallback rungs stopped elsewhere
    (measured: 4.682 vs 4.766 for one design): the interval must overlap the default one."""
    areas, K, L1 = _published_case1()
    ref = ica_analysis.gamma_interval(areas, K, L1)
    real = ica_analysis.analyse

    def scripted(*args, **kw):
        out = dict(real(*args, **kw))
        if seed.startswith("no point"):
            return dict(out, gamma=None, P=None, c=None, beta=None, g2=None)
        factor = 1.02 if seed.startswith("2 %") else 0.8
        return dict(out, gamma=out["gamma"] * factor, g2=out["g2"] * factor ** 2)

    monkeypatch.setattr(ica_analysis, "analyse", scripted)
    r = ica_analysis.gamma_interval(areas, K, L1)
    assert r["gamma_lo"] <= ref["gamma_hi"] and ref["gamma_lo"] <= r["gamma_hi"], (r, ref)
    assert _certifies(areas, K, L1, r)


def test_gamma_interval_agrees_on_clarabels_other_linear_solver(monkeypatch):
    """The second in-process floating-point path: Clarabel's qdldl factorisation."""
    from pipeline.lmi import clarabel_call

    areas, K, L1 = _published_case1()
    ref = ica_analysis.gamma_interval(areas, K, L1)
    monkeypatch.setenv(clarabel_call.DIRECT_SOLVE_ENV, "qdldl")
    monkeypatch.setenv("LFC_SOLVE_MEMO", "0")            # solve again, do not answer from the memo
    r = ica_analysis.gamma_interval(areas, K, L1)
    assert r["gamma_lo"] <= ref["gamma_hi"] and ref["gamma_lo"] <= r["gamma_hi"], (r, ref)
