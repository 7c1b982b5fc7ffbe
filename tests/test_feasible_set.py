"""The feasible-set study (pipeline.studies.feasible_set): its table by hand, and a seeded objective."""
import numpy as np

from pipeline import integrated
from pipeline.design import from_published
from pipeline.studies import feasible_set as fs


def test_table_ranges_and_inside_by_hand(case1, plant):
    pub = from_published(case1.published, plant)
    K = [a["K"] for a in pub.areas]
    L1 = [a["L1"] for a in pub.areas]
    samples = [{"certified": True, "K": [2 * k for k in K], "L1": L1},
               {"certified": True, "K": [0.5 * k for k in K], "L1": L1},
               {"certified": False, "K": [10 * k for k in K], "L1": L1}]      # not certified: not counted
    t = fs.table(plant, pub, samples)
    assert list(t.columns) == fs.COLUMNS
    k = t[t.quantity == "K"]
    assert len(k) == 15 and k.inside.all() and (k.n_samples == 2).all()
    # every printed K entry is positive, so the range is [0.5 p, 2 p]
    assert np.allclose(k.sampled_max, 2 * k.printed) and np.allclose(k.sampled_min, 0.5 * k.printed)
    one = fs.table(plant, pub, samples[:1])
    assert not one[one.quantity == "K"].inside.any()


def test_random_objective_is_seeded(case1, plant):
    spec = integrated.case_spec(plant, case1)
    a = fs.sample_objective(spec, "random_1", 7)
    b = fs.sample_objective(spec, "random_1", 7)
    c = fs.sample_objective(spec, "random_1", 8)
    assert dict(a.params)["C_sha256"] == dict(b.params)["C_sha256"] != dict(c.params)["C_sha256"]
