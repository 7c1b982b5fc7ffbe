"""The numpy re-check behind every certificate (pipeline.lmi.recheck)."""
from pipeline.lmi.recheck import spectral_norm_sym


def test_spectral_norm_of_a_symmetric_matrix_from_its_eigenvalues():
    """spectral_norm_sym (the re-check's ||S L S||_2) is numpy's 2-norm to rounding, for
    indefinite, negative definite and badly scaled symmetric matrices."""
    import numpy as np

    rng = np.random.default_rng(3)
    for n, scale in ((5, 1.0), (40, 1e-6), (78, 1e8)):
        A = rng.normal(size=(n, n)) * scale
        for L in ((A + A.T) / 2, -(A @ A.T) - np.eye(n) * scale):
            ref = np.linalg.norm(L, 2)
            assert abs(spectral_norm_sym(np.linalg.eigvalsh(L)) - ref) <= 1e-12 * ref
