"""Issue 30: hostile files, three families. Each test failed on main before the fix.

1. A printed gain whose value, rounding bound or product with its ``*_scale`` is no finite
   double ("0e400", "1e400", "1e308" x 1000): an OverflowError traceback or RuntimeWarning lines
   before the error line; now one ``error:`` line naming the entry, with no warning (``-W error`` too).
2. ``LC_ALL=C PYTHONUTF8=0``: the stage keys read the package's source (non-ASCII in places) with the
   locale's codec (UnicodeDecodeError); every text read and write of the package is UTF-8 now.
3. A damaged entry of the shared solve memo (``LFC_SOLVE_MEMO_DIR``): EOFError / BadZipFile from the
   lookup, or a wrong point returned; now a miss, the entry moved aside, one notice.
"""
from __future__ import annotations

import ast
import io
import os
import subprocess
import sys
import textwrap
import warnings
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp

from conftest import one_error_line as _one_error_line
from conftest import CASES, ROOT
from conftest import run_cli as _run
from pipeline.infra.errors import EXIT_INPUT
from pipeline.lmi import clarabel_call


def _edit(p: Path, old: str, new: str) -> None:
    text = p.read_text(encoding="utf-8")
    assert old in text, old
    p.write_text(text.replace(old, new, 1), encoding="utf-8")


def _env(**extra) -> dict:
    env = {k: v for k, v in os.environ.items() if k != clarabel_call.MEMO_DIR_ENV}
    return env | {"LFC_PROGRESS": "0"} | extra


# --------------------------------------------------------------------------- 1. printed gains that overflow

#: (published file, [(old, new) edits], field named, words of the problem).
OVERFLOWS = {
    # the value is 0, but half a unit of its last digit, 0.5e400, has no double (OverflowError in 10.0 ** 400)
    "zero with a huge exponent": ("published_case1.toml", [('"3.0247"', '"0e400"')], "area1.K[1][3]", "overflows"),
    "negative zero, decimals": ("published_case1.toml", [('"-0.5018"', '"-0.000e999"')], "area1.N[1][1]",
                                "overflows"),
    # the value itself has no double
    "1e400": ("published_case1.toml", [('"3.0247"', '"1e400"')], "area1.K[1][3]", "not a finite number"),
    "-1e309": ("published_case1.toml", [('"-0.5018"', '"-1e309"')], "area1.N[1][1]", "not a finite number"),
    # finite entries whose product with the scale overflows (RuntimeWarning lines before the error)
    "1e308 x K_scale 1000": ("published_case2.toml", [('"2.3518"', '"1e308"')], "area1.K[1][1]", "overflows"),
    "1e300 x K_scale 1e9": ("published_case1.toml", [("[area1]\n", "[area1]\nK_scale = 1e9\n"),
                                                     ('"3.0247"', '"1e300"')], "area1.K[1][3]", "overflows"),
    # a zero whose rounding bound times the scale overflows
    "0e300 x K_scale 1e9": ("published_case1.toml", [("[area1]\n", "[area1]\nK_scale = 1e9\n"),
                                                     ('"3.0247"', '"0e300"')], "area1.K[1][3]", "overflows"),
    "0e305 x L_scale 1e9, area 2": ("published_case1.toml", [("[area2]\n", "[area2]\nL_scale = 1e9\n"),
                                                             ('"2.3977"', '"0e305"')], "area2.L[4][1]", "overflows"),
}


def _hostile_published(cases: Path, variant: str) -> tuple[Path, str, str]:
    name, edits, fld, words = OVERFLOWS[variant]
    p = cases / name
    for old, new in edits:
        _edit(p, old, new)
    return p, fld, words


@pytest.mark.parametrize("variant", list(OVERFLOWS))
def test_overflowing_printed_gain_is_one_line_exit_2_without_warnings(capsys, cases, tmp_path, variant):
    """``check`` of the published file and of the case file naming it, and ``reproduce --dry-run``:
    exit 2, one line naming the file, the entry and "overflows" / "not a finite number", and no
    warning (any warning is recorded here, so a RuntimeWarning fails the test)."""
    pub, fld, words = _hostile_published(cases, variant)
    case = cases / ("case2.toml" if pub.name == "published_case2.toml" else "case1.toml")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for argv in (["check", pub], ["check", case],
                     ["reproduce", "--cases", cases, "--out", tmp_path / "out", "--dry-run"]):
            rc, _, err = _run(capsys, *argv)
            line = _one_error_line(err)
            assert rc == EXIT_INPUT, err
            assert str(pub) in line and words in line, line
            assert f": {fld}: " in line, line
    assert [str(w.message) for w in caught] == []
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("variant", ["zero with a huge exponent", "1e308 x K_scale 1000", "0e300 x K_scale 1e9"])
def test_overflowing_printed_gain_under_w_error_is_one_line_exit_2(cases, variant):
    """``python -W error``: a RuntimeWarning was an exception there, i.e. a traceback (exit 1)."""
    pub, fld, words = _hostile_published(cases, variant)
    p = subprocess.run([sys.executable, "-W", "error", "-m", "pipeline", "check", str(pub)], cwd=ROOT, env=_env(),
                       capture_output=True, text=True, timeout=120)
    line = _one_error_line(p.stderr)
    assert p.returncode == EXIT_INPUT, p.stderr
    assert f": {fld}: " in line and words in line, line


@pytest.mark.parametrize("printed,scale", [("0e13", None), ("0.0e200", None), ("0e4", "1e9")])
def test_rounding_bound_over_the_gain_limit_is_refused(capsys, cases, printed, scale):
    """A printed "0e13" is a gain known only to +-5e12: over ``GAIN_MAX`` like the entry it
    bounds. (Accepted before, and downstream the bound enters matrix products that overflow.)
    The paper's own files read as before, values and bounds entry by entry."""
    from pipeline.paper.cases import load_case

    g = load_case(cases / "case2.toml").published[0]
    assert g.values["K"][0, 0] == 1000 * 2.3518 and g.precision["K"][0, 0] == 1000 * (0.5 * 10.0 ** -4)
    g = load_case(cases / "case1.toml").published[0]
    assert g.values["N"][2, 2] == -10.0 and g.precision["N"][2, 2] == 0.5 * 10.0 ** -2
    p = cases / "published_case1.toml"
    if scale:
        _edit(p, "[area1]\n", f"[area1]\nK_scale = {scale}\n")
    _edit(p, '"3.0247"', f'"{printed}"')
    rc, _, err = _run(capsys, "check", p)
    line = _one_error_line(err)
    assert rc == EXIT_INPUT and ": area1.K[1][3]: " in line and "rounding bound" in line, line


# --------------------------------------------------------------------------- 2. LC_ALL=C

def _c_locale_env() -> dict:
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONIOENCODING", "PYTHONUTF8", "PYTHONCOERCECLOCALE", "LANG", "LANGUAGE")
           and not k.startswith("LC_") and k != clarabel_call.MEMO_DIR_ENV}
    return env | {"LC_ALL": "C", "PYTHONUTF8": "0", "LFC_PROGRESS": "0"}


def _run_in_c_locale(code: str, *args: str) -> subprocess.CompletedProcess:
    prelude = textwrap.dedent("""
        import locale, sys
        enc = locale.getpreferredencoding(False)
        assert not sys.flags.utf8_mode and enc.lower().replace("-", "") in ("ansi_x3.41968", "ascii", "usascii"), enc
    """)
    return subprocess.run([sys.executable, "-c", prelude + textwrap.dedent(code), *args], cwd=ROOT,
                          env=_c_locale_env(), capture_output=True, text=True, encoding="utf-8", timeout=300)


#: What the scripts below read: package sources, case files, report fragments and certificates.
_READS = """
    import json
    from pathlib import Path
    from pipeline.run import stages
    from pipeline.run.codedeps import code_deps
    from pipeline.paper import cases, numbering
    from pipeline.report.markdown import read_fragment
    from pipeline.ledger.claims import load_tables

    mods = [s.module for s in stages.CASE_STAGES] + [stages.REPORT_MODULE]
    deps = {p for m in mods for p in code_deps(m)}
    assert any(b"\\xce\\xb3" in p.read_bytes() for p in deps), "no non-ASCII source reached: the test tests nothing"
    for c in cases.load_cases(sys.argv[1]):
        assert c.published is not None
    for p in sorted(Path(sys.argv[1]).glob("*.toml")):
        cases.load_any(p)
    assert numbering.labels()
    out = Path(sys.argv[2])
    (out / "case1").mkdir(parents=True)
    (out / "case1" / "findings.md").write_bytes("# Gains\\n\\u03b3 = 7.5, \\u00b1 0.5 \\u2264 1\\n".encode("utf-8"))
    assert read_fragment(out / "case1" / "findings.md") == ["#### Gains", "\\u03b3 = 7.5, \\u00b1 0.5 \\u2264 1"]
    (out / "case1" / "certificate_integrated.json").write_bytes(
        json.dumps({"note": "\\u03b3 min"}, ensure_ascii=False).encode("utf-8"))
    certs = load_tables(out, ["case1"])["case1"]["certificates"]
    assert certs == {"integrated": {"note": "\\u03b3 min"}}, certs
    print("ok")
"""


def test_package_reads_its_files_as_utf8_in_the_c_locale(tmp_path):
    """LC_ALL=C, PYTHONUTF8=0 (preferred encoding ASCII): the stage keys' source reading raised
    UnicodeDecodeError (pipeline/studies/plots.py has a gamma); a fragment or certificate with
    non-ASCII text was a crash or, where ValueError was caught, silently dropped."""
    p = _run_in_c_locale(_READS, str(CASES), str(tmp_path / "out"))
    assert p.returncode == 0 and p.stdout.strip() == "ok", p.stderr[-3000:]


def test_artifacts_are_written_as_utf8_in_the_c_locale(tmp_path):
    """Every text artifact goes through ``artifacts.write_text`` (findings, report, DATA.md, CSVs)."""
    code = """
        from pathlib import Path
        from pipeline.infra import artifacts
        from pipeline.report import data_dictionary
        out = Path(sys.argv[1])
        artifacts.write_text(out / "findings.md", "\\u03b3 = 7.5\\n")
        assert (out / "findings.md").read_bytes() == "\\u03b3 = 7.5\\n".encode("utf-8")
        artifacts.write_text(out / "DATA.md", data_dictionary.data_dictionary())
        print("ok")
    """
    (tmp_path / "out").mkdir()
    p = _run_in_c_locale(code, str(tmp_path / "out"))
    assert p.returncode == 0 and p.stdout.strip() == "ok", p.stderr[-3000:]


#: Text-mode I/O allowed to use the locale's codec: none.
PENDING: set = set()


def _text_io_without_encoding(path: Path) -> list[str]:
    """Calls in ``path`` that read or write text with the locale's codec: ``read_text``/``write_text``,
    ``open``/``os.fdopen``/``.open`` in a text mode, ``subprocess`` with ``text=True``, and no ``encoding=``."""
    src = path.read_text(encoding="utf-8")
    found = []
    for node in ast.walk(ast.parse(src)):
        if not isinstance(node, ast.Call):
            continue
        kw = {k.arg: k.value for k in node.keywords}
        if "encoding" in kw:
            continue
        f = node.func
        name = f.attr if isinstance(f, ast.Attribute) else f.id if isinstance(f, ast.Name) else ""
        owner = f.value.id if isinstance(f, ast.Attribute) and isinstance(f.value, ast.Name) else None
        if name in ("read_text", "write_text") and isinstance(f, ast.Attribute):
            bad = True
        elif name in ("open", "fdopen") and not (owner == "os" and name == "open"):   # os.open: bytes only
            if isinstance(f, ast.Name) or owner in ("io", "os"):         # open(file, mode), os.fdopen(fd, mode)
                mode = node.args[1] if len(node.args) > 1 else None
            elif node.args and not isinstance(node.args[0], ast.Constant):
                continue                                                # Image.open(p): not a text file
            else:                                                       # a Path's .open(mode)
                mode = node.args[0] if node.args else None
            mode = kw.get("mode", mode)
            bad = not (isinstance(mode, ast.Constant) and "b" in str(mode.value))
        elif any(k in kw and isinstance(kw[k], ast.Constant) and kw[k].value is True
                 for k in ("text", "universal_newlines")):
            bad = True
        else:
            bad = False
        if bad:
            found.append(ast.get_source_segment(src, node))
    return found


def test_no_text_io_of_the_package_depends_on_the_locale():
    """Every text read and write of ``pipeline/`` names its encoding (or reads bytes)."""
    found = {(str(p.relative_to(ROOT)), call) for p in sorted((ROOT / "pipeline").rglob("*.py"))
             for call in _text_io_without_encoding(p)}
    assert found - PENDING == set()


# --------------------------------------------------------------------------- 3. damaged solve-memo entries

def _tiny_program():
    """min x1 + x2 subject to x >= (1, 2): a conic problem Clarabel solves in a few iterations."""
    import clarabel

    return (sp.csc_matrix((2, 2)), np.array([1.0, 1.0]), sp.csc_matrix(-np.eye(2)), np.array([-1.0, -2.0]),
            [clarabel.NonnegativeConeT(2)])


def _npz(**fields) -> bytes:
    """An entry as ``_shared_put`` writes it, with ``fields`` changed (None: left out)."""
    buf = io.BytesIO()
    base = dict(status="optimal", has_x=True, x=np.array([1.0, 2.0]), iterations=5, solve_time=1e-4, message="")
    np.savez(buf, **{k: v for k, v in (base | fields).items() if v is not None})
    return buf.getvalue()


def _flip_middle(raw: bytes) -> bytes:
    k = len(raw) // 2
    return raw[:k] + bytes([raw[k] ^ 0xFF]) + raw[k + 1:]


#: How an entry gets damaged (a full disk, a killed copy, a bad sector), from the real entry's bytes.
DAMAGES = {
    "empty": lambda raw: b"",                                       # EOFError
    "truncated to half": lambda raw: raw[: len(raw) // 2],          # BadZipFile
    "truncated to the magic": lambda raw: raw[:4],
    "one byte flipped": _flip_middle,                               # a CRC mismatch or a bad header
    "not a zip at all": lambda raw: b"garbage " * 40,
    "a point of the wrong size": lambda raw: _npz(x=np.array([0.5])),      # loads: a wrong answer
    "an unknown status": lambda raw: _npz(status="maybe"),
    "a member missing": lambda raw: _npz(message=None),
}


def _solve(folder: Path):
    clarabel_call._MEMO.clear()                    # a fresh process of the run: only the folder remembers
    with clarabel_call.shared_memo(str(folder)):
        return clarabel_call.solve_conic(*_tiny_program(), {})


@pytest.mark.parametrize("damage", list(DAMAGES))
def test_damaged_memo_entry_is_moved_aside_solved_again_and_said_once(capsys, tmp_path, monkeypatch, damage):
    monkeypatch.delenv("LFC_SOLVE_MEMO", raising=False)
    monkeypatch.delenv(clarabel_call.DIRECT_SOLVE_ENV, raising=False)
    folder = tmp_path / "memo"
    folder.mkdir()
    first = _solve(folder)
    assert first.status == "optimal" and first.solver_time > 0
    [entry] = folder.glob("*.npz")
    bad = DAMAGES[damage](entry.read_bytes())
    capsys.readouterr()
    for _ in range(2):                             # damaged twice in the same run: one notice
        entry.write_bytes(bad)
        again = _solve(folder)
        assert again.solver_time > 0, "answered from a damaged entry"
        assert again.status == first.status and np.array_equal(again.x, first.x)
        assert again.iterations == first.iterations and again.message == first.message
    err = capsys.readouterr().err
    notes = [ln for ln in err.splitlines() if ln.strip()]
    assert len(notes) == 1 and entry.name in notes[0] and "moved aside" in notes[0], err
    aside = sorted(folder.glob(entry.name + ".corrupt-*"))
    assert len(aside) == 2 and all(p.read_bytes() == bad for p in aside)      # kept, never deleted
    assert [p.name for p in folder.glob("*.npz")] == [entry.name]
    hit = _solve(folder)                           # the entry written by the solve again answers the next
    assert hit.solver_time == 0.0 and np.array_equal(hit.x, first.x)
    entry.unlink()                                 # a missing entry: a plain miss, nothing said or moved
    again = _solve(folder)
    assert again.solver_time > 0 and np.array_equal(again.x, first.x)
    assert capsys.readouterr().err == "" and len(list(folder.glob("*.corrupt-*"))) == 2
