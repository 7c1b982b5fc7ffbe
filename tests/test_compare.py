"""The reference comparison fails on a perturbed table, a missing topic and a truncated archive."""
import json
import shutil

import pandas as pd
import pytest

from pipeline import archive, compare, simulate
from pipeline.cases import load_case
from pipeline.design import Design, from_published
from pipeline.model import build_plant
from simcase import stage_inputs, write_short_case

TOL = """
[archive]
atol = 1e-12
rtol = 1e-9
times = [0.0, 0.6, 1.5, 3.0]

[gains]
default = { atol = 1e-12, rtol = 1e-9 }
"""


@pytest.fixture(scope="module")
def fresh(tmp_path_factory):
    """A small artifact folder (tables + archive) and a reference set made from it."""
    root = tmp_path_factory.mktemp("cmp")
    case = load_case(write_short_case(root / "cases"))
    out = root / "fresh" / "short"
    stage_inputs(out, case)
    simulate.run(case, out)
    ref = root / "reference"
    ref.mkdir()
    (ref / "tolerances.toml").write_text(TOL)
    compare.write_reference(root / "fresh", ref, ["short"])
    return root / "fresh", ref


def _copy(fresh, tmp_path):
    dst = tmp_path / "fresh"
    shutil.copytree(fresh, dst)
    return dst


def test_identical_artifacts_pass(fresh):
    out, ref = fresh
    assert (ref / "short" / "gains.csv").exists() and (ref / "short" / compare.DIGEST).exists()
    assert compare.compare_dirs(out, ref) == []
    assert "within tolerance" in compare.format_mismatches([])


def test_perturbed_table_value_fails(fresh, tmp_path):
    out, ref = fresh
    dst = _copy(out, tmp_path)
    g = pd.read_csv(dst / "short" / "gains.csv")
    g.loc[3, "value"] *= 1 + 1e-6            # 1000x the relative tolerance
    g.to_csv(dst / "short" / "gains.csv", index=False, float_format="%.17g")
    rows = compare.compare_dirs(dst, ref)
    assert len(rows) == 1 and rows[0].quantity == "value" and rows[0].where == "row 5"
    text = compare.format_mismatches(rows)
    assert "gains.csv" in text and "1 quantities out of tolerance" in text


def test_perturbation_within_tolerance_passes(fresh, tmp_path):
    out, ref = fresh
    dst = _copy(out, tmp_path)
    g = pd.read_csv(dst / "short" / "gains.csv")
    g["value"] *= 1 + 1e-11
    g.to_csv(dst / "short" / "gains.csv", index=False, float_format="%.17g")
    assert compare.compare_dirs(dst, ref) == []


def test_missing_topic_fails(fresh, tmp_path):
    out, ref = fresh
    dst = _copy(out, tmp_path)
    case = load_case(next((out.parent / "cases").glob("short_*.toml")))
    plant = build_plant(case.system)
    pub = from_published(case.published, plant)
    # Re-write the archive with only two areas' topics kept
    tr = simulate.simulate(plant, pub, case)
    full = archive.list_topics(out / "short" / archive.ARCHIVE_NAME)
    keep = [t for t in full if not t.endswith("area3")]
    original = simulate.Trajectory.area_frame
    assert len(keep) == len(full) - 1

    class TwoAreas:
        design, n_areas = tr.design, 2

        def area_frame(self, i):
            return original(tr, i)

    archive.write_archive(dst / "short" / archive.ARCHIVE_NAME, case, [TwoAreas()])
    rows = compare.compare_dirs(dst, ref)
    assert any(r.quantity == "topic" and r.where == full[-1] and r.fresh == "missing" for r in rows)


def test_truncated_archive_fails(fresh, tmp_path):
    out, ref = fresh
    dst = _copy(out, tmp_path)
    p = dst / "short" / archive.ARCHIVE_NAME
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 2])
    rows = compare.compare_dirs(dst, ref)
    assert len(rows) == 1 and rows[0].quantity == "readable" and "timeseries.mcap" in rows[0].file


def test_missing_file_and_changed_rows_fail(fresh, tmp_path):
    out, ref = fresh
    dst = _copy(out, tmp_path)
    (dst / "short" / "gains.csv").unlink()
    rows = compare.compare_dirs(dst, ref)
    assert [(r.file, r.fresh) for r in rows] == [("short/gains.csv", "missing")]
    g = pd.read_csv(out / "short" / "gains.csv").iloc[:-1]
    g.to_csv(dst / "short" / "gains.csv", index=False)
    assert compare.compare_dirs(dst, ref)[0].quantity == "row count"


def test_digest_is_decoded_values(fresh):
    out, ref = fresh
    d = json.loads((ref / "short" / compare.DIGEST).read_text())
    df = archive.read_topic(out / "short" / archive.ARCHIVE_NAME, "/published/area1")
    assert d["/published/area1"]["count"] == len(df)
    assert d["/published/area1"]["signals"]["df"]["min"] == df["df"].min()


def test_table_rules_for_infinities_and_ignored_columns():
    ref = pd.DataFrame({"k": ["a", "b"], "x": [float("inf"), 1.0], "time_s": [0.1, 0.2]})
    tol = {"default": {"atol": 0.0, "rtol": 1e-6}, "ignore": ["time_s"]}
    same = ref.assign(time_s=[9.0, 9.0])
    assert compare.compare_table(same, ref, "t.csv", tol) == []
    worse = ref.assign(x=[1e300, 1.0])
    assert [m.quantity for m in compare.compare_table(worse, ref, "t.csv", tol)] == ["x"]
    renamed = ref.assign(k=["a", "c"])
    assert [m.reference for m in compare.compare_table(renamed, ref, "t.csv", tol)] == ["b"]
