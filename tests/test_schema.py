"""The schema: it refuses what it does not document, and DATA.md lists every column of it."""
from __future__ import annotations

import pandas as pd
import pytest

from pipeline import schema

from simcase import stage_inputs, write_short_case


def _gains():
    return pd.DataFrame({"design": ["published"] * 2, "area": [1, 2], "matrix": ["K", "K"], "row": [1, 1],
                         "col": [1, 5], "value": [139.45, 6.47]})


def test_valid_frame_passes():
    assert schema.validate("gains.csv", _gains()) is not None


@pytest.mark.parametrize("edit, message", [
    (lambda d: d.assign(area=[0, 1]), "index 0 < 1"),                       # 0-based slipped in
    (lambda d: d.assign(extra=1.0), "'extra': not in the schema"),
    (lambda d: d.drop(columns="value"), "'value': missing"),
    (lambda d: d.assign(matrix=["K", "Q"]), "'Q' not in"),
    (lambda d: d.assign(value=["x", 1.0]), "non-numeric"),
    (lambda d: d.assign(row=[1.5, 1]), "non-integer"),
])
def test_each_problem_is_one_line_naming_table_and_column(edit, message):
    with pytest.raises(schema.SchemaError, match="gains.csv: column") as e:
        schema.validate("gains.csv", edit(_gains()))
    assert message in str(e.value) and "\n" not in str(e.value)


def test_unknown_table_refused():
    with pytest.raises(schema.SchemaError, match="no schema"):
        schema.validate("new_table.csv", _gains())


def test_area_pattern_columns_are_one_based():
    t = schema.TABLES["formulations.csv"]
    assert t.column("K_max_rel_area3").name == "K_max_rel_area{i}"
    assert t.column("K_max_rel_area0") is None


def test_verification_comparison_must_agree_with_passed():
    v = pd.DataFrame({"design": ["published"] * 3, "check": ["hinf_identity", "area1_controller_min_re", "c"],
                      "value": [1.99, -15.5, -1e-15], "limit": [7.5, -30.0, 1e-9],
                      "comparison": ["value < limit", "value > limit", "|value| < limit"],
                      "passed": [True, True, True]})
    schema.validate("verification.csv", v)
    with pytest.raises(schema.SchemaError, match="row 2 .*passed = True but value < limit is False"):
        schema.validate("verification.csv", v.assign(comparison=["value < limit"] * 3))
    with pytest.raises(schema.SchemaError, match="not in"):
        schema.validate("verification.csv", v.assign(comparison=["value ~ limit"] * 3))


def test_stage_tables_validate(tmp_path):
    case = __import__("pipeline.cases", fromlist=["load_case"]).load_case(write_short_case(tmp_path, "case2"))
    out = stage_inputs(tmp_path / "o", case)
    for name in ("gains.csv", "eigenvalues.csv"):
        schema.validate(name, pd.read_csv(out / name))


def test_dictionary_lists_every_column_with_unit_and_base():
    text = schema.data_dictionary()
    for t in schema.TABLES.values():
        assert f"## `{t.name}`" in text
        for c in t.columns:
            assert f"| `{c.name}` |" in text
    assert "| `area` | control area i (1-based, as in the paper) | - | int | 1 | yes |" in text
    assert "**1-based**" in text
