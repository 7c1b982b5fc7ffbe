"""The LMIs of Theorem 2/3 (pipeline.lmi.omega): sizes and symmetry for every variant."""
import numpy as np

from pipeline.lmi.omega import lmis
from pipeline.lmi.variants import VARIANTS


def test_omega_size_and_symmetry(spec1):
    rng = np.random.default_rng(1)
    Z = [np.eye(5) * 1e-3 for _ in range(3)]
    Q = [np.eye(5) * 1e2 for _ in range(3)]
    M1 = [rng.standard_normal((1, 5)) for _ in range(3)]
    M2 = [rng.standard_normal((5, 3)) for _ in range(3)]
    for name, v in VARIANTS.items():
        L = lmis(spec1, v, Z, Q, M1, M2)["Omega"]
        assert np.allclose(L, L.T)
        assert L.shape[0] == (15 * 7 + 3 if v.interaction_bound else 15 * 5 + 3)
