"""report.md: its structure, the ledger by scope, volatile markers, figures with captions, optional tables."""
from __future__ import annotations

import re

import numpy as np
import pandas as pd
import pytest

from pipeline.paper import numbering as paper
from pipeline.report import document as report
from pipeline.report import appendix, captions, ledger_view, markdown, sections
from pipeline.report import summary as report_summary
from pipeline.report import tables as report_tables
from pipeline.report import figures
from pipeline.simulation import metrics
from pipeline.report import data_dictionary
from pipeline.simulation import simulate
from pipeline.infra.artifacts import write_csv
from pipeline.paper.cases import load_case

from simcase import stage_inputs, write_short_case
from pipeline.run import comparators

NEW_LEDGER = pd.DataFrame([
    # id, scope, section, claim, reading, implied_by_paper, design, check, measured, verdict
    ("C05", "paper", "3.2, 4.1", "the composite closed-loop system (14) is stable", "C_x = C_e = I", "yes",
     "published", "H-inf norm", "1.99 < 7.5", "reproduced"),
    ("C05", "paper", "3.2, 4.2", "the composite closed-loop system (14) is stable", "frequency outputs", "no",
     "published", "H-inf norm", "4.44 > 1", "not reproduced"),
    ("C06", "ours", "3.2", "the composite closed-loop system (14) is stable", "C_x = C_e = I", "yes",
     "integrated", "H-inf norm", "2.03 < 7.5", "holds"),
    ("C07", "ours", "4.1", "eigenvalues almost on the real axis", "interconnected loop", "yes", "integrated",
     "damping", "0.9", "holds"),
    ("C20", "beyond", "4.2", "robust against Table 1 changes", "Monte Carlo +-30 %", "no", "separated",
     "fraction stable", "0.97", "holds"),
], columns=["id", "scope", "section", "claim", "reading", "implied_by_paper", "design", "check", "measured",
            "verdict"])


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    """A short case named case2 (so it maps to Section 4.2 and Figs. 6-8), simulated, tabulated and drawn."""
    tmp = tmp_path_factory.mktemp("rep")
    src = write_short_case(tmp / "in", "case2")
    p = src.with_name("case2.toml")
    p.write_text(src.read_text().replace('name = "short_case2"', 'name = "case2"'))
    case = load_case(p)
    out = tmp / "artifacts"
    d = stage_inputs(out / "case2", case, extra_names=("integrated", "separated"))
    simulate.run(case, d)
    metrics.run(case, d)
    figures.run(case, d)
    figures.plt.close("all")
    write_csv(d / "verification.csv", pd.DataFrame({
        "design": ["lmi_as_printed", "published", "published"],
        "check": ["max_rel_wT_Omega11_w", "hinf_identity", "global_controller_without_conserved_mode_max_re"],
        "value": [3.3e-17, 4.44, -0.921], "limit": [1e-12, 1.0, -1.0],
        "comparison": ["value < limit", "value < limit", "value < limit"], "passed": [True, False, False]}))
    return case, out


def _sections(text: str) -> list[str]:
    return re.findall(r"^## (.+)$", text, flags=re.M)


def test_structure_in_paper_order(site):
    case, out = site
    text = report.build_report([case], out, NEW_LEDGER)
    assert _sections(text) == ["Summary", "Ledger", *[f"{n} {t}" for n, t in report.SECTIONS], "Appendix"]
    summ = text.split("## Summary")[1].split("## Ledger")[0]
    assert summ.index("obstruction") < summ.index("What holds") < summ.index("What does not")
    assert "3.3e-17" in summ and "Eq. (22)" in summ and "Eq. (14)" in summ
    assert len(summ) < 4000                                      # half a page, not a dump
    for k in ("A. Glossary", "B. Formulation variants", "C. Formulation sweep", "E. Provenance"):
        assert f"### {k}" in text
    for word in ("feasp-like t*", "pilot", "scaled coordinates", "as_printed", "decoupled"):
        assert word in text.split("### A. Glossary")[1]


def test_headline_counts_only_scope_paper(site):
    case, out = site
    text = report.build_report([case], out, NEW_LEDGER)
    # two rows of one claim id are one claim, judged under the reading the paper implies (C_x = C_e = I)
    assert ("1 claim about the paper's printed results (scope `paper`), one verdict per claim id: the printed "
            "gains under the reading the paper implies: 1 reproduced.") in text
    assert "`paper` 2 rows (1 reproduced, 1 not reproduced)" in text and "`ours` 2 rows (2 holds)" in text
    ledger = text.split("## Ledger")[1].split("\n## ")[0]
    heads = re.findall(r"^### (.+)$", ledger, flags=re.M)
    assert heads == [f"{t} (scope `{s}`)" for s, t in ledger_view.SCOPES]
    paper_part = ledger.split("### ")[1]
    assert "| id | the paper's sentence | reading | design | check | measured | verdict |" in paper_part
    assert "“the composite closed-loop system (14) is stable”" in paper_part and "C20" not in paper_part
    assert "frequency outputs" in paper_part and "C_x = C_e = I **(implied)**" in paper_part


def test_ledger_shortens_long_texts_but_keeps_every_verdict(site):
    case, out = site
    long = NEW_LEDGER.assign(measured=NEW_LEDGER["measured"] + " " + "word " * 200)
    text = report.build_report([case], out, long)
    ledger = text.split("## Ledger")[1].split("\n## ")[0]
    rows = [r for r in ledger.splitlines() if r.startswith("| C")]
    assert len(rows) == len(long)                                  # one line per ledger row, none dropped
    for line, verdict in zip(rows, long["verdict"]):
        assert line.rstrip().endswith(f"| {verdict} |") and len(line) < 700 and "..." in line
    assert len(ledger) < 5000


def test_old_ledger_without_scope_still_renders(site):
    case, out = site
    old = NEW_LEDGER.drop(columns=["scope", "reading", "implied_by_paper", "design"])
    text = report.build_report([case], out, old)
    assert "the ledger has no scope column yet" in text and "| C20 |" in text


def test_volatile_lines_are_marked_and_nothing_else_varies(site, monkeypatch):
    case, out = site
    first = report.build_report([case], out, NEW_LEDGER)
    monkeypatch.setattr(appendix, "provenance", lambda: {"python": "9.9", "packages": {"x": "1"},
                                                       "git_commit": "deadbeef", "git_dirty": True, "os": "elsewhere"})
    second = report.build_report([case], out, NEW_LEDGER)
    assert first != second

    def strip(t):
        return re.sub(r"<!-- volatile -->.*?<!-- /volatile -->", "", t, flags=re.S)
    assert strip(first) == strip(second)
    assert first.count(markdown.VOLATILE_OPEN) == first.count(markdown.VOLATILE_CLOSE) >= 1
    for line in first.splitlines():
        if line.startswith(("<!-- volatile", "<!-- /volatile")):
            assert line in (markdown.VOLATILE_OPEN, markdown.VOLATILE_CLOSE)
    prov = first.split("### E. Provenance")[1]
    assert prov.index(markdown.VOLATILE_OPEN) < prov.index("git commit") < prov.index(markdown.VOLATILE_CLOSE)


def test_every_figure_inline_once_with_a_caption(site):
    case, out = site
    text = report.build_report([case], out, NEW_LEDGER)
    pngs = sorted((out / "case2" / "figures").glob("*.png"))
    assert len(pngs) == 5
    lines = text.splitlines()
    for p in pngs:
        refs = [k for k, line in enumerate(lines) if line.startswith("![") and line.endswith(f"(case2/figures/{p.name})")]
        assert len(refs) == 1, p.name
        cap = lines[refs[0] + 2]
        assert cap.startswith("*") and ("Look at" in cap or "Compare" in cap), cap
    section = text.split("## 4.2")[1].split("\n## ")[0]
    assert "![Fig. 6 (redrawn here): eigenvalues, Case 2](case2/figures/fig6_eigenvalues.png)" in section
    assert "printed gains (simulated here) -0.921" in section     # the caption reads its numbers from the tables


def test_report_cites_compiled_numbers(site):
    case, out = site
    assert paper.check_references(report.build_report([case], out, NEW_LEDGER)) == []


def test_optional_tables_render_and_absent_ones_do_not_crash(site, tmp_path):
    case, out = site
    d = out / "case2"
    rng = np.random.default_rng(1)
    # stand-ins with other columns than the studies write: plain to_csv (write_csv validates the real schema)
    pd.DataFrame({"design": np.repeat(["published", "integrated"], 600), "draw": np.tile(np.arange(1, 601), 2),
                  "hinf": rng.uniform(1, 2, 1200)}).to_csv(d / "robustness.csv", index=False)
    pd.DataFrame({"gamma": [0.5, 1.0], "eps1": [1e-4] * 2, "eps2": [1e-3] * 2,
                  "verdict": ["integrated better", "separated better"]}).to_csv(d / "sensitivity.csv", index=False)
    pd.DataFrame({"x": [1, 2]}).to_csv(d / "new_study.csv", index=False)   # a table the schema does not know yet
    study_png = d / "figures" / "sensitivity_heatmap.png"
    study_png.write_bytes((d / "figures" / "fig6_eigenvalues.png").read_bytes())
    try:
        text = report.build_report([case], out, NEW_LEDGER)
    finally:
        for n in ("robustness.csv", "sensitivity.csv", "new_study.csv"):
            (d / n).unlink()
        study_png.unlink()
    assert "(case2/figures/sensitivity_heatmap.png)" in text and "the ITAE ratio (integrated / separated) crosses 1" in text
    section = text.split("## 4.2")[1].split("\n## ")[0]
    # an unknown layout of a known study table is summarised generically: 1200 rows -> one per design
    assert "(`robustness.csv`)" in section and "| published | 600 |" in section
    assert "`sensitivity.csv` (one row per cell of the gamma line" in section and "### `new_study.csv`" in section
    assert "separated better" not in section                 # per-cell tables only referenced by name
    assert "robustness" not in report.build_report([case], out, NEW_LEDGER)


def test_sweep_table_once(site, tmp_path):
    case, out = site
    d = out / "case2"
    pd.DataFrame({"variant": ["as_printed", "decoupled"], "Cx": ["identity"] * 2,      # the old wide layout
                  "Ce": ["identity"] * 2, "objective": ["min_t"] * 2, "certified": [False, True],
                  "t_star": [8e-4, -0.3], "solve_time_s": [1.3, 0.7],
                  "K_max_rel_area1": [np.nan, 0.8]}).to_csv(d / "formulations.csv", index=False)
    try:
        text = report.build_report([case], out, NEW_LEDGER)
    finally:
        (d / "formulations.csv").unlink()
    assert text.count("| variant | Cx | Ce | objective | certified | t_star | K_max_rel_area1 |") == 1
    assert "solve_time_s" not in text                     # run times only in the volatile appendix


def test_stage_writes_html_and_data_dictionary(site, monkeypatch):
    case, out = site
    monkeypatch.setattr(report, "ledger", lambda tables: NEW_LEDGER)
    paths = report.run([case], out)
    assert [p.name for p in paths] == ["claims.csv", "report.md", "report.html", "DATA.md"]
    assert (out / "DATA.md").read_text() == data_dictionary.data_dictionary()
    html = (out / "report.html").read_text()
    assert html.count("<img") == 5 and "<!-- volatile -->" in html and 'id="claim-C05"' in html


def test_foxglove_layout_committed_and_current():
    from pipeline.simulation import archive
    from pipeline.simulation import foxglove

    committed = foxglove.LAYOUT_PATH.read_text()
    assert committed == foxglove.text(), "artifacts/foxglove_layout.json is stale: run python -m pipeline.simulation.foxglove"
    lay = json_loads(committed)
    paths = [p["value"] for c in lay["configById"].values() for p in c["paths"]]
    assert len(lay["configById"]) == 3 and len(paths) == 9
    assert "/separated.area3.df" in paths and all(p.split(".")[2] in archive.FIELDS for p in paths)
    assert {p.split(".")[0] for p in paths} == {archive.channel_topic(d) for d in foxglove.DESIGNS}
    assert {p.split(".")[1] for p in paths} == {archive.area_key(a) for a in range(3)}


def json_loads(s):
    import json
    return json.loads(s)


def test_eigen_summary_counts_strips_only_where_there_are_strips(tmp_path):
    case = load_case(write_short_case(tmp_path, "case1"))
    e = pd.read_csv(stage_inputs(tmp_path / "o", case) / "eigenvalues.csv")     # Case 1: no strip
    assert "inside strip" not in report_tables._eig_summary(e).columns
    case2 = load_case(write_short_case(tmp_path / "b", "case2"))
    s = report_tables._eig_summary(pd.read_csv(stage_inputs(tmp_path / "p", case2) / "eigenvalues.csv"))
    row = s[(s.design == "published") & (s.scope == "global") & (s.system == "controller")].iloc[0]
    assert row["inside strip"] == "13/14" and row["conserved mode"] == 1     # -0.921 is outside b = -1


def test_summary_names_each_claim_id_once_and_the_rows_that_differ(site):
    """An id was listed under both 'What holds' and 'What does not' when its readings differed: each id is
    listed once, with the implied reading's verdict, and its differing rows are named apart."""
    case, out = site
    summ = report.build_report([case], out, NEW_LEDGER).split("## Summary")[1].split("## Ledger")[0]
    holds = summ.split("**What holds**")[1].split("**What does not:**")
    assert "C05" in holds[0] and holds[1].split(".")[0].strip() == "none"
    assert "C05 (frequency outputs: not reproduced)" in summ.split("**Other rows of the same id differ**")[1]
    assert "C06" not in holds[0]                                     # scope ours: no claim of the paper


def test_summary_judges_the_printed_gains_by_the_lmi_and_the_normwise_distance(site):
    """The summary printed entrywise errors of 84,558 %: it now says whether the printed gains pass the
    case's LMI and how far our design is norm-wise, in plain numbers."""
    from claimtables import gain_comparison
    case, out = site
    f = pd.DataFrame({"variant": ["decoupled", "as_printed"], "Cx": ["frequency"] * 2, "Ce": ["frequency"] * 2,
                      "in_case_file": [True, False], "certified": [1.0, 0.0], "t_star": [-0.08, 0.002],
                      "published_certified": [1.0, 0.0], "published_t_star": [-0.871, 0.105],
                      "published_t_status": ["optimal"] * 2})
    g = gain_comparison(836.8)
    tables = {"case2": {"formulations": f, "gain_comparison": g}}
    line = report_summary._printed_gains_line(case, tables)
    assert "pass the case's LMI (decoupled, C_x = frequency, C_e = frequency, t* = -0.871)" in line
    assert "K_i 837 away" in line and "%" not in line
    text = report_summary.summary(NEW_LEDGER, {"case2": {**tables["case2"], "verification": None}}, [case])
    assert "**The printed gains**" in "\n".join(text) and "%" not in "\n".join(text)
    tables["case2"]["formulations"] = f.assign(published_certified=0.0)
    assert "fail the case's LMI" in report_summary._printed_gains_line(case, tables)


def test_feasible_set_caption_does_not_read_the_bounded_sample_as_the_set(site):
    case, out = site
    text = captions.caption(case, "feasible_set", {})
    assert "not outside the set" in text and "LMI test" in text and "inside means" not in text


def test_captions_name_what_the_redrawn_figures_now_show(site):
    """Each caption says what its figure draws: u - d, the unmeasured errors, the zooms, Eq. (14)."""
    case, out = site
    assert "u_i - d_i" in captions.caption(case, "control_effort", {})
    assert "dPm_i and dPv_i" in captions.caption(case, "estimation_error", {})
    assert "20 s around each step" in captions.caption(case, "frequency_deviation", {})
    assert f"composite loop of {paper.eq('closed-sys2')}" in captions.caption(case, "eigenvalues", {})


def test_certificate_loops_table_gives_every_designs_slowest_observer_pole():
    """Issue 19 item 3: the report states the slowest observer pole of every design (max Re of Phi_i
    over the areas, from eigenvalues.csv), beside the loop its certificate speaks about."""
    from types import SimpleNamespace

    v = pd.DataFrame({"design": ["integrated", "separated"], "check": ["hinf_identity"] * 2,
                      "value": [3.0, 2.0], "comparison": ["value < limit"] * 2, "limit": [7.5] * 2,
                      "passed": [True] * 2})
    e = pd.DataFrame({"design": ["integrated"] * 3 + ["separated"] * 2,
                      "scope": ["area1", "area2", "global", "area1", "area3"],
                      "system": ["observer", "observer", "observer", "observer", "controller"],
                      "real": [-2.0, -0.6, -0.01, -0.0025, -0.001], "imag": [0.0] * 5})
    t = {"c": {"verification": v, "eigenvalues": e,
               "certificates": {"integrated": {"certified_loop": "true_loop", "certified": True,
                                               "parameters": {"gamma": 7.5}}}}}
    text = "\n".join(sections.certificate_loops(t, [SimpleNamespace(name="c")]))
    assert "slowest observer pole" in text
    rows = [r for r in text.splitlines() if r.startswith("| c ")]
    assert "-0.6" in rows[0] and "-0.01" not in rows[0]          # per-area Phi_i only, not the global block
    assert "-0.0025" in rows[1] and "-0.001" not in rows[1]       # observers only


def test_fronts_summary_is_one_row_per_design_with_the_reason_of_an_uncertified_one():
    """fronts.csv is tidy (one metric per row); the body shows one row per design, a design without
    metrics (not certified) keeps its row and gets the first clause of its fronts_designs.csv reason."""
    rows = []
    for method, family, point, knob in (("integrated", "gamma_cap", 1, 1.0), ("separated", "rule", 0, np.nan)):
        for metric, value in (("gamma", 2.0 + point), ("itae_df", 0.5), ("peak_du_dt", 3.0)):
            rows.append({"method": method, "family": family, "point": point, "knob": knob, "metric": metric,
                         "value": value})
    f = pd.DataFrame(rows)
    designs = pd.DataFrame([
        {"method": "integrated", "family": "gamma_cap", "point": 1, "certified": True, "reason": ""},
        {"method": "separated", "family": "rule", "point": 0, "certified": True, "reason": ""},
        {"method": "integrated", "family": "seeded", "point": 3, "certified": False,
         "reason": "no certified point: control_right: recomputed margin 1.3e+00 > -5.0e-05"}])
    f = pd.concat([f, pd.DataFrame([{"method": "integrated", "family": "seeded", "point": 3, "knob": 4.6,
                                     "metric": "certified", "value": 0.0}])])
    out = report_tables._fronts_summary(f, designs)
    assert len(out) == 3
    assert list(out["gamma"].iloc[:2]) == [3.0, 2.0]
    assert out["ITAE df"].iloc[0] == 0.5 and out["peak |du/dt| (pu/s)"].iloc[1] == 3.0
    seeded = out[out["family"] == "seeded"].iloc[0]
    assert seeded["not certified because"] == "no certified point: control_right" and pd.isna(seeded["gamma"])
    assert "gamma" in report_tables._fronts_summary(f).columns


def test_a_long_cell_is_cut_at_the_same_word_whatever_its_numbers_print_with():

    a = "case2: df: ITAE 0.00797 vs 0.0699, max peak 0.00152 vs 0.00349; dPtie: ITAE 0.00908 vs 0.0661, max peak"
    b = a.replace("0.0699", "0.0695").replace("0.00349", "3.49e-3")
    sa, sb = markdown.shorten(a, 60), markdown.shorten(b, 60)
    assert sa.endswith(" ...") and comparators.split_numbers(sa)[0] == comparators.split_numbers(sb)[0]
    assert markdown.shorten("short 1.0", 60) == "short 1.0"


def test_a_verbatim_copy_of_a_csv_is_masked_by_compare_and_its_name_kept():

    a = "\n".join(["# x", *markdown.copy_of("case1/formulations.csv", ["| a |", "|---|", "| 3.36e+05 |"]), "end 1.0"])
    b = a.replace("3.36e+05", "4.52e+06")
    assert comparators.compare_text(b, a, "report.md", {"atol": 0.0, "rtol": 0.0}) == []
    c = a.replace("case1/formulations.csv", "case2/formulations.csv")
    assert comparators.compare_text(c, a, "report.md", {"atol": 0.0, "rtol": 0.0}) != []
    assert comparators.compare_text(a.replace("end 1.0", "end 2.0"), a, "report.md", {"atol": 0.0, "rtol": 0.0}) != []
