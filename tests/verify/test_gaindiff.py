import dataclasses

import numpy as np

from pipeline.verify import gaindiff
from pipeline.model.design import from_published


def test_gain_comparison_of_published_with_itself_is_zero(case1, plant):
    pub = from_published(case1.published, plant)
    g = gaindiff.gain_comparison(pub, [dataclasses.replace(pub, name="copy")])
    assert list(g.columns) == gaindiff.COMPARISON_COLUMNS
    assert (g.abs_diff == 0).all() and set(g.matrix) == {"K", "L1", "Phi", "L"}


def test_normwise_by_hand(case1, plant):
    pub = from_published(case1.published, plant)
    areas = tuple(dict(a, K=2 * a["K"]) for a in pub.areas)
    n = gaindiff.normwise(pub, [dataclasses.replace(pub, name="double", areas=areas)])
    k = n[n.matrix == "K"]
    assert np.allclose(k.rel_diff, 1.0) and (k.row == 0).all() and len(k) == 3
