"""The design rule (pipeline.rule): well posed (no dependence on a radius), and its bounds mean what they say."""
import numpy as np
import pytest

from pipeline import integrated, rule
from pipeline.model import build_plant
from pipeline.scaling import Scaling


@pytest.fixture(scope="module")
def case1_rule(case1, plant):
    spec = integrated.case_spec(plant, case1)
    hints, _ = integrated.decoupled_hint(spec, "interactions_as_uncertainty")
    return spec, hints, integrated.rule_design(spec, "interactions_as_uncertainty", hints)


def test_design_does_not_move_with_the_radius(case1_rule):
    """Issue 8 item 2. Under feasp's min t the design sat on ||x|| <= R (R = 1e4 -> 1e6 moved K's
    largest error from 90 % to 108 %). Under the rule, R = 1e4 and 1e6 against no radius at all,
    Case 1, measured: K moves by at most 4.3e-4 (relative, per area), the rule's optimal value by
    2.7e-3, and L1 by at most 2.7e-2: the optimum is flat along L1's small entries (the value does
    not see them), so L1 is pinned less tightly than K; Case 2 measured 1e-4 (K) and 8e-2 (L1).
    Bounds: K 2e-3, value 1e-2, L1 5e-2 (about twice the measurements), all far below the 18 % the
    old design's K moved, which a design still set by the radius would exceed."""
    spec, hints, base = case1_rule
    assert base.certified

    def value(o):
        return (sum(np.array(o.point.rho_K) / np.array(o.weights["K"]))
                + sum(np.array(o.point.rho_L) / np.array(o.weights["L"])))

    for R in (1e4, 1e6):
        out = integrated.rule_design(spec, "interactions_as_uncertainty", hints, radius=R)
        assert out.certified
        for a, b in zip(out.K, base.K):
            assert np.linalg.norm(a - b) / np.linalg.norm(b) < 2e-3
        assert abs(value(out) - value(base)) / value(base) < 1e-2
        for a, b in zip(out.L1, base.L1):
            assert np.linalg.norm(a - b) / np.linalg.norm(b) < 5e-2


def test_bounds_hold_at_the_design_point(case1_rule):
    """(R1)-(R3) recomputed with numpy: K Z K^T <= rho_K (to 1e-6 relative), cond <= kappa."""
    _, _, out = case1_rule
    for b in out.bounds:
        assert b["gain_bound"] <= b["rho"] * (1 + 1e-6) + 1e-12
        assert b["cond"] <= 1.01 * rule.KAPPA


def test_bound_check_by_hand():
    X = np.diag([2.0, 0.5])
    M = np.array([[1.0, 1.0]])       # K = M X^-1 = [0.5, 2]; K X K^T = 0.25 * 2 + 4 * 0.5 = 2.5
    b = rule.bound_check(X, M, 2.5, 10.0, "controller")
    assert b["gain_bound"] == pytest.approx(2.5) and b["cond"] == pytest.approx(4.0)
    # observer: L1 = X^-1 M, L1^T X L1 = M^T X^-1 M
    Mo = np.array([[1.0], [1.0]])
    assert rule.bound_check(X, Mo, 0, 10.0, "observer")["gain_bound"] == pytest.approx(0.5 + 2.0)


def test_integrated_case1_design_is_the_lowest_of_solves_in_other_coordinates(case1, plant):
    """The polish cannot re-solve Case 1's integrated rule (its re-centred solve ends
    optimal_inaccurate), so the first "Solved" is checked another way: the same problem solved at
    the pilot's scaling times 0.3, 3 and 10 finds no certified point lower than the design by more
    than POLISH_RTOL (measured: 0.06456, 0.06418, 0.06552 against 0.06415)."""
    import numpy as np
    from pipeline import integrated, rule
    spec = integrated.case_spec(plant, case1)
    variant = integrated.formulation(case1)["variant"]
    hints, _ = integrated.decoupled_hint(spec, variant)
    out = integrated.rule_design(spec, variant, hints)
    assert out.certified
    v0 = rule.objective_value(out.point.rho_K, out.point.rho_L, out.weights)
    base, found = out.pilot.scaling, []
    for f in (0.3, 3.0, 10.0):
        sc = Scaling(tuple(np.asarray(base.z) * f), tuple(np.asarray(base.q) * f))
        pt, _ = rule.solve_rule(spec, variant, sc, out.weights)
        if pt.Z is not None and rule.recheck(spec, variant, sc, pt)[0]:
            found.append(rule.objective_value(pt.rho_K, pt.rho_L, out.weights))
    assert len(found) >= 2
    assert min(found) >= v0 * (1 - rule.POLISH_RTOL)
