"""pipeline.verify.regions: Theorem 3's regions read three ways, and the gate that decides the word.

Issue 25: the strips were checked on the blocks (A - BK + Delta A, each Phi_i), not on the loop that runs
(Eq. (14), Delta A in both equations). These tests recompute each reading from the matrices themselves
and plant designs on either side of an edge.
"""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from pipeline.model import closedloop
from pipeline.model.design import from_published
from pipeline.model.plant import build_plant, conserved_tie_mode
from pipeline.paper.cases import Strip
from pipeline.synthesis import dissipative, sound
from pipeline.verify import eigen, regions


@pytest.fixture(scope="module")
def printed2(case2):
    plant = build_plant(case2.system)
    return plant, from_published(case2.published, plant)


def test_each_reading_is_its_own_matrices_eigenvalues(case2, printed2):
    """Every row's min/max Re is recomputed from the matrix the reading names (the conserved mode found
    numerically and left out of Eq. (13) and Eq. (14) only)."""
    plant, d = printed2
    rd = regions.readings(plant, case2, d).set_index(["reading", "system"])
    W = conserved_tie_mode(plant)
    for i in range(plant.n_areas):
        ev = np.linalg.eigvals(closedloop.area_controller(plant, d, i)).real
        assert rd.loc[("per_area", f"controller_{i + 1}"), "max_re"] == pytest.approx(ev.max(), abs=1e-9)
    g = eigen.check(closedloop.global_controller(plant, d), None, W)
    assert rd.loc[("eq13", "controller"), "max_re"] == pytest.approx(g.values[~g.conserved].real.max(), abs=1e-9)
    Acl = closedloop.composite(plant, d)[0]
    ev = np.sort(np.linalg.eigvals(Acl).real)
    ev = ev[np.abs(ev) > 1e-9]                       # the conserved mode is the one eigenvalue at 0
    assert len(ev) == len(Acl) - 1
    assert rd.loc[("true_loop", "closed_loop"), "max_re"] == pytest.approx(ev.max(), abs=1e-9)
    assert rd.loc[("true_loop", "closed_loop"), "strip_low"] == min(case2.control_strip.a, case2.observer_strip.a)
    assert rd.loc[("true_loop", "closed_loop"), "strip_high"] == max(case2.control_strip.b, case2.observer_strip.b)


def test_printed_gains_meet_the_per_area_reading_and_the_gate_names_the_first_miss(case2, printed2):
    """The printed Case 2 gains: every block of the per-area reading inside its strip, Eq. (13)'s
    control-system matrix not (its slowest non-conserved eigenvalue right of b = -1), and the gate's
    reason names that reading and that eigenvalue."""
    plant, d = printed2
    rd = regions.readings(plant, case2, d)
    assert rd[rd.reading == "per_area"]["inside"].all()
    row = rd[(rd.reading == "eq13") & (rd.system == "controller")].iloc[0]
    assert not row.inside and row.max_re > case2.control_strip.b
    ok, why = regions.gate(rd)
    assert not ok and "eq13 controller" in why and f"{row.max_re:.6g}" in why


def test_gate_needs_the_margin_inside_every_edge():
    """A reading exactly at the margin fails, just inside passes; the left edge counts as the right."""
    def frame(lo, hi):
        return pd.DataFrame([regions._row("d", "true_loop", "closed_loop", np.array([lo, hi]), Strip(-40.0, -1.0))])

    m = regions.GATE_MARGIN
    assert regions.gate(frame(-20.0, -1.0 - 2 * m))[0]
    assert not regions.gate(frame(-20.0, -1.0 - m / 2))[0]
    ok, why = regions.gate(frame(-40.0 + m / 2, -5.0))
    assert not ok and "edge -40" in why
    # without strips the true loop's reading is stability
    r = regions._row("d", "true_loop", "closed_loop", np.array([-3.0, -1e-7]), None)
    assert r["strip_high"] == 0.0 and not r["inside"]


def test_true_loop_reduced_carries_every_non_conserved_eigenvalue_of_eq14(case2, printed2):
    """``dissipative.true_loop_reduced`` (the matrix the synthesis constrains) has exactly the
    eigenvalues of Eq. (14) less the conserved one, for gains that are not the published ones too."""
    from pipeline.model import network
    from pipeline.model.design import from_K_L1

    plant, _ = printed2
    pb = sound.problem(plant, case2, case2.gamma)
    rng = np.random.default_rng(7)
    K = [rng.normal(size=(1, 5)) for _ in range(3)]
    L1 = [rng.normal(size=(5, ad.C.shape[0])) for ad in pb.areas]
    V = network.reduced_basis(conserved_tie_mode(plant))
    red = np.linalg.eigvals(dissipative.true_loop_reduced(plant, pb.areas, K, L1, V))
    full = np.linalg.eigvals(closedloop.composite(plant, from_K_L1("x", K, L1, plant))[0])
    assert len(red) == len(full) - 1
    assert max(np.min(np.abs(full - z)) for z in red) < 1e-9
    left_over = [z for z in full if np.min(np.abs(red - z)) > 1e-9]
    assert len(left_over) == 1 and abs(left_over[0]) < 1e-9


def test_a_design_the_gate_refuses_is_not_certified(case2, monkeypatch):
    """Scripted: the region readings say the true loop has an eigenvalue right of b. The design keeps its
    certificate record, is not certified, has no gains, and its reason carries the eigenvalue."""
    plant = build_plant(case2.system)

    def outside(plant_, case_, design, control=None, observer=None):
        return pd.DataFrame([regions._row(design.name, "true_loop", "closed_loop", np.array([-20.0, -0.92]),
                                          Strip(-40.0, -1.0))])

    monkeypatch.setattr(regions, "readings", outside)
    start = sound.point_from_record(_main_point(plant, case2))
    d, cert, _ = sound.design(plant, case2, steps=0, start_point=start, map_fn=lambda f, ts: list(map(f, ts)))
    assert d is None and cert["certified"] is False
    assert "region gate: true_loop closed_loop eigenvalue Re = -0.92" in cert["reason"]
    assert cert["regions"]["passed"] is False and cert["regions"]["margin_min"] < 0


def _main_point(plant, case):
    """A certified point of Case 2 to start from (the LQR ladder's, phase 1 only), cached per session."""
    if not hasattr(_main_point, "rec"):
        pb = sound.problem(plant, case, case.gamma)
        pt, _, st = sound.start(pb)
        _main_point.rec = sound.point_record(pt, st["kappa"])
    return _main_point.rec
