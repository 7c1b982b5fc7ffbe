"""Sensitivity study: the verdict rule, the grid (gamma line and varied choices) with a stand-in
synthesis, fragility and flips, the two stages through their files (designs, then responses), the
start certificate's checks, the metrics against pipeline.simulation.metrics, the synthesis adapter (the
integrated cells are keeps_delta_a designs from the main design's point), and the session run."""
from __future__ import annotations

import dataclasses
import json

import numpy as np
import pandas as pd
import pytest

from pipeline.simulation import metrics
from pipeline.model.design import from_published
from pipeline.infra.errors import InputError
from pipeline.model.plant import build_plant
from pipeline.simulation.simulate import simulate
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
    slowest = max(np.linalg.eigvals(a["Phi"]).real.max() for a in pub.areas)
    assert m["slowest_observer_pole"] == slowest < 0


def test_gamma_line_has_nine_values_from_half_to_eight(case1):
    f = np.array(SD.GAMMA_FACTORS)
    assert len(f) == 9 and f[0] == 0.5 and f[-1] == 8.0 and 1.0 in SD.GAMMA_FACTORS
    np.testing.assert_allclose(f[1:] / f[:-1], np.sqrt(2.0), rtol=1e-15)
    line = SD.line_cells(case1)
    assert [c.gamma for c in line] == [case1.gamma * x for x in SD.GAMMA_FACTORS]
    assert all(c.axis == "gamma" and c.separated and c.method == "keeps_delta_a" and c.steps == SD.STEPS
               for c in line)
    assert SD.STEPS <= int(case1.synthesis["rule_steps"])


# --------------------------------------------------------------------------- a stand-in synthesis

def _fake(monkeypatch, sep_ok, integ_ok=lambda cell, case: True):
    """Stand-in for the synthesis adapter: the printed gains for both designs, the integrated K scaled by
    1 + observer_weight (so the rule's cells move), separated certified iff sep_ok(gamma, C_x)."""
    calls = []

    def fake(plant, case, cell, which, start):
        calls.append((which, cell.axis, cell.value, cell.gamma, case.synthesis.get("Cx")))
        pub = from_published(case.published, plant, name=which)
        info = {"feasibility_steps": None, "K_change": None, "L1_change": None}
        if which == "separated":
            return (pub, "", info) if sep_ok(cell.gamma, case.synthesis.get("Cx")) else \
                (None, "not certified (stand-in)", info)
        if not integ_ok(cell, case):
            return None, "no certified point (stand-in)", info
        w = float(case.synthesis.get("observer_weight", 0.0))
        areas = tuple({**a, "K": (1 + w) * a["K"]} for a in pub.areas)
        return dataclasses.replace(pub, areas=areas), "", dict(info, feasibility_steps=0, K_change=w, L1_change=0.0)

    monkeypatch.setattr(SD, "synthesize", fake)
    # the stand-in lives in this process only: keep the study's tasks here (one worker = in-process)
    monkeypatch.setenv("LFC_WORKERS", "1")
    return calls


def test_grid_shape_and_compare_gamma(case1, monkeypatch):
    """Case 1's choices: separated not certified at or below the paper's gamma -> the varied choices at the
    paper's gamma and at the next gamma of the line (the comparison gamma), rule_steps at the latter only."""
    calls = _fake(monkeypatch, lambda g, cx: g > case1.gamma)
    cells, designs = SD.designs_study(case1, start=None)
    grid = S.responses(case1, cells, designs)
    g_cmp = case1.gamma * SD.GAMMA_FACTORS[3]
    per_gamma = {"observer_decay": 2, "observer_weight": 2, "outputs": 1, "formulation": 1}
    assert len(grid) == 9 + 2 * sum(per_gamma.values()) + 1
    assert (grid["axis"] == "rule_steps").sum() == 1 and (grid.loc[grid["axis"] == "rule_steps", "gamma"] == g_cmp).all()
    for axis, n in per_gamma.items():
        rows = grid[grid["axis"] == axis]
        assert sorted(set(rows["gamma"])) == [case1.gamma, g_cmp] and len(rows) == 2 * n, axis
    assert sorted(grid.loc[grid["axis"] == "observer_decay", "value"].unique()) == ["0.25", "1"]
    assert sorted(grid.loc[grid["axis"] == "observer_weight", "value"].unique()) == ["0.0001", "0.01"]
    out = grid[grid["axis"] == "outputs"]
    assert (out["Cx"] == "frequency").all() and (out["Ce"] == "frequency").all()
    form = grid[grid["axis"] == "formulation"]
    assert (form["value"] == "interactions_as_uncertainty").all()
    assert (form["integrated_formulation"] == "interactions_as_uncertainty").all()
    assert (grid.loc[grid["axis"] != "formulation", "integrated_formulation"] == "keeps_delta_a").all()
    # separated syntheses: the line's 9 and the outputs cells' own (flipped C_x, C_e); like for like
    seps = [c for c in calls if c[0] == "separated"]
    assert len(seps) == 9 + 2 and sorted(c[4] for c in seps if c[1] == "outputs") == ["frequency", "frequency"]
    sep_cell = dict(zip(cells.loc[cells["design"] == "separated", "cell"], cells.loc[cells["design"] == "separated", "Cx"]))
    assert all(sep_cell[s] == cx for s, cx in zip(grid["separated_cell"], grid["Cx"]))
    # the rule's cells share the line's baseline at their gamma
    line_cell = {r.gamma: r.cell for r in grid[grid["axis"] == "gamma"].itertuples()}
    rule = grid[grid["axis"].isin(["observer_decay", "observer_weight", "formulation", "rule_steps"])]
    assert all(line_cell[g] == s for g, s in zip(rule["gamma"], rule["separated_cell"]))
    nc = grid[grid["gamma"] <= case1.gamma]
    assert (nc["verdict"] == "not_comparable").all() and (nc["reason"] == "separated_uncertified").all()
    assert nc["integrated_beats_separated"].isna().all()
    summ = S.summarise(case1, grid).iloc[0]
    assert summ["paper_cell_verdict"] == "not_comparable" and summ["compare_gamma"] == g_cmp
    assert summ["varied_gammas"] == f"{case1.gamma:.6g}; {g_cmp:.6g}"
    assert summ["n_cells"] == len(grid) and summ["n_not_comparable"] == len(nc)


def test_case2_varies_what_applies(case2, monkeypatch):
    """observer_decay = 0 in case2.toml: x0.5 and x2 change nothing, so there is no such cell and the summary
    says why; the comparison gamma is the paper's, so every varied cell is at gamma = 1."""
    _fake(monkeypatch, lambda g, cx: g >= case2.gamma and cx == "frequency")
    grid = S.study(case2, None)
    assert "observer_decay" not in set(grid["axis"])
    assert set(grid["axis"]) == {"gamma", "observer_weight", "outputs", "formulation", "rule_steps"}
    assert (grid.loc[grid["axis"] != "gamma", "gamma"] == case2.gamma).all()
    out = grid[grid["axis"] == "outputs"].iloc[0]
    assert out["Cx"] == out["Ce"] == "identity" and out["reason"] == "separated_uncertified"
    summ = S.summarise(case2, grid).iloc[0]
    assert "observer_decay: 0 in the case file" in summ["axes_not_varied"] and "b = -2" in summ["axes_not_varied"]
    assert summ["compare_gamma"] == case2.gamma and summ["varied_gammas"] == "1"
    assert "outputs: 0/0 (1 not comparable)" in summ["beats_by_axis"]


def _canned(monkeypatch, integ_itae):
    """Responses by cell: separated ITAE 2 and peak 1; integrated ITAE integ_itae(case, design) and peak 1."""
    def canned(task):
        case, which, design = task
        return _res(2.0, 1.0) if which == "separated" else _res(integ_itae(design), 1.0)
    monkeypatch.setattr(S, "response_task", canned)


def test_a_varied_cell_that_flips_makes_the_verdict_fragile(case1, monkeypatch):
    """Integrated wins everywhere except with observer_weight x10 (its stand-in K is scaled by 1 + 0.01):
    fragile, and the flips name that choice against the unvaried cell at each gamma."""
    _fake(monkeypatch, lambda g, cx: True)
    k0 = from_published(case1.published, build_plant(case1.system)).areas[0]["K"]
    _canned(monkeypatch, lambda d: 3.0 if np.allclose(d.areas[0]["K"], 1.01 * k0) else 1.0)
    grid = S.study(case1, None)
    summ = S.summarise(case1, grid).iloc[0]
    assert bool(summ["fragile"]) and summ["verdict_if_not_fragile"] == ""
    assert summ["paper_cell_verdict"] == "integrated" and summ["compare_gamma"] == case1.gamma
    fl = summ["flips"].split("; ")
    assert fl == [f"observer_weight = 0.01 at gamma {case1.gamma:.4g}: separated (unvaried: integrated)"]
    assert summ["fragile_axes"] == "observer_weight" and summ["n_flips"] == 1
    assert summ["three_way_flips"] == summ["flips"]
    assert "observer_weight: 1/2" in summ["beats_by_axis"]

    _canned(monkeypatch, lambda d: 1.0)
    summ = S.summarise(case1, S.study(case1, None)).iloc[0]
    assert not bool(summ["fragile"]) and summ["verdict_if_not_fragile"] == "integrated beats separated"
    assert summ["flips"] == "" and summ["n_flips"] == 0


def test_fragile_without_a_neighbour_flip_is_still_fragile(case1, monkeypatch):
    """The only winning cell is a varied one whose unvaried cell is not comparable (Case 1 at 7.5 with flipped
    outputs): the verdict takes both values, so it is fragile, though no flip can be listed."""
    _fake(monkeypatch, lambda g, cx: g > case1.gamma or cx == "frequency")
    _canned(monkeypatch, lambda d: 3.0)
    grid = S.study(case1, None)
    ok = grid["verdict"] != "not_comparable"
    grid.loc[ok & (grid["axis"] == "outputs") & (grid["gamma"] == case1.gamma), ["verdict", "integrated_beats_separated"]] = \
        ["integrated", True]
    summ = S.summarise(case1, grid).iloc[0]
    assert bool(summ["fragile"]) and summ["flips"] == ""
    assert "outputs: 1/2" in summ["beats_by_axis"]


def test_line_flips_skip_cells_that_are_not_comparable(case1):
    rows = [{"axis": "gamma", "gamma": g, "value": str(g), "verdict": v,
             "integrated_beats_separated": pd.NA if v == "not_comparable" else v == "integrated"}
            for g, v in ((1.0, "integrated"), (2.0, "not_comparable"), (3.0, "separated"), (4.0, "separated"),
                         (5.0, "mixed"))]
    grid = pd.DataFrame(rows)
    assert S.flips(grid) == ["gamma 1 (integrated) -> 3 (separated)"]
    assert S.flips(grid, S._three_way) == ["gamma 1 (integrated) -> 3 (separated)", "gamma 4 (separated) -> 5 (mixed)"]


# --------------------------------------------------------------------------- the adapter

def test_adapter_records_an_uncertifiable_cell(case1):
    """Case 1's separated baseline is not certified at the paper's gamma = 7.5 (its smallest certifiable
    gamma is ~7.75, certificate_separated.json): the adapter says so, no exception, no file path."""
    plant = build_plant(case1.system)
    cell = SD.line_cells(case1)[SD.GAMMA_FACTORS.index(1.0)]
    d, why, info = SD.synthesize(plant, case1, cell, "separated", None)
    assert d is None and "not certified" in why and str(case1.path) not in why
    assert info == {"feasibility_steps": None, "K_change": None, "L1_change": None, "loop": None}


def test_integrated_cells_are_keeps_delta_a_designs_from_the_main_point(case1, monkeypatch):
    """The adapter designs a keeps_delta_a cell with sound.design at the cell's gamma, from the start point,
    STEPS steps, map inside the task; the formulation cell with integrated.integrated (the simplified
    variant); never the other way round."""
    from pipeline.synthesis import integrated
    from pipeline.synthesis import sound

    plant = build_plant(case1.system)
    pub = from_published(case1.published, plant)
    seen = []

    def fake_sound(plant_, case, gamma=None, steps=None, start_point=None, map_fn=None, **kw):
        seen.append(("sound", gamma, steps, start_point, map_fn, case.synthesis.get("observer_weight")))
        return pub, {"attempts": [{"purpose": "feasibility step 1"}, {"purpose": "feasibility step 2"},
                                  {"purpose": "rule step 1"}], "reason": "", "certified_loop": "true_loop"}, None

    def fake_integrated(plant_, case, gamma=None, variant=None, **kw):
        seen.append(("integrated", gamma, variant))
        return pub, {}

    monkeypatch.setattr(sound, "design", fake_sound)
    monkeypatch.setattr(sound, "point_from_record", lambda rec: ("point", rec["kappa"]))
    monkeypatch.setattr(integrated, "integrated", fake_integrated)
    start = {"K": [a["K"].tolist() for a in pub.areas], "L1": [a["L1"].tolist() for a in pub.areas], "kappa": 1e4}
    line = SD.line_cells(case1)
    d, why, info = SD.synthesize(plant, case1, line[4], "integrated", start)
    assert seen[-1] == ("sound", line[4].gamma, SD.STEPS, ("point", 1e4), map, 1e-3)
    assert info == {"feasibility_steps": 2, "K_change": 0.0, "L1_change": 0.0, "loop": "true_loop"}
    var = {c.axis + "=" + c.value: c for c in SD.varied_cells(case1, [line[4].gamma], 100, line[4].gamma)}
    SD.design_task((case1, var["observer_weight=0.01"], "integrated", start))
    assert seen[-1][0] == "sound" and seen[-1][-1] == pytest.approx(1e-2)
    SD.design_task((case1, var["rule_steps=15"], "integrated", start))
    assert seen[-1][:3] == ("sound", line[4].gamma, 15)
    SD.design_task((case1, var["formulation=interactions_as_uncertainty"], "integrated", start))
    assert seen[-1] == ("integrated", line[4].gamma, "interactions_as_uncertainty")


# --------------------------------------------------------------------------- the start certificate

def _cert(case):
    return {"design": "integrated", "formulation": {"variant": "keeps_delta_a"}, "certified": True,
            "parameters": {"case_gamma": case.gamma},
            "point": {"K": [[[1.0] * 5]] * 3, "L1": [[[1.0]] * 5] * 3, "P": [np.eye(10).tolist()] * 3,
                      "c": 1.0, "beta": 1.0, "kappa": 1e4}}


@pytest.mark.parametrize("edit, field", [
    (lambda c: c.pop("point"), "point"),
    (lambda c: c["point"].update(K=[[[1.0] * 5]]), "point"),
    (lambda c: c["formulation"].update(variant="decoupled"), "formulation.variant"),
    (lambda c: c["parameters"].update(case_gamma=1.0), "parameters.case_gamma"),
    (lambda c: c.update(certified=False), "certified"),
])
def test_a_bad_start_certificate_names_the_file_and_field(case1, tmp_path, edit, field):
    cert = _cert(case1)
    assert SD.read_start(_write(tmp_path, cert), case1) == cert["point"]
    edit(cert)
    with pytest.raises(InputError) as e:
        SD.read_start(_write(tmp_path, cert), case1)
    assert str(e.value).startswith(f"{tmp_path / SD.START_NAME}: {field}: ") and "\n" not in str(e.value)


def test_a_missing_or_broken_start_certificate_is_bad_input(case1, tmp_path):
    with pytest.raises(InputError, match=f"{SD.START_NAME}: <file>: no such file .written by case1/synthesize"):
        SD.read_start(tmp_path, case1)
    (tmp_path / SD.START_NAME).write_text("{not json")
    with pytest.raises(InputError, match=f"{SD.START_NAME}: <file>: not JSON"):
        SD.read_start(tmp_path, case1)


def _write(d, cert):
    (d / SD.START_NAME).write_text(json.dumps(cert))
    return d


# --------------------------------------------------------------------------- the two stages

def test_the_two_stages_through_their_files_give_the_in_memory_study(case2, monkeypatch, tmp_path):
    """sensitivity_designs writes every synthesis's certificate status and gains; sensitivity rebuilds
    the designs from those files, bit for bit, without a synthesis, and writes the same grid."""
    calls = _fake(monkeypatch, lambda g, cx: g > case2.gamma)
    grid = S.study(case2, None)
    cells_mem, designs_mem = S.designs_study(case2, None)
    n_syn = len(calls)
    monkeypatch.setattr(SD, "read_start", lambda outdir, case: None)     # no synthesize stage here
    written = SD.run_designs(case2, tmp_path)
    assert [p.name for p in written] == [S.DESIGNS_NAME, SD.GAINS_NAME]
    cells, designs = S.read_designs(tmp_path)
    assert list(cells.columns) == SD.CELLS_COLUMNS and list(pd.read_csv(written[1]).columns) == SD.GAINS_COLUMNS
    # one row per synthesis: both designs on the line and on the outputs cell, the integrated one elsewhere
    assert len(cells) == len(calls) - n_syn == len(grid) + 9 + 2     # the line's and two outputs cells' baselines
    sep = cells[cells["design"] == "separated"]
    assert list(sep["designed"]) == [g > case2.gamma for g in sep["gamma"]]
    assert (sep["reason"][~sep["designed"]] == "not certified (stand-in)").all()
    assert (sep["reason"][sep["designed"]] == "").all()
    assert set(designs) == {(int(r.cell), r.design) for r in cells.itertuples() if r.designed} == set(designs_mem)
    assert not cells["certified"].any()           # the stand-in names no certificate: certified on no loop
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
    assert summ["n_cells"].iloc[0] == len(grid) and summ["compare_gamma"].iloc[0] == case2.gamma * 2 ** 0.5
    assert (tmp_path / "figures" / "sensitivity.png").stat().st_size > 0


def _csv(path, frame):
    from pipeline.infra.artifacts import write_csv
    return write_csv(path, frame)


def test_response_stage_refuses_designs_of_another_case_in_one_line(case2, monkeypatch, tmp_path):
    _fake(monkeypatch, lambda g, cx: True)
    monkeypatch.setattr(SD, "read_start", lambda outdir, case: None)
    SD.run_designs(case2, tmp_path)
    other = dataclasses.replace(case2, gamma=2 * case2.gamma)     # cells written for another gamma
    with pytest.raises(InputError, match="sensitivity_designs.csv: cell: no integrated design at gamma") as e:
        S.run(other, tmp_path)
    assert "\n" not in str(e.value)
    cells = pd.read_csv(tmp_path / S.DESIGNS_NAME)
    cells[cells["axis"] != "outputs"].to_csv(tmp_path / S.DESIGNS_NAME, index=False)
    cells = pd.read_csv(tmp_path / S.DESIGNS_NAME)
    cells.assign(Cx=np.where(cells["axis"] == "formulation", "zero", cells["Cx"])).to_csv(
        tmp_path / S.DESIGNS_NAME, index=False)
    with pytest.raises(InputError, match="sensitivity_designs.csv: cell: cell [0-9]+: 0 separated designs at gamma"):
        S.run(case2, tmp_path)
    cells.assign(axis=np.where(cells["axis"] == "formulation", "eps", cells["axis"])).to_csv(
        tmp_path / S.DESIGNS_NAME, index=False)
    with pytest.raises(InputError, match="sensitivity_designs.csv: axis: unknown axis 'eps'"):
        S.run(case2, tmp_path)
    cells.assign(designed="yes").to_csv(tmp_path / S.DESIGNS_NAME, index=False)
    with pytest.raises(InputError, match="sensitivity_designs.csv: designed: not a boolean: 'yes'"):
        S.run(case2, tmp_path)
    cells.drop(columns="designed").to_csv(tmp_path / S.DESIGNS_NAME, index=False)
    with pytest.raises(InputError, match="sensitivity_designs.csv: columns: missing designed"):
        S.run(case2, tmp_path)


def test_an_edit_of_the_response_half_leaves_the_syntheses_key_alone():
    """The stage key hashes the stage module's source and its imports: the design stage's module
    must not import the response half (simulation, verdict rule, figure); it starts from the synthesize
    stage's certificate, so it follows that stage."""
    from pipeline.infra.paths import PACKAGE as PKG
    from pipeline.run.codedeps import code_deps
    from pipeline.run.stages import CASE_STAGES

    spec = {s.name: s for s in CASE_STAGES}
    design_deps = set(code_deps(spec["sensitivity_designs"].module))
    response_deps = set(code_deps(spec["sensitivity"].module))
    assert PKG / "studies" / "sensitivity.py" not in design_deps
    assert PKG / "synthesis" / "sound.py" in design_deps and PKG / "synthesis" / "separated.py" in design_deps
    assert PKG / "studies" / "sensitivity_designs.py" in response_deps      # it reads the design files
    assert "disturbance" not in spec["sensitivity_designs"].fields and "disturbance" in spec["sensitivity"].fields
    assert set(spec["sensitivity_designs"].needs) == {SD.START_NAME} <= set(spec["synthesize"].writes)
    assert set(spec["sensitivity"].needs) == {SD.DESIGNS_NAME, SD.GAINS_NAME}


# --------------------------------------------------------------------------- the session run

def test_sensitivity_of_the_session_run(pipeline_run):
    """Both cases: the gamma line has both designs at 9 gammas spanning 0.5 to 8 x the paper's; every
    integrated cell but the formulation one is a keeps_delta_a design; the summary's fragility is what the
    rows say; one cell re-designed here is the design of the file (the same design, not the old variant)."""
    from pipeline.synthesis import sound
    from pipeline.paper.cases import load_case

    for name in ("case1", "case2"):
        case = load_case(pipeline_run.cases / f"{name}.toml")
        out = pipeline_run.out / name
        cells, designs = SD.read_designs(out)
        grid = pd.read_csv(out / S.SENSITIVITY_NAME)
        summ = pd.read_csv(out / S.SUMMARY_NAME).iloc[0]
        line = cells[cells["axis"] == "gamma"]
        for w in SD.DESIGNS:
            g = np.sort(line.loc[line["design"] == w, "gamma"].to_numpy())
            np.testing.assert_array_equal(g, [case.gamma * f for f in SD.GAMMA_FACTORS])
        integ = cells[cells["design"] == "integrated"]
        assert (integ.loc[integ["axis"] != "formulation", "formulation"] == sound.NAME).all()
        assert (integ.loc[integ["axis"] == "formulation", "formulation"] == case.synthesis["simplified"]).all()
        assert (integ.loc[integ["axis"].isin(["gamma", "outputs", "observer_weight"]), "steps"] == SD.STEPS).all()
        # above the case gamma the start is certified as it is: phase 1 is empty
        above = integ[(integ["axis"] == "gamma") & (integ["gamma"] > case.gamma)]
        assert above["certified"].all() and (above["feasibility_steps"] == 0).all()
        comp = grid[grid["verdict"] != "not_comparable"]
        assert bool(summ["fragile"]) == (comp["integrated_beats_separated"].astype(str).nunique() > 1)
        assert summ["n_cells"] == len(grid) == len(integ)
        # the line cell at 2 x the paper's gamma, re-designed here: the same keeps_delta_a design
        cell = next(c for c in SD.line_cells(case) if c.gamma_factor == 2.0)
        start = SD.read_start(out, case)
        d, why, info = SD.synthesize(build_plant(case.system), case, cell, "integrated", start)
        assert d is not None, why
        ref = designs[(cell.n, "integrated")]
        for a, b in zip(d.areas, ref.areas):
            # the ICA gains' spread across floating-point paths is below 3e-4 (pipeline/synthesis/ica.py KAPPA_LADDER)
            np.testing.assert_allclose(a["K"], b["K"], rtol=1e-3)
            np.testing.assert_allclose(a["L1"], b["L1"], rtol=1e-3, atol=1e-3 * np.abs(b["L1"]).max())
        assert info["K_change"] == pytest.approx(integ.loc[integ["cell"] == cell.n, "K_change"].iloc[0], rel=1e-3)
