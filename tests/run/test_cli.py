"""Issue 11 item 3: one top-level handler, distinct exit statuses, one stderr line (the CLI's main(), in-process)."""
import os
import subprocess

import pytest

from conftest import ROOT
from conftest import run_cli as _run
from pipeline.run import stages
from pipeline.infra.errors import EXIT_BUG, EXIT_ENVIRONMENT, EXIT_INPUT, EXIT_INFEASIBLE, SynthesisError


def _one_error_line(err):
    """The failure's one line, last on stderr; before it only the run's own progress lines (a stage's
    heartbeat shows when the pool is slow to start, as on a loaded machine)."""
    lines = err.strip().splitlines()
    errors = [ln for ln in lines if ln.startswith("error: ")]
    assert errors == lines[-1:] and "Traceback" not in err, err
    assert all(ln.split()[-1] in ("...", "s") for ln in lines[:-1]), err      # "<stage> running 3.7 s ..."
    return lines[-1]


def test_bad_input_is_exit_2(capsys, cases, tmp_path):
    p = cases / "case1.toml"
    p.write_text(p.read_text().replace('name = "case1"', 'name = "../../escaped"'))
    rc, _, err = _run(capsys, "check", str(p))
    assert rc == EXIT_INPUT and "name" in _one_error_line(err)
    rc, _, err = _run(capsys, "reproduce", "--cases", str(cases), "--out", str(tmp_path / "out"))
    assert rc == EXIT_INPUT and "name" in _one_error_line(err)
    assert not (tmp_path / "out").exists() and not (tmp_path.parent / "escaped").exists()


def test_case_without_published_gains_is_one_line_exit_2(capsys, cases, tmp_path):
    """Issue 9 item 5: no traceback from the audit's missing published gains."""
    p = cases / "case2.toml"
    p.write_text(p.read_text().replace('published = "published_case2.toml"\n', ""))
    rc, out, _ = _run(capsys, "check", str(p))
    assert rc == 0                                        # a valid case file
    rc, _, err = _run(capsys, "reproduce", "--cases", str(cases), "--out", str(tmp_path / "out"))
    assert rc == EXIT_INPUT and "case2.toml: published: missing" in _one_error_line(err)
    assert not (tmp_path / "out").exists()


def test_synthesis_error_is_exit_3(capsys, monkeypatch, cases, tmp_path):
    def boom(*a):
        raise SynthesisError("case1.toml: synthesis: not certified (t* = 0.1 > 0)")
    monkeypatch.setattr(stages, "_call", lambda module, func, *args: boom)
    rc, _, err = _run(capsys, "reproduce", "--cases", str(cases), "--out", str(tmp_path / "out"))
    assert rc == EXIT_INFEASIBLE and "not certified" in _one_error_line(err)


def test_solver_panic_is_exit_3(capsys, monkeypatch, cases, tmp_path):
    PanicException = type("PanicException", (BaseException,), {})

    def panic(*a):
        raise PanicException("index out of bounds: clique_graph.rs")
    monkeypatch.setattr(stages, "_call", lambda module, func, *args: panic)
    rc, _, err = _run(capsys, "reproduce", "--cases", str(cases), "--out", str(tmp_path / "out"))
    assert rc == EXIT_INFEASIBLE and "solver panic" in _one_error_line(err)


@pytest.mark.skipif(os.geteuid() == 0, reason="root ignores directory permissions")
def test_read_only_output_is_exit_4(capsys, cases, tmp_path):
    out = tmp_path / "ro"
    out.mkdir()
    out.chmod(0o500)
    rc, _, err = _run(capsys, "reproduce", "--cases", str(cases), "--out", str(out))
    out.chmod(0o700)
    assert rc == EXIT_ENVIRONMENT and "environment" in _one_error_line(err)


def test_an_output_path_through_a_file_is_a_refused_path_exit_2_even_as_root(capsys, cases, tmp_path):
    """The output's parent is a file: a refused path (README: 2), named before the file system's
    ENOTDIR would make it an environment error (issue 30: it was 4)."""
    blocker = tmp_path / "file"
    blocker.write_text("")
    rc, _, err = _run(capsys, "reproduce", "--cases", str(cases), "--out", str(blocker / "out"))
    assert rc == EXIT_INPUT and "not a folder" in _one_error_line(err)


def test_os_error_during_a_stage_is_exit_4(capsys, monkeypatch, cases, tmp_path):
    """A full disk (ENOSPC) or a read-only file system mid-run: one line, exit 4."""
    def full(*a):
        raise OSError(28, "No space left on device", str(tmp_path / "out" / "case1" / "x.csv"))
    monkeypatch.setattr(stages, "_call", lambda module, func, *args: full)
    rc, _, err = _run(capsys, "reproduce", "--cases", str(cases), "--out", str(tmp_path / "out"))
    line = _one_error_line(err)
    assert rc == EXIT_ENVIRONMENT and "No space left on device" in line and "x.csv" in line


def test_lock_held_by_another_run_is_exit_4(capsys, cases, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    with stages.run_lock(out, log=lambda s: None):
        rc, _, err = _run(capsys, "reproduce", "--cases", str(cases), "--out", str(out), "--dry-run")
    assert rc == EXIT_ENVIRONMENT and "another run" in _one_error_line(err)


def test_unexpected_bug_keeps_its_traceback_exit_1(capsys, monkeypatch, cases, tmp_path):
    def bug(*a):
        raise KeyError("a bug")
    monkeypatch.setattr(stages, "_call", lambda module, func, *args: bug)
    rc, _, err = _run(capsys, "reproduce", "--cases", str(cases), "--out", str(tmp_path / "out"))
    assert rc == EXIT_BUG and "Traceback" in err and "KeyError" in err


def test_out_inside_the_reference_set_is_refused(capsys, cases):
    rc, _, err = _run(capsys, "reproduce", "--cases", str(cases), "--out", str(ROOT / "artifacts" / "reference"),
                      "--dry-run")
    assert rc == EXIT_INPUT and "reference" in _one_error_line(err)


def test_dry_run_writes_no_artifact(capsys, cases, tmp_path):
    out = tmp_path / "out"
    rc, _, err = _run(capsys, "reproduce", "--cases", str(cases), "--out", str(out), "--dry-run")
    assert rc == 0 and "would run" in err
    assert [p.name for p in out.iterdir()] == [".lock"]


def test_make_reproduce_reports_the_pipeline_status(cases, tmp_path):
    """make exits 2 on any failed recipe; the pipeline's own status is its last line and make's 'Error N'."""
    p = cases / "case1.toml"
    p.write_text(p.read_text().replace("\ngamma = 7.5", "\ngamma = -7.5"))
    r = subprocess.run(["make", "-s", "-C", str(ROOT), "-o", ".venv/.installed", "reproduce", f"CASES={cases}",
                        f"OUT={tmp_path / 'out'}"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert lines[0].startswith("error: ") and "synthesis.gamma" in lines[0]
    assert lines[1] == "pipeline exit status: 2" and "Error 2" in lines[-1] and "Traceback" not in r.stderr
