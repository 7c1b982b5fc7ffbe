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
    with pytest.raises(InputError, match="same number of rows"):
        load_case(p2)
