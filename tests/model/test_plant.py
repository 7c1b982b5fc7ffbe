"""Eq. (1)-(2) against entries computed by hand from Table 1."""
import numpy as np
import pytest

from pipeline.paper.cases import Area, System
from pipeline.model.plant import build_plant, conserved_tie_mode


def test_area1_matrices_by_hand(plant):
    A1 = plant.Ai[0]
    # Table 1, area 1: T_ch=0.3, T_g=0.1, R=0.05, D=1, M=10, beta=1; T_12+T_13 = 0.4134
    expected = np.array([
        [-0.1, 0.1, 0, -0.1, 0],
        [0, -1 / 0.3, 1 / 0.3, 0, 0],
        [-200.0, 0, -10.0, 0, 0],
        [2 * np.pi * 0.4134, 0, 0, 0, 0],
        [1.0, 0, 0, 1.0, 0],
    ])
    np.testing.assert_allclose(A1, expected, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(plant.Bi[0].ravel(), [0, 0, 10.0, 0, 0])
    np.testing.assert_array_equal(plant.Fi[0].ravel(), [-0.1, 0, 0, 0, 0])
    np.testing.assert_array_equal(plant.Ci[0], [[1, 0, 0, 0, 0], [0, 0, 0, 1, 0], [0, 0, 0, 0, 1]])


def test_area2_and_3_entries_by_hand(plant):
    A2, A3 = plant.Ai[1], plant.Ai[2]
    assert A2[0, 0] == pytest.approx(-1.5 / 12)
    assert A2[2, 0] == pytest.approx(-1 / (0.05 * 0.17))
    assert A2[3, 0] == pytest.approx(2 * np.pi * (0.1986 + 0.1830))
    assert A3[1, 1] == pytest.approx(-1 / 0.35)
    assert A3[3, 0] == pytest.approx(2 * np.pi * (0.2148 + 0.1830))
    assert plant.Bi[2][2, 0] == pytest.approx(5.0)


def test_interaction_blocks(plant):
    dA = plant.dA
    assert dA.shape == (15, 15)
    # Delta A_12 (rows of area 1, columns of area 2): only dPtie_1 <- df_2
    assert dA[3, 5] == pytest.approx(-2 * np.pi * 0.1986)
    assert dA[13, 5] == pytest.approx(-2 * np.pi * 0.1830)   # Delta A_32
    assert np.count_nonzero(dA) == 6
    assert np.all(dA[0:5, 0:5] == 0)


def test_composite_shapes(plant):
    assert plant.A.shape == (15, 15) and plant.B.shape == (15, 3)
    assert plant.F.shape == (15, 3) and plant.C.shape == (9, 15)


def _system(n, seed):
    rng = np.random.default_rng(seed)
    areas = tuple(Area(f"a{i}", T_ch=rng.uniform(0.2, 0.5), T_g=rng.uniform(0.08, 0.3), R=0.05,
                       D=rng.uniform(0.5, 2), M=rng.uniform(8, 14), beta=rng.uniform(0.5, 1.5)) for i in range(n))
    T = np.triu(rng.uniform(0.1, 0.3, (n, n)), 1)
    return System("random", areas, T + T.T)


@pytest.mark.parametrize("n", [2, 3, 5])
def test_any_number_of_areas_and_the_conserved_mode(n):
    p = build_plant(_system(n, seed=n))
    assert p.A.shape == (5 * n, 5 * n)
    W = conserved_tie_mode(p)
    assert W.shape == (5 * n, 1)
    w = W[:, 0] / W[3, 0]
    expected = np.zeros(5 * n)
    expected[3::5] = 1.0          # sum of the tie-line deviations, found numerically
    np.testing.assert_allclose(w, expected, atol=1e-10)
    # Any decentralised K leaves the eigenvalue at 0
    K = np.zeros((n, 5 * n))
    rng = np.random.default_rng(0)
    for i in range(n):
        K[i, 5 * i:5 * i + 5] = rng.normal(size=5) * 10
    lam = np.linalg.eigvals(p.A + p.dA - p.B @ K)
    assert np.min(np.abs(lam)) < 1e-9


def test_disconnected_system_has_one_mode_per_island():
    s = _system(4, seed=1)
    T = s.T.copy()
    T[:2, 2:] = T[2:, :2] = 0.0       # two islands of two areas
    W = conserved_tie_mode(build_plant(System("islands", s.areas, T)))
    assert W.shape[1] == 2


def test_block_diagonal_is_scipys_block_diag():
    """model.block_diagonal replaces scipy.linalg.block_diag on the hot paths: same array, bit for bit."""
    import numpy as np
    from scipy.linalg import block_diag

    from pipeline.model.plant import block_diagonal

    rng = np.random.default_rng(1)
    for shapes in ([(5, 5)] * 3, [(1, 5)] * 2, [(5, 1)] * 3, [(3, 5)], [(0, 0), (2, 2)], [(5, 3), (5, 5)]):
        mats = [rng.normal(size=s) for s in shapes]
        a, b = block_diag(*mats), block_diagonal(mats)
        assert a.shape == b.shape and a.dtype == b.dtype and np.array_equal(a, b)
