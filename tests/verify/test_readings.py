"""The second readings' numbers: H-infinity under both output choices, and the interconnection sweep."""
import numpy as np
import pytest

from pipeline.model import closedloop
from pipeline.verify import eigen
from pipeline.verify import hinf
from pipeline.verify import readings
from pipeline.model.design import from_K_L1, from_published
from pipeline.model.plant import build_plant, conserved_tie_mode


@pytest.fixture(scope="module")
def exact(case2):
    """The printed Case 2 K_i and L_i1 with Phi, G, L2 recomputed from cond1-cond3, so Eq. (14) holds exactly."""
    plant = build_plant(case2.system)
    pub = from_published(case2.published, plant)
    return plant, from_K_L1("exact", [a["K"] for a in pub.areas], [a["L1"] for a in pub.areas], plant)


def test_frequency_selector_picks_the_df_entries():
    S = readings.frequency_selector(3)
    assert S.shape == (15, 15) and np.array_equal(np.flatnonzero(np.diag(S)), [0, 5, 10]) and S.sum() == 3


def test_hinf_agrees_with_python_control_under_both_outputs(exact):
    plant, d = exact
    W = conserved_tie_mode(plant)
    for C in (np.eye(15), readings.frequency_selector(3)):
        ours = readings.hinf_composite(plant, d, C, C)
        A, B, Cc = closedloop.composite(plant, d, C, C)
        red = hinf.remove_conserved(A, B, Cc, np.vstack([W, np.zeros_like(W)]))
        assert ours == pytest.approx(hinf.control_norm(red.A, red.B, red.C), rel=1e-5)
    # the two readings are different numbers, not one number twice
    assert readings.hinf_composite(plant, d, np.eye(15), np.eye(15)) > 10 * readings.hinf_composite(
        plant, d, readings.frequency_selector(3), readings.frequency_selector(3))


def test_implemented_loop_equals_eq14_at_nominal_interactions(exact):
    plant, d = exact
    A, _, _ = closedloop.composite(plant, d)
    W = conserved_tie_mode(plant)
    vals, flag = eigen.conserved_mask(A, np.vstack([W, np.zeros_like(W)]))
    assert readings.implemented_max_re(plant, d) == pytest.approx(vals[~flag].real.max(), rel=1e-8)


def test_interaction_margin_brackets_the_loss_of_stability(case2, exact):
    _, d = exact
    sw = readings.interaction_sweep(case2.system, d)
    s = sw["interaction_margin"]
    assert 1.0 < s < readings.S_MAX and sw["stable_interactions_0_to_1"] == 1.0
    re = [readings.implemented_max_re(build_plant(readings.scaled_system(case2.system, x)), d)
          for x in (s - 2 * readings.S_TOL, s + 2 * readings.S_TOL)]
    assert re[0] < 0 <= re[1]
