"""bench/spread.py: the fit behind tolerances.toml covers every measured entry, and the sections it
writes are tolerances compare reads and applies."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))

import spread  # noqa: E402


from pipeline.run import tolerance

from pipeline.run import comparators


def test_fit_covers_every_entry_and_sends_loose_mid_size_entries_to_the_absolute_part():
    rng = np.random.default_rng(5)
    ref = np.concatenate([rng.uniform(50, 100, 40), rng.uniform(0.05, 0.1, 20), [0.0]])
    d = np.concatenate([ref[:40] * 1e-3, ref[40:60] * 0.9, [1e-9]])     # mid-size entries change 90 %
    atol, rtol = spread.fit(ref, d)
    assert np.all(d <= atol + rtol * ref + 1e-15)
    assert rtol < 0.01          # not ~0.9: the mid-size entries are covered by atol (<= 0.09)
    assert atol <= 0.1


def test_generated_sections_parse_and_pass_the_data_they_were_fitted_on(tmp_path):
    t = pd.DataFrame([
        {"file": "gains.csv", "column": "value", "group": "K", "n": 2, "max_abs": 1e-3, "max_rel": 1e-3,
         "atol_fit": 1e-6, "rtol_fit": 1e-3, "text_differ": 0, "where": ""},
        {"file": "gains.csv", "column": "value", "group": "L1", "n": 2, "max_abs": 0.1, "max_rel": 0.01,
         "atol_fit": 0.05, "rtol_fit": 0.01, "text_differ": 0, "where": ""},
        {"file": "fig.png", "column": "(pixels)", "group": "", "n": 1, "max_abs": 0.2, "max_rel": 1e-3,
         "atol_fit": np.nan, "rtol_fit": np.nan, "text_differ": 0, "where": ""}])
    t["paths"] = "default vs other"
    f = tmp_path / "tolerances.toml"
    f.write_text(spread.toml_sections(t))
    tol = tolerance.load_tolerances(f)
    sec = tolerance.section(tol, "gains.csv")
    assert sec["by"] == "matrix" and sec["rows"]["L1"]["rtol"] >= 3 * 0.01
    assert tol["fig.png"]["max_fraction"] >= 3e-3 and tol["fig.png"]["max_mean_difference"] >= 1.0
    ref = pd.DataFrame({"design": ["a", "a"], "area": [1, 1], "matrix": ["K", "L1"], "row": [1, 1], "col": [1, 1],
                        "value": [2.0, 10.0]})
    moved = ref.assign(value=[2.0 * (1 + 1e-3), 10.0 * 1.01 + 0.05])
    assert comparators.compare_table(moved, ref, "gains.csv", sec) == []
    assert comparators.compare_table(ref.assign(value=[2.0 * 1.01, 10.0]), ref, "gains.csv", sec) != []
