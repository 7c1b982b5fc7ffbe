"""The feasible-set study (pipeline.studies.feasible_set): its table by hand, and a seeded objective."""
import numpy as np

from pipeline.synthesis import integrated
from pipeline.model.design import from_published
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


def test_feasible_set_figure_written_from_the_table(case2, tmp_path):
    """The figure is drawn from feasible_set.csv's rows alone (PNG and SVG, non-empty)."""
    import pandas as pd

    from pipeline.studies import plots

    rows = [("K", "", a, j, 10.0 * a, 1.0, 2.0, 5.0, a == 1, 7) for a in (1, 2, 3) for j in range(1, 6)]
    rows += [("eig_real", s, a, j, -2.0, -5.0, -2.5, -1.5, True, 7) for s in ("controller", "observer")
             for a in (1, 2, 3) for j in range(1, 6)]
    tab = pd.DataFrame(rows, columns=["quantity", "system", "area", "index", "printed", "sampled_min",
                                      "sampled_median", "sampled_max", "inside", "n_samples"])
    out = plots.feasible_set_figure(case2, tab, tmp_path / "feasible_set")
    assert [p.suffix for p in out] == [".png", ".svg"] and all(p.stat().st_size > 10_000 for p in out)


def test_a_sample_is_counted_when_its_point_rechecks_whatever_the_status(case2, plant, monkeypatch):
    """A sample whose solve says optimal_inaccurate but whose point re-checks counts (the status word
    is advice); the same point tampered with (Z negated) does not."""
    import dataclasses

    real = fs.solve

    def relabel(tamper):
        def solve(built, settings=None):
            sol = real(built, settings)
            if sol.Z is None:
                return sol
            return dataclasses.replace(sol, status="optimal_inaccurate", Z=[-z for z in sol.Z] if tamper else sol.Z)
        return solve

    f = integrated.formulation(case2)
    spec = integrated.case_spec(plant, case2)
    design = integrated.rule_design(spec, f["variant"], t_star=False)
    task = (spec, f["variant"], design.scaling, "min_trace_Z", None)
    monkeypatch.setattr(fs, "solve", relabel(False))
    out = fs._sample(task)
    assert out["certified"] and out["status"] == "optimal_inaccurate"
    monkeypatch.setattr(fs, "solve", relabel(True))
    assert not fs._sample(task)["certified"]
