"""Sensitivity study: the verdict rule, the grid's plumbing (with a stand-in synthesis), the flip
detection, the two stages through their files (designs, then responses), the metrics against
pipeline.metrics, and the synthesis adapter on a real cell."""
from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pytest

from pipeline import metrics
from pipeline.design import from_published
from pipeline.errors import InputError
from pipeline.model import build_plant
from pipeline.simulate import simulate
from pipeline.studies import sensitivity as S
from pipeline.studies import sensitivity_designs as SD


def _res(itae, peak, ok=True):
    return {"certified": ok, "reason": "" if ok else "t* > 0", "itae": itae, "peak_df": peak, "u2": 1.0,
            "u2_dev": 1.0}


def test_verdict_rule_branches():
    assert S.verdict(_res(1.0, 1.0), _res(2.0, 1.0)) == ("integrated", "")      # equal peak allowed
    assert S.verdict(_res(1.0, 1.1), _res(2.0, 1.0)) == ("mixed", "")
    assert S.verdict(_res(2.0, 1.0), _res(1.0, 1.0)) == ("separated", "")
    assert S.verdict(_res(1.0, 1.0), _res(1.0, 1.0)) == ("mixed", "")           # a tie is nobody's win
    assert S.verdict(_res(1.0, 1.0, False), _res(2.0, 1.0)) == ("not_comparable", "integrated_uncertified")
    assert S.verdict(_res(1.0, 1.0), _res(2.0, 1.0, False)) == ("not_comparable", "separated_uncertified")
    assert S.verdict(_res(1.0, 1.0, False), _res(2.0, 1.0, False)) == ("not_comparable", "both_uncertified")


def test_design_metrics_agree_with_pipeline_metrics(case2):
    plant = build_plant(case2.system)
    pub = from_published(case2.published, plant)
    m = S.design_metrics(plant, pub, case2)
    tr = simulate(plant, pub, case2)
    frames = {("published", i + 1): tr.area_frame(i) for i in range(plant.n_areas)}
    df = metrics.wide(metrics.frames_metrics(case2, frames))
    df = df[df["signal"] == "df"]
    assert m["itae"] == pytest.approx(df["itae"].sum(), rel=1e-12)
    assert m["peak_df"] == pytest.approx(df["peak"].max(), rel=1e-12)
    assert m["peak_u"] == pytest.approx(np.abs(tr.u).max())
    # in steady state u_i = d_i: the transient effort is far below the total
    assert 0 < m["u2_dev"] < m["u2"]
    assert m["max_re"] < 0


def _fake(monkeypatch, plant_case, sep_ok):
    """Stand-in for the synthesis adapter: the printed gains for both designs (integrated's K
    scaled by 1 + eps2, so eps2 moves its metrics), separated certified iff sep_ok(gamma)."""
    calls = []

    def fake(plant, case, which):
        calls.append((which, case.gamma, case.eps1, case.eps2))
        pub = from_published(case.published, plant, name=which)
        if which == "separated":
            if not sep_ok(case.gamma):
                return None, "not certified (stand-in)"
            return pub, ""
        areas = tuple({**a, "K": (1 + 100 * case.eps2) * a["K"]} for a in pub.areas)
        return dataclasses.replace(pub, areas=areas), ""

    monkeypatch.setattr(SD, "synthesize", fake)
    # the stand-in lives in this process only: keep the study's tasks here (one worker = in-process)
    monkeypatch.setenv("LFC_WORKERS", "1")
    return calls


def test_grid_shape_and_eps_gamma(case2, monkeypatch):
    calls = _fake(monkeypatch, case2, lambda g: g > case2.gamma)
    grid, extra = S.study(case2)
    assert len(grid) == len(S.GAMMA_FACTORS) + len(S.EPS_FACTORS) ** 2 - 1
    # the separated baseline has no eps: once per gamma
    assert sum(1 for c in calls if c[0] == "separated") == len(S.GAMMA_FACTORS)
    # not certified at the paper's gamma -> the eps grid sits at the next gamma of the line
    assert extra["eps_grid_gamma"] == pytest.approx(case2.gamma * S.GAMMA_FACTORS[3])
    eps = grid[grid["axis"].isin(["eps", "both"])]
    assert len(eps) == 9 and np.allclose(eps["gamma"], extra["eps_grid_gamma"])
    line = grid[grid["axis"].isin(["gamma", "both"])]
    assert sorted(line["gamma_factor"]) == sorted(S.GAMMA_FACTORS)
    nc = grid[grid["gamma"] <= case2.gamma]
    assert (nc["verdict"] == "not_comparable").all() and (nc["reason"] == "separated_uncertified").all()
    assert nc["integrated_beats_separated"].isna().all()
    summ = S.summarise(case2, grid, extra)
    assert summ["paper_cell_verdict"].iloc[0] == "not_comparable"
    assert summ["n_cells"].iloc[0] == len(grid)
    assert summ["n_not_comparable"].iloc[0] == int((grid["gamma"] <= case2.gamma).sum())


def test_fragile_verdict_is_found_with_its_cell(case2, monkeypatch):
    """Canned cell results: the integrated design wins (lower ITAE, same peak) except at the
    largest eps2, where its ITAE is higher: fragile, and the flip names eps2 and the cell."""
    top = case2.eps2 * S.EPS_FACTORS[-1]

    _fake(monkeypatch, case2, lambda g: True)    # the designs half, in-process; the responses are canned

    def canned(task):
        case, which, _ = task
        if which == "separated":
            return _res(2.0, 1.0)
        return _res(3.0 if case.eps2 == top else 1.0, 1.0)

    monkeypatch.setattr(S, "response_task", canned)
    grid, extra = S.study(case2)
    summ = S.summarise(case2, grid, extra).iloc[0]
    assert bool(summ["fragile"]) and summ["verdict_if_not_fragile"] == ""
    assert summ["paper_cell_verdict"] == "integrated"
    fl = summ["flips"].split("; ")
    assert len(fl) == 3                                  # one per eps1 column, along eps2
    assert all(f.startswith("eps2 ") and f"-> {top:g} (separated)" in f for f in fl)
    assert summ["three_way_flips"] == summ["flips"]

    monkeypatch.setattr(S, "response_task", lambda task: _res(2.0, 1.0) if task[1] == "separated" else _res(1.0, 1.0))
    grid, extra = S.study(case2)
    summ = S.summarise(case2, grid, extra).iloc[0]
    assert not bool(summ["fragile"]) and summ["verdict_if_not_fragile"] == "integrated beats separated"
    assert summ["flips"] == ""


@pytest.mark.parametrize("which", ["separated"])
def test_adapter_records_an_uncertifiable_cell(case1, which):
    """Case 1's separated baseline is not certified at the paper's gamma = 7.5 (its smallest
    certifiable gamma is ~7.54, certificate_separated.json): the adapter says so, no exception."""
    plant = build_plant(case1.system)
    d, why = SD.synthesize(plant, case1, which)
    assert d is None and "not certified" in why and str(case1.path) not in why


def test_the_two_stages_through_their_files_give_the_in_memory_study(case2, monkeypatch, tmp_path):
    """sensitivity_designs writes every cell's certificate status and gains; sensitivity rebuilds
    the designs from those files, bit for bit, without a synthesis, and writes the same grid."""
    calls = _fake(monkeypatch, case2, lambda g: g > case2.gamma)
    grid, extra = S.study(case2)
    cells_mem, designs_mem = S.designs_study(case2)
    n_syn = len(calls)
    written = SD.run_designs(case2, tmp_path)
    assert [p.name for p in written] == [S.DESIGNS_NAME, S.GAINS_NAME]
    cells, designs = S.read_designs(tmp_path)
    assert list(cells.columns) == S.CELLS_COLUMNS and list(pd.read_csv(written[1]).columns) == S.GAINS_COLUMNS
    # one row per synthesis: both designs on the gamma line, the integrated one on the eps grid off it
    n_line, n_eps = len(S.GAMMA_FACTORS), len(S.EPS_FACTORS) ** 2 - 1
    assert len(cells) == 2 * n_line + n_eps == len(calls) - n_syn
    assert cells.groupby("design").size().to_dict() == {"integrated": n_line + n_eps, "separated": n_line}
    sep = cells[cells["design"] == "separated"]
    assert list(sep["certified"]) == [g > case2.gamma for g in sep["gamma"]]
    assert (sep["reason"][~sep["certified"]] == "not certified (stand-in)").all()
    assert (sep["reason"][sep["certified"]] == "").all()
    assert set(designs) == {(int(r.cell), r.design) for r in cells.itertuples() if r.certified} == set(designs_mem)
    for k, d in designs_mem.items():
        assert designs[k].name == k[1]
        for a, b in zip(d.areas, designs[k].areas):
            for m in ("K", "L1", "L", "Phi", "G", "H"):
                assert np.array_equal(a[m], b[m]), (k, m)       # repr-exact floats: the same gains

    def no_synthesis(*a):
        raise AssertionError("the response stage must not synthesise")

    monkeypatch.setattr(SD, "synthesize", no_synthesis)
    S.run(case2, tmp_path)
    back = pd.read_csv(tmp_path / S.SENSITIVITY_NAME)
    pd.testing.assert_frame_equal(back, pd.read_csv(_csv(tmp_path / "mem" / S.SENSITIVITY_NAME, grid)))
    summ = pd.read_csv(tmp_path / S.SUMMARY_NAME)
    assert summ["eps_grid_gamma"].iloc[0] == extra["eps_grid_gamma"]


def _csv(path, frame):
    from pipeline.artifacts import write_csv
    return write_csv(path, frame)


def test_response_stage_refuses_designs_of_another_case_in_one_line(case2, monkeypatch, tmp_path):
    _fake(monkeypatch, case2, lambda g: True)
    SD.run_designs(case2, tmp_path)
    other = dataclasses.replace(case2, gamma=2 * case2.gamma)     # cells written for another gamma
    with pytest.raises(InputError, match="sensitivity_designs.csv: cell: no separated design at gamma") as e:
        S.run(other, tmp_path)
    assert "\n" not in str(e.value)
    cells = pd.read_csv(tmp_path / S.DESIGNS_NAME)
    cells.assign(certified="yes").to_csv(tmp_path / S.DESIGNS_NAME, index=False)
    with pytest.raises(InputError, match="sensitivity_designs.csv: certified: not a boolean: 'yes'"):
        S.run(case2, tmp_path)
    cells = cells.drop(columns="certified")
    cells.to_csv(tmp_path / S.DESIGNS_NAME, index=False)
    with pytest.raises(InputError, match="sensitivity_designs.csv: columns: missing certified"):
        S.run(case2, tmp_path)


def test_an_edit_of_the_response_half_leaves_the_syntheses_key_alone():
    """The stage key hashes the stage module's source and its imports: the design stage's module
    must not import the response half (simulation, verdict rule, figure)."""
    from pipeline.stages import CASE_STAGES, PKG, code_deps

    spec = {s.name: s for s in CASE_STAGES}
    design_deps = set(code_deps(spec["sensitivity_designs"].module))
    response_deps = set(code_deps(spec["sensitivity"].module))
    assert PKG / "studies" / "sensitivity.py" not in design_deps
    assert PKG / "studies" / "sensitivity_designs.py" in response_deps      # it reads the design files
    assert "disturbance" not in spec["sensitivity_designs"].fields and "disturbance" in spec["sensitivity"].fields
    assert set(spec["sensitivity"].needs) == {SD.DESIGNS_NAME, SD.GAINS_NAME}
