"""Designs, verification and comparisons of pipeline.synthesis (Case 2 strips, gamma too small, published)."""
import dataclasses

import numpy as np
import pandas as pd
import pytest

from pipeline import audit, lmi, synthesis
from pipeline.design import from_published
from pipeline.errors import SynthesisError


def _both_designs(plant, case):
    """(integrated design, its certificate, separated design, its certificate)."""
    return (*synthesis.integrated(plant, case), *synthesis.separated(plant, case))


@pytest.fixture(scope="module")
def case2_designs(case2, plant):
    return _both_designs(plant, case2)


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


@pytest.fixture(scope="module")
def case1_designs(case1, plant):
    return _both_designs(plant, case1)


def test_case1_integrated_with_identity_outputs(case1, plant, case1_designs):
    """The case file's design (interactions as uncertainty, C_x = C_e = I): certified, and on
    Eq. (13) itself stable with ||G||_inf < gamma. LMI points are not unique, so no entrywise
    agreement with the published K is claimed; what a different point of the same problem
    should share with the paper's is the sign of every K entry and the order of magnitude:
    measured median relative error 34 %, 37 %, 32 % per area; the bound 0.5 is that
    measurement plus half again, a regression guard, not a reproduction claim. The
    H-inf bound: measured 2.03 and the published gains' 1.99; 2.5 is a regression guard,
    well below gamma = 7.5."""
    assert synthesis.formulation(case1) == {"variant": "interactions_as_uncertainty", "Cx": "identity",
                                           "Ce": "identity", "objective": "min_t"}
    d_int, cert, _, _ = case1_designs
    assert cert["certified"] and cert["status"] == "optimal" and cert["t_star"] < -lmi.DELTA
    assert cert["pilot_hint"]["used"]
    pub = from_published(case1.published, plant)
    for a, p in zip(d_int.areas, pub.areas):
        assert np.array_equal(np.sign(a["K"]), np.sign(p["K"]))
        assert np.median(np.abs(a["K"] - p["K"]) / np.abs(p["K"])) < 0.5
    v = synthesis.verification(plant, case1, [d_int])
    h = v[v.check == "hinf_identity"].value.item()
    assert h < 2.5 and v[v.check == "composite_stable_without_conserved_mode"].passed.item()


def test_case1_separated_gamma_is_the_smallest_certifiable(case1, plant, case1_designs):
    """With C = I the separated controller of area 3 has no strictly feasible point at
    gamma = 7.5; gamma_sep must be certified and the next value down (gamma_sep / (1 + tol),
    or the case gamma when that is larger) must not be: a bisection that stopped early, or
    a gamma_sep that was not re-checked, fails this."""
    _, _, d_sep, cert = case1_designs
    g = cert["gamma_search"]
    assert g["failing_at_case_gamma"] == ["controller area 3"]
    assert case1.gamma < g["gamma_sep"] <= case1.gamma * 2 ** synthesis.SEP_BRACKET_DOUBLINGS
    assert g["gamma_design"] == pytest.approx(synthesis.SEP_SAFETY * g["gamma_sep"], rel=1e-12)
    assert cert["parameters"]["gamma"] == g["gamma_design"]
    keys = [(2, "controller")]
    at = synthesis.separated_problems(plant, case1, g["gamma_sep"], "min_t", keys)
    assert all(r["certified"] for r in at.values())
    below = max(g["gamma_sep"] / (1 + g["tol"]), case1.gamma)
    assert not any(r["certified"] for r in synthesis.separated_problems(plant, case1, below, "min_t", keys).values())
    # the verification rows say the baseline used a larger gamma than the case's
    rows = synthesis.gamma_rows(case1, cert)
    assert list(rows.check) == ["gamma_sep", "gamma_used"]
    assert not rows.passed.any() and (rows.limit == case1.gamma).all()
    assert rows.value.iloc[0] == g["gamma_sep"]


def test_case2_separated_is_designed_at_the_case_gamma(case2, case2_designs):
    _, _, _, cert = case2_designs
    g = cert["gamma_search"]
    assert g["gamma_sep"] == g["gamma_design"] == case2.gamma and g["steps"] == []
    assert synthesis.gamma_rows(case2, cert).passed.all()


def test_separated_gamma_bracket_failure_is_one_line(case2, plant):
    """Case 2 with C = I: the separated controllers are not certified at gamma = 1 or 2
    (measured t* ~ 1e-4 > 0 at both), so a one-doubling bracket must end in a one-line error."""
    c = dataclasses.replace(case2, synthesis=dict(case2.synthesis, Cx="identity", Ce="identity"))
    with pytest.raises(SynthesisError) as err:
        synthesis.separated_gamma(plant, c, doublings=1)
    msg = str(err.value)
    assert "\n" not in msg and "not certified even at gamma = 2" in msg


def test_inaccurate_point_is_never_certified(case1, plant, monkeypatch):
    """Every solve is made to end 'optimal_inaccurate' (point kept aside): the driver must not
    certify, must leave t* empty, and must still report the status and a recomputed margin."""
    real = lmi.solve

    def inaccurate(built, settings=None):
        sol = real(built, settings)
        if sol.Z is None:
            return sol
        return dataclasses.replace(sol, status="optimal_inaccurate", t=None, Z=None, Q=None, M1=None, M2=None,
                                   inaccurate=(sol.Z, sol.Q, sol.M1, sol.M2))

    monkeypatch.setattr(lmi, "solve", inaccurate)
    spec = synthesis.case_spec(plant, case1, Cx="frequency", Ce="frequency")
    out = lmi.synthesize(spec, "decoupled", "min_t")
    assert not out.certified and out.K is None
    assert out.t_star is None and out.t_status == "optimal_inaccurate"
    assert out.t_recomputed is not None and np.isfinite(out.t_recomputed)
    assert sum(a["purpose"].startswith("t*") for a in out.attempts) == 1 + lmi.T_RETRIES


def test_published_gains_analysis_retries_instead_of_nan(case2, plant):
    """Published Case 2 gains, decoupled, C_x = I, C_e = 0: the first min-t solve ends
    optimal_inaccurate (measured, 200 iterations); the retry with equilibration off must end
    optimal, so the sweep records a number, with the status, and no certificate (t* > 0)."""
    pub = from_published(case2.published, plant)
    spec = synthesis.case_spec(plant, case2, Cx="identity", Ce="zero")
    out = lmi.analyse_gains(spec, "decoupled", ([a["K"] for a in pub.areas], [a["L1"] for a in pub.areas]))
    assert out.attempts[0]["status"] == "optimal_inaccurate"
    assert out.t_status == "optimal" and out.t_star > 0 and not out.certified
    assert out.t_recomputed == pytest.approx(out.t_star, abs=1e-6)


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


def test_run_writes_no_sweep(case2, case2_designs, tmp_path, monkeypatch):
    """The stage's files (designs reused from the fixture: they are tested above)."""
    d_int, c_int, d_sep, c_sep = case2_designs
    monkeypatch.setattr(synthesis, "integrated", lambda plant, case: (d_int, dict(c_int)))
    monkeypatch.setattr(synthesis, "separated", lambda plant, case: (d_sep, dict(c_sep)))
    written = synthesis.run(case2, tmp_path)
    assert sorted(p.name for p in written) == sorted(
        ["certificate_integrated.json", "certificate_separated.json", "synthesis_gains.csv", "verification.csv",
         "gain_comparison.csv", "synthesis_findings.md"])
    assert not (tmp_path / "formulations.csv").exists()
    v = pd.read_csv(tmp_path / "verification.csv")
    assert set(v[v.design == "separated"].check) >= {"gamma_sep", "gamma_used"}


def test_run_sweep_rows_and_the_case_file_row_is_the_design(case1, case1_designs, tmp_path):
    sw = synthesis.run_sweep(case1, tmp_path, outputs=(("identity", "identity"),))
    assert sorted(p.name for p in sw) == ["formulations.csv", "formulations_findings.md"]
    df = pd.read_csv(tmp_path / "formulations.csv")
    assert len(df) == 3 and df.t_star.notna().all() and (df.t_status == "optimal").all()
    assert df.published_t_star.notna().all() and (df.published_t_status == "optimal").all()
    # same procedure, same solves: the case file's row is the integrated design
    row = df[df.in_case_file].iloc[0]
    assert row.t_star == pytest.approx(case1_designs[1]["t_star"], rel=1e-9)
    ap = df[df.variant == "as_printed"].iloc[0]
    assert not ap.certified and ap.n_solves == 1 and "structurally infeasible" in ap.reason
    assert "As printed" in (tmp_path / "formulations_findings.md").read_text()


def test_obstruction_rows_confirm_the_printed_lmis_cannot_hold(case1, case2, plant):
    from pipeline.synthesis import OBSTRUCTION_ZERO, case_spec, obstruction_rows
    r1 = obstruction_rows(plant, case1)
    assert [(d, c, ok) for d, c, _, _, ok in r1] == [("lmi_as_printed", "max_rel_wT_Omega11_w", True)]
    r2 = {c: (v, ok) for _, c, v, _, ok in obstruction_rows(plant, case2)}
    assert r2["max_rel_wT_Omega11_w"][1]
    assert r2["min_wT_strip_right_w"][0] > 0 and r2["min_wT_strip_right_w"][1]
    # the same measurement on the variant without Delta A Z in Omega_11 is far from zero: the check can fail
    ob = lmi.structural_obstruction(case_spec(plant, case1), lmi.VARIANTS["interactions_as_uncertainty"], plant)
    assert ob["max_rel_wT_Omega11_w"] > 1e3 * OBSTRUCTION_ZERO
