"""Exact simulation (pipeline.simulation.simulate) against independent references."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from pipeline.simulation import simulate
from pipeline.paper.cases import Disturbance, load_case
from pipeline.model.closedloop import implemented
from pipeline.model.design import from_published
from pipeline.model.plant import build_plant

from simcase import stage_inputs, write_short_case

# The agreement target, per signal relative to that signal's peak.
AGREEMENT = 1e-8


def _setup(base, tmp_path, **kw):
    case = load_case(write_short_case(tmp_path, base, **kw))
    plant = build_plant(case.system)
    return case, plant, from_published(case.published, plant)


_rel_error = simulate.relative_error


def _ivp(plant, design, case, **kw) -> simulate.Trajectory:
    return simulate.ivp_trajectory(plant, design, case, **kw)


@pytest.mark.parametrize("base", ["case1", "case2"])
def test_exact_matches_solve_ivp(base, tmp_path):
    case, plant, design = _setup(base, tmp_path)
    tr = simulate.simulate(plant, design, case)
    ref = _ivp(plant, design, case)
    np.testing.assert_array_equal(ref.t, tr.t)
    err = _rel_error(tr, ref)
    assert err <= AGREEMENT, f"exact vs RK45 (rtol 1e-12) relative error {err:.2e}"


def test_the_agreement_test_can_fail(tmp_path):
    """Negative control: snapping the off-grid event at 1.005 s to 1.01 s (what a
    naive grid simulation does) must be caught by the same comparison."""
    case, plant, design = _setup("case2", tmp_path)
    snapped = tuple(Disturbance(1.01, d.area, d.step) if d.time == 1.005 else d for d in case.disturbances)
    tr = simulate.simulate(plant, design, dataclasses.replace(case, disturbances=snapped))
    assert _rel_error(tr, _ivp(plant, design, case)) > 100 * AGREEMENT


def test_step_maps_scalar_closed_form():
    a, tau = 3.0, 0.37
    Phi, Gam = simulate.step_maps(np.array([[-a]]), np.array([[2.0]]), tau)
    assert Phi[0, 0] == pytest.approx(np.exp(-a * tau), rel=1e-14)
    assert Gam[0, 0] == pytest.approx(2.0 * (1 - np.exp(-a * tau)) / a, rel=1e-14)


def test_exact_at_any_grid_step(tmp_path):
    """The samples do not depend on dt: halving it reproduces every common sample
    up to rounding (1e-10 allows for rounding amplified by the strongly
    non-normal loop matrix; any discretisation error would be >= 1e-4)."""
    case, plant, design = _setup("case2", tmp_path)
    coarse = simulate.simulate(plant, design, case)
    fine = simulate.simulate(plant, design, dataclasses.replace(case, dt=case.dt / 2))
    sub = dataclasses.replace(fine, **{f: getattr(fine, f)[::2] for f in ("t", "x", "z", "xhat", "e", "u", "d", "ace")})
    np.testing.assert_allclose(sub.t, coarse.t, rtol=0, atol=1e-12)
    assert _rel_error(coarse, sub) <= 1e-10


def test_two_events_inside_one_step():
    """Split steps with several events: compare with the direct exponential from t = 0."""
    M = np.array([[-1.0, 0.5], [0.0, -2.0]])
    Bd = np.array([[1.0], [0.3]])
    sched = simulate.Schedule(np.array([0.013, 0.017]), np.array([[1.0], [-2.0]]))
    out = simulate.exact_response(M, Bd, 0.01, 3, sched)
    P1, G1 = simulate.step_maps(M, Bd, 0.017 - 0.013)
    P2, G2 = simulate.step_maps(M, Bd, 0.03 - 0.017)
    s = P2 @ (P1 @ np.zeros(2) + G1 @ [1.0]) + G2 @ [-2.0]
    np.testing.assert_allclose(out[3], s, rtol=1e-13, atol=1e-18)
    assert np.all(out[:2] == 0.0)


@pytest.mark.parametrize("name", ["case1", "case2"])
def test_tie_line_sum_stays_zero(name, request):
    """sum_i dPtie_i is conserved by Eq. (1) and starts at 0 (full paper horizon)."""
    case = request.getfixturevalue(name)
    plant = build_plant(case.system)
    tr = simulate.simulate(plant, from_published(case.published, plant), case)
    ties = tr.x[:, [3, 8, 13]]
    assert np.abs(ties).max() > 1e-3
    assert np.abs(ties.sum(axis=1)).max() <= 1e-12 * np.abs(ties).max()


def test_recorded_signals_are_consistent(tmp_path):
    case, plant, design = _setup("case2", tmp_path)
    tr = simulate.simulate(plant, design, case)
    n = plant.A.shape[0]
    np.testing.assert_array_equal(tr.e, tr.x - tr.xhat)
    np.testing.assert_allclose(tr.xhat, tr.z + tr.x @ (design.blk("H") @ plant.C).T, rtol=0, atol=1e-15)
    np.testing.assert_allclose(tr.u, -tr.xhat @ design.blk("K").T, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(tr.ace[:, 1], plant.beta[1] * tr.x[:, 5] + tr.x[:, 8], rtol=0, atol=1e-16)
    assert tr.x.shape == (len(tr.t), n)
    # d is right-continuous: new value from the event's grid point on; 1.005 s is off-grid.
    t = tr.t
    assert np.all(tr.d[t < 0.5] == 0.0) and np.all(tr.d[(t >= 0.5) & (t < 2.0), 0] == 0.1)
    assert np.all(tr.d[t <= 1.0, 1] == 0.0) and np.all(tr.d[t >= 1.01, 1] == 0.15)
    assert np.all(tr.d[t >= 2.0] == np.array([0.1 + 0.05, 0.15, -0.12]))
    assert np.all(tr.x[t <= 0.5] == 0.0)  # zero initial state, nothing before the first event


def test_schedule_accumulates_increments():
    ds = (Disturbance(1.0, 0, 0.1), Disturbance(2.0, 1, 0.2), Disturbance(2.0, 0, -0.05))
    s = simulate.load_schedule(ds, 2)
    np.testing.assert_array_equal(s.times, [1.0, 2.0])
    np.testing.assert_allclose(s.levels, [[0.1, 0.0], [0.05, 0.2]])
    np.testing.assert_allclose(s.at(np.array([0.0, 1.0, 1.5, 2.0])), [[0, 0], [0.1, 0], [0.1, 0], [0.05, 0.2]])


def test_implemented_loop_matches_equations(tmp_path):
    """closedloop.implemented: the (x, z) derivative equals Eq. (1)-(3), (10) written out."""
    case, plant, design = _setup("case1", tmp_path)
    M, Bd, HC = implemented(plant, design)
    rng = np.random.default_rng(0)
    n = plant.A.shape[0]
    x, z, d = rng.normal(size=n), rng.normal(size=n), rng.normal(size=3)
    K, Phi, G, L = (design.blk(m) for m in ("K", "Phi", "G", "L"))
    y = plant.C @ x
    u = -K @ (z + design.blk("H") @ y)
    xdot = (plant.A + plant.dA) @ x + plant.B @ u + plant.F @ d
    zdot = Phi @ z + G @ u + L @ y
    np.testing.assert_allclose(M @ np.r_[x, z] + Bd @ d, np.r_[xdot, zdot], rtol=1e-12, atol=1e-9)


def test_run_simulates_every_design_in_gains(tmp_path):
    case, plant, design = _setup("case2", tmp_path)
    out = stage_inputs(tmp_path / "out", case, extra_names=("integrated",))
    paths = simulate.run(case, out)
    from pipeline.simulation import archive
    assert paths == [out / "timeseries.mcap"]
    assert archive.designs_in(paths[0]) == ["published", "integrated"]
    assert simulate.ordered_designs(["separated", "x", "published", "integrated"]) == \
        ["published", "integrated", "separated", "x"]
