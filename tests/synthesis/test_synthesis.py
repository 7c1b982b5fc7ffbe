"""The synthesis stage (pipeline.synthesis.stage.run): its files and designs."""
import numpy as np
import pandas as pd
import pytest

from pipeline.lmi import solve as lmi
from pipeline.synthesis import stage as synthesis
from pipeline.synthesis import integrated
from pipeline.model.design import from_published


def test_published_gains_analysis_records_a_rechecked_number(case2, plant):
    """Published Case 2 gains, decoupled, C_x = I, C_e = 0: the sweep records a number, not NaN,
    that the numpy re-check reproduces, and no certificate (t* > 0: no point with the margin).
    Whichever solve of the retry plan gave it (the first ends optimal_inaccurate on some
    floating-point paths, optimal on others), the outcome is the same."""
    pub = from_published(case2.published, plant)
    spec = integrated.case_spec(plant, case2, Cx="identity", Ce="zero")
    out = lmi.analyse_gains(spec, "decoupled", ([a["K"] for a in pub.areas], [a["L1"] for a in pub.areas]))
    assert out.t_star is not None and np.isfinite(out.t_star) and out.t_star > 0 and not out.certified
    assert out.t_recomputed == pytest.approx(out.t_star, abs=lmi.T_AGREE)


def test_analysis_retries_a_solve_whose_point_does_not_recheck(case2, plant, monkeypatch):
    """The retry branch, scripted: the first solve returns a point whose t its re-check does not
    reproduce (status optimal_inaccurate, t moved by 1); the analysis must not take that t, and
    must report the t of a later solve that its re-check reproduces."""
    import dataclasses

    real_solve = lmi.solve
    calls = []

    def scripted_solve(built, settings=None):
        st = real_solve(built, settings)
        calls.append(st)
        if len(calls) == 1 and st.t is not None:
            return dataclasses.replace(st, status="optimal_inaccurate", t=st.t - 1.0)
        return st

    monkeypatch.setattr(lmi, "solve", scripted_solve)
    pub = from_published(case2.published, plant)
    spec = integrated.case_spec(plant, case2, Cx="identity", Ce="zero")
    out = lmi.analyse_gains(spec, "decoupled", ([a["K"] for a in pub.areas], [a["L1"] for a in pub.areas]))
    assert len(calls) >= 2 and out.attempts[0]["accepted"] is False
    assert out.t_star is not None and out.t_recomputed == pytest.approx(out.t_star, abs=lmi.T_AGREE)
    assert out.t_star != pytest.approx(calls[0].t - 1.0, abs=0.5)


def test_run_case2_files_and_designs(case2, tmp_path):
    written = synthesis.run(case2, tmp_path)
    names = sorted(p.name for p in written)
    assert {"certificate_integrated.json", "certificate_separated.json", "synthesis_gains.csv", "verification.csv",
            "gain_comparison.csv", "synthesis_findings.md"} <= set(names)
    assert not (tmp_path / "formulations.csv").exists()
    g = pd.read_csv(tmp_path / "synthesis_gains.csv")
    assert {"integrated", "separated"} <= set(g.design)
    comp = pd.read_csv(tmp_path / "gain_comparison.csv")
    nw = comp[(comp.row == 0) & (comp.col == 0)]
    assert set(nw.matrix) == {"K", "L1"} and len(nw) == 2 * 3 * comp.design.nunique()
    import json
    ci = json.loads((tmp_path / "certificate_integrated.json").read_text())
    cs = json.loads((tmp_path / "certificate_separated.json").read_text())
    for k in ("gamma", "eps1", "eps2"):
        assert ci["parameters"][k] == cs["parameters"][k]
    for k in ("Cx", "Ce"):
        assert ci["formulation"][k] == cs["formulation"][k]
    # each certificate says which loop it certifies; only the integrated design's is the true loop
    assert ci["certified_loop"] == "true_loop_strips" and ci["certified"]
    assert cs["certified_loop"] == "per_area_disturbance"
    # the companion of synthesis_gains.csv says of which loop each certificate is, from the eigenvalues
    from pipeline.verify import regions
    sd = pd.read_csv(tmp_path / "synthesis_designs.csv").set_index("design")
    assert sd.loc["published", "certified_loop"] == "none" and not sd.loc["published", "certified"]
    assert sd.loc["separated", "certified_loop"] == "per_area" and not sd.loc["separated", "certified"]
    assert sd.loc["integrated", "certified_loop"] == "true_loop_strips" and sd.loc["integrated", "certified"]
    for r in regions.READINGS:       # the main Case 2 design meets all three readings of the strips
        assert sd.loc["integrated", f"region_{r}"] > regions.GATE_MARGIN, r
    # every design, the printed gains included, has the true loop's own numbers in verification.csv
    ver = pd.read_csv(tmp_path / "verification.csv")
    tl = ver[ver.check == "true_loop_certified_gamma"]
    assert {"published", "integrated", "separated"} <= set(tl.design)
    hinf = ver[ver.check == "hinf_frequency_frequency"].set_index("design").value
    for d, g in tl.set_index("design").value.items():
        assert g >= hinf[d] * (1 - 1e-6)        # a sound certificate never proves less than the norm
