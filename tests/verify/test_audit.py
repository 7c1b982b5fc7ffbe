"""Eigenvalues of the published gains against the strips, and the conserved mode."""
import numpy as np
import pandas as pd
import pytest

from pipeline.verify import audit
from pipeline.model.design import from_published


@pytest.fixture(scope="module")
def checks2(case2, plant):
    return audit.eigen_checks(plant, case2, from_published(case2.published, plant))


def test_case2_published_per_area_eigenvalues_lie_in_their_strips(checks2):
    for i in (1, 2, 3):
        ctrl, obs = checks2[(f"area{i}", "controller")], checks2[(f"area{i}", "observer")]
        assert ctrl.all_inside(), ctrl.values
        assert obs.all_inside(), obs.values
        assert not ctrl.conserved.any()


def test_case2_published_global_controller_leaves_the_strip(checks2):
    """What the global check finds: the conserved mode sits at 0 (outside b = -1), and one
    more real eigenvalue (about -0.92) lies right of b = -1 once the areas are coupled."""
    g = checks2[("global", "controller")]
    assert g.conserved.sum() == 1
    zero = g.values[g.conserved][0]
    assert abs(zero) < 1e-12
    others = g.values[~g.conserved]
    outside = others[~g.inside[~g.conserved]]
    assert len(outside) == 1 and outside[0].imag == 0
    assert -1.0 < outside[0].real < -0.85
    assert g.all_inside() is False and g.all_inside(include_conserved=False) is False


def test_composite_loop_carries_the_conserved_mode(checks2):
    c = checks2[("composite", "closed_loop")]
    assert c.conserved.sum() == 1
    assert np.all(c.values[~c.conserved].real < 0)


def test_case1_published_is_stable_apart_from_the_conserved_mode(case1, plant):
    checks = audit.eigen_checks(plant, case1, from_published(case1.published, plant))
    g = checks[("global", "controller")]
    assert g.inside is None                      # Case 1 has no strip
    assert g.conserved.sum() == 1
    assert np.all(g.values[~g.conserved].real < 0)


def test_audit_stage_writes_its_tables(case2, tmp_path):
    paths = audit.run(case2, tmp_path)
    assert {p.name for p in paths} == {"gains.csv", "consistency.csv", "eigenvalues.csv", "findings.md"}
    gains = pd.read_csv(tmp_path / "gains.csv")
    assert list(gains.columns) == ["design", "area", "matrix", "row", "col", "value"]
    assert set(gains["matrix"]) == {"K", "L1", "L", "Phi", "G", "H"}
    # K_1 of Case 2, first entry, is printed as 10^3 x 2.3518
    k = gains[(gains.area == 1) & (gains.matrix == "K") & (gains.col == 1)]["value"].item()
    assert k == pytest.approx(2351.8)
    eig = pd.read_csv(tmp_path / "eigenvalues.csv")
    assert list(eig.columns[:8]) == ["design", "scope", "system", "real", "imag", "strip_low", "strip_high",
                                     "inside"]
    assert (eig["mode"] == "conserved_tie_sum").sum() == 2     # global controller + composite
    assert len(eig) == 3 * 10 + 15 + 15 + 30
    text = (tmp_path / "findings.md").read_text()
    assert "conserved" in text and "impossible for any gain" in text
