"""The structural obstruction of Theorems 2/3 as printed (pipeline.model.obstruction), from the plant's arrays."""
import numpy as np

from pipeline.model.plant import I_DPTIE, N_STATES, block_diagonal
from pipeline.model.obstruction import omega11, structural_infeasibility, structural_obstruction
from pipeline.lmi.omega import lmis
from pipeline.lmi.spec import make_spec
from pipeline.lmi.variants import VARIANTS


def test_as_printed_quadratic_form_vanishes_on_the_conserved_mode(case2, plant):
    """w^T Omega_11 w = 0 for every Z, M1 (the reason Omega < 0 is impossible); the variant
    without Delta A Z does not have it, so the check can fail."""
    ob = structural_obstruction(plant)
    assert ob["max_rel_wT_Omega11_w"] < 1e-13
    other = structural_obstruction(plant, delta_a=False)
    assert other["max_rel_wT_Omega11_w"] > 1e-3
    # Theorem 3: with b_1 = -1, w^T (Omega_11 - 2 b_1 Z) w = 2 w^T Z w > 0
    assert structural_obstruction(plant, [case2.control_strip.b] * plant.n_areas)["min_wT_strip_right_w"] > 0


def test_omega11_is_the_lmi_codes_block_bit_for_bit(case2, plant):
    """omega11 from the plant's blocks equals the top-left block of omega.lmis' Omega, and the right
    control strip its strip_control_right, exactly (the obstruction's written digits depend on it)."""
    spec = make_spec(plant, case2.gamma, case2.eps1, case2.eps2, control_strip=case2.control_strip)
    rng = np.random.default_rng(4)
    Z = []
    for _ in range(spec.N):
        G = rng.standard_normal((N_STATES, N_STATES))
        Z.append(G @ G.T + 0.1 * np.eye(N_STATES))
    M1 = [rng.standard_normal((1, N_STATES)) for _ in range(spec.N)]
    Q = [np.eye(N_STATES)] * spec.N
    M2 = [np.zeros((N_STATES, 3))] * spec.N
    for v in VARIANTS.values():
        L = lmis(spec, v, Z, Q, M1, M2)
        O11 = omega11(plant.Ai, plant.Bi, Z, M1, plant.dA if v.delta_a_in_omega11 else None)
        assert np.array_equal(O11, L["Omega"][:spec.n, :spec.n]), v.name
    b = block_diagonal([s[1] * np.eye(N_STATES) for s in spec.control_strips])
    O11 = omega11(plant.Ai, plant.Bi, Z, M1, plant.dA)
    assert np.array_equal(O11 - 2 * b @ block_diagonal(Z), lmis(spec, VARIANTS["as_printed"], Z, Q, M1, M2)
                          ["strip_control_right"])


def test_structural_infeasibility_finds_the_sum_of_tie_line_deviations(plant):
    found = structural_infeasibility(plant.A + plant.dA, plant.B)
    assert found is not None and found["residual"] <= 1e-12
    w = np.asarray(found["w"])
    tie = [N_STATES * i + I_DPTIE for i in range(plant.n_areas)]
    assert np.allclose(np.abs(w[tie]), 1 / np.sqrt(plant.n_areas)) and np.allclose(np.delete(w, tie), 0)
    assert len(set(np.sign(w[tie]))) == 1
