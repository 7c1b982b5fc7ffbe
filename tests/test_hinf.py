"""H-infinity norm tool against systems whose norm is known in closed form."""
import numpy as np
import pytest

from pipeline import closedloop, hinf
from pipeline.design import from_published
from pipeline.model import conserved_tie_mode


@pytest.mark.parametrize("zeta", [0.05, 0.1, 0.3, 0.5])
def test_second_order_resonance_peak(zeta):
    """G(s) = 1 / (s^2 + 2 zeta s + 1): ||G||_inf = 1 / (2 zeta sqrt(1 - zeta^2)) at
    w = sqrt(1 - 2 zeta^2) (zeta < 1/sqrt 2; any control textbook). The bisection stops at
    rtol 1e-9, so 1e-7 leaves two orders for the peak search."""
    A = np.array([[0.0, 1.0], [-1.0, -2 * zeta]])
    B = np.array([[0.0], [1.0]])
    C = np.array([[1.0, 0.0]])
    g, w = hinf.hinf_norm(A, B, C)
    assert g == pytest.approx(1 / (2 * zeta * np.sqrt(1 - zeta ** 2)), rel=1e-7)
    assert w == pytest.approx(np.sqrt(1 - 2 * zeta ** 2), rel=1e-3)
    # python-control bisects to ~1e-6
    assert hinf.control_norm(A, B, C) == pytest.approx(g, rel=1e-5)


def test_mimo_first_order_peak_at_dc_and_non_square():
    """diag(1/(s+1), 2/(s+3)) has norm max(1, 2/3) = 1 at w = 0; a third zero output makes the
    system non-square (3 x 2), the case python-control 0.10.2 mishandles without squaring up."""
    A = np.diag([-1.0, -3.0])
    B = np.diag([1.0, 2.0])
    C = np.vstack([np.eye(2), np.zeros((1, 2))])
    g, w = hinf.hinf_norm(A, B, C)
    assert g == pytest.approx(1.0, rel=1e-8) and w == 0.0
    assert hinf.control_norm(A, B, C) == pytest.approx(1.0, rel=1e-5)


def test_zero_output_and_unstable_input():
    A = np.diag([-1.0, -2.0])
    assert hinf.hinf_norm(A, np.ones((2, 1)), np.zeros((1, 2)))[0] == 0.0
    assert hinf.control_norm(A, np.ones((2, 1)), np.zeros((1, 2))) == 0.0
    with pytest.raises(ValueError, match="Hurwitz"):
        hinf.hinf_norm(np.diag([-1.0, 0.0]), np.ones((2, 1)), np.ones((1, 2)))


def test_conserved_mode_removed_exactly_and_only_it(case1, plant):
    d = from_published(case1.published, plant)
    Acl, Bcl, Ccl = closedloop.composite(plant, d)
    W = conserved_tie_mode(plant)
    red = hinf.remove_conserved(Acl, Bcl, Ccl, np.vstack([W, np.zeros_like(W)]))
    assert red.A.shape[0] == Acl.shape[0] - 1
    assert len(red.removed_eigs) == 1 and abs(red.removed_eigs[0]) < 1e-12
    assert np.all(np.linalg.eigvals(red.A).real < 0)
    # the transfer function is unchanged (away from s = 0, where the full resolvent is singular)
    n, k = Acl.shape[0], red.A.shape[0]
    for w in (0.3, 3.0):
        G = Ccl @ np.linalg.solve(1j * w * np.eye(n) - Acl, Bcl)
        Gr = red.C @ np.linalg.solve(1j * w * np.eye(k) - red.A, red.B)
        assert np.allclose(G, Gr, atol=1e-10)
    # a vector that is not left-invariant is refused
    with pytest.raises(ValueError, match="left-invariant"):
        hinf.remove_conserved(Acl, Bcl, Ccl, np.eye(Acl.shape[0])[:, :1])
