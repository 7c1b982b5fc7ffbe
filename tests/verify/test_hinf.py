"""H-infinity norm tool against systems whose norm is known in closed form."""
import numpy as np
import pytest

from pipeline.model import closedloop
from pipeline.verify import hinf
from pipeline.model.design import from_published
from pipeline.model.plant import conserved_tie_mode


METHODS = {"slicot": hinf.hinf_norm, "bisection": hinf.hinf_bisection, "two_step": hinf.hinf_two_step}


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("zeta", [0.05, 0.1, 0.3, 0.5])
def test_second_order_resonance_peak(zeta, method):
    """G(s) = 1 / (s^2 + 2 zeta s + 1): ||G||_inf = 1 / (2 zeta sqrt(1 - zeta^2)) at
    w = sqrt(1 - 2 zeta^2) (zeta < 1/sqrt 2; any control textbook). The bisection stops at
    rtol 1e-9, so 1e-7 leaves two orders for the peak search."""
    A = np.array([[0.0, 1.0], [-1.0, -2 * zeta]])
    B = np.array([[0.0], [1.0]])
    C = np.array([[1.0, 0.0]])
    g, w = METHODS[method](A, B, C)
    assert g == pytest.approx(1 / (2 * zeta * np.sqrt(1 - zeta ** 2)), rel=1e-7)
    assert w == pytest.approx(np.sqrt(1 - 2 * zeta ** 2), rel=1e-3)
    # python-control bisects to ~1e-6
    assert hinf.control_norm(A, B, C) == pytest.approx(g, rel=1e-5)


@pytest.mark.parametrize("method", METHODS)
def test_mimo_first_order_peak_at_dc_and_non_square(method):
    """diag(1/(s+1), 2/(s+3)) has norm max(1, 2/3) = 1 at w = 0; a third zero output makes the
    system non-square (3 x 2), the case python-control 0.10.2 mishandles without squaring up."""
    A = np.diag([-1.0, -3.0])
    B = np.diag([1.0, 2.0])
    C = np.vstack([np.eye(2), np.zeros((1, 2))])
    g, w = METHODS[method](A, B, C)
    assert g == pytest.approx(1.0, rel=1e-8) and w == 0.0
    assert hinf.control_norm(A, B, C) == pytest.approx(1.0, rel=1e-5)


@pytest.mark.parametrize("method", METHODS)
def test_zero_output_and_unstable_input(method):
    A = np.diag([-1.0, -2.0])
    assert METHODS[method](A, np.ones((2, 1)), np.zeros((1, 2)))[0] == 0.0
    assert hinf.control_norm(A, np.ones((2, 1)), np.zeros((1, 2))) == 0.0
    with pytest.raises(ValueError, match="Hurwitz"):
        METHODS[method](np.diag([-1.0, 0.0]), np.ones((2, 1)), np.ones((1, 2)))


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


@pytest.mark.parametrize("which", ["case1", "case2"])
def test_slicot_agrees_with_the_bisection_on_the_reduced_paper_loops(which, request, plant):
    """Eq. (14) with the printed gains, conserved mode removed, C_x = C_e = I: AB13DD, our
    bisection (rtol 1e-9) and the two-step algorithm agree to 1e-7 relative (issue 9 measured 1.990118 on Case 1), and so
    do their peak frequencies (to 1e-3: the norm is flat at its peak)."""
    case = request.getfixturevalue(which)
    d = from_published(case.published, plant)
    Acl, Bcl, Ccl = closedloop.composite(plant, d)
    W = conserved_tie_mode(plant)
    red = hinf.remove_conserved(Acl, Bcl, Ccl, np.vstack([W, np.zeros_like(W)]))
    g, w = hinf.hinf_norm(red.A, red.B, red.C)
    gb, wb = hinf.hinf_bisection(red.A, red.B, red.C)
    assert g == pytest.approx(gb, rel=1e-7)
    assert w == pytest.approx(wb, rel=1e-3, abs=1e-6)
    gt, wt = hinf.hinf_two_step(red.A, red.B, red.C)       # the large-system path, on the paper's loops
    assert gt == pytest.approx(g, rel=1e-7)


@pytest.mark.parametrize("seed", range(4))
def test_two_step_agrees_with_slicot_on_random_lightly_damped_mimo_systems(seed):
    """The large-system path (``hinf_two_step``, used above ``hinf.LARGE_N`` states) against AB13DD on
    random stable systems with lightly damped modes, the kind that hide a peak between grid points."""
    rng = np.random.default_rng(seed)
    n, m, p = 40, 3, 4
    blocks = []
    for _ in range(n // 2):
        w, z = rng.uniform(0.05, 20.0), rng.uniform(0.002, 0.3)
        blocks.append(np.array([[-z * w, w], [-w, -z * w]]))
    T = rng.normal(size=(n, n))
    import scipy.linalg as sla
    A = T @ sla.block_diag(*blocks) @ np.linalg.inv(T)
    B, C = rng.normal(size=(n, m)), rng.normal(size=(p, n))
    g2, w2 = hinf.hinf_two_step(A, B, C)
    g1, _ = hinf.hinf_norm(A, B, C)
    assert g2 == pytest.approx(g1, rel=1e-6)
    assert hinf._sigma_max(A, B, C, np.zeros((p, m)), w2) == pytest.approx(g2, rel=1e-12)
