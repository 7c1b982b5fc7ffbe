"""The formulation sweep (pipeline.studies.formulations): rows by the rule, tidy output."""

from pipeline.lmi.conic import DELTA
from pipeline.studies import formulations


def test_formulations_sweep_rows_and_tidy(case1, plant):
    df = formulations.formulations(plant, case1, variants=("as_printed", "decoupled"),
                                   outputs=(("frequency", "frequency"),), analyse_published=False)
    assert len(df) == 2
    ap = df[df.variant == "as_printed"].iloc[0]
    assert not ap.certified and ap.t_star > -DELTA
    dc = df[df.variant == "decoupled"].iloc[0]
    assert dc.certified and dc.t_star < 0 and dc.objective == "min_gain"
    t = formulations.tidy(df)
    assert list(t.columns) == formulations.TIDY_COLUMNS
    assert not t.duplicated(subset=["variant", "Cx", "Ce", "metric", "area"]).any()
    k = t[(t.variant == "decoupled") & (t.metric == "K_max_rel")]
    assert sorted(k.area) == [1, 2, 3]
    c = t[(t.variant == "as_printed") & (t.metric == "certified")]
    assert c.value.item() == 0.0
    r = t[(t.variant == "as_printed") & (t.metric == "reason")]
    assert "structurally infeasible" in r.text.item()
