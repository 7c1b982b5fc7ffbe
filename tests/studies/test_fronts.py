"""The trade-off fronts (pipeline/studies/fronts.py) and the readings that compare the methods on them."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from pipeline.ledger import checks_performance as ck
from pipeline.ledger.protocol import NOT_CHECKABLE, verdict
from pipeline.studies import fronts
from pipeline.studies import fronts_designs


def _front(method, family, xs, ys, gammas=None):
    rows = []
    for k, (x, y) in enumerate(zip(xs, ys)):
        vals = {"designed": 1.0, "certified": float(method == "integrated"), "gamma": (gammas or [1.0] * len(xs))[k],
                "itae_df": y, "peak_df": 1.0,
                "peak_du_dt": x, "int_u_minus_d_sq": x, "max_norm_K": x}
        rows += [(method, family, k + 1, float(k), m, v) for m, v in vals.items()]
    return rows


def _tables(rows):
    return {"c": {"fronts": pd.DataFrame(rows, columns=fronts.COLUMNS)}}


def test_envelope_keeps_the_pareto_points_and_interpolates_log_linearly():
    pts = pd.DataFrame({"peak_du_dt": [1.0, 2.0, 4.0, 3.0], "itae_df": [10.0, 5.0, 6.0, 2.0]})
    xs, ys = ck._envelope(pts, "peak_du_dt")
    assert list(xs) == [1.0, 2.0, 3.0] and list(ys) == [10.0, 5.0, 2.0]     # (4, 6) is dominated by (3, 2)
    assert ck._front_at(xs, ys, np.array([np.sqrt(2.0)]))[0] == pytest.approx(np.sqrt(50.0))
    assert np.isnan(ck._front_at(xs, ys, np.array([0.5, 3.5]))).all()     # no extrapolation


@pytest.mark.parametrize("factor, expected", [(0.5, verdict(True)), (2.0, verdict(False))])
def test_front_dominance_follows_the_fronts(factor, expected):
    """The integrated front below the separated one at every shared effort holds, above fails."""
    xs = [1.0, 2.0, 4.0, 8.0]
    sep = [8.0, 4.0, 2.0, 1.0]
    t = _tables(_front("separated", "gamma_cap", xs, sep) +
                _front("integrated", "gamma_cap", [1.5, 3.0, 6.0], [factor * 5.3, factor * 2.7, factor * 1.3]))
    text, v = ck.front_dominance(t, "c", None, "integrated")
    assert v == expected, text
    assert "shared effort range [1.5, 6]" in text


@pytest.mark.parametrize("shift, expected", [(-0.6, NOT_CHECKABLE), (0.6, NOT_CHECKABLE),
                                            (-1.2, verdict(True)), (1.2, verdict(False))])
def test_fronts_closer_than_the_resolution_are_not_told_apart(shift, expected):
    """Case 1's fronts under two BLAS core types: ratio 0.963-0.993 (holds) and 0.970-1.01 (fails). Within
    FRONT_RESOLUTION of 1 the verdict is not checkable on both sides; beyond it, it is decided."""
    factor = 1 + shift * ck.FRONT_RESOLUTION     # shift in units of the resolution
    xs = [1.0, 2.0, 4.0, 8.0]
    sep = [8.0, 4.0, 2.0, 1.0]
    t = _tables(_front("separated", "gamma_cap", xs, sep) +
                _front("integrated", "gamma_cap", xs, [factor * y for y in sep]))
    text, v = ck.front_dominance(t, "c", None, "integrated")
    assert v == expected, text
    assert ("not resolved" in text) == (expected == NOT_CHECKABLE)


def test_front_dominance_without_a_shared_range_is_not_checkable():
    t = _tables(_front("separated", "gamma_cap", [10.0, 20.0], [2.0, 1.0]) +
                _front("integrated", "gamma_cap", [0.1, 0.2], [0.5, 0.4]))
    text, v = ck.front_dominance(t, "c", None, "integrated")
    assert v == NOT_CHECKABLE and "no shared effort range" in text


def test_smallest_gamma_compares_each_methods_best():
    t = _tables(_front("separated", "gamma_cap", [1.0, 2.0], [2.0, 1.0], gammas=[7.7, 7.6]) +
                _front("integrated", "gamma_cap", [1.0, 2.0], [3.0, 2.0], gammas=[6.0, 5.0]))
    text, v = ck.smallest_gamma(t, "c", None, "integrated")
    assert v == verdict(True) and "5 (true loop) vs separated 7.6" in text


def test_fronts_of_the_session_run(pipeline_run):
    """Every case has both methods' fronts: 10 cap points per method, the seeded and the decay families,
    the rule designs and the printed gains; every certified point's true-loop norm is finite."""
    for case in ("case1", "case2"):
        f = pd.read_csv(pipeline_run.out / case / "fronts.csv")
        w = fronts.wide(f)
        for m in fronts_designs.METHODS:
            assert len(w[(w["method"] == m) & (w["family"] == "gamma_cap")]) == len(fronts_designs.CAP_FACTORS)
            assert len(w[(w["method"] == m) & (w["family"] == "decay")]) == len(fronts_designs.DECAY_RATES)
            assert len(w[(w["method"] == m) & (w["family"] == "rule")]) == 1
        assert len(w[w["family"] == "seeded"]) == len(fronts_designs.SEEDED_POINTS)
        assert len(w[w["method"] == "published"]) == 1
        cert = w[w["designed"] > 0]
        assert len(cert) >= 2 * len(fronts_designs.CAP_FACTORS)
        assert np.isfinite(cert["hinf_identity"]).all() and (cert["slowest_composite_pole"] < 0).all()
        # certified means certified on the true loop: never the separated baseline or the printed gains
        certified = w[w["certified"] > 0]
        assert set(certified["method"]) <= {"integrated"} and (certified["designed"] > 0).all()


def test_design_half_round_trips_and_names_a_broken_file(pipeline_run, tmp_path):
    """fronts_designs.csv + fronts_gains.csv read back give every record, gains bit-identical to what the
    response half simulated; a certified design without gains, or a non-boolean flag, is one error
    naming the file and the field."""
    import shutil

    from pipeline.infra.errors import InputError

    src = pipeline_run.out / "case1"
    recs = fronts_designs.read_designs(src)
    d = pd.read_csv(src / fronts_designs.DESIGNS_NAME)
    assert len(recs) == len(d) and sum(r["design"] is not None for r in recs) == int(d["designed"].sum())
    assert set(d["certified_loop"]) <= {"true_loop", "true_loop_strips", "per_area", "none"}
    assert (d["certified"] == d["certified_loop"].isin(["true_loop", "true_loop_strips"])).all()
    assert (d.loc[d["method"] == "published", "certified_loop"] == "none").all()
    assert (d.loc[(d["method"] == "separated") & d["designed"], "certified_loop"] == "per_area").all()
    f = pd.read_csv(src / "fronts.csv")
    assert len(f) == len(recs) * len(fronts.METRICS)
    for name in (fronts_designs.DESIGNS_NAME, fronts_designs.GAINS_NAME):
        shutil.copy(src / name, tmp_path / name)
    g = pd.read_csv(tmp_path / fronts_designs.GAINS_NAME)
    first = d.loc[d["designed"].astype(bool), "design"].iloc[0]
    g[g["design"] != first].to_csv(tmp_path / fronts_designs.GAINS_NAME, index=False)
    with pytest.raises(InputError, match="fronts_gains.csv.*design.*no gains for design"):
        fronts_designs.read_designs(tmp_path)
    d.assign(designed="maybe").to_csv(tmp_path / fronts_designs.DESIGNS_NAME, index=False)
    with pytest.raises(InputError, match="fronts_designs.csv.*designed.*not a boolean"):
        fronts_designs.read_designs(tmp_path)
