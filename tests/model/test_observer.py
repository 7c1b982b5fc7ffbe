"""Section 3.1 algebra: H, Psi, G against the printed matrices; cond1-cond4."""
import numpy as np
import pytest

from pipeline.verify.audit import consistency
from pipeline.model.design import from_published
from pipeline.model.observer import L1_from_Phi, decoupling_H, observer_from_L1, psi


@pytest.mark.parametrize("case_name", ["case1", "case2"])
def test_H_Psi_G_equal_printed_exactly(request, plant, case_name):
    case = request.getfixturevalue(case_name)
    for i, g in enumerate(case.published):
        H = decoupling_H(plant.Ci[i], plant.Fi[i])
        np.testing.assert_allclose(H, g.values["H"], rtol=0, atol=1e-15)
        P = psi(H, plant.Ci[i])
        np.testing.assert_array_equal(P @ plant.Fi[i], 0.0)           # Eq. (9): total decoupling
        # Eq. (7) G = Psi B, printed to its digits (area 2: 1/0.17 printed as 5.8824)
        np.testing.assert_allclose(P @ plant.Bi[i], g.values["G"], rtol=0, atol=g.precision["G"].max())


def test_observer_from_L1_roundtrip(plant):
    rng = np.random.default_rng(3)
    A, B, C, F = plant.Ai[1], plant.Bi[1], plant.Ci[1], plant.Fi[1]
    L1 = rng.normal(size=(5, 3))
    ob = observer_from_L1(A, B, C, F, L1)
    np.testing.assert_allclose(L1_from_Phi(A, C, F, ob.Phi), L1, atol=1e-12)
    np.testing.assert_allclose(ob.L, L1 + ob.Phi @ ob.H)


@pytest.mark.parametrize("case_name", ["case1", "case2"])
def test_printed_gains_satisfy_cond1_to_cond4_to_printed_precision(request, plant, case_name):
    case = request.getfixturevalue(case_name)
    table = consistency(plant, case, from_published(case.published, plant))
    assert len(table) == 12
    assert table["passed"].all(), table[~table["passed"]]
    # the residuals are rounding-sized, not zero by construction
    assert table["max_residual"].max() < 5e-5
    assert table[table["condition"] == "cond1"]["max_residual"].min() > 1e-6


def test_consistency_detects_a_wrong_entry(plant, case1):
    import dataclasses
    g0 = case1.published[0]
    L = g0.values["L"].copy()
    L[3, 1] += 1e-3                     # 20 printed half-units off
    bad = dataclasses.replace(g0, values={**g0.values, "L": L})
    case = dataclasses.replace(case1, published=(bad,) + case1.published[1:])
    table = consistency(plant, case, from_published(case.published, plant))
    row = table[(table["area"] == 1) & (table["condition"] == "cond3")].iloc[0]
    assert not row["passed"] and row["max_residual"] == pytest.approx(1e-3, rel=0.1)
