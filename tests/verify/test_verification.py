"""Checks of any design (pipeline.verify.verification): H-inf of Eq. (14), eigenvalues, the obstruction."""


from pipeline.verify import verification as checks
from pipeline.model.design import from_published
from pipeline.model.obstruction import structural_obstruction


def test_verification_of_published_case1(case1, plant):
    pub = from_published(case1.published, plant)
    v = checks.verification(plant, case1, [pub])
    assert list(v.columns) == checks.VERIFICATION_COLUMNS
    h = v[v.check == "hinf_identity"].value.item()
    # measured 1.990 (peak at w = 0); gamma = 7.5, so this holds with a wide margin
    assert 1.9 < h < 2.1
    assert v[v.check == "hinf_identity_vs_python_control"].passed.item()
    assert v[v.check == "conserved_mode_eigenvalue"].passed.item()
    assert v[v.check.str.startswith("area")].passed.all()


def test_verification_detects_a_violated_gamma(case2, plant):
    """Published Case 2 with C_x = C_e = I has ||G|| = 4.44 > gamma = 1 (measured): the check can fail."""
    pub = from_published(case2.published, plant)
    v = checks.verification(plant, case2, [pub])
    row = v[v.check == "hinf_identity"]
    assert not row.passed.item() and row.value.item() > 4


def test_obstruction_rows_confirm_the_printed_lmis_cannot_hold(case1, case2, plant):
    from pipeline.verify.verification import OBSTRUCTION_ZERO, obstruction_rows
    r1 = obstruction_rows(plant, case1)
    assert [(d, c, ok) for d, c, _, _, _, ok in r1] == [("lmi_as_printed", "max_rel_wT_Omega11_w", True)]
    r2 = {c: (v, ok) for _, c, v, _, _, ok in obstruction_rows(plant, case2)}
    assert r2["max_rel_wT_Omega11_w"][1]
    assert r2["min_wT_strip_right_w"][0] > 0 and r2["min_wT_strip_right_w"][1]
    # the same measurement on the variant without Delta A Z in Omega_11 is far from zero: the check can fail
    ob = structural_obstruction(plant, delta_a=False)
    assert ob["max_rel_wT_Omega11_w"] > 1e3 * OBSTRUCTION_ZERO
