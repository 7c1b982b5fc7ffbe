"""Issue 30: hostile inputs, round 3. Every refusal is ONE ``error:`` line naming the flag or file,
the field and the problem, a non-zero exit, no traceback, and nothing written or half-written.

Each test failed on the code before the fix (a file overwritten, a value accepted, a crash, a
folder left behind). Nothing here regenerates: ``stages.run_all`` is replaced by a stub, so a
refusal is seen to come before the regeneration, and no test needs the session's full run.
"""
from __future__ import annotations

import json
import os
import shutil
import socket
import subprocess
import sys
import tempfile
from pathlib import Path

import pandas as pd
import pytest

from conftest import one_error_line as _one_error_line
from conftest import CASES, ROOT
from conftest import run_cli as _run
from pipeline import cli
from pipeline.infra.errors import EXIT_INPUT, InputError
from pipeline.run import comparators, compare, stages, tolerance

MISMATCH_HEADER = "file,where,quantity,fresh,reference,limit"


def _no_run(monkeypatch):
    """Regenerating (or refreshing the reference) at all is a failure: every refusal comes first."""
    def fail(*a, **k):
        raise AssertionError("regenerated before refusing")

    monkeypatch.setattr(stages, "run_all", fail)
    monkeypatch.setattr(compare, "write_reference", fail)


def _empty_run(monkeypatch, seen=None):
    """A stub regeneration that writes nothing into its folder (every reference file is then missing)."""
    def run(cases, out, **k):
        Path(out).mkdir(parents=True, exist_ok=True)
        if seen is not None:
            seen.append(Path(out))
        return 0

    monkeypatch.setattr(stages, "run_all", run)


def _small_reference(tmp_path: Path, tol: str = "[default]\natol = 1e-12\nrtol = 1e-9\n") -> Path:
    """A reference folder with a few files (a section must name one of them) and its tolerance file."""
    ref = tmp_path / "reference"
    (ref / "case1" / "figures").mkdir(parents=True)
    pd.DataFrame({"design": ["a"], "matrix": ["K"], "value": [1.0]}).to_csv(ref / "case1" / "gains.csv", index=False)
    pd.DataFrame({"metric": ["peak"], "value": [0.5]}).to_csv(ref / "case1" / "metrics.csv", index=False)
    (ref / "case1" / "certificate_integrated.json").write_text('{"point": {"P": [1.0]}}\n')
    (ref / "case1" / "figures" / "fig3_eigenvalues.png").write_bytes(b"not read here")
    (ref / "claims.csv").write_text("claim,verdict\nc1,holds\n")
    (ref / "report.md").write_text("# report\n")
    (ref / "tolerances.toml").write_text(tol)
    return ref


def _state(p: Path):
    """What is at ``p``: bytes of a file, the target of a link, a folder marker, or None."""
    if p.is_symlink():
        return ("link", os.readlink(p))
    if p.is_dir():
        return ("dir", sorted(x.name for x in p.iterdir()))
    return p.read_bytes() if p.exists() else None


# --------------------------------------------------------------------------- 1. --mismatches writes anywhere

def _victim(kind: str, tmp_path: Path, ref: Path, cases: Path) -> Path:
    if kind == "reference-file":
        return ref / "claims.csv"
    if kind == "reference-new-file":
        return ref / "case1" / "mismatches.csv"
    if kind == "committed-ledger":
        return stages.REFERENCE / "claims.csv"
    if kind == "committed-reference-new":
        return stages.REFERENCE / "compare_mismatches.csv"
    if kind == "case-file":
        return cases / "case1.toml"
    if kind == "cases-folder-new":
        return cases / "mismatches.csv"
    if kind == "paper_cases-new":
        return CASES / "mismatches.csv"
    if kind.startswith("source:"):
        return ROOT / kind.split(":", 1)[1]
    if kind == "other-csv":
        p = tmp_path / "notes.csv"
        p.write_text("name,value\na,1\n")
        return p
    if kind == "header-prefix":               # the mismatch header plus a column: not ours
        p = tmp_path / "m.csv"
        p.write_text(MISMATCH_HEADER + ",extra\n")
        return p
    if kind == "text-file":
        p = tmp_path / "notes.txt"
        p.write_text("my notes\n")
        return p
    if kind == "empty-file":
        p = tmp_path / "empty.csv"
        p.write_text("")
        return p
    if kind == "folder":
        p = tmp_path / "somefolder"
        p.mkdir()
        return p
    if kind == "symlink-to-list":
        target = tmp_path / "real.csv"
        target.write_text(MISMATCH_HEADER + "\n")
        p = tmp_path / "link.csv"
        p.symlink_to(target)
        return p
    raise AssertionError(kind)


@pytest.mark.parametrize("kind", [
    "reference-file", "reference-new-file", "committed-ledger", "committed-reference-new", "case-file",
    "cases-folder-new", "paper_cases-new", "source:pipeline/run/compare_mismatches.csv",
    "source:tests/mismatches.csv", "source:bench/mismatches.csv", "source:Makefile", "source:README.md",
    "source:pyproject.toml", "other-csv", "header-prefix", "text-file", "empty-file", "folder",
    "symlink-to-list"])
def test_mismatch_list_is_refused_where_it_would_replace_a_file_not_its_own(capsys, monkeypatch, tmp_path,
                                                                             cases, kind):
    """`compare --mismatches artifacts/reference/claims.csv` replaced the committed ledger."""
    ref = _small_reference(tmp_path)
    victim = _victim(kind, tmp_path, ref, cases)
    before = _state(victim)
    _no_run(monkeypatch)
    rc, _, err = _run(capsys, "compare", "--cases", cases, "--reference", ref, "--mismatches", victim)
    assert rc == EXIT_INPUT and "--mismatches" in _one_error_line(err)
    assert _state(victim) == before
    if kind == "symlink-to-list":
        assert (tmp_path / "real.csv").read_text() == MISMATCH_HEADER + "\n"


@pytest.mark.parametrize("where", ["same-folder", "new-subfolder", "relative"])
def test_a_previous_mismatch_list_is_replaced_and_nothing_else_is(capsys, monkeypatch, tmp_path, where):
    ref = _small_reference(tmp_path)
    _empty_run(monkeypatch)
    target = {"same-folder": tmp_path / "m.csv", "new-subfolder": tmp_path / "new" / "deeper" / "m.csv",
              "relative": Path("m.csv")}[where]
    monkeypatch.chdir(tmp_path)
    for _ in range(2):                            # written, then replaced: it is the tool's own list
        rc, out, err = _run(capsys, "compare", "--reference", ref, "--mismatches", target)
        assert rc == 1, err
        written = (tmp_path / target) if not target.is_absolute() else target
        assert written.read_text().splitlines()[0] == MISMATCH_HEADER
    # the same name holding something else: refused, untouched
    written.write_text("file,where\nmy,data\n")
    rc, _, err = _run(capsys, "compare", "--reference", ref, "--mismatches", target)
    assert rc == EXIT_INPUT and "--mismatches" in _one_error_line(err) and "mismatch list" in err
    assert written.read_text() == "file,where\nmy,data\n"


@pytest.mark.parametrize("planted", ["other-csv", "symlink", "folder"])
def test_a_file_put_at_the_mismatch_path_during_the_run_is_not_replaced(capsys, monkeypatch, tmp_path, planted):
    """The path is checked before the regeneration and again when the list is written (minutes later)."""
    ref = _small_reference(tmp_path)
    target = tmp_path / "m.csv"
    mine = tmp_path / "mine.csv"
    mine.write_text("name,value\na,1\n")

    def run(cases, out, **k):
        Path(out).mkdir(parents=True)
        if planted == "other-csv":
            target.write_text("name,value\na,1\n")
        elif planted == "symlink":
            target.symlink_to(mine)
        else:
            target.mkdir()
        return 0

    monkeypatch.setattr(stages, "run_all", run)
    before = _state(mine)
    rc, _, err = _run(capsys, "compare", "--reference", ref, "--mismatches", target)
    assert rc == EXIT_INPUT and "--mismatches" in _one_error_line(err)
    assert _state(mine) == before
    assert planted != "other-csv" or target.read_text() == "name,value\na,1\n"


@pytest.mark.parametrize("where", ["reference", "committed", "cases", "source"])
def test_write_mismatch_list_itself_is_confined(tmp_path, cases, where):
    ref = _small_reference(tmp_path)
    dest = {"reference": ref / "m.csv", "committed": stages.REFERENCE / "m.csv", "cases": cases / "m.csv",
            "source": ROOT / "pipeline" / "m.csv"}[where]
    rows = [tolerance.Mismatch("a.csv", "row 2", "x", "1", "2", "0.1")]
    with pytest.raises(InputError, match="--mismatches"):
        compare.write_mismatch_list(dest, rows, reference=ref, cases=cases)
    assert not dest.exists()
    ok = compare.write_mismatch_list(tmp_path / "out" / "m.csv", rows, reference=ref, cases=cases)
    assert pd.read_csv(ok).to_dict("records") == [{"file": "a.csv", "where": "row 2", "quantity": "x", "fresh": 1,
                                                   "reference": 2, "limit": 0.1}]


# --------------------------------------------------------------------------- 2. --wait nan / -inf / negative

@pytest.mark.parametrize("argv", [["--wait", "nan"], ["--wait", "NaN"], ["--wait", "inf"], ["--wait", "1e400"],
                                  ["--wait", "-inf"], ["--wait", "-1"], ["--wait", "-0.5"], ["--wait", "-1e3"],
                                  ["--wait=-1"], ["--wait=nan"], ["--wait", "-nan"], ["--wait", "abc"],
                                  ["--wait", ""]])
def test_wait_must_be_a_finite_number_of_seconds_at_least_zero(capsys, monkeypatch, tmp_path, argv):
    """`--wait nan` waited forever on a held lock; `--wait -inf` was read as an option."""
    _no_run(monkeypatch)
    out = tmp_path / "out"
    rc, _, err = _run(capsys, "reproduce", "--out", out, "--dry-run", *argv)
    line = _one_error_line(err)
    assert rc == EXIT_INPUT and "--wait" in line
    assert not out.exists()


@pytest.mark.parametrize("text,value", [("0", 0.0), ("2.5", 2.5), ("1e3", 1000.0), ("600", 600.0), ("0.0", 0.0)])
def test_valid_waits_still_parse_and_a_negative_one_is_a_value_refused(capsys, monkeypatch, tmp_path, text, value):
    args = cli.parser().parse_args(["reproduce", "--wait", text])
    assert args.wait == value
    assert cli.parser().parse_args(["reproduce", f"--wait={text}"]).wait == value
    # '-2.5' right after --wait is the option's value (argparse would take '-inf' or '-1e3' for an
    # option): refused for what it is, naming --wait and the rule
    _no_run(monkeypatch)
    rc, _, err = _run(capsys, "reproduce", "--out", tmp_path / "out", "--wait", "-" + text if value > 0 else "-inf",
                      "--dry-run")
    line = _one_error_line(err)
    assert rc == EXIT_INPUT and "--wait" in line and ">= 0" in line


# --------------------------------------------------------------------------- 3. empty paths and the root

@pytest.mark.parametrize("cmd,flag,value", [
    ("reproduce", "--out", ""), ("reproduce", "--out", "/"), ("reproduce", "--out", "//"),
    ("reproduce", "--out", "/.."), ("reproduce", "--out", "<root-link>"), ("reproduce", "--out", "   "),
    ("reproduce", "--cases", ""), ("reproduce", "--cases", "/"),
    ("compare", "--reference", ""), ("compare", "--reference", "/"), ("compare", "--mismatches", ""),
    ("compare", "--mismatches", "/"), ("compare", "--cases", ""),
    ("reference", "--out", ""), ("reference", "--out", "/"), ("reference", "--reference", ""),
    ("reference", "--reference", "/")])
def test_empty_paths_and_the_filesystem_root_are_refused(capsys, monkeypatch, tmp_path, cmd, flag, value):
    """`--out ""` meant the current folder, and a dry run with `--out /` created /.lock."""
    _no_run(monkeypatch)
    if value == "<root-link>":
        (tmp_path / "rootlink").symlink_to("/")
        value = str(tmp_path / "rootlink")
    monkeypatch.chdir(tmp_path)
    lock = Path("/") / stages.LOCK_NAME
    had_lock = lock.exists()
    extra = ["--dry-run"] if cmd == "reproduce" else []
    rc, _, err = _run(capsys, cmd, flag, value, *extra)
    line = _one_error_line(err)
    assert rc == EXIT_INPUT and flag in line and ("empty" in line or "root" in line), line
    assert lock.exists() == had_lock
    assert sorted(p.name for p in tmp_path.iterdir()) == (["rootlink"] if "rootlink" in str(value) else [])


# --------------------------------------------------------------------------- 4. tolerances.toml's schema

@pytest.mark.parametrize("text,field,word", [
    ('[gains]\nby = "matrix"\nrows = { K = { rtol = 0.1 } }\n', "gains.rows.K.atol", "missing"),
    ('[gains]\nby = "matrix"\nrows = { K = 0.1 }\n', "gains.rows.K", "table"),
    ('[gains]\nby = "matrix"\nrows = [1, 2]\n', "gains.rows", "table"),
    ("[gains]\ncolumns = 5\n", "gains.columns", "table"),
    ('[gains]\ncolumns = { value = { atol = 1e-9 } }\n', "gains.columns.value.rtol", "missing"),
    ("[gains]\ndefault = 5\n", "gains.default", "table"),
    ("[gains]\ndefault = { atol = 1e-9, rtol = 1e-6, rtoll = 2 }\n", "gains.default.rtoll", "unknown key"),
    ("[gains]\natol = 1e-9\nrtoll = 1e-6\n", "gains.rtoll", "unknown key"),
    ('[gains]\nrows = { K = { atol = 0.1, rtol = 0.1 } }\n', "gains.rows", "by"),
    ("[gains]\nmax_rows_off = 1.5\n", "gains.max_rows_off", "integer"),
    ("[gains]\nwindow = 100\n", "gains.window", "archive"),
    ("[archive]\nsignals = 3\n", "archive.signals", "table"),
    ("[archive]\nsignals = { df = { atol = 1e-9, rtol = 1e-6, window = 3 } }\n", "archive.signals.df.window",
     "unknown key"),
    ("[archive]\nignore = [\"x\"]\n", "archive.ignore", "unknown key"),
    ("[certificate]\nkeys = { point = { atoll = 1 } }\n", "certificate.keys.point.atoll", "unknown key"),
    ("[certificate]\nkeys = { point = 1 }\n", "certificate.keys.point", "table"),
    ('["metric.csv"]\nby = "metric"\n', "metric.csv", "metrics.csv"),
    ("[gainz]\natol = 1e-9\n", "gainz", "no file"),
    ("atol = 1e-9\n", "atol", "unknown key"),
    ("[default]\natol = 1e-9\n[default.columns]\nvalue = { atol = 1, rtol = 1, extra = 1 }\n",
     "default.columns.value.extra", "unknown key"),
])
def test_malformed_tolerance_file_is_exit_2_before_regenerating(capsys, monkeypatch, tmp_path, text, field, word):
    """A rows entry without atol (KeyError), `columns = 5` (AttributeError) crashed after the full
    regeneration; an unknown key or a section naming no file was ignored."""
    ref = _small_reference(tmp_path, text)
    _no_run(monkeypatch)
    rc, _, err = _run(capsys, "compare", "--reference", ref, "--mismatches", tmp_path / "m.csv")
    line = _one_error_line(err)
    assert rc == EXIT_INPUT and f"tolerances.toml: {field}:" in line and word in line, line
    assert not (tmp_path / "m.csv").exists()


@pytest.mark.parametrize("old,new,field", [('["metrics.csv"]', '["metric.csv"]', "metric.csv"),
                                           ("\nrtol = 1e-3\n", "\nrtoll = 1e-3\n", "default.rtoll"),
                                           ("\nmax_rows_off = ", "\nmax_row_off = ", "robustness_draws.csv.max_row_off"),
                                           ('by = "metric"', 'bi = "metric"', "formulations.csv.bi")])
def test_the_committed_tolerances_validate_and_one_typo_in_them_does_not(tmp_path, old, new, field):
    tol = compare.check_reference(stages.REFERENCE)          # the committed file, the committed set
    assert tol["archive"]["window"] == 100 and "equivalent" in tol
    ref = tmp_path / "reference"
    shutil.copytree(stages.REFERENCE, ref)
    text = (ref / "tolerances.toml").read_text()
    assert old in text
    (ref / "tolerances.toml").write_text(text.replace(old, new, 1))
    with pytest.raises(InputError, match=f"tolerances.toml: {field.replace('.', '[.]')}:"):
        compare.check_reference(ref)


# --------------------------------------------------------------------------- 5. text in a float column

@pytest.mark.parametrize("text", ["abc", "1,5", "--", "n/a?", "[1]", "1.0.0"])
@pytest.mark.parametrize("side", ["fresh", "reference"])
def test_text_cell_in_a_float_column_is_a_mismatch_row_not_a_crash(text, side):
    ref = pd.DataFrame({"k": ["a", "b", "c"], "x": [1.0, 2.0, 3.0]})
    fresh = ref.copy()
    fresh.loc[2, "x"] = 3.5                                   # a plain numeric difference too
    if side == "fresh":
        fresh["x"] = fresh["x"].astype(object)
        fresh.loc[0, "x"] = text
    else:
        ref["x"] = ref["x"].astype(object)
        ref.loc[0, "x"] = text
    rows = comparators.compare_table(fresh, ref, "t.csv", {"default": {"atol": 0.0, "rtol": 1e-9}})
    got = {(m.where, m.quantity): m for m in rows}
    assert len(rows) == 2 and got[("row 4", "x")].fresh == "3.5"            # the others still compared
    m = got[("row 2", "x")]
    assert m.limit == "a number" and (m.fresh if side == "fresh" else m.reference) == text
    assert (m.reference if side == "fresh" else m.fresh) == "1"


@pytest.mark.parametrize("fresh_cell,ref_cell,shown", [("abc", "1.5", ("abc", "1.5")), ("1.5", "abc", ("1.5", "abc")),
                                                       ("abc", "inf", ("abc", "inf")), ("-", "nan", ("-", "nan")),
                                                       ('"1,5"', "1.5", ("1,5", "1.5"))])
def test_text_cell_in_a_reference_csv_on_disk_is_a_mismatch(tmp_path, fresh_cell, ref_cell, shown):
    fresh, ref = tmp_path / "fresh", tmp_path / "reference"
    for d, cell in ((fresh, fresh_cell), (ref, ref_cell)):
        d.mkdir()
        (d / "t.csv").write_text(f"k,x\na,1.0\nb,{cell}\nc,2.0\n")
    (ref / "tolerances.toml").write_text("[default]\ndefault = { atol = 0.0, rtol = 1e-9 }\n")
    rows = compare.compare_dirs(fresh, ref)
    cells = [m for m in rows if m.file == "t.csv"]
    assert [(m.where, m.quantity, m.limit) for m in cells] == [("row 3", "x", "a number")]
    assert (cells[0].fresh, cells[0].reference) == shown


# --------------------------------------------------------------------------- 6. stale lfc-compare-* folders

def _dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def _plant(tmp: Path, name: str, pid: int | None, host: str | None = None, memo: str | None = None) -> Path:
    d = tmp / name
    (d / "artifacts" / "case1").mkdir(parents=True)
    (d / "artifacts" / "case1" / "gains.csv").write_text("half,written\n")
    if pid is not None:
        (d / compare.OWNER_FILE).write_text(json.dumps({"pid": pid, "host": host or socket.gethostname(),
                                                        "tool": compare.OWNER_TOOL}) + "\n")
    if memo is not None:
        m = tmp / memo
        m.mkdir()
        (m / "a.npz").write_bytes(b"memo")
        (d / "artifacts" / ".lfc-temps").write_text(f"dir:{m.resolve()}\n")
    return d


@pytest.mark.parametrize("kept", ["live-pid", "no-marker", "other-host", "symlink", "plain-file", "other-prefix",
                                  "unjournaled-memo", "bad-marker", "other-tool"])
def test_folders_of_a_killed_compare_are_removed_and_nothing_else(capsys, monkeypatch, tmp_path, kept):
    """A SIGTERM'd compare left its lfc-compare-* folder and its lfc-solves-* memo folder for ever."""
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(tmp))
    dead = _dead_pid()
    stale = _plant(tmp, compare.WORK_PREFIX + "stale1", dead, memo="lfc-solves-stale1")
    keep: list[Path] = []
    if kept == "live-pid":
        keep.append(_plant(tmp, compare.WORK_PREFIX + "live", os.getpid(), memo="lfc-solves-live"))
        keep.append(tmp / "lfc-solves-live")
    elif kept == "no-marker":
        keep.append(_plant(tmp, compare.WORK_PREFIX + "nomarker", None, memo="lfc-solves-nomarker"))
        keep.append(tmp / "lfc-solves-nomarker")
    elif kept == "other-host":
        keep.append(_plant(tmp, compare.WORK_PREFIX + "remote", dead, host="another-machine.example"))
    elif kept == "symlink":
        target = _plant(tmp_path, "elsewhere", dead)
        (tmp / (compare.WORK_PREFIX + "link")).symlink_to(target)
        keep += [tmp / (compare.WORK_PREFIX + "link"), target]
    elif kept == "plain-file":
        (tmp / (compare.WORK_PREFIX + "file")).write_text(json.dumps({"pid": dead}))
        keep.append(tmp / (compare.WORK_PREFIX + "file"))
    elif kept == "other-prefix":
        keep.append(_plant(tmp, "lfc-comparex-1", dead))
        keep.append(_plant(tmp, "mine-lfc-compare-1", dead))
    elif kept == "unjournaled-memo":
        (tmp / "lfc-solves-someone").mkdir()
        keep.append(tmp / "lfc-solves-someone")
    elif kept == "bad-marker":
        d = _plant(tmp, compare.WORK_PREFIX + "bad", None)
        (d / compare.OWNER_FILE).write_text("not json")
        keep.append(d)
    elif kept == "other-tool":
        d = _plant(tmp, compare.WORK_PREFIX + "tool", None)
        (d / compare.OWNER_FILE).write_text(json.dumps({"pid": dead, "host": socket.gethostname(), "tool": "x"}))
        keep.append(d)
    before = {p: _state(p) for p in keep}
    seen: list[Path] = []
    _empty_run(monkeypatch, seen)
    ref = _small_reference(tmp_path)
    rc, _, err = _run(capsys, "compare", "--reference", ref, "--mismatches", tmp_path / "m.csv")
    assert rc == 1, err
    assert not stale.exists() and not (tmp / "lfc-solves-stale1").exists()
    assert {p: _state(p) for p in keep} == before
    # this run's own folder: in the temp dir, marked with this process while it ran, removed after
    assert len(seen) == 1 and seen[0].parent.parent == tmp and seen[0].parent.name.startswith(compare.WORK_PREFIX)
    assert not seen[0].parent.exists()


def test_the_running_compare_marks_its_folder_with_its_pid(capsys, monkeypatch, tmp_path):
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(tmp))
    marks = []

    def run(cases, out, **k):
        marks.append(json.loads((Path(out).parent / compare.OWNER_FILE).read_text()))
        # a second compare starting now must leave this one's folder alone
        assert compare.remove_stale_work_folders() == []
        assert Path(out).parent.exists()
        return 0

    monkeypatch.setattr(stages, "run_all", run)
    rc, _, err = _run(capsys, "compare", "--reference", _small_reference(tmp_path), "--mismatches",
                      tmp_path / "m.csv")
    assert rc == 1, err
    assert marks and marks[0]["pid"] == os.getpid() and marks[0]["host"] == socket.gethostname()
    assert list(tmp.iterdir()) == []


# --------------------------------------------------------------------------- 7. a refused name or path is exit 2

def _bad_out(tmp_path: Path, kind: str) -> Path:
    if kind == "symlink loop":
        (tmp_path / "a").symlink_to(tmp_path / "b")
        (tmp_path / "b").symlink_to(tmp_path / "a")
        return tmp_path / "a"
    if kind == "loop inside":
        (tmp_path / "a").symlink_to(tmp_path / "a")
        return tmp_path / "a" / "out"
    if kind == "dangling link":
        (tmp_path / "a").symlink_to(tmp_path / "nowhere")
        return tmp_path / "a"
    if kind == "name over 255 bytes":
        return tmp_path / ("x" * 256)
    if kind == "multibyte name over 255 bytes":
        return tmp_path / ("γ" * 128)                   # 256 bytes in UTF-8
    if kind == "through a file":
        (tmp_path / "f").write_text("a file")
        return tmp_path / "f" / "out"
    if kind == "an existing file":
        (tmp_path / "README.md").write_text("mine")
        return tmp_path / "README.md"
    if kind == "/dev/null":
        return Path("/dev/null")
    raise ValueError(kind)


@pytest.mark.parametrize("kind", ["symlink loop", "loop inside", "dangling link", "name over 255 bytes",
                                  "multibyte name over 255 bytes", "through a file", "an existing file",
                                  "/dev/null"])
def test_a_refused_out_path_is_exit_2(capsys, tmp_path, kind):
    out = _bad_out(tmp_path, kind)
    before = _state(out) if kind == "an existing file" else None
    rc, _, err = _run(capsys, "reproduce", "--cases", CASES, "--out", out, "--dry-run")
    assert rc == EXIT_INPUT and "--out" in _one_error_line(err), err
    if kind == "an existing file":
        assert _state(out) == before                     # untouched


@pytest.mark.parametrize("what", ["a folder", "a folder with files"])
def test_a_lock_that_is_a_folder_is_exit_2(capsys, tmp_path, what):
    out = tmp_path / "out"
    (out / ".lock").mkdir(parents=True)
    if what == "a folder with files":
        (out / ".lock" / "x").write_text("mine")
    rc, _, err = _run(capsys, "reproduce", "--cases", CASES, "--out", out, "--dry-run")
    assert rc == EXIT_INPUT and ".lock" in _one_error_line(err), err
    assert (out / ".lock").is_dir()


def test_a_name_of_exactly_255_bytes_is_accepted(capsys, tmp_path):
    out = tmp_path / ("x" * 255)
    rc, _, err = _run(capsys, "reproduce", "--cases", CASES, "--out", out, "--dry-run")
    assert rc == 0, err


# --------------------------------------------------------------------------- 8. a run lists only its own cases

def test_a_run_drops_the_records_of_cases_it_does_not_run(capsys, monkeypatch, tmp_path):
    """A case1/case2 run into a folder that holds case9's records (an earlier run's): the manifest
    afterwards lists none of case9's files, which stay on disk; the log names the dropped stage."""
    from pipeline.infra.artifacts import sha256
    from pipeline.run.manifest import write_manifest

    out = tmp_path / "out"
    f = out / "case9" / "gains.csv"
    f.parent.mkdir(parents=True)
    f.write_text("design,area\n")
    write_manifest(out / "manifest.json", {"version": 1, "stages": {"case9/audit": {
        "key": "k", "inputs": {}, "outputs": {"case9/gains.csv": {"sha256": sha256(f), "size": f.stat().st_size}}}}})

    def no_stages(*args, **kwargs):
        return None

    monkeypatch.setattr(stages, "run_stages", no_stages)
    rc, _, err = _run(capsys, "reproduce", "--cases", CASES, "--out", out)
    assert rc == 0, err
    m = json.loads((out / "manifest.json").read_text())
    assert "case9/audit" not in m["stages"] and "case9/gains.csv" not in m.get("artifacts", {})
    assert "case9/audit" in err and "dropped" in err and f.exists()


def test_reference_refuses_records_not_made_by_the_checkouts_code(monkeypatch, tmp_path):
    """A clean run at the checkout's commit whose stage records hash other code (here: none) is not
    promoted; --allow-dirty still copies it."""
    from simcase import write_manifest as write_run_manifest

    src = tmp_path / "run"
    (src / "case1").mkdir(parents=True)
    (src / "case1" / "gains.csv").write_text("design,area\n")
    write_run_manifest(src)
    m = json.loads((src / "manifest.json").read_text())
    head = {"git_commit": "a" * 40, "git_dirty": False}
    m["provenance"] = dict(head)
    (src / "manifest.json").write_text(json.dumps(m))
    monkeypatch.setattr(compare, "provenance", lambda: dict(head))
    ref = tmp_path / "reference"
    ref.mkdir()
    (ref / "tolerances.toml").write_text("[default]\natol = 1e-12\nrtol = 1e-9\n")
    with pytest.raises(InputError, match="not made by the checkout's code"):
        compare.write_reference(src, ref)
    assert sorted(p.name for p in ref.iterdir()) == ["tolerances.toml"]
    compare.write_reference(src, ref, allow_dirty=True)
    assert (ref / "case1" / "gains.csv").exists()
