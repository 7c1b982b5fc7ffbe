"""The separated baseline (pipeline.synthesis.separated): same gamma and rule, smallest certifiable gamma."""
import numpy as np
import pytest

from pipeline.synthesis import integrated
from pipeline.lmi import rule
from pipeline.synthesis import separated


@pytest.fixture(scope="module")
def case1_sep(case1, plant):
    return separated.separated(plant, case1)


def test_case1_baseline_uses_the_rule_and_the_smallest_certifiable_gamma(case1, plant, case1_sep):
    """With C = I the controllers of areas 2 and 3 have no point with the margin and cond <= kappa at
    gamma = 7.5 (measured min gamma 7.63 and 7.67): gamma_sep = 1.01 x the largest, rounded up to 4
    significant digits (so that it is the same number on every floating-point path); just below the
    smallest (gamma_min / 1.01) the binding problem has no certified design, at gamma_sep it has."""
    d, cert = case1_sep
    g = cert["gamma_search"]
    assert set(g["failing_at_case_gamma"]) >= {"controller area 3"}
    gmax = max(g["gamma_min"].values())
    lo = gmax * (1 + integrated.GAMMA_TOL)
    assert case1.gamma < gmax < lo <= g["gamma_sep"] < lo * (1 + 1e-3)
    assert float(f"{g['gamma_sep']:.4g}") == g["gamma_sep"]
    assert cert["parameters"]["gamma"] == g["gamma_sep"]
    assert cert["formulation"]["objective"] == rule.NAME and cert["rule"]["kappa"] == rule.KAPPA
    binding = max(g["gamma_min"], key=g["gamma_min"].get)
    part, _, area = binding.split()
    k = (int(area) - 1, part)
    below = separated.problems(plant, case1, gmax / (1 + integrated.GAMMA_TOL), [k])[k]
    assert not below["certified"]
    at = separated.problems(plant, case1, g["gamma_sep"], [k])[k]
    assert at["certified"]


def test_baseline_records_the_same_indices_as_the_integrated_design(case1, plant, case1_sep):
    _, cs = case1_sep
    f = integrated.formulation(case1)
    assert (cs["formulation"]["Cx"], cs["formulation"]["Ce"]) == (f["Cx"], f["Ce"])
    assert (cs["parameters"]["eps1"], cs["parameters"]["eps2"]) == (case1.eps1, case1.eps2)
    assert cs["rule"]["kappa"] == rule.KAPPA and cs["formulation"]["objective"] == f["objective"] == rule.NAME


def test_case2_baseline_at_the_case_gamma_in_its_strips(case2, plant):
    from pipeline.verify import audit
    d, cert = separated.separated(plant, case2)
    assert cert["gamma_search"] is None and cert["parameters"]["gamma"] == case2.gamma
    checks = audit.eigen_checks(plant, case2, d)
    for i in (1, 2, 3):
        assert checks[(f"area{i}", "controller")].all_inside()
        assert checks[(f"area{i}", "observer")].all_inside()


def test_matched_effort_below_the_baselines_minimum_is_infeasible_without_a_solve(case1, plant, case1_sep):
    _, cs = case1_sep
    ref = {"rule": {"rho_K": [r / 2 for r in cs["rule"]["rho_K"]]}}
    d, rec = separated.matched(plant, case1, ref, cs["parameters"]["gamma"], own=cs)
    assert d is None and not rec["certified"] and "minimum" in rec["reason"]


def test_direct_and_cvxpy_backends_build_the_same_area_problem(case1, plant):
    """One area problem, the same scaling and settings, both backends: the same optimum (the
    direct data are the cross-checked translation of the cvxpy problem)."""
    spec = integrated.case_spec(plant, case1)
    d = np.full(5, 1.0)
    out = {}
    for be in ("cvxpy", "clarabel"):
        rec, X, M = separated._solve_once(spec, 0, "observer", "min_gain", d, w=1.0, backend=be)
        assert rec["status"] == "optimal"
        out[be] = (rec["rho"], X, M)
    assert out["clarabel"][0] == pytest.approx(out["cvxpy"][0], rel=1e-5)
    for a, b in zip(out["cvxpy"][1:], out["clarabel"][1:]):
        assert np.abs(a - b).max() <= 1e-3 * np.abs(a).max()
    for be in ("cvxpy", "clarabel"):       # min_t and min_gamma too
        r_t, _, _ = separated._solve_once(spec, 0, "controller", "min_t", d, backend=be)
        r_g, _, _ = separated._solve_once(spec, 0, "controller", "min_gamma", d, backend=be)
        out[be] = (r_t["t"], r_g["gamma"])
    # min t is solved to about 1 % only, by either backend (measured: t* = -5.58e-4 by cvxpy and
    # -5.55e-4 direct at the default tolerances; cvxpy at 1e-12 moves to -5.61e-4, the direct solve
    # ends optimal_inaccurate), so the pilot uses t* for its sign against SOLVE_MARGIN only
    assert out["clarabel"][0] == pytest.approx(out["cvxpy"][0], rel=2e-2)
    assert out["clarabel"][0] < -rule.SOLVE_MARGIN and out["cvxpy"][0] < -rule.SOLVE_MARGIN
    assert out["clarabel"][1] == pytest.approx(out["cvxpy"][1], rel=1e-4)


def test_polish_reaches_the_same_minimum_from_different_coordinates(case1, plant):
    """Case 1's observer of area 3: Clarabel's first "Solved" depends on the coordinates by a factor
    of up to 20 (rule.POLISH_MAX's docstring: 19.3, 5.09, 2.18 from these three starts); after the
    passes they agree to half a percent (a pass replaces the design only when it gains more than
    POLISH_RTOL, so they are no sharper than that), and the passes are never worse than the first."""
    spec = integrated.case_spec(plant, case1)
    i, part = 2, "observer"
    _, best = separated._pilot(spec, i, part)
    _, Xf, Mf = separated._solve_once(spec, i, part, "feasibility", np.sqrt(np.diag(best[0])))
    w = rule.bound_check(Xf, Mf, 1.0, 1.0, part)["gain_bound"]
    finals, firsts = [], []
    for d in (np.linalg.cholesky(Xf), np.diag(np.sqrt(np.diag(Xf))), np.eye(5)):
        rec, X, M = separated._solve_once(spec, i, part, "min_gain", d, w=w)
        firsts.append(rec["rho"])

        def resolve(pt):        # the baseline's own order: Xh = I, then unit diagonal
            for dd in (np.linalg.cholesky(pt[0]), np.diag(np.sqrt(np.diag(pt[0])))):
                r2, X2, M2 = separated._solve_once(spec, i, part, "min_gain", dd, w=w)
                if X2 is not None:
                    return (X2, M2), r2["rho"]
            return None

        _, v, _ = rule.polish((X, M), rec["rho"], resolve)
        assert v <= rec["rho"]
        finals.append(v)
    assert max(firsts) / min(firsts) > 2           # the defect the polish is for is present
    assert max(finals) / min(finals) - 1 < 5e-3
    full = separated.separated_area(spec, i, part)
    assert full["certified"] and full["bound"]["gain_bound"] == pytest.approx(min(finals), rel=5e-3)


def test_area_problem_accepts_an_inaccurate_point_that_rechecks(case2, plant, monkeypatch):
    """Every per-area solve relabelled optimal_inaccurate (its point kept): the area's design is
    still made, from points that re-check (the LMIs in the margin's coordinates, (R1)-(R3)), and
    every rule attempt records the status beside its acceptance. A tampered point (X negated) never
    is accepted."""
    import dataclasses

    from pipeline.lmi import sdp
    real = sdp.Program.solve

    def relabel(tamper):
        def solve(self, opts=None, t0=None):
            r = real(self, opts, t0)
            if r.values is None:
                return r
            vals = dict(r.values, X=-r.values["X"]) if tamper else r.values
            return dataclasses.replace(r, status="optimal_inaccurate", values=vals)
        return solve

    spec = integrated.case_spec(plant, case2)
    monkeypatch.setattr(sdp.Program, "solve", relabel(False))
    out = separated.separated_area(spec, 0, "controller")
    rule_runs = [a for a in out["attempts"] if a["objective"] == "min_gain"]
    assert out["certified"], out["reason"]
    assert rule_runs and all(a["status"] == "optimal_inaccurate" for a in rule_runs) and rule_runs[0]["accepted"]
    monkeypatch.setattr(sdp.Program, "solve", relabel(True))
    bad = separated.separated_area(spec, 0, "controller")
    assert not bad["certified"]
