"""The integrated design (pipeline.synthesis.integrated) and Case 2 with the interactions kept."""
import numpy as np
import pytest

from pipeline.verify import audit
from pipeline.synthesis import integrated
from pipeline.lmi import rule
from pipeline.lmi.conic import DELTA
from pipeline.infra.errors import SynthesisError


def test_case2_integrated_is_certified_and_in_its_strips(case2, plant):
    d, cert = integrated.integrated(plant, case2)
    assert cert["certified"] and cert["status"] == "optimal" and cert["formulation"]["objective"] == rule.NAME
    assert all(v["lmax_scaled"] <= -DELTA / 2 for v in cert["lmi_lambda_max"].values())
    assert max(cert["cond_Z"]) <= 1.01 * rule.KAPPA
    checks = audit.eigen_checks(plant, case2, d)
    for i in (1, 2, 3):
        assert checks[(f"area{i}", "controller")].all_inside()
        assert checks[(f"area{i}", "observer")].all_inside()


def test_gamma_too_small_is_a_synthesis_error_with_one_line(case1, plant):
    with pytest.raises(SynthesisError) as err:
        integrated.integrated(plant, case1, gamma=1e-3)
    msg = str(err.value)
    assert "\n" not in msg and "not certified" in msg


def test_case2_interactions_kept_has_no_certifiable_gamma(case2, plant):
    """interactions_as_uncertainty with the strips: feasp-like t* > 0 at gamma = 1, 10, 1000 (measured
    2.0e-3, 1.0e-3, 1.0e-3): raising gamma does not keep the interactions; no design is made."""
    d, rec = integrated.coupled_at_smallest_gamma(plant, case2)
    assert d is None and not rec["certified"]
    assert all(v["status"] == "optimal" and v["t_star"] > 0 for v in rec["t_star"].values())


def test_gamma_above_rounds_up_to_four_significant_digits():
    """(1 + GAMMA_TOL) x gamma_min rounded up to 4 significant digits: never below it, less than one
    unit of the 4th digit above, and the same number for optima that differ in their last digits."""
    for g in (7.674123, 7.6, 1.0, 0.0642, 123456.7, 7.67326732673267):
        lo = g * (1 + integrated.GAMMA_TOL)
        x = integrated.gamma_above(g)
        assert lo * (1 - 1e-12) <= x < lo * (1 + 1e-3) and float(f"{x:.4g}") == x, (g, x)
    assert integrated.gamma_above(7.674123) == integrated.gamma_above(7.674123 * (1 + 5e-10)) == 7.751


def test_ring_of_ten_areas_synthesises_with_the_simplified_variant(case1, monkeypatch):
    """Issue 18 item 4: ring N = 10 (bench/bench_scaling.py's system), interactions_as_uncertainty,
    by the design rule: certified, every coupled solve with the problem's clique merge (none,
    conic.merge_method) and no Clarabel panic on the way."""
    import dataclasses

    from pipeline.lmi import clarabel_call
    from pipeline.model.plant import build_plant
    N, T = 10, np.zeros((10, 10))
    for e in range(N):             # bench_scaling.n_area_system: Table 1's areas and T_ij cycled
        T[e, (e + 1) % N] = T[(e + 1) % N, e] = (0.1986, 0.2148, 0.1830)[e % 3]
    areas = tuple(dataclasses.replace(case1.system.areas[k % 3], name=f"area{k + 1}") for k in range(N))
    system = dataclasses.replace(case1.system, name="ring10", areas=areas, T=T)
    spec = integrated.case_spec(build_plant(system), case1)
    panics, real = [], clarabel_call.is_panic
    monkeypatch.setattr(clarabel_call, "is_panic", lambda err: panics.append(err) or real(err))
    hints, _ = integrated.decoupled_hint(spec, "interactions_as_uncertainty", t_star=False)
    out = integrated.rule_design(spec, "interactions_as_uncertainty", hints, t_star=False)
    assert out.certified, out.reason
    assert not panics
    assert {a["merge"] for a in out.attempts} == {"none"}
