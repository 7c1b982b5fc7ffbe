"""Issue 11 item 5: mutated case, system and published files through the CLI, in-process.

Every example writes a copy of paper_cases/ with one file mutated (a value's
type, NaN/inf/huge/tiny, a missing, extra or duplicated key, binary bytes,
unicode, a path string), then runs ``python -m pipeline check`` on the file and,
for a case file that passes, ``reproduce --dry-run`` (validation, bounds,
lock, manifest and the stage plan: everything that runs before a stage).
Asserted for every example: the exit status is 0 or a documented one (2, 3, 4);
a failure prints exactly one stderr line ``error: ...`` and no traceback; a
mutation that must be rejected (NaN, inf, a path leaving the folder, ...)
never exits 0; nothing is written outside the output folder. Fixed seed
(``derandomize``); ``FUZZ_EXAMPLES`` in the default run, ``FUZZ_EXAMPLES_LONG``
under ``-m fuzz``, which also runs a few real reproduces of the cheap stages.
"""
from __future__ import annotations

import contextlib
import io
import json
import math
import os
import shutil
import tempfile
import tomllib
from collections import Counter
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import CASES, ROOT
from pipeline import cli

#: Default run: modest (the env and symlink kinds add a dry run each; ~15 s). The long run is below.
FUZZ_EXAMPLES = 150
#: The long run must reach 2,000 examples (issue 21); hypothesis stops at max_examples, a few above.
FUZZ_EXAMPLES_LONG = 2100
FUZZ_EXAMPLES_LONG_MIN = 2000
DOCUMENTED = {0, 2, 3, 4}
FILES = ("case1.toml", "case2.toml", "three_area.toml", "published_case2.toml")
COUNTS: Counter = Counter()

# --------------------------------------------------------------------------- a small TOML writer


def _scalar(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v == math.inf else "-inf" if v == -math.inf else repr(v))
    if isinstance(v, str):
        return json.dumps(v)                # JSON string escapes are TOML basic-string escapes
    if isinstance(v, list):
        return "[" + ", ".join(_scalar(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {_scalar(x)}" for k, x in v.items()) + "}"
    raise TypeError(type(v))


def dumps(data: dict) -> str:
    lines, tables, arrays = [], [], []
    for k, v in data.items():
        if isinstance(v, dict):
            tables.append((k, v))
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            arrays.append((k, v))
        else:
            lines.append(f"{json.dumps(k)} = {_scalar(v)}")
    for k, v in tables:
        lines += ["", f"[{json.dumps(k)}]"] + [f"{json.dumps(a)} = {_scalar(b)}" for a, b in v.items()]
    for k, v in arrays:
        for item in v:
            lines += ["", f"[[{json.dumps(k)}]]"] + [f"{json.dumps(a)} = {_scalar(b)}" for a, b in item.items()]
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- mutations

#: (value, must the file then be rejected whatever the field is?)
NASTY = [(math.nan, True), (math.inf, True), (-math.inf, True), (1e308, False), (-1e308, False), (5e-324, False),
         (0, False), (-1, False), (10 ** 30, False), (True, False), ("", False), ("é$\\x\u2603", False),
         ("../../escaped", False), ("/etc/passwd", False), (".", False), ("reference", False), ([], False),
         ([[1.0]], False), ({}, False), ({"a": 1}, False), ("a\u0000b", False), ("$x^2$", False),
         (0.1, False), (3, False), ("case1", False),
         # issue 21: integers past the float range, deep nesting, explicit matrices of every shape
         (10 ** 400, False), (-(10 ** 309), False), (int(1.7976931348623157e308), False),
         ([[[[[[[[[[[[[[[[[[[[1.0]]]]]]]]]]]]]]]]]]]], False), ([[]], False), ([[], []], False),
         ([[1.0] * 15] * 15, False), ([[0.0] * 15] * 3, False), ([[1e7] * 15] * 15, False),
         ([[1.0] * 14] * 15, False), ([[10 ** 400]], False), ("-2004e-1", False), ("13_9.45_04", False),
         ("1e400", False), (3.0, False), (2.0, False)]
#: Environment values a run reads (issue 21): (variable, value, must the dry run fail?).
ENV_VALUES = [("LFC_WORKERS", "0", True), ("LFC_WORKERS", "10000", True), ("LFC_WORKERS", "x", True),
              ("LFC_WORKERS", "2", False), ("LFC_WORKERS", " 1 ", False), ("LFC_WORKERS", "-1", True),
              ("LFC_WORKERS", "1" * 400, True),
              ("DASK_SCHEDULER_ADDRESS", "abc", True), ("DASK_SCHEDULER_ADDRESS", " ", True),
              ("DASK_SCHEDULER_ADDRESS", "http://127.0.0.1:1", True),
              ("DASK_SCHEDULER_ADDRESS", "inproc://nothing", True),
              ("DASK_SCHEDULER_ADDRESS", "tcp://127.0.0.1:1", True), ("DASK_SCHEDULER_ADDRESS", "127.0.0.1:0", True),
              ("DASK_SCHEDULER_ADDRESS", "[::1]:1", True), ("DASK_SCHEDULER_ADDRESS", "\u00e9:1", True), ("DASK_SCHEDULER_ADDRESS", "a..b:1", True),
              ("LFC_SOLVE_MEMO_DIR", "/nonexistent/memo", True), ("LFC_SOLVE_MEMO_DIR", "<out>", True),
              ("LFC_SOLVE_MEMO_DIR", "<out>/case1", True), ("LFC_SOLVE_MEMO_DIR", "<reference>", True),
              ("LFC_SOLVE_MEMO_DIR", "<tmp>", False), ("LFC_SOLVE_MEMO_DIR", "<cases>/case1.toml", True),
              ("LFC_PROGRESS", "\u2603", False), ("LFC_SOLVE_MEMO", "maybe", False)]
#: Symlinks planted before a run: (where, pointing to) with names resolved in ``_plant``.
SYMLINKS = [("<out>/.lock", "<victim>"), ("<cases>/case9.toml", "<outside>/case1.toml"),
            ("<cases>/three_area.toml", "<outside>/three_area.toml"), ("<cases>/three_area.toml", "/etc/hostname"),
            ("<out>/case1", "<outside>"), ("<out>/.lfc-temps", "<victim>"), ("<out>/manifest.json", "<victim>")]
PATH_VALUES = ["../three_area.toml", "/etc/hostname", ".", "sub/../../x.toml", "..", "three_area.toml/",
               "\u0000", "nonexistent.toml", "case1.toml"]


def _paths(obj, prefix=()):
    """Every (path, value) in a parsed TOML document, tables and arrays included."""
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield prefix + (k,), v
            yield from _paths(v, prefix + (k,))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield prefix + (i,), v
            yield from _paths(v, prefix + (i,))


def _set(obj, path, value):
    for p in path[:-1]:
        obj = obj[p]
    obj[path[-1]] = value


def _delete(obj, path):
    for p in path[:-1]:
        obj = obj[p]
    if isinstance(obj, list):
        obj.pop(path[-1])
    else:
        del obj[path[-1]]


@st.composite
def mutation(draw):
    """(file to mutate, its new bytes, must_fail, kind)."""
    name = draw(st.sampled_from(FILES))
    text = (CASES / name).read_text()
    data = tomllib.loads(text)
    paths = [p for p, _ in _paths(data)]
    kind = draw(st.sampled_from(["value", "value", "value", "delete", "extra", "duplicate", "binary", "unicode",
                                 "path", "truncate", "env", "symlink"]))
    must_fail = False
    if kind == "env":
        var, value, must_fail = draw(st.sampled_from(ENV_VALUES))
        return name, text.encode(), must_fail, kind, ("env", var, value)
    if kind == "symlink":
        return name, text.encode(), False, kind, ("symlink",) + draw(st.sampled_from(SYMLINKS))
    if kind == "value":
        path = draw(st.sampled_from(paths))
        value, must_fail = draw(st.sampled_from(NASTY))
        if isinstance(path[-1], int) and isinstance(value, (dict, list)) and value:
            must_fail = False
        _set(data, path, value)
        out = dumps(data).encode()
    elif kind == "delete":
        _delete(data, draw(st.sampled_from(paths)))
        out = dumps(data).encode()
    elif kind == "extra":
        tables = [p for p, v in _paths(data) if isinstance(v, dict)] + [()]
        where = draw(st.sampled_from(tables))
        target = data
        for p in where:
            target = target[p]
        target[draw(st.sampled_from(["bias", "zzz", "Name", "système"]))] = draw(st.sampled_from([1, "x", 1.5]))
        must_fail = True                     # every table of every file refuses unknown keys
        out = dumps(data).encode()
    elif kind == "duplicate":
        line = draw(st.sampled_from([ln for ln in text.splitlines() if "=" in ln and not ln.startswith("#")]))
        out = text.replace(line, line + "\n" + line, 1).encode()
        must_fail = True                     # TOML forbids a key twice
    elif kind == "binary":
        raw = text.encode()
        at = draw(st.integers(0, len(raw)))
        out = raw[:at] + draw(st.binary(min_size=1, max_size=16)) + raw[at:]
    elif kind == "unicode":
        raw = text
        at = draw(st.integers(0, len(raw)))
        out = (raw[:at] + draw(st.text(min_size=1, max_size=8)) + raw[at:]).encode("utf-8", "surrogatepass")
    elif kind == "path":
        if "system" in data:
            field = draw(st.sampled_from(["system", "published"]))
            data[field] = draw(st.sampled_from(PATH_VALUES))
            # pathlib drops a trailing "/", so "three_area.toml/" still names the system file
            must_fail = not (field == "system" and data[field] == "three_area.toml/")
        else:
            data["name"] = draw(st.sampled_from(PATH_VALUES))
            must_fail = True                 # not a label (system file) or an unknown key (published file)
        out = dumps(data).encode()
    else:
        raw = text.encode()
        out = raw[: draw(st.integers(0, len(raw)))]
    return name, out, must_fail, kind, None


# --------------------------------------------------------------------------- the property

def _snapshot(root: Path, skip: Path) -> dict:
    return {str(p): (p.stat().st_size, p.stat().st_mtime_ns) for p in root.rglob("*")
            if p.is_file() and skip not in p.parents}


def _call(argv) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = cli.main(argv)
        except SystemExit as e:              # argparse only; never expected here
            rc = e.code
    return rc, out.getvalue(), err.getvalue()


def _judge(rc, err, must_fail, what):
    COUNTS[f"{what} exit {rc}"] += 1
    assert "Traceback" not in err, err
    assert rc in DOCUMENTED, (rc, err)
    lines = [ln for ln in err.splitlines() if ln.strip()]
    if rc != 0:
        assert len(lines) == 1 and lines[0].startswith("error: "), err
    if must_fail and what == "check":
        assert rc != 0, "silent exit 0 on an input that must be rejected"


def _resolve(spec: str, tmp: Path) -> str:
    return (spec.replace("<out>", str(tmp / "out")).replace("<cases>", str(tmp / "cases"))
            .replace("<outside>", str(tmp / "outside")).replace("<victim>", str(tmp / "victim"))
            .replace("<tmp>", str(tmp / "memo")).replace("<reference>", str(ROOT / "artifacts" / "reference")))


@contextlib.contextmanager
def _environ(var: str, value: str):
    from pipeline.infra import parallel as runner

    saved, config = os.environ.get(var), dict(runner._config)
    os.environ[var] = value
    try:
        yield
    finally:
        if saved is None:
            os.environ.pop(var, None)
        else:
            os.environ[var] = saved
        runner._config.update(config)


def _plant(extra, tmp: Path) -> None:
    """Before the run: the symlink of a ``symlink`` example (its target folders made first)."""
    (tmp / "outside").mkdir()
    for f in ("case1.toml", "three_area.toml", "published_case1.toml"):
        shutil.copy(CASES / f, tmp / "outside" / f)
    (tmp / "outside" / "case1.toml").write_text((CASES / "case1.toml").read_text().replace('"case1"', '"case9"'))
    (tmp / "victim").write_text("precious\n")
    link, target = Path(_resolve(extra[1], tmp)), _resolve(extra[2], tmp)
    link.parent.mkdir(parents=True, exist_ok=True)
    if link.exists() or link.is_symlink():
        link.unlink()
    link.symlink_to(target)


def _example(mut, base: Path):
    name, data, must_fail, kind, extra = mut
    COUNTS["examples"] += 1
    COUNTS[f"kind {kind}"] += 1
    with tempfile.TemporaryDirectory(dir=base) as tmp:
        tmp = Path(tmp)
        cases = tmp / "cases"
        shutil.copytree(CASES, cases)
        (cases / name).write_bytes(data)
        out = tmp / "out"
        (tmp / "memo").mkdir()
        if kind == "symlink":
            _plant(extra, tmp)
        before = _snapshot(tmp, out)
        reference = _reference_state()
        env = _environ(extra[1], _resolve(extra[2], tmp)) if kind == "env" else contextlib.nullcontext()
        with env:
            rc, _, err = _call(["check", str(cases / name)])
            _judge(rc, err, must_fail and kind != "env", "check")
            if kind in ("env", "symlink") or name.startswith("case") and rc == 0 \
                    or name not in ("case1.toml", "case2.toml"):
                rc, _, err = _call(["reproduce", "--cases", str(cases), "--out", str(out), "--dry-run"])
                _judge(rc, err, False, "dry-run")
                if kind == "env" and must_fail:
                    assert rc != 0, f"silent exit 0 with {extra[1]}={extra[2]!r}"
                    COUNTS["env refused"] += 1
        after = _snapshot(tmp, out)
        assert after == before, "a write outside the output folder"
        if kind == "symlink":
            assert (tmp / "victim").read_text() == "precious\n", "a symlink's target was written"
        if out.exists():                     # os.walk: a planted symlinked folder is not entered
            assert {n for d, _, files in os.walk(out) for n in files
                    if not (Path(d) / n).is_symlink()} <= {".lock"}
        assert not (tmp.parent / "escaped").exists()
        assert _reference_state() == reference


def _reference_state():
    ref = ROOT / "artifacts" / "reference"
    return {str(p): p.stat().st_mtime_ns for p in ref.rglob("*") if p.is_file()}


SETTINGS = dict(derandomize=True, deadline=None, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture,
                                       HealthCheck.filter_too_much, HealthCheck.data_too_large])


def test_fuzz_inputs_never_traceback_nor_write_outside(tmp_path):
    ref = _reference_state()
    COUNTS.clear()

    @settings(max_examples=FUZZ_EXAMPLES, **SETTINGS)
    @given(mutation())
    def prop(mut):
        _example(mut, tmp_path)

    prop()
    print("\nfuzz counts:", json.dumps(dict(sorted(COUNTS.items()))))
    assert _reference_state() == ref
    assert COUNTS["examples"] >= FUZZ_EXAMPLES * 0.9
    assert COUNTS["check exit 2"] > 0 and COUNTS["check exit 0"] > 0


@pytest.mark.fuzz
def test_fuzz_long(tmp_path):
    ref = _reference_state()
    COUNTS.clear()

    @settings(max_examples=FUZZ_EXAMPLES_LONG, **SETTINGS)
    @given(mutation())
    def prop(mut):
        _example(mut, tmp_path)

    prop()
    print("\nfuzz counts (long):", json.dumps(dict(sorted(COUNTS.items()))))
    assert _reference_state() == ref
    assert COUNTS["examples"] >= FUZZ_EXAMPLES_LONG_MIN, COUNTS["examples"]
    for kind in ("env", "symlink", "value"):       # each shape reached (measured: 96 env, 28 symlink of 2,100)
        assert COUNTS[f"kind {kind}"] >= 20, kind


@pytest.mark.fuzz
@settings(max_examples=6, **SETTINGS)
@given(step=st.sampled_from([0.0, -1.0, 1e-300, 1e308, math.nan, 0.2, -0.05]),
       horizon=st.sampled_from([60.0, 1e308, 59.0, 61.0]))
def test_fuzz_reproduce_of_the_cheap_stages(pipeline_run, tmp_path_factory, step, horizon):
    """A real reproduce after a load-schedule mutation: only the response stages (simulate, tabulate, figures,
    the studies' response halves robustness and sensitivity) and the report may run."""
    run = pipeline_run.copy(tmp_path_factory.mktemp("cheap"))
    p = run.cases / "case2.toml"
    data = tomllib.loads(p.read_text())
    data["disturbance"][0]["step"] = step
    data["simulation"]["horizon"] = horizon
    p.write_text(dumps(data))
    before = _snapshot(run.out.parent, run.out)
    rc, _, err = _call(["reproduce", "--cases", str(run.cases), "--out", str(run.out)])
    _judge(rc, err, False, "reproduce")
    assert _snapshot(run.out.parent, run.out) == before
    if rc == 0:
        ran = {ln.split()[0] for ln in err.splitlines() if " ran " in ln}
        # the response stages: the archive and what is read from it, and the two studies judged under the steps
        # (fronts simulates the designs fronts_designs found, under the steps: a response stage too)
        assert ran <= {"case2/simulate", "case2/tabulate", "case2/figures", "case2/robustness",
                       "case2/sensitivity", "case2/fronts", "report"}, ran
    os.sync()
