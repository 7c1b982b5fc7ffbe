"""The reference comparison fails on a perturbed table, a missing topic and a truncated archive."""
import json
import shutil
from pathlib import Path

import pandas as pd
import pytest

from pipeline.simulation import archive
from pipeline.run import compare
from pipeline.run import tolerance
from pipeline.run import comparators
from pipeline.simulation import simulate
from pipeline.paper.cases import load_case
from pipeline.model.design import from_published
from pipeline.model.plant import build_plant
from simcase import stage_inputs, write_manifest, write_short_case
from pipeline.infra.errors import InputError

TOL = """
[archive]
atol = 1e-12
rtol = 1e-9
window = 100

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
    write_manifest(root / "fresh")
    compare.write_reference(root / "fresh", ref, allow_dirty=True)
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
    assert any(r.quantity == "readable" and "timeseries.mcap" in r.file for r in rows), rows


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
    assert d["/published/area1"]["signals"]["df"]["min"][0] == float(f"{df['df'].iloc[:100].min():.8g}")
    assert len(d["/published/area1"]["signals"]["df"]["max"]) == -(-len(df) // 100)


def test_table_rules_for_infinities_and_ignored_columns():
    ref = pd.DataFrame({"k": ["a", "b"], "x": [float("inf"), 1.0], "time_s": [0.1, 0.2]})
    tol = {"default": {"atol": 0.0, "rtol": 1e-6}, "ignore": ["time_s"]}
    same = ref.assign(time_s=[9.0, 9.0])
    assert comparators.compare_table(same, ref, "t.csv", tol) == []
    worse = ref.assign(x=[1e300, 1.0])
    assert [m.quantity for m in comparators.compare_table(worse, ref, "t.csv", tol)] == ["x"]
    renamed = ref.assign(k=["a", "c"])
    assert [m.reference for m in comparators.compare_table(renamed, ref, "t.csv", tol)] == ["b"]



def test_tidy_table_rows_get_the_tolerance_of_what_they_hold():
    """``by`` + ``rows``: in a tidy table (one value column, a column saying what each row is), each kind
    of row has its own tolerance; a column of ``columns`` keeps its own; unknown kinds the default."""
    ref = pd.DataFrame({"metric": ["t_star", "hinf", "other"], "value": [-0.48, 7.38, 1.0]})
    tol = {"default": {"atol": 0.0, "rtol": 1e-6}, "by": "metric",
           "rows": {"t_star": {"atol": 0.0, "rtol": 0.02}, "hinf": {"atol": 0.0, "rtol": 1e-3}}}
    ok = ref.assign(value=[-0.483, 7.381, 1.0])
    assert comparators.compare_table(ok, ref, "f.csv", tol) == []
    bad = ref.assign(value=[-0.483, 7.40, 1.00001])
    assert [m.where for m in comparators.compare_table(bad, ref, "f.csv", tol)] == ["row 3", "row 4"]
    own = dict(tol, columns={"value": {"atol": 0.0, "rtol": 0.1}})
    assert comparators.compare_table(bad, ref, "f.csv", own) == []


def test_json_keys_and_archive_signals_have_their_own_tolerances():
    sec = {"atol": 0.0, "rtol": 1e-6, "keys": {"point": {"atol": 0.0, "rtol": 0.05}}}
    ref = {"point": {"P": [[1.0, 2.0]]}, "rho_K": [3.0]}
    moved = {"point": {"P": [[1.01, 2.0]]}, "rho_K": [3.0]}
    assert comparators.compare_json(moved, ref, "c.json", sec) == []
    assert [m.where for m in comparators.compare_json(moved | {"rho_K": [3.01]}, ref, "c.json", sec)] == ["/rho_K[0]"]
    dig = {"t": {"count": 2, "window": 1, "signals": {"df": {"max": [1e-3, 2e-3]}, "u": {"max": [0.1, 0.2]}}}}
    fresh = {"t": {"count": 2, "window": 1, "signals": {"df": {"max": [1.01e-3, 2e-3]}, "u": {"max": [0.1, 0.2]}}}}
    tol = {"atol": 0.0, "rtol": 1e-6, "signals": {"df": {"atol": 2e-5, "rtol": 0.0}}}
    assert comparators.compare_digest(fresh, dig, "a.mcap", tol) == []
    fresh["t"]["signals"]["u"]["max"][0] = 0.1001
    assert [m.quantity for m in comparators.compare_digest(fresh, dig, "a.mcap", tol)] == ["u max samples 0-0"]


def test_a_by_column_that_is_not_a_name_is_refused(tmp_path):
    from pipeline.infra.errors import InputError

    f = tmp_path / "tolerances.toml"
    f.write_text('[formulations]\nby = 3\n')
    with pytest.raises(InputError, match="formulations.by"):
        tolerance.load_tolerances(f)


# --------------------------------------------------------------------------- issue 11 item 7: the whole gate

def test_ten_percent_change_to_one_sample_is_caught_between_any_fixed_times(fresh):
    out, _ = fresh
    df = archive.read_topic(out / "short" / archive.ARCHIVE_NAME, "/published/area2")
    tol = {"atol": 1e-7, "rtol": 1e-3}           # the committed [archive] tolerance
    ref = {"t": comparators.digest_frame(df, 100)}
    k = 157                                       # inside a window, far from its edges
    assert abs(df["df"].iloc[k]) > 1e-5
    bad = df.copy()
    bad.loc[k, "df"] *= 1.10
    rows = comparators.compare_digest({"t": comparators.digest_frame(bad, 100)}, ref, "a.mcap", tol)
    assert rows and all("df" in r.quantity and "100-199" in r.quantity for r in rows)


def test_new_table_is_picked_up_and_compared_with_the_default_tolerance(fresh, tmp_path):
    out, ref = fresh
    src, r2 = _copy(out, tmp_path), tmp_path / "ref2"
    r2.mkdir()
    (r2 / "tolerances.toml").write_text(TOL + "\n[default]\ndefault = { atol = 0.0, rtol = 1e-6 }\n")
    pd.DataFrame({"gamma": [1.0, 2.0], "value": [0.5, 0.25]}).to_csv(src / "short" / "sensitivity.csv", index=False)
    write_manifest(src)                       # as the stage that writes it records it
    written = compare.write_reference(src, r2, allow_dirty=True)
    assert r2 / "short" / "sensitivity.csv" in written
    assert compare.compare_dirs(src, r2) == []
    pd.DataFrame({"gamma": [1.0, 2.0], "value": [0.5, 0.2501]}).to_csv(src / "short" / "sensitivity.csv",
                                                                        index=False)
    rows = compare.compare_dirs(src, r2)
    assert [(r.file, r.quantity) for r in rows] == [("short/sensitivity.csv", "value")]


def test_reference_drops_large_archives_keeps_digests_and_removes_files_no_longer_written(fresh, tmp_path):
    out, _ = fresh
    src, r2 = _copy(out, tmp_path), tmp_path / "ref2"
    r2.mkdir()
    (r2 / "tolerances.toml").write_text(TOL)
    (r2 / "short").mkdir()
    (r2 / "short" / "old_table.csv").write_text("a\n1\n")      # written by an earlier `reference` ...
    write_manifest(r2)                                           # ... so its manifest lists it
    (r2 / "short" / "my_notes.txt").write_text("mine")           # put there by hand: never removed
    compare.write_reference(src, r2, allow_dirty=True)
    size = (src / "short" / archive.ARCHIVE_NAME).stat().st_size
    assert (r2 / "short" / archive.ARCHIVE_NAME).exists() == (size < compare.ARCHIVE_COPY_LIMIT)
    assert (r2 / "short" / compare.DIGEST).exists() and not (r2 / "short" / "old_table.csv").exists()
    assert (r2 / "tolerances.toml").exists() and (r2 / "short" / "my_notes.txt").read_text() == "mine"


REPORT = """# Report
<!-- volatile -->
Run on 2026-12-14 in 38.5 s, git commit 89be25f.
<!-- /volatile -->
C12 reproduced: t* = -0.166, 3 areas, gamma = 7.5.
"""


def test_report_volatile_blocks_are_masked_and_numbers_compared():
    tol = {"atol": 1e-6, "rtol": 1e-3}
    other_run = REPORT.replace("2026-12-14 in 38.5 s, git commit 89be25f", "2027-01-01 in 12.0 s, git commit abc")
    assert comparators.compare_text(other_run, REPORT, "report.md", tol) == []
    assert [r.quantity for r in comparators.compare_text(REPORT.replace("-0.166", "-0.183"), REPORT, "r", tol)] == ["number"]
    assert comparators.compare_text(REPORT.replace("-0.166", "-0.167"), REPORT, "r", tol) == []  # last digit rounding
    assert [r.quantity for r in comparators.compare_text(REPORT.replace("C12", "C13"), REPORT, "r", tol)] == ["text"]
    assert [r.quantity for r in comparators.compare_text(REPORT.replace("reproduced", "not reproduced"), REPORT, "r",
                                                     tol)] == ["text"]
    html = "<p>x</p>\n" + REPORT.replace("\n", "\n<br>\n")
    assert comparators.compare_text(html.replace("38.5", "40.1"), html, "report.html", tol) == []


def test_certificate_numeric_fields_within_tolerance_times_ignored():
    sec = {"atol": 1e-6, "rtol": 1e-3, "ignore": ["*time*", "provenance"]}
    ref = {"t_star": -0.166, "certified": True, "status": "optimal", "solve_time_s": 0.2,
           "attempts": [{"wall_time": 0.1, "t": -0.16}], "provenance": {"git_commit": "a"}}
    same = json.loads(json.dumps(ref)) | {"solve_time_s": 9.0, "provenance": {"git_commit": "b"}}
    same["attempts"][0]["wall_time"] = 5.0
    assert comparators.compare_json(same, ref, "certificate_integrated.json", sec) == []
    moved = json.loads(json.dumps(ref))
    moved["attempts"][0]["t"] = -0.17
    assert [r.where for r in comparators.compare_json(moved, ref, "c", sec)] == ["/attempts[0]/t"]
    assert [r.where for r in comparators.compare_json(ref | {"certified": False}, ref, "c", sec)] == ["/certified"]


def test_png_changed_or_deleted_fails(tmp_path):
    import numpy as np

    img = np.full((200, 300, 4), 255, dtype=np.uint8)
    img[100, :, :3] = 0                                   # a curve
    ref, new = tmp_path / "ref.png", tmp_path / "new.png"
    ref.write_bytes(comparators.png_bytes_of(img))
    sec = {"channel_threshold": 64, "max_fraction": 2e-4}
    new.write_bytes(comparators.png_bytes_of(img))
    assert comparators.compare_png(new, ref, "f.png", sec) == []
    moved = img.copy()
    moved[100, :, :3], moved[104, :, :3] = 255, 0         # the curve moved by 4 px
    new.write_bytes(comparators.png_bytes_of(moved))
    assert "pixels off by > 64" in [r.quantity for r in comparators.compare_png(new, ref, "f.png", sec)]
    faint = img.copy()
    faint[100, :150, :3] = 30                             # anti-aliasing-size change: passes
    new.write_bytes(comparators.png_bytes_of(faint))
    assert comparators.compare_png(new, ref, "f.png", sec) == []
    refdir, freshdir = tmp_path / "r", tmp_path / "f"
    (refdir / "c" / "figures").mkdir(parents=True)
    (freshdir / "c").mkdir(parents=True)
    (refdir / "tolerances.toml").write_text("[png]\nchannel_threshold = 64\nmax_fraction = 2e-4\n")
    (refdir / "c" / "figures" / "fig3.png").write_bytes(ref.read_bytes())
    assert [(r.file, r.fresh) for r in compare.compare_dirs(freshdir, refdir)] == [("c/figures/fig3.png", "missing"),
                                                                                  ("manifest.json", "")]
    # identical bytes skip the decode but not the readability check: the same corrupt PNG
    # (a flipped byte inside its image data, CRC now wrong) on both sides is still a mismatch
    bad = bytearray(ref.read_bytes())
    bad[len(bad) // 2] ^= 0xFF
    ref.write_bytes(bytes(bad))
    new.write_bytes(bytes(bad))
    assert [r.quantity for r in comparators.compare_png(new, ref, "f.png", sec)] == ["readable"]


def test_svg_data_change_fails_but_renumbered_ids_pass():
    svg = '<path clip-path="url(#p0123456789)" d="M 10.5 20.25 L 30.5 40.75"/>\n<clipPath id="p0123456789"/>\n'
    tol = {"atol": 1e-2, "rtol": 1e-3}
    assert comparators.compare_text(svg.replace("0123456789", "abcdef0123"), svg, "f.svg", tol) == []
    assert [r.quantity for r in comparators.compare_text(svg.replace("40.75", "44.75"), svg, "f.svg", tol)] == ["number"]


def test_full_run_reference_round_trip_and_each_kind_caught(pipeline_run, tmp_path):
    """The session's run as a reference set: identical passes; one deliberate change per kind fails."""
    out = pipeline_run.out
    ref = tmp_path / "ref"
    ref.mkdir()
    shutil.copy(compare.ROOT_TOLERANCES, ref / "tolerances.toml")
    compare.write_reference(out, ref, allow_dirty=True)
    names = {str(p.relative_to(ref)) for p in ref.rglob("*") if p.is_file()}
    for must in ("claims.csv", "report.md", "manifest.json", "case1/synthesis_gains.csv", "case1/findings.md",
                 "case1/certificate_integrated.json", "case2/timeseries_digest.json"):
        assert must in names, must
    assert any(n.startswith("case1/figures/") and n.endswith(".png") for n in names)
    assert "case1/timeseries.mcap" not in names          # 11 MB: digest only
    rows = compare.compare_dirs(out, ref)
    assert rows == [], compare.format_mismatches(rows)
    tol = tolerance.load_tolerances(ref / "tolerances.toml")
    png = next((ref / "case1" / "figures").glob("*.png"))
    from PIL import Image
    import numpy as np
    a = np.asarray(Image.open(png).convert("RGBA")).copy()
    a[a.shape[0] // 3: a.shape[0] // 3 + 40, 100:400, :3] = 0       # a changed region of the figure
    changed = {"case1/synthesis_gains.csv": lambda t: t.replace("1", "2", 40),
               "case1/findings.md": lambda t: t.replace("dimension 1", "dimension 2"),
               "case1/certificate_integrated.json": lambda t: t.replace('"certified": true', '"certified": false'),
               "report.md": lambda t: t.replace("reproduced", "not reproduced", 1),
               "claims.csv": lambda t: t.replace("not reproduced", "reproduced", 1)}
    for rel, edit in changed.items():
        text = (ref / rel).read_text()
        assert edit(text) != text, rel
        fake = tmp_path / ("x" + Path(rel).suffix)
        fake.write_text(edit(text))
        assert compare.compare_file(fake, ref / rel, rel, tol), rel
    fake = tmp_path / "x.png"
    fake.write_bytes(comparators.png_bytes_of(a))
    assert compare.compare_file(fake, png, png.name, tol)


@pytest.mark.slow
def test_digest_sensitivity_to_one_sample_changed_by_ten_percent(pipeline_run):
    """Exhaustive-ish: random single samples of every topic's main signals, each changed by 10 %."""
    import numpy as np

    path = pipeline_run.out / "case1" / archive.ARCHIVE_NAME
    tol = tolerance.load_tolerances(compare.ROOT_TOLERANCES)["archive"]
    rng = np.random.default_rng(0)
    tried = caught = skipped = 0
    for topic in archive.list_topics(path):
        df = archive.read_topic(path, topic)
        ref = {"t": comparators.digest_frame(df, tol["window"])}
        for col in ("df", "dPtie", "u", "ACE", "df_err"):
            # the signal's own tolerance (fitted to the spread across floating-point paths, issue 20)
            st = tol.get("signals", {}).get(col, {})
            atol, rtol = st.get("atol", tol["atol"]), st.get("rtol", tol["rtol"])
            for k in rng.integers(0, len(df), 50):
                v = abs(df[col].iloc[k])
                if 0.1 * v <= atol + rtol * v:
                    skipped += 1                  # within the signal's tolerance: a pointwise compare passes it too
                    continue
                bad = df.copy()
                bad.loc[k, col] *= 1.10
                tried += 1
                caught += bool(comparators.compare_digest({"t": comparators.digest_frame(bad, tol["window"])}, ref, "a", tol))
    print(f"\n10 % single-sample changes caught by the digest: {caught}/{tried} "
          f"({skipped} within the signal's tolerance, not tried)")
    # a miss is a sample in the window of a load step, whose jump (kinked response) hides it
    assert tried > 500 and caught / tried >= 0.99


def test_text_cells_compare_their_words_exactly_and_their_numbers_within_tolerance():
    """A reason quotes a margin ("recomputed margin 4.576e+01" on one path, "4.620e+01" on another): the
    words must match, the number is held to the column's tolerance; a changed verdict word never passes."""
    ref = pd.DataFrame({"k": ["a"], "reason": ["observer_left_3: recomputed margin 4.576e+01 > -5.0e-05"]})
    tol = {"default": {"atol": 0.0, "rtol": 1e-6}, "columns": {"reason": {"atol": 0.0, "rtol": 0.02}}}
    near = ref.assign(reason=["observer_left_3: recomputed margin 4.620e+01 > -5.0e-05"])
    assert comparators.compare_table(near, ref, "t.csv", tol) == []
    far = ref.assign(reason=["observer_left_3: recomputed margin 5.620e+01 > -5.0e-05"])
    assert [m.quantity for m in comparators.compare_table(far, ref, "t.csv", tol)] == ["reason"]
    word = ref.assign(reason=["observer_right_3: recomputed margin 4.576e+01 > -5.0e-05"])
    assert [m.quantity for m in comparators.compare_table(word, ref, "t.csv", tol)] == ["reason"]
    sec = {"atol": 0.0, "rtol": 1e-6, "keys": {"why": {"atol": 0.0, "rtol": 0.02}}}
    assert comparators.compare_json({"why": "t* = 2.688e-07"}, {"why": "t* = 2.689e-07"}, "c.json", sec) == []
    assert comparators.compare_json({"why": "holds"}, {"why": "fails"}, "c.json", sec) != []


def test_equivalent_words_and_svgs_compared_through_their_png(tmp_path):
    """tolerances.toml's ``equivalent``: a status word of the same class passes, another word does not;
    an SVG with a PNG twin and ``via = "png"`` must only be a readable SVG (its PNG is compared)."""
    eq = [["optimal", "optimal_inaccurate"]]
    assert comparators.text_within("t* -0.4 optimal_inaccurate", "t* -0.4 optimal", 0.0, 0.0, eq)
    assert not comparators.text_within("t* -0.4 solver_error", "t* -0.4 optimal", 0.0, 0.0, eq)
    assert not comparators.text_within("t* -0.4 optimal_inaccurate", "t* -0.4 optimal", 0.0, 0.0)
    ref, fresh = tmp_path / "ref", tmp_path / "fresh"
    for d in (ref, fresh):
        (d / "f").mkdir(parents=True)
        (d / "f" / "fig.png").write_bytes(b"png")
    (ref / "f" / "fig.svg").write_text('<svg xmlns="http://www.w3.org/2000/svg"><path d="M 0 0 L 1 1"/></svg>')
    (fresh / "f" / "fig.svg").write_text('<svg xmlns="http://www.w3.org/2000/svg"><path d="M 0 0 L 1 1 L 2 2"/></svg>')
    tol = {"svg": {"via": "png", "atol": 0.0, "rtol": 0.0}}
    assert compare.compare_file(fresh / "f" / "fig.svg", ref / "f" / "fig.svg", "f/fig.svg", tol) == []
    (fresh / "f" / "fig.svg").write_text("<svg><path d=")
    assert compare.compare_file(fresh / "f" / "fig.svg", ref / "f" / "fig.svg", "f/fig.svg", tol) != []
    assert compare.compare_file(fresh / "f" / "fig.svg", ref / "f" / "fig.svg", "f/fig.svg", {"svg": {}}) != []


def test_a_sampled_table_may_have_at_most_max_rows_off_rows_that_differ():
    ref = pd.DataFrame({"draw": [0, 1, 2], "settling": [10.0, 299.5, 12.0]})
    tol = {"default": {"atol": 0.0, "rtol": 1e-6}, "max_rows_off": 1}
    one = ref.assign(settling=[10.0, float("inf"), 12.0])
    assert comparators.compare_table(one, ref, "d.csv", tol) == []
    two = ref.assign(settling=[11.0, float("inf"), 12.0])
    assert len(comparators.compare_table(two, ref, "d.csv", tol)) == 2
    assert comparators.compare_table(one, ref, "d.csv", dict(tol, max_rows_off=0)) != []


# --------------------------------------------------------------------------- a reference made by HEAD (issue 28 item 3)

HEAD = {"git_commit": "a" * 40, "git_dirty": False}


@pytest.mark.parametrize("run, head, why", [
    ({"git_commit": "a" * 40, "git_dirty": True}, HEAD, "uncommitted changes"),
    ({}, HEAD, "does not say its tree was clean"),
    ({"git_commit": "b" * 40, "git_dirty": False}, HEAD, "made at commit bbbbbbbbbbbb"),
    ({"git_commit": "a" * 40, "git_dirty": False}, {"git_commit": "a" * 40, "git_dirty": True}, "checkout has"),
])
def test_a_run_from_other_code_may_not_become_the_reference(run, head, why):
    assert why in compare.source_problem(run, head)


def test_a_clean_run_at_the_checkouts_commit_may():
    assert compare.source_problem(dict(HEAD), dict(HEAD)) is None


def test_write_reference_refuses_a_dirty_run_unless_told(fresh, tmp_path):
    out, _ = fresh
    src, r2 = _copy(out, tmp_path), tmp_path / "ref2"
    r2.mkdir()
    (r2 / "tolerances.toml").write_text(TOL)
    m = json.loads((src / "manifest.json").read_text())
    m["provenance"] = {"git_commit": "0" * 40, "git_dirty": True}
    (src / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(InputError, match="uncommitted changes.*--allow-dirty"):
        compare.write_reference(src, r2)
    assert sorted(p.name for p in r2.iterdir()) == ["tolerances.toml"]          # nothing written
    compare.write_reference(src, r2, allow_dirty=True)
    assert json.loads((r2 / "manifest.json").read_text())["provenance"]["git_dirty"] is True   # the record


def test_stale_stages_names_the_stage_and_the_file(tmp_path):
    """A reference stage whose recorded code hashes are the checkout's is current; one changed hash,
    one file the stage no longer reads, one it reads that the record lacks: each makes it stale."""
    from pipeline.infra.artifacts import sha256
    from pipeline.infra.paths import REPO
    from pipeline.run.codedeps import code_deps
    from pipeline.run.stages import LOCK

    now = {str(p.relative_to(REPO)): sha256(p) for p in [*code_deps("verify.audit"), LOCK]}
    first = sorted(k for k in now if k.startswith("pipeline/"))[0]
    stages = {"case1/audit": {"key": "k", "outputs": {}, "inputs": dict(now, **{"field:case1.name": "x"})},
              "case2/audit": {"key": "k", "outputs": {}, "inputs": dict(now, **{first: "0" * 64})},
              "report": {"key": "k", "outputs": {}, "inputs": {"pipeline/report.py": "0" * 64}},
              "case1/readings": {"key": "k", "outputs": {}, "inputs": {}}}
    (tmp_path / "manifest.json").write_text(json.dumps({"version": 1, "stages": stages}))
    stale = compare.stale_stages(tmp_path)
    assert "case1/audit" not in stale
    assert stale["case2/audit"] == [first]
    assert "pipeline/report.py" in stale["report"] and "pipeline/report/document.py" in stale["report"]
    assert "pipeline/verify/readings.py" in stale["case1/readings"]


# --------------------------------------------------------------------------- fixed rows (issue 28 item 5)

REF = Path(__file__).resolve().parents[2] / "artifacts" / "reference"


def _section(name):
    return tolerance.section(tolerance.load_tolerances(REF / tolerance.TOLERANCES), name)


def _planted(name: str, design: str, where: dict, factor: float = 1.01) -> pd.DataFrame:
    """The reference's own table with one value of one design's row scaled by ``factor``."""
    ref = pd.read_csv(REF / "case1" / name)
    fresh = ref.copy()
    m = (fresh["design"] == design)
    for col, val in where.items():
        m &= fresh[col] == val
    i = fresh.index[m][0]
    fresh.loc[i, "value"] = fresh.loc[i, "value"] * factor
    return fresh, ref


@pytest.mark.parametrize("name, where", [
    ("metrics.csv", {"signal": "df", "metric": "peak", "area": 1}),
    ("metrics.csv", {"signal": "dPtie", "metric": "itae", "area": 2}),
    ("gains.csv", {"matrix": "K", "area": 1}),
    ("gains.csv", {"matrix": "L1", "area": 3}),
])
def test_a_one_percent_change_of_a_printed_gains_row_fails(name, where):
    """The printed gains (a fixed input) and their exact simulation are compared tightly, whatever
    the design spread of the same quantity: a 1 % change in one value is a mismatch."""
    fresh, ref = _planted(name, "published", where)
    assert comparators.compare_table(ref, ref, name, _section(name)) == []
    rows = comparators.compare_table(fresh, ref, name, _section(name))
    assert [r.quantity for r in rows] == ["value"], rows


def test_a_designs_row_keeps_its_measured_spread():
    """A synthesised design's peak moves with the floating-point path (the design layer): 1 % is within
    its measured spread; issue 28's downstream layer (re-simulating the reference's own gains) is
    what would catch it, and is not built."""
    fresh, ref = _planted("metrics.csv", "integrated", {"signal": "df", "metric": "peak", "area": 1})
    assert comparators.compare_table(fresh, ref, "metrics.csv", _section("metrics.csv")) == []


def test_fixed_needs_its_four_keys(tmp_path):
    base = '["gains.csv"]\ndefault = { atol = 0.0, rtol = 0.0 }\n'
    for bad, what in [('fixed = { by = "design", values = ["published"], atol = 0.0 }', "fixed.rtol"),
                      ('fixed = { by = "design", values = [], atol = 0.0, rtol = 0.0 }', "fixed.values"),
                      ('fixed = { by = "design", values = ["published"], atol = 0.0, rtol = 0.0, rtoll = 1 }', "rtoll"),
                      ('fixed = 5', "gains.csv.fixed")]:
        (tmp_path / "tolerances.toml").write_text(base + bad + "\n")
        with pytest.raises(InputError, match=what.replace(".", r"\.")):
            tolerance.load_tolerances(tmp_path / "tolerances.toml")
