"""Robustness study: seeded Monte Carlo reproducibility, the perturbation space, the loop
reduction, the modal step response against the exact simulation, and the margin search."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from pipeline.model import closedloop
from pipeline.simulation.metrics import settling_time
from pipeline.model.design import from_published
from pipeline.model.plant import build_plant
from pipeline.simulation.simulate import simulate
from pipeline.studies import robustness as R


@pytest.fixture(scope="module")
def setup2(case2):
    plant = build_plant(case2.system)
    pub = from_published(case2.published, plant)
    # a second, different design on the same plant: the printed gains with K scaled (draws must
    # be shared by designs, so the test needs more than one)
    soft = R.FixedDesign("soft", tuple({**a, "K": 0.5 * a["K"]} for a in pub.areas),
                         {m: pub.blk(m) if m != "K" else 0.5 * pub.blk("K") for m in ("K", "L1", "L", "Phi", "G", "H")})
    return R.make_setup(case2, [pub, soft], n_hinf=1)


def test_monte_carlo_reproduces_exactly(setup2):
    a = R.monte_carlo(setup2, n_draws=20, chunk=20)
    b = R.monte_carlo(setup2, n_draws=20, chunk=20)
    c = R.monte_carlo(setup2, n_draws=20, chunk=7)
    pd.testing.assert_frame_equal(a, b, check_exact=True)
    pd.testing.assert_frame_equal(a, c, check_exact=True)
    assert list(a["draw"]) == [k for k in range(20) for _ in range(2)]
    assert a["hinf"].notna().sum() == 1 * 2          # the first n_hinf draws, every design
    # a different seed gives different draws (the test above could not pass by ignoring the seed)
    other = R.monte_carlo(R.dataclasses.replace(setup2, seed=setup2.seed + 1), n_draws=20, chunk=20)
    assert not np.allclose(a["max_re"], other["max_re"])


def test_draws_depend_only_on_seed_and_index(case2):
    space = R.parameter_space(case2.system)
    f5 = R.draw_factors(123, 5, space)
    assert np.array_equal(f5, R.draw_factors(123, 5, space))
    # the spawn key of SeedSequence(seed).spawn(n)[k]
    child = np.random.SeedSequence(123).spawn(6)[5]
    u = np.random.default_rng(child).uniform(-1, 1, size=space.size)
    assert np.array_equal(f5, 1 + space.half_width * u)
    assert not np.array_equal(f5, R.draw_factors(123, 6, space))


def test_parameter_space_and_ranges(case2):
    space = R.parameter_space(case2.system)
    assert space.names[:5] == ("M_1", "D_1", "T_ch_1", "T_g_1", "R_1")
    assert space.names[-3:] == ("T_12", "T_13", "T_23")
    F = np.array([R.draw_factors(R.SEED, k, space) for k in range(400)])
    assert np.all(F >= 1 - space.half_width) and np.all(F <= 1 + space.half_width)
    # the draws fill the box: every parameter comes within 5 % of both ends of its range
    assert np.all(F.min(axis=0) < 1 - 0.9 * space.half_width)
    assert np.all(F.max(axis=0) > 1 + 0.9 * space.half_width)
    hw = dict(zip(space.names, space.half_width))
    assert hw["M_2"] == 0.3 and hw["R_3"] == 0.2 and hw["T_23"] == 0.5


def test_perturbed_system(case2):
    space = R.parameter_space(case2.system)
    same = R.perturbed_system(case2.system, space, np.ones(space.size))
    assert np.array_equal(build_plant(same).A, build_plant(case2.system).A)
    f = np.ones(space.size)
    f[space.names.index("M_2")] = 1.3
    f[space.names.index("T_13")] = 0.5
    s = R.perturbed_system(case2.system, space, f)
    assert s.areas[1].M == pytest.approx(1.3 * case2.system.areas[1].M)
    assert s.areas[0].M == case2.system.areas[0].M
    assert s.T[0, 2] == s.T[2, 0] == pytest.approx(0.5 * case2.system.T[0, 2])
    assert case2.system.T[0, 2] == pytest.approx(0.2148)   # the original is untouched


def test_reduction_is_exact_and_refuses_a_non_conserved_loop(case2):
    plant = build_plant(case2.system)
    pub = from_published(case2.published, plant)
    M, Bd, _ = closedloop.implemented(plant, pub)
    Wz = R.conserved_basis(plant)
    Ar, _, _ = R.reduced(M, Bd, Wz)
    full = np.sort_complex(np.linalg.eigvals(M))
    red = np.sort_complex(np.linalg.eigvals(Ar))
    # the reduced loop keeps every eigenvalue but the conserved zero
    assert np.abs(full[np.argmin(np.abs(full))]) < 1e-9
    rest = np.delete(full, np.argmin(np.abs(full)))
    assert np.allclose(np.sort_complex(rest), red, rtol=1e-8, atol=1e-8)
    with pytest.raises(ValueError, match="not conserved"):
        R.reduced(R.composite_scaled(plant, pub, 1.5), np.vstack([plant.F, plant.F]), Wz)


def test_composite_scaled_at_one_is_eq14(case2):
    plant = build_plant(case2.system)
    pub = from_published(case2.published, plant)
    assert np.array_equal(R.composite_scaled(plant, pub, 1.0), closedloop.composite(plant, pub)[0])
    A0 = R.composite_scaled(plant, pub, 0.0)
    n = plant.A.shape[0]
    assert not np.any(A0[n:, :n])     # without Delta A the error does not see x


@pytest.mark.parametrize("base", ["case1", "case2"])
def test_modal_step_response_matches_exact_simulation(base, request):
    case = request.getfixturevalue(base)
    plant = build_plant(case.system)
    pub = from_published(case.published, plant)
    setup = R.make_setup(case, [pub], n_hinf=0)
    tr = simulate(plant, pub, case)
    win = setup.window
    m = (tr.t >= win.time - 1e-9) & (tr.t < win.time + win.n_samples * win.dt - 1e-9)
    ex = tr.x[m][:, [0, 5, 10]]
    M, Bd, _ = closedloop.implemented(plant, pub)
    Ar, Br, V = R.reduced(M, Bd, R.conserved_basis(plant))
    Cdf, _ = R.output_maps(plant, pub, setup.Cx, setup.Ce)
    y, exact = R.step_response(Ar, Br @ win.d, Cdf @ V, win)
    assert not exact
    assert y.shape == ex.shape
    assert np.abs(y - ex).max() <= 1e-9 * np.abs(ex).max()
    # the bands are 2 % of the printed gains' own nominal peaks per area
    assert np.allclose(setup.bands, 0.02 * np.abs(ex).max(axis=0), rtol=1e-9)


def test_exact_fallback_agrees(case2, monkeypatch):
    plant = build_plant(case2.system)
    pub = from_published(case2.published, plant)
    setup = R.make_setup(case2, [pub], n_hinf=0)
    M, Bd, _ = closedloop.implemented(plant, pub)
    Ar, Br, V = R.reduced(M, Bd, R.conserved_basis(plant))
    Cdf, _ = R.output_maps(plant, pub, setup.Cx, setup.Ce)
    y, _ = R.step_response(Ar, Br @ setup.window.d, Cdf @ V, setup.window)
    monkeypatch.setattr(R, "MODAL_RTOL", -1.0)      # every modal result rejected
    y2, exact = R.step_response(Ar, Br @ setup.window.d, Cdf @ V, setup.window)
    assert exact
    assert np.abs(y - y2).max() <= 1e-9 * np.abs(y).max()


def test_settling_with_an_absolute_band():
    t = np.linspace(0.0, 10.0, 10001)
    y = np.exp(-t)
    assert settling_time(t, y, limit=0.02) == pytest.approx(np.log(50.0), abs=1e-6)
    # the band is absolute: a response half as large settles earlier by ln 2
    assert settling_time(t, 0.5 * y, limit=0.02) == pytest.approx(np.log(25.0), abs=1e-6)
    assert np.isnan(settling_time(t, np.ones_like(t), limit=0.5))
    assert settling_time(t, 0.01 * y, limit=0.02) == 0.0


def test_first_failure_bisects_and_caps():
    grid = np.round(np.arange(0.1, 1.9 + 1e-12, 0.1), 12)
    s, capped = R.first_failure(lambda x: x < 0.7333, grid, tol=1e-4)
    assert not capped and 0.7333 - 1e-4 <= s < 0.7333
    s, capped = R.first_failure(lambda x: True, grid)
    assert capped and s == pytest.approx(1.9)
    # a stable set that is not an interval: the first failure counts, not a later recovery
    s, _ = R.first_failure(lambda x: not (0.35 < x < 0.45), grid, tol=1e-4)
    assert 0.35 - 1e-4 <= s <= 0.35


def test_quantile_counts_unstable_as_largest():
    x = np.array([1.0, 2.0, np.inf, np.nan])
    assert R.quantile(x, 0.25) == 1.0
    assert R.quantile(x, 0.95) == np.inf
    assert R.quantile(np.array([3.0, 1.0, 2.0]), 0.5) == 2.0


def test_unstable_draw_is_recorded(case2):
    plant = build_plant(case2.system)
    pub = from_published(case2.published, plant)
    bad = R.FixedDesign("bad", pub.areas, {**{m: pub.blk(m) for m in ("L1", "L", "Phi", "G", "H")},
                                           "K": -pub.blk("K")})
    setup = R.make_setup(case2, [pub, bad], n_hinf=1)
    out = R.evaluate(plant, bad, setup, True)
    assert not out["stable"] and out["max_re"] > 0
    assert out["hinf"] == np.inf and out["peak_df"] == np.inf and out["settling"] == np.inf


def test_promise_rows_same_readings_for_every_design(case2):
    plant = build_plant(case2.system)
    pub = from_published(case2.published, plant)
    other = R.FixedDesign("other", pub.areas, {m: pub.blk(m) for m in ("K", "L1", "L", "Phi", "G", "H")})
    rows = R.promise_rows(case2, [pub, other])
    a, b = (rows[rows["design"] == n].reset_index(drop=True) for n in ("published", "other"))
    cols = ["scope", "check", "reading", "comparison", "limit"]
    pd.testing.assert_frame_equal(a[cols], b[cols])
    assert np.allclose(a["value"], b["value"])          # same gains, same numbers
    by = a.set_index("check")
    # the scan agrees with the point checks it brackets
    assert (by.loc["deltaA_scale_max_re_at_0.99", "value"] < 0) == (by.loc["deltaA_scale_s_max", "value"] >= 0.99)
    assert by.loc["composite_eq14_max_re", "value"] == pytest.approx(by.loc["implemented_max_re", "value"], abs=1e-4)


def test_same_rows_in_worker_processes(setup2):
    """The chunks are self-contained (picklable setup, seeds from the draw index): a process pool
    gives the in-process rows exactly."""
    from concurrent.futures import ProcessPoolExecutor

    tasks = [(setup2, a, min(a + 6, 12)) for a in range(0, 12, 6)]
    here = [r for part in map(R.mc_chunk, tasks) for r in part]
    with ProcessPoolExecutor(2) as ex:
        there = [r for part in ex.map(R.mc_chunk, tasks) for r in part]
    pd.testing.assert_frame_equal(pd.DataFrame(here), pd.DataFrame(there), check_exact=True)
