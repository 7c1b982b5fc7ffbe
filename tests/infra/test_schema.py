"""The schema: it refuses what it does not document, and DATA.md lists every column of it."""
from __future__ import annotations

import re

import pandas as pd
import pytest

from pipeline.infra import schema
from pipeline.report import data_dictionary
from pipeline.paper.cases import load_case

from simcase import stage_inputs, write_short_case


def _gains():
    return pd.DataFrame({"design": ["published"] * 2, "area": [1, 2], "matrix": ["K", "K"], "row": [1, 1],
                         "col": [1, 5], "value": [139.45, 6.47]})


def test_valid_frame_passes():
    assert schema.validate("gains.csv", _gains()) is not None


@pytest.mark.parametrize("edit, message", [
    (lambda d: d.assign(area=[0, 1]), "index 0 < 1"),                       # 0-based slipped in
    (lambda d: d.assign(row=[0, 0]), "index 0 < 1"),                        # row 0 means nothing in gains.csv
    (lambda d: d.assign(extra=1.0), "'extra': not in the schema"),          # undocumented column
    (lambda d: d.drop(columns="value"), "'value': missing"),                # required column missing
    (lambda d: d.assign(matrix=["K", "Q"]), "'Q' not in"),
    (lambda d: d.assign(value=["x", 1.0]), "non-numeric"),
    (lambda d: d.assign(row=[1.5, 1]), "non-integer"),
])
def test_each_problem_is_one_line_naming_table_and_column(edit, message):
    with pytest.raises(schema.SchemaError, match="gains.csv: column") as e:
        schema.validate("gains.csv", edit(_gains()))
    assert message in str(e.value) and "\n" not in str(e.value)


def test_a_key_repeated_is_refused():
    with pytest.raises(schema.SchemaError, match=r"gains.csv: row 2: key .* = \(published, 1, K, 1, 1\) repeats"):
        schema.validate("gains.csv", _gains().assign(area=[1, 1], col=[1, 1]))


def test_unknown_table_refused():
    with pytest.raises(schema.SchemaError, match="no schema"):
        schema.validate("new_table.csv", _gains())


def test_zero_only_where_its_meaning_is_stated():
    g = pd.DataFrame({"design": ["integrated"] * 2, "area": [1, 1], "matrix": ["K", "K"], "row": [1, 0],
                      "col": [1, 0], "published": [139.45, 141.5], "reproduced": [0.86, 1.12],
                      "abs_diff": [138.6, 140.5], "rel_diff": [0.99, 0.99]})
    schema.validate("gain_comparison.csv", g)                               # row = col = 0: the whole matrix
    with pytest.raises(schema.SchemaError, match="row = 0 only with col = 0"):
        schema.validate("gain_comparison.csv", g.assign(col=[1, 1]))
    with pytest.raises(schema.SchemaError, match="index -1 < 1"):
        schema.validate("gain_comparison.csv", g.assign(row=[1, -1], col=[1, -1]))


def test_pattern_columns_are_one_based():
    t = schema.TABLES["robustness_draws.csv"]
    assert t.column("M_3").name == "M_{i}" and t.column("T_12").name == "T_{i}{j}"
    assert t.column("integrated_at_separated_gamma_hinf").name == "{design}_hinf"
    d = pd.DataFrame({"draw": [1, 2], "M_1": [1.1, 0.9], "D_1": [1.0, 1.2], "T_ch_1": [0.8, 1.0],
                      "T_g_1": [1.0, 1.1], "R_1": [0.9, 1.0], "T_12": [1.3, 0.6], "published_stable": [True, False],
                      "published_max_re": [-0.1, 0.2], "published_peak_df": [0.004, float("inf")],
                      "published_settling": [5.0, float("nan")]})
    schema.validate("robustness_draws.csv", d)
    with pytest.raises(schema.SchemaError, match="'M_0': area number 0 < 1"):
        schema.validate("robustness_draws.csv", d.rename(columns={"M_1": "M_0"}))
    with pytest.raises(schema.SchemaError, match="'draw': index 0 < 1"):
        schema.validate("robustness_draws.csv", d.assign(draw=[0, 1]))


def _verification():
    return pd.DataFrame({"design": ["published"] * 3, "check": ["hinf_identity", "area1_controller_min_re", "c"],
                         "value": [1.99, -15.5, -1e-15], "limit": [7.5, -30.0, 1e-9],
                         "comparison": ["value < limit", "value > limit", "|value| < limit"],
                         "passed": [True, True, True]})


def test_verification_comparison_must_agree_with_passed():
    v = _verification()
    schema.validate("verification.csv", v)
    with pytest.raises(schema.SchemaError, match=r"row 2 \(area1_controller_min_re\): passed = True but "
                                                 r"value < limit is False"):
        schema.validate("verification.csv", v.assign(comparison=["value < limit"] * 3))
    with pytest.raises(schema.SchemaError, match="passed = False but"):
        schema.validate("verification.csv", v.assign(passed=[False, True, True]))
    with pytest.raises(schema.SchemaError, match="not in"):
        schema.validate("verification.csv", v.assign(comparison=["value ~ limit"] * 3))
    with pytest.raises(schema.SchemaError, match="'comparison': missing"):
        schema.validate("verification.csv", v.drop(columns="comparison"))


def test_comparison_may_carry_a_note():
    assert schema.holds("value > limit (stable beyond the nominal interactions)", 1.0, 1.001) is False
    assert schema.holds("|value| <= limit", -1e-12, 1e-9) is True
    with pytest.raises(schema.SchemaError):
        schema.holds("value > limit and more", 2.0, 1.0)


def _metrics():
    return pd.DataFrame({"design": ["published"] * 3, "area": [1, 1, 1], "signal": ["df", "df", "u"],
                         "step": [1, 1, 1], "step_time": [5.0] * 3, "window_end": [100.0] * 3,
                         "metric": ["peak", "itae", "integral_u2"], "value": [0.004, 0.3, 1.2],
                         "unit": ["Hz", "Hz s^2", "pu^2 s"]})


def test_metrics_names_and_units_are_documented():
    m = _metrics()
    schema.validate("metrics.csv", m)
    with pytest.raises(schema.SchemaError, match="'overshoot' not documented"):
        schema.validate("metrics.csv", m.assign(metric=["peak", "overshoot", "integral_u2"]))
    with pytest.raises(schema.SchemaError, match="unit 'pu s', the schema says 'Hz s\\^2'"):
        schema.validate("metrics.csv", m.assign(unit=["Hz", "pu s", "pu^2 s"]))


def test_formulations_area_zero_means_not_per_area():
    f = pd.DataFrame({"variant": ["decoupled"] * 3, "Cx": ["identity"] * 3, "Ce": ["identity"] * 3,
                      "in_case_file": [False] * 3, "metric": ["t_star", "K_max_rel", "controller"],
                      "area": [0, 2, 2], "value": [-0.3, 0.8, float("nan")], "text": ["", "", "pass"]})
    schema.validate("formulations.csv", f)
    with pytest.raises(schema.SchemaError, match=r"row 1 \(t_star\): area 1.*not per area"):
        schema.validate("formulations.csv", f.assign(area=[1, 2, 2]))
    with pytest.raises(schema.SchemaError, match=r"row 2 \(K_max_rel\): area 0.*per area"):
        schema.validate("formulations.csv", f.assign(area=[0, 0, 2]))
    with pytest.raises(schema.SchemaError, match="a text metric"):
        schema.validate("formulations.csv", f.assign(value=[-0.3, 0.8, 1.0]))


def test_stage_tables_validate(tmp_path):
    case = load_case(write_short_case(tmp_path, "case2"))
    out = stage_inputs(tmp_path / "o", case)       # written through write_csv, so validated
    for name in ("gains.csv", "eigenvalues.csv"):
        schema.validate(name, pd.read_csv(out / name))


def test_dictionary_lists_every_column_with_unit_and_base():
    text = data_dictionary.data_dictionary()
    for t in schema.TABLES.values():
        assert f"## `{t.name}`" in text
        for c in t.columns:
            assert f"| `{c.name}` |" in text
        for e in t.entries:
            assert f"| `{e.name}` |" in text
    assert "| `area` | control area i (1-based, as in the paper) | - | int | 1 | yes |" in text
    assert "| `row` | row of the entry (1-based) | - | int | 1; 0 = the whole matrix" in text
    assert "**1-based**" in text and "provisional" not in text.lower()


def _documented(text: str) -> list[re.Pattern]:
    """The column names of DATA.md's tables, as patterns ({i}, {design}, ... placeholders)."""
    names = re.findall(r"^\| `([^`]+)` \|", text, flags=re.M)
    return [schema.Column(n, "").pattern() for n in names]


def test_every_csv_of_the_pipeline_run_validates_and_is_in_data_md(pipeline_run):
    out = pipeline_run.out
    text = (out / "DATA.md").read_text()
    assert text == data_dictionary.data_dictionary()
    sections = {m.group(1): m.group(2) for m in re.finditer(r"^## `([^`]+)`\n(.*?)(?=^## |\Z)", text,
                                                             flags=re.M | re.S)}
    csvs = sorted(p for p in out.rglob("*.csv") if "reference" not in p.relative_to(out).parts)
    seen = set()
    for p in csvs:
        frame = pd.read_csv(p)
        assert schema.problems(p.name, frame) == [], p
        pats = _documented(sections[p.name])
        for col in frame.columns:
            assert any(q.match(col) for q in pats), f"{p}: column {col} not in DATA.md"
        seen.add(p.name)
    # every case writes the per-case tables; claims.csv is the one table at the top
    assert seen == set(schema.TABLES), set(schema.TABLES) ^ seen
