"""The design rule (pipeline.lmi.rule): well posed (no dependence on a radius), and its bounds mean what they say."""
import numpy as np
import pytest

from pipeline.synthesis import integrated
from pipeline.lmi import rule
from pipeline.lmi.scaling import Scaling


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
    """The design after its re-centred passes is checked another way: the same problem (the margin
    held in the design's coordinates) solved at the margin's scaling times 0.3, 3 and 10 finds no
    accepted point lower than the design by more than POLISH_RTOL."""
    import numpy as np
    from pipeline.synthesis import integrated
    from pipeline.lmi import rule
    spec = integrated.case_spec(plant, case1)
    variant = integrated.formulation(case1)["variant"]
    hints, _ = integrated.decoupled_hint(spec, variant)
    out = integrated.rule_design(spec, variant, hints)
    assert out.certified
    v0 = rule.objective_value(out.point.rho_K, out.point.rho_L, out.weights)
    base, found = out.scaling, []
    for f in (0.3, 3.0, 10.0):
        sc = Scaling(tuple(np.asarray(base.z) * f), tuple(np.asarray(base.q) * f))
        pt, _ = rule.solve_rule(spec, variant, sc, out.weights, margin_scaling=base)
        if pt.Z is not None and rule.recheck_point(spec, variant, base, pt)[0]:
            found.append(rule.objective_value(pt.rho_K, pt.rho_L, out.weights))
    assert len(found) >= 2
    assert min(found) >= v0 * (1 - rule.POLISH_RTOL)


def test_passes_continue_from_the_previous_pass_and_replace_the_design_only_beyond_rtol():
    """rule.polish: each pass starts from the previous pass's point; a pass replaces the design only
    when lower by more than POLISH_RTOL (a lower value in the last digits is the floating-point
    path's choice, not the rule's); a failed pass ends the passes."""
    seen = []
    values = iter([1.0 * (1 - rule.POLISH_RTOL / 10), 0.5, 0.6])

    def resolve(pt):
        seen.append(pt)
        v = next(values)
        return (f"p{len(seen)}", v), v

    best, v, steps = rule.polish(("p0", 1.0), 1.0, resolve)
    assert best == ("p2", 0.5) and v == 0.5 and steps == rule.POLISH_MAX
    assert seen == [("p0", 1.0), ("p1", 1.0 * (1 - rule.POLISH_RTOL / 10)), ("p2", 0.5)]
    best, v, steps = rule.polish("p0", 1.0, lambda pt: None)
    assert best == "p0" and steps == 1


def test_units_and_margin_coordinates_are_powers_of_two(case1, plant):
    """The rule's weights (rule.weights_at) and the margin's coordinates (Scaling.rounded) are powers
    of two within a factor sqrt 2 of the point's own numbers, and a perturbation of the point in its
    last digits (1e-9 relative) leaves them bit-identical."""
    from pipeline.lmi import solve as lmi
    spec = integrated.case_spec(plant, case1)
    sol = lmi.synthesize(spec, "decoupled", "feasibility", t_star=False).solution
    raw = [rule.bound_check(z, m, 1.0, 1.0, "controller")["gain_bound"] for z, m in zip(sol.Z, sol.M1)]
    w = rule.weights_at(sol.Z, sol.Q, sol.M1, sol.M2)
    for x, r in zip(w["K"] + w["L"], raw + [rule.bound_check(q, m, 1.0, 1.0, "observer")["gain_bound"]
                                            for q, m in zip(sol.Q, sol.M2)]):
        assert np.log2(x) == np.round(np.log2(x)) and 2 ** -0.5 <= x / r <= 2 ** 0.5
    sc = Scaling.from_point(sol.Z, sol.Q)
    rd = sc.rounded()
    for a, b in zip(rd.z + rd.q, sc.z + sc.q):
        assert np.log2(a) == np.round(np.log2(a)) and 2 ** -0.5 <= a / b <= 2 ** 0.5
    f = 1 + 1e-9
    assert rule.weights_at([z * f for z in sol.Z], [q * f for q in sol.Q], sol.M1, sol.M2) == w
    assert Scaling.from_point([z * f for z in sol.Z], [q * f for q in sol.Q]).rounded() == rd


def test_conditioning_rows_do_not_spread_the_conic_data(case1, plant):
    """Issue 18 item 4: the (R3) rows z_i I <= Z_i <= kappa z_i I carried kappa z_i D^-2 in scaled
    coordinates and spread the columns' largest entries over eight decades (2.2e-2 to 3.7e6,
    Case 1, measured); with the floors in units of their binding value (rule._scalar_scale) the
    columns' largest entries span 2.2e-2 to 2.6e2, the spread of Omega's own columns."""
    from pipeline.lmi import solve as lmi
    from pipeline.lmi import conic
    spec = integrated.case_spec(plant, case1)
    hints, _ = integrated.decoupled_hint(spec, "interactions_as_uncertainty", t_star=False)
    pilot = lmi.synthesize(spec, "interactions_as_uncertainty", "feasibility", hints=hints, t_star=False)
    sol = pilot.solution
    w = rule.weights_at(sol.Z, sol.Q, sol.M1, sol.M2)
    A = conic.build(spec, "interactions_as_uncertainty", rule.objective(spec, w), pilot.scaling,
                    margin=rule.SOLVE_MARGIN).conic["A"].tocsc()
    cmax = np.array([np.abs(A[:, j].data).max() for j in range(A.shape[1]) if A[:, j].nnz])
    assert cmax.max() / cmax.min() < 1e5, (cmax.min(), cmax.max())


def test_rule_design_accepts_an_inaccurate_point_that_rechecks(case2, plant, monkeypatch):
    """Every rule solve relabelled optimal_inaccurate (its point kept): the design is still made,
    because its points re-check (every LMI, (R1)-(R3)); the attempts record the status and the
    re-check. A tampered point (Z negated) is never accepted."""
    import dataclasses

    from pipeline.lmi.conic import solve as real
    spec = integrated.case_spec(plant, case2)
    variant = integrated.formulation(case2)["variant"]

    def relabel(tamper):
        def solve(built, settings=None):
            sol = real(built, settings)
            if sol.Z is None:
                return sol
            return dataclasses.replace(sol, status="optimal_inaccurate",
                                       Z=[-z for z in sol.Z] if tamper else sol.Z)
        return solve

    monkeypatch.setattr(rule, "solve", relabel(False))
    out = integrated.rule_design(spec, variant, t_star=False)
    runs = [a for a in out.attempts if a["objective"] == rule.NAME]
    assert out.certified, out.reason
    assert runs and all(a["status"] == "optimal_inaccurate" and a["accepted"] for a in runs)
    monkeypatch.setattr(rule, "solve", relabel(True))
    bad = integrated.rule_design(spec, variant, t_star=False)
    assert not bad.certified and "re-check" in bad.reason
