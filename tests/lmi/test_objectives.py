"""What a solve minimises (pipeline.lmi.objectives): the built-in objectives solve, agree across backends, and validate."""
import numpy as np
import pytest

from lmicase import case_formulation, objective_for, random_C
from pipeline.lmi import solve as lmi
from pipeline.lmi.conic import DELTA, build, solve
from pipeline.lmi.objectives import OBJECTIVES, Objective, as_objective
from pipeline.lmi.recheck import certified, recheck
from pipeline.lmi.variants import VARIANTS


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
    spec, vname = case_formulation(case, plant)
    out = lmi.synthesize(spec, vname, objective_for(oname, spec))
    assert out.certified, out.reason
    # the objective's own solve ran (not only the pilot); its status word is advice, the re-check below decides
    assert any(a["purpose"].startswith("design") for a in out.attempts)
    sol, v = out.solution, VARIANTS[vname]
    g2 = out.extra.get("gamma2") if out.extra else None
    ok, why = certified(recheck(spec, v, out.scaling, sol.Z, sol.Q, sol.M1, sol.M2, g2=g2), DELTA)
    assert ok, why
    if oname == "min_gamma":
        assert 0 < out.extra["gamma2"] < spec.gamma ** 2
        # at gamma slightly below the optimum the same point fails the re-check (the check can fail)
        bad = recheck(spec, v, out.scaling, sol.Z, sol.Q, sol.M1, sol.M2, g2=0.5 * g2)
        assert not certified(bad, DELTA)[0]
    if oname == "min_gain":
        assert max(c["lmax_scaled"] for c in out.extra_checks.values()) <= 1e-7
        kappa = dict(OBJECTIVES["min_gain"].params)["kappa"]
        for i, (K, z, q) in enumerate(zip(out.K, sol.Z, sol.Q)):
            assert np.linalg.cond(z) <= kappa * (1 + 1e-6) and np.linalg.cond(q) <= kappa * (1 + 1e-6)
            # what the objective bounds: ||K_i||^2 <= rho_K / z (up to the solver tolerance)
            assert np.linalg.norm(K, 2) ** 2 <= out.extra["rho_K"] / out.extra["z"] * (1 + 1e-6)
            assert K @ z @ K.T <= out.extra["rho_K"] * (1 + 1e-6)


#: Relative gap allowed between the two backends' minimal gamma^2. Measured: 2e-6 on the default
#: OpenBLAS path, 1.1e-4 under OPENBLAS_CORETYPE=Sandybridge (2.536055 vs 2.536340), where one solve
#: stops short of the optimum (optimal_inaccurate); the two problems' conic data are bit-identical
#: (test_conic), so the gap is the solver's stopping point, not a different problem.
BACKEND_GAMMA2_RTOL = 1e-3


def test_objectives_agree_across_backends(case1, plant):
    """min_gamma and a linear functional, one design solve each through both backends: each returns
    a point the numpy re-check certifies (at its own gamma^2 for min_gamma), whatever its status
    word, and the two minimal gamma^2 agree to the solver's stopping accuracy."""
    spec, vname = case_formulation(case1, plant)
    v = VARIANTS[vname]
    sc = lmi.synthesize(spec, vname, "feasibility").scaling
    for obj in ("min_gamma", Objective.linear(random_C(spec, 7))):
        sols = [solve(build(spec, vname, obj, sc, backend=backend)) for backend in ("cvxpy", "clarabel")]
        for s in sols:
            assert s.Z is not None, s.status
            g2 = s.extra.get("gamma2") if obj == "min_gamma" else None
            ok, why = certified(recheck(spec, v, sc, s.Z, s.Q, s.M1, s.M2, g2=g2), DELTA)
            assert ok, (s.backend, s.status, why)
        if obj == "min_gamma":
            a, b = (s.extra["gamma2"] for s in sols)
            assert b == pytest.approx(a, rel=BACKEND_GAMMA2_RTOL)


def test_objective_validation():
    with pytest.raises(ValueError, match="unknown objective"):
        as_objective("fastest")
    with pytest.raises(ValueError, match="gamma2"):
        Objective("bad", scalars=("a",), gamma2="b")
    assert as_objective("min_t").radius and not as_objective("min_gamma").radius
