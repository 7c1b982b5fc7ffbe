"""Designs, verification and comparisons of pipeline.synthesis (Case 2 strips, gamma too small, published)."""
import dataclasses

import numpy as np
import pandas as pd
import pytest

from pipeline import audit, lmi, synthesis
from pipeline.design import from_published
from pipeline.errors import SynthesisError


@pytest.fixture(scope="module")
def case2_designs(case2, plant):
    d_int, c_int = synthesis.integrated(plant, case2)
    d_sep, c_sep = synthesis.separated(plant, case2)
    return d_int, c_int, d_sep, c_sep


def test_case2_integrated_is_certified_and_in_its_strips(case2, plant, case2_designs):
    d_int, cert, _, _ = case2_designs
    assert cert["certified"] and cert["status"] == "optimal"
    assert all(v["lmax_scaled"] <= -lmi.DELTA / 2 for v in cert["lmi_lambda_max"].values())
    checks = audit.eigen_checks(plant, case2, d_int)
    for i in (1, 2, 3):
        assert checks[(f"area{i}", "controller")].all_inside(), checks[(f"area{i}", "controller")].values
        assert checks[(f"area{i}", "observer")].all_inside(), checks[(f"area{i}", "observer")].values


def test_case2_separated_is_certified_and_in_its_strips(case2, plant, case2_designs):
    _, _, d_sep, cert = case2_designs
    assert cert["certified"]
    checks = audit.eigen_checks(plant, case2, d_sep)
    for i in (1, 2, 3):
        assert checks[(f"area{i}", "controller")].all_inside()
        assert checks[(f"area{i}", "observer")].all_inside()


def test_gamma_too_small_is_a_synthesis_error_with_one_line(case1, plant):
    with pytest.raises(SynthesisError) as err:
        synthesis.integrated(plant, case1, gamma=1e-3)
    msg = str(err.value)
    assert "\n" not in msg and "not certified" in msg and "t* =" in msg


def test_verification_of_published_case1(case1, plant):
    pub = from_published(case1.published, plant)
    v = synthesis.verification(plant, case1, [pub])
    assert list(v.columns) == synthesis.VERIFICATION_COLUMNS
    h = v[v.check == "hinf_identity"].value.item()
    # measured 1.990 (peak at w = 0); gamma = 7.5, so this holds with a wide margin
    assert 1.9 < h < 2.1
    assert v[v.check == "hinf_identity_vs_python_control"].passed.item()
    assert v[v.check == "conserved_mode_eigenvalue"].passed.item()
    assert v[v.check.str.startswith("area")].passed.all()


def test_verification_detects_a_violated_gamma(case2, plant):
    """Published Case 2 with C_x = C_e = I has ||G|| = 4.44 > gamma = 1 (measured); the
    verification must say so, i.e. the check can fail."""
    pub = from_published(case2.published, plant)
    v = synthesis.verification(plant, case2, [pub])
    row = v[v.check == "hinf_identity"]
    assert not row.passed.item() and row.value.item() > 4


def test_gain_comparison_of_published_with_itself_is_zero(case1, plant):
    pub = from_published(case1.published, plant)
    g = synthesis.gain_comparison(pub, [dataclasses.replace(pub, name="copy")])
    assert list(g.columns) == synthesis.COMPARISON_COLUMNS
    assert (g.abs_diff == 0).all()
    assert set(g.matrix) == {"K", "L1", "Phi", "L"}


def test_case1_closest_formulation_has_the_published_sign_pattern(case1, plant):
    """Interactions as uncertainty, C_x = C_e = I (the sweep's closest to the published K):
    LMI points are not unique, so no entrywise agreement is claimed. What a different point of
    the same problem should share with the paper's is the sign of every K entry and the order
    of magnitude: measured median relative error 33 % per area; the bound 0.5 is that
    measurement plus half again, a regression guard, not a reproduction claim."""
    spec = lmi.make_spec(plant, case1.gamma, case1.eps1, case1.eps2)
    out = lmi.synthesize(spec, "interactions_as_uncertainty", "min_t")
    assert out.certified
    pub = from_published(case1.published, plant)
    for K, a in zip(out.K, pub.areas):
        assert np.array_equal(np.sign(K), np.sign(a["K"]))
        assert np.median(np.abs(K - a["K"]) / np.abs(a["K"])) < 0.5


def test_formulations_sweep_rows(case1, plant):
    df = synthesis.formulations(plant, case1, variants=("as_printed", "decoupled"),
                                outputs=(("frequency", "frequency"),), analyse_published=False)
    assert len(df) == 2
    ap = df[df.variant == "as_printed"].iloc[0]
    assert not ap.certified and ap.t_star > -lmi.DELTA
    dc = df[df.variant == "decoupled"].iloc[0]
    assert dc.certified and dc.t_star < 0
    for col in ("hinf_identity", "hinf_choice", "K_max_rel_area1", "L1_median_rel_area3", "area2_observer"):
        assert col in df.columns
