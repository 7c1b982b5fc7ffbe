"""The true-loop certificate (pipeline.synthesis.dissipative): its derivation checked as an identity, and its soundness."""
from __future__ import annotations

import numpy as np
import pytest

from conftest import CASES
from pipeline.verify import verification as checks
from pipeline.synthesis import dissipative
from pipeline.synthesis import ica
from pipeline.model import network
from pipeline.paper.cases import load_case
from pipeline.model.closedloop import composite
from pipeline.model.design import from_K_L1, from_published
from pipeline.model.plant import build_plant, conserved_tie_mode


def _setup(case_file: str, Cx="identity", Ce="identity"):
    from pipeline.model.outputs import output_matrix

    case = load_case(CASES / case_file)
    plant = build_plant(case.system)
    N = plant.n_areas
    return case, plant, dissipative.area_data(plant, output_matrix(Cx, N), output_matrix(Ce, N), case.system.T)


def test_per_area_forms_sum_to_the_dissipation_of_eq14_on_the_invariant_subspace():
    """The docstring's derivation, numerically: for random P_i, gains, multipliers and a random point
    (x on w^T x = 0, e, d), sum_i [zeta_i; v_i; d_i]^T Lambda_i [...] equals
    V' + |z_c|^2 - gamma^2 |d|^2 + beta sum_i (ahat_i df_i^2 - v_i^2) with V' the derivative of
    V = sum_i zeta_i^T P_i zeta_i + (c / 4 pi) y^T L_T^+ y along Eq. (14) itself (closedloop.composite),
    and the last sum is >= 0 (Cauchy-Schwarz)."""
    case, plant, areas = _setup("case1.toml")
    rng = np.random.default_rng(7)
    N, n = plant.n_areas, 5
    W = conserved_tie_mode(plant)
    V = network.reduced_basis(W)
    T = case.system.T
    Lp = np.linalg.pinv(network.laplacian(T))
    for trial in range(5):
        K = [rng.standard_normal((1, n)) for _ in range(N)]
        L1 = [rng.standard_normal((n, 3)) for _ in range(N)]
        P = []
        for _ in range(N):
            G = rng.standard_normal((10, 10))
            P.append(G @ G.T + np.eye(10))
        c, beta, g2 = float(rng.uniform(0, 5)), float(rng.uniform(0, 5)), float(rng.uniform(0.5, 3))
        x = V @ rng.standard_normal(V.shape[1])
        e = rng.standard_normal(n * N)
        d = rng.standard_normal(N)
        design = from_K_L1("t", K, L1, plant)
        Acl, Bcl, Ccl = composite(plant, design)
        xe = np.concatenate([x, e])
        dot = Acl @ xe + Bcl @ d
        xd, ed = dot[:n * N], dot[n * N:]
        y, yd = x[3::n], xd[3::n]
        df = x[0::n]
        Vdot = sum(2 * np.concatenate([x[n * i:n * i + n], e[n * i:n * i + n]]) @ P[i]
                   @ np.concatenate([xd[n * i:n * i + n], ed[n * i:n * i + n]]) for i in range(N))
        Vdot += c / (2 * np.pi) * y @ Lp @ yd
        z = Ccl @ xe
        v = 2 * np.pi * T @ df
        lhs = 0.0
        for i, ad in enumerate(areas):
            Lam, _ = dissipative.hinf_pencil(ad, P[i], K[i], L1[i], c, beta, g2)
            w = np.concatenate([x[n * i:n * i + n], e[n * i:n * i + n], [v[i]], [d[i]]])
            lhs += w @ Lam @ w
        slack = float(np.sum(areas[0].ahat * 0 + np.array([a.ahat for a in areas]) * df ** 2 - v ** 2))
        rhs = Vdot + z @ z - g2 * d @ d + beta * slack
        assert lhs == pytest.approx(rhs, rel=1e-9, abs=1e-9 * (abs(lhs) + 1))
        assert slack >= -1e-12


def test_network_storage_derivative_is_per_area_only_on_the_invariant_subspace():
    """d/dt (y^T L_T^+ y / 4 pi) along y' = 2 pi L_T df is y^T df exactly when 1^T y = 0, and not off it."""
    case, plant, _ = _setup("case1.toml")
    T = case.system.T
    L = network.laplacian(T)
    Lp = np.linalg.pinv(L)
    rng = np.random.default_rng(3)
    df = rng.standard_normal(3)
    y = rng.standard_normal(3)
    y0 = y - y.mean()
    assert (2 * y0 @ Lp @ (2 * np.pi * L @ df)) / (4 * np.pi) == pytest.approx(y0 @ df, rel=1e-12)
    assert (2 * y @ Lp @ (2 * np.pi * L @ df)) / (4 * np.pi) != pytest.approx(y @ df, rel=1e-6)


def test_neighbour_bound_majorises_the_interaction_gramian():
    """diag(ahat) - (2 pi)^2 T^T T >= 0 for the paper's network, a chain and a ring, and the gap is small
    for the paper's three areas (issue 18: within 2 % of lambda_max)."""
    case, _, _ = _setup("case1.toml")
    for T in (case.system.T, np.diag([0.2, 0.18, 0.21], 1) + np.diag([0.2, 0.18, 0.21], -1),
              np.roll(np.eye(6), 1, axis=1) * 0.2 + np.roll(np.eye(6), -1, axis=1) * 0.2):
        M = np.diag(network.neighbour_bound(T)) - (2 * np.pi) ** 2 * T.T @ T
        assert np.linalg.eigvalsh(M).min() >= -1e-9 * np.abs(M).max()
    assert network.bound_gap(case.system.T) < 1.02


@pytest.mark.parametrize("case_file, outputs", [("case1.toml", ("identity", "identity")),
                                                ("case2.toml", ("frequency", "frequency"))])
def test_analysis_of_fixed_gains_is_sound_for_the_printed_gains(case_file, outputs):
    """The certificate proves, for the printed gains (data, not a result), a gamma that is never below
    their true-loop H-infinity norm (soundness), computed independently by checks.hinf_of."""
    from pipeline.model.outputs import output_matrix

    case, plant, areas = _setup(case_file, *outputs)
    pub = from_published(case.published, plant)
    K = [a["K"] for a in pub.areas]
    L1 = [a["L1"] for a in pub.areas]
    an = ica.analyse(areas, K, L1)
    assert an["gamma"] is not None, an
    N = plant.n_areas
    true = checks.hinf_of(plant, pub, output_matrix(outputs[0], N), output_matrix(outputs[1], N),
                          crosscheck=False)["norm"]
    assert an["gamma"] >= true * (1 - 1e-6)


def test_recheck_fails_a_point_that_violates_the_certificate():
    """A point certified at its own gamma is refused at a gamma below the true-loop norm (the re-check
    can fail: a margin above -delta / 2)."""
    case, plant, areas = _setup("case1.toml")
    pub = from_published(case.published, plant)
    K = [a["K"] for a in pub.areas]
    L1 = [a["L1"] for a in pub.areas]
    an = ica.analyse(areas, K, L1)
    cert = dissipative.Certificate(K=tuple(K), L1=tuple(L1), P=tuple(an["P_list"]), c=an["c"], beta=an["beta"],
                                   gamma=an["gamma"])
    assert dissipative.certified(dissipative.recheck_certificate(areas, cert), ica.DELTA)[0]
    low = dissipative.Certificate(**{**cert.__dict__, "gamma": 1.0})
    ok, why = dissipative.certified(dissipative.recheck_certificate(areas, low), ica.DELTA)
    assert not ok and "hinf" in why


def test_explicit_output_matrix_coupling_areas_is_refused():
    """The per-area certificate needs block-diagonal C_x, C_e: a coupling output is a clear error."""
    case, plant, _ = _setup("case1.toml")
    Cx = np.eye(15)
    Cx[0, 5] = 1.0
    with pytest.raises(ValueError, match="not block diagonal"):
        dissipative.area_data(plant, Cx, np.eye(15), case.system.T)
