"""Claim checks decide from the tables, and can fail."""
import pandas as pd

from pipeline import claims


def _consistency(passed=True):
    return pd.DataFrame({"area": [1, 1], "condition": ["cond1", "cond4"], "equation": ["", ""],
                         "max_residual": [3e-5, 0.0], "printed_precision": [5e-5, 0.05], "passed": [passed, True]})


def test_consistency_claim_follows_the_table():
    ok = {"case1": {"consistency": _consistency(True)}}
    bad = {"case1": {"consistency": _consistency(False)}}
    assert claims._consistency(ok)[1] == claims.REPRODUCED
    assert claims._consistency(bad)[1] == claims.NOT_REPRODUCED


def _eig(design, rows):
    return pd.DataFrame([dict(design=design, scope=s, system=y, real=r, imag=i, strip_low=-30, strip_high=-1,
                              inside=str(ins), mode=m) for s, y, r, i, ins, m in rows])


def test_strip_claim_counts_per_area_and_reports_the_conserved_mode():
    rows = [("area1", "controller", -5.0, 0.0, True, ""), ("area1", "observer", -10.0, 0.0, True, ""),
            ("global", "controller", 0.0, 0.0, False, "conserved_tie_sum"),
            ("global", "controller", -0.9, 0.0, False, "")]
    t = {"case2": {"eigenvalues": _eig("published", rows)}}
    measured, verdict = claims._strips("published")(t)
    assert verdict == claims.REPRODUCED and "2/2" in measured and "-0.900" in measured
    rows[0] = ("area1", "controller", -0.5, 0.0, False, "")
    measured, verdict = claims._strips("published")(t | {"case2": {"eigenvalues": _eig("published", rows)}})
    assert verdict == claims.NOT_REPRODUCED and "1/2" in measured


def test_almost_real_uses_the_stated_damping_threshold():
    def table(im_int):
        return pd.concat([
            _eig("integrated", [("area1", "controller", -1.0, im_int, "", ""), ("area1", "observer", -3.0, 0.0, "", "")]),
            _eig("separated", [("area1", "controller", -1.0, 5.0, "", ""), ("area1", "observer", -3.0, 0.0, "", "")]),
        ])
    gains = pd.DataFrame({"design": ["integrated", "separated"]})
    good = {"case1": {"eigenvalues": table(0.9), "gains": gains}}       # zeta = 0.743
    poor = {"case1": {"eigenvalues": table(1.1), "gains": gains}}       # zeta = 0.673 < 0.707
    assert claims._almost_real("integrated")(good)[1] == claims.REPRODUCED
    assert claims._almost_real("integrated")(poor)[1] == claims.NOT_REPRODUCED


def test_metric_comparison_needs_every_area_and_step():
    def m(design, step, settle, peak, zc):
        return dict(design=design, area=1, step=step, signal="df", settling_time=settle, peak=peak,
                    zero_crossings=zc, itae=1.0)
    # rows deliberately out of step order: the check pairs them by (area, step)
    t = {"case1": {"metrics": pd.DataFrame([m("integrated", 1, 5.0, 1e-3, 0), m("separated", 2, 9.0, 2e-3, 3),
                                            m("integrated", 2, 5.0, 1e-3, 0),
                                            m("separated", 1, float("nan"), 2e-3, 3)])}}
    assert claims._metric_compare("case1", "integrated", signals=("df",))(t)[1] == claims.REPRODUCED
    t["case1"]["metrics"].loc[2, "peak"] = 3e-3
    measured, verdict = claims._metric_compare("case1", "integrated", signals=("df",))(t)
    assert verdict == claims.NOT_REPRODUCED and "peak no larger in 1/2" in measured


def test_every_claim_quotes_the_paper():
    ids = [c.id for c in claims.CLAIMS]
    assert len(ids) == len(set(ids))
    assert all(c.quote and c.check for c in claims.CLAIMS)
