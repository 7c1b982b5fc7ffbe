"""The separated baseline (pipeline.separated): same gamma and rule, smallest certifiable gamma."""
import numpy as np
import pytest

from pipeline import integrated, rule, separated


@pytest.fixture(scope="module")
def case1_sep(case1, plant):
    return separated.separated(plant, case1)


def test_case1_baseline_uses_the_rule_and_the_smallest_certifiable_gamma(case1, plant, case1_sep):
    """With C = I the controllers of areas 2 and 3 have no point with the margin and cond <= kappa at
    gamma = 7.5 (measured min gamma 7.63 and 7.67): gamma_sep = 1.01 x the largest; just below the
    smallest (gamma_min / 1.01) the binding problem has no certified design, at gamma_sep it has."""
    d, cert = case1_sep
    g = cert["gamma_search"]
    assert set(g["failing_at_case_gamma"]) >= {"controller area 3"}
    gmax = max(g["gamma_min"].values())
    assert case1.gamma < gmax < g["gamma_sep"] == pytest.approx(gmax * (1 + integrated.GAMMA_TOL))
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
    from pipeline import audit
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
