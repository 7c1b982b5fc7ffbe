"""write_csv validates against the schema before anything is written."""
from __future__ import annotations

import pandas as pd
import pytest

from pipeline.infra import artifacts
from pipeline.infra import schema


def _gains():
    return pd.DataFrame({"design": ["published"], "area": [1], "matrix": ["K"], "row": [1], "col": [1],
                         "value": [139.4504]})


def test_write_csv_writes_a_documented_table(tmp_path):
    p = artifacts.write_csv(tmp_path / "case1" / "gains.csv", _gains())
    assert p.read_text() == "design,area,matrix,row,col,value\npublished,1,K,1,1,139.4504\n"


@pytest.mark.parametrize("name, frame, message", [
    ("new_study.csv", pd.DataFrame({"x": [1]}), "no schema"),
    ("gains.csv", _gains().assign(note="x"), "'note': not in the schema"),
    ("gains.csv", _gains().drop(columns="matrix"), "'matrix': missing"),
    ("gains.csv", _gains().assign(area=[0]), "1-based"),
])
def test_write_csv_refuses_what_the_schema_does_not_document(tmp_path, name, frame, message):
    with pytest.raises(schema.SchemaError, match=message):
        artifacts.write_csv(tmp_path / name, frame)
    assert list(tmp_path.iterdir()) == []          # nothing written, not even a temporary file
