"""Issue 21: hostile inputs, round 2. One test per item: no traceback, no silent pass, no lost file.

Each test failed on main 0ffd439 (a traceback, exit 0 on a wrong result, or a deleted file).
The process-level items (kill -9, ulimit -v, signals) run the CLI in a subprocess; the rest
call ``cli.main`` in-process.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest

from conftest import CASES, ROOT
from conftest import run_cli as _run
from pipeline.paper import cases as cases_mod
from pipeline.lmi import clarabel_call
from pipeline.run import stages
from pipeline.run.manifest import manifest_problem
from pipeline.infra.errors import EXIT_ENVIRONMENT, EXIT_INPUT, InputError
from pipeline.infra import parallel as runner
from pipeline.run import comparators
from pipeline.run import tolerance


def _one_error_line(err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert lines and lines[-1].startswith("error: ") and "Traceback" not in err, err
    return lines[-1]


def _edit(p: Path, old: str, new: str) -> None:
    text = p.read_text()
    assert old in text, old
    p.write_text(text.replace(old, new, 1))


# --------------------------------------------------------------------------- tracebacks in the input

def test_integer_over_308_digits_is_one_line_exit_2(capsys, cases):
    p = cases / "case1.toml"
    _edit(p, "\ngamma = 7.5", "\ngamma = 1" + "0" * 400)
    rc, _, err = _run(capsys, "check", p)
    assert rc == EXIT_INPUT and "synthesis.gamma" in _one_error_line(err) and "too large" in err
    s = cases / "three_area.toml"
    _edit(s, "\nM = 10.0", "\nM = 9" + "9" * 320)
    rc, _, err = _run(capsys, "check", s)
    assert rc == EXIT_INPUT and "area[1].M" in _one_error_line(err)


def test_50000_deep_nested_array_is_one_line_exit_2(capsys, tmp_path):
    p = tmp_path / "case9.toml"
    p.write_text('name = "x"\nsystem = ' + "[" * 50000 + "]" * 50000 + "\n")
    rc, _, err = _run(capsys, "check", p)
    assert rc == EXIT_INPUT and "nested too deeply" in _one_error_line(err)
    p.write_text('name = "x"\nsystem = ' + "[" * 200 + "]" * 200 + "\n")     # parses, then refused by depth
    rc, _, err = _run(capsys, "check", p)
    assert rc == EXIT_INPUT and "levels deep" in _one_error_line(err)


@pytest.mark.parametrize("value", ["[[]]", "[[], []]"])
def test_empty_output_matrix_rows_are_refused(capsys, cases, value):
    p = cases / "case1.toml"
    _edit(p, 'Cx = "identity"', f"Cx = {value}")
    rc, _, err = _run(capsys, "check", p)
    assert rc == EXIT_INPUT and "synthesis.Cx" in _one_error_line(err) and "empty" in err


def test_explicit_output_matrix_must_be_n_by_n(capsys, cases):
    p = cases / "case1.toml"
    _edit(p, 'Cx = "identity"', "Cx = [" + ", ".join(["[" + ", ".join(["0.0"] * 15) + "]"] * 3) + "]")
    rc, _, err = _run(capsys, "check", p)
    assert rc == EXIT_INPUT and "must be 15x15" in _one_error_line(err)


def _matrix_case(case2):
    """Case 2 with C_x = C_e = the 'frequency' choice written out as an explicit 15 x 15 matrix."""
    import dataclasses

    from pipeline.model.outputs import output_matrix

    m = output_matrix("frequency", 3)
    return dataclasses.replace(case2, synthesis=dict(case2.synthesis, Cx=m, Ce=m.copy()))


def test_explicit_matrices_run_the_sweep_and_the_verification(case2):
    """formulations.py:82 compared a matrix with == (ambiguous truth value), checks.py:59 too."""
    from pipeline.verify.verification import verification
    from pipeline.model.design import from_published
    from pipeline.model.plant import build_plant
    from pipeline.studies import formulations

    case = _matrix_case(case2)
    plant = build_plant(case.system)
    sweep = formulations.formulations(plant, case, variants=("decoupled",), outputs=[("frequency", "frequency")],
                                      analyse_published=False)
    assert len(sweep) == 1 and not sweep["in_case_file"].any()       # a matrix is no named choice
    rows = verification(plant, case, [from_published(case.published, plant)])
    assert "matrix_matrix" in set(rows.astype(str).to_numpy().ravel().tolist()) or len(rows) > 0


def test_theorem_3_0_is_refused_not_printed_as_theorem_3_0(capsys, cases):
    p = cases / "case2.toml"
    _edit(p, "theorem = 3", "theorem = 3.0")
    rc, _, err = _run(capsys, "check", p)
    assert rc == EXIT_INPUT and "theorem" in _one_error_line(err)


# --------------------------------------------------------------------------- silent-wrong input

@pytest.mark.parametrize("text,value,half", [("-2004e-1", -200.4, 0.05), ("-2.004e2", -200.4, 0.05),
                                              ("139.4504", 139.4504, 5e-5), ("1E3", 1000.0, 500.0),
                                              ("-0.0055", -0.0055, 5e-5), ("2.5e-3", 2.5e-3, 5e-5)])
def test_printed_precision_honours_the_exponent(text, value, half):
    v, h = cases_mod._printed("f.toml", text, "K")
    assert v == pytest.approx(value) and h == pytest.approx(half)


@pytest.mark.parametrize("text", ["13_9.45_04", "1_000", " 1.0", "1.0 ", "inf", "nan", "0x10", "1e", "--1", "1.2.3"])
def test_printed_numbers_refuse_underscores_and_non_decimals(text):
    with pytest.raises(InputError, match="not a number"):
        cases_mod._printed("f.toml", text, "K")


def test_net_zero_load_event_is_refused(capsys, cases):
    p = cases / "case2.toml"
    data = tomllib.loads(p.read_text())
    first = data["disturbance"][0]
    text = p.read_text().replace("[[disturbance]]", f"[[disturbance]]\ntime = {first['time']}\narea = "
                                 f"{first['area']}\nstep = {-first['step']}\n\n[[disturbance]]", 1)
    p.write_text(text)
    rc, _, err = _run(capsys, "check", p)
    assert rc == EXIT_INPUT and "net-zero" in _one_error_line(err)


def test_horizon_too_short_for_the_metrics_says_how_long_is_needed(capsys, tmp_path):
    from simcase import write_short_case

    p = write_short_case(tmp_path / "c", horizon=0.02, dt=0.01, events=((0.01, 1, 0.1),))
    rc, _, err = _run(capsys, "check", p)
    line = _one_error_line(err)
    assert rc == EXIT_INPUT and "simulation.horizon" in line and "horizon >= 0.11 s" in line
    p = write_short_case(tmp_path / "d", horizon=0.11, dt=0.01, events=((0.01, 1, 0.1),))
    assert _run(capsys, "check", p)[0] == 0


def test_archive_limit_message_shows_the_difference():
    a, b = cases_mod._distinct_mb(1_000_000_004, 1_000_000_000)
    assert a != b and "MB" in a
    assert cases_mod._distinct_mb(2.5e9, 1e9) == ("2500 MB", "1000 MB")


def test_system_file_without_tie_lines_is_checked_as_a_system_file(capsys, cases):
    p = cases / "three_area.toml"
    text = p.read_text()
    p.write_text(text[:text.index("[tie_lines]")])
    rc, _, err = _run(capsys, "check", p)
    assert rc == EXIT_INPUT and "tie_lines: missing" in _one_error_line(err)


def test_case_file_symlinked_from_outside_the_cases_folder_is_refused(capsys, cases, tmp_path):
    other = tmp_path / "elsewhere"
    shutil.copytree(CASES, other)
    _edit(other / "case1.toml", 'name = "case1"', 'name = "case9"')
    (cases / "case9.toml").symlink_to(other / "case1.toml")
    rc, _, err = _run(capsys, "reproduce", "--cases", cases, "--out", tmp_path / "out", "--dry-run")
    assert rc == EXIT_INPUT and "case9.toml" in _one_error_line(err) and "outside the cases folder" in err


# --------------------------------------------------------------------------- the environment

def test_lfc_workers_is_capped_with_a_clear_message(capsys, monkeypatch, cases, tmp_path):
    monkeypatch.setitem(runner._config, "workers", None)
    monkeypatch.setenv(runner.ENV_WORKERS, "10000")
    rc, _, err = _run(capsys, "reproduce", "--cases", cases, "--out", tmp_path / "out", "--dry-run")
    assert rc == EXIT_INPUT and "LFC_WORKERS" in _one_error_line(err) and "over the limit" in err
    monkeypatch.delenv(runner.ENV_WORKERS)
    rc, _, err = _run(capsys, "reproduce", "--cases", cases, "--out", tmp_path / "out", "--dry-run",
                      "--workers", str(runner.max_workers() + 1))
    assert rc == EXIT_INPUT and "--workers" in _one_error_line(err)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("address", ["abc", " ", "http://127.0.0.1:1", "inproc://nothing", "tcp://127.0.0.1:1",
                                     "127.0.0.1:99999"])
def test_bad_dask_address_is_one_line_exit_4_quickly(capsys, monkeypatch, cases, tmp_path, address):
    monkeypatch.setenv(runner.ENV_DASK, address)
    t0 = time.monotonic()
    rc, _, err = _run(capsys, "reproduce", "--cases", cases, "--out", tmp_path / "out", "--dry-run")
    assert rc == EXIT_ENVIRONMENT and runner.ENV_DASK in _one_error_line(err)
    assert time.monotonic() - t0 < runner.DASK_CONNECT_S + 2
    assert runner._state["client"] is None


def test_memo_folder_that_does_not_exist_is_named_at_the_start_exit_4(capsys, monkeypatch, cases, tmp_path):
    """Issue 20 item 5."""
    monkeypatch.setenv(clarabel_call.MEMO_DIR_ENV, str(tmp_path / "no-such-memo"))
    rc, _, err = _run(capsys, "reproduce", "--cases", cases, "--out", tmp_path / "out")
    assert rc == EXIT_ENVIRONMENT and clarabel_call.MEMO_DIR_ENV in _one_error_line(err)
    assert len([ln for ln in err.splitlines() if ln.strip()]) == 1
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("where", ["out", "out/case1", "reference"])
def test_memo_folder_inside_the_output_or_reference_is_refused(capsys, monkeypatch, cases, tmp_path, where):
    target = stages.REFERENCE if where == "reference" else tmp_path / where
    if where != "reference":
        target.mkdir(parents=True)
    monkeypatch.setenv(clarabel_call.MEMO_DIR_ENV, str(target))
    before = sorted(p.name for p in stages.REFERENCE.rglob("*"))
    rc, _, err = _run(capsys, "reproduce", "--cases", cases, "--out", tmp_path / "out")
    assert rc == EXIT_ENVIRONMENT and "overlaps" in _one_error_line(err)
    assert sorted(p.name for p in stages.REFERENCE.rglob("*")) == before


def test_memo_folder_above_the_output_folder_is_accepted(capsys, monkeypatch, cases, tmp_path):
    """The memo writes its .npz files into the folder itself, never below it."""
    monkeypatch.setenv(clarabel_call.MEMO_DIR_ENV, str(tmp_path))
    rc, _, err = _run(capsys, "reproduce", "--cases", cases, "--out", tmp_path / "out", "--dry-run")
    assert rc == 0, err


def test_dry_run_checks_disk_space(capsys, monkeypatch, cases, tmp_path):
    import collections

    usage = collections.namedtuple("usage", "total used free")
    monkeypatch.setattr(stages.shutil, "disk_usage", lambda p: usage(10 ** 9, 10 ** 9, 1000))
    rc, _, err = _run(capsys, "reproduce", "--cases", cases, "--out", tmp_path / "out", "--dry-run")
    assert rc == EXIT_ENVIRONMENT and "MB free" in _one_error_line(err)


@pytest.mark.parametrize("seconds", ["abc", None, [1], {"a": 1}, -1, float("inf"), True, 10 ** 400])
def test_manifest_seconds_of_any_type_only_lose_the_schedule_hint(seconds):
    manifest = {"stages": {"case1/sweep": {"seconds": seconds}}}
    assert stages._seconds("case1/sweep", manifest) == stages._reference_seconds().get("case1/sweep",
                                                                                        stages.UNKNOWN_STAGE_S)


def test_manifest_with_string_seconds_runs_the_graph_scheduler(tmp_path):
    m = {"version": 1, "stages": {"case1/sweep": {"key": "k", "inputs": {}, "outputs": {}, "seconds": "abc"}}}
    assert manifest_problem(m) is None
    assert stages._path_lengths([], [], m) == {}
    assert stages._seconds("case1/sweep", m) > 0


# --------------------------------------------------------------------------- processes (subprocesses)

def _env(**extra) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in (clarabel_call.MEMO_DIR_ENV, runner.ENV_DASK, runner.ENV_WORKERS)}
    return env | {"LFC_PROGRESS": "0"} | extra


def _limited(kb: int):
    def pre():
        import resource
        resource.setrlimit(resource.RLIMIT_AS, (kb * 1024, kb * 1024))
    return pre


@pytest.mark.parametrize("kb,argv", [(60000, ["check", "paper_cases/case1.toml"]),
                                     (60000, ["reproduce"]), (300000, ["reproduce"]), (600000, ["reproduce"])])
def test_out_of_memory_is_one_line_exit_4_without_a_hang(tmp_path, kb, argv):
    """ulimit -v: 300000 hung (OpenBLAS retrying its malloc in a worker), 600000 gave BrokenProcessPool,
    60000 an ImportError traceback."""
    if argv[0] == "reproduce":
        argv = argv + ["--cases", str(CASES), "--out", str(tmp_path / "out")]
    p = subprocess.run([sys.executable, "-m", "pipeline", *argv], cwd=ROOT, env=_env(), capture_output=True,
                       text=True, timeout=120, preexec_fn=_limited(kb))
    if argv[0] == "check" and p.returncode == 0:
        pytest.skip("python, numpy and pandas fit in the limit on this machine")
    assert p.returncode == EXIT_ENVIRONMENT, p.stderr[-2000:]
    assert "out of memory" in _one_error_line(p.stderr)
    assert not (tmp_path / "out" / "manifest.json").exists()


def _children(pid: int) -> list[int]:
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                fields = (d / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                out.append(int(d.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")


def _snapshot(folder: Path) -> dict:
    out = {}
    for p in folder.rglob("*"):
        try:
            if p.is_file():
                st = p.stat()
                out[str(p.relative_to(folder))] = (st.st_size, st.st_mtime_ns)
        except OSError:
            pass
    return out


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_kill_9_of_the_main_process_leaves_no_worker_and_no_later_write(tmp_path):
    """Issue 21: 3 workers survived > 90 s and wrote 12+ files into the output folder without the lock."""
    cases = tmp_path / "cases"
    cases.mkdir()
    for f in ("three_area.toml", "case2.toml", "published_case2.toml"):
        shutil.copy(CASES / f, cases / f)
    out = tmp_path / "out"
    err = open(tmp_path / "stderr.log", "wb")
    proc = subprocess.Popen([sys.executable, "-m", "pipeline", "reproduce", "--cases", str(cases), "--out", str(out)],
                            cwd=ROOT, env=_env(LFC_WORKERS="2"), stdout=subprocess.DEVNULL, stderr=err)
    try:
        deadline = time.monotonic() + 90
        workers: list[int] = []
        while time.monotonic() < deadline and proc.poll() is None:
            # the pool's workers (the resource tracker is a child too): the stage graph is running
            workers = [c for c in _children(proc.pid)
                       if "spawn_main" in Path(f"/proc/{c}/cmdline").read_bytes().decode(errors="replace")]
            log = (tmp_path / "stderr.log").read_text()
            if len(workers) >= 2 and "running" in log:
                break
            time.sleep(0.2)
        assert proc.poll() is None and len(workers) >= 2, (tmp_path / "stderr.log").read_text()
        time.sleep(1.0)                       # the workers are inside their stages now
        proc.kill()
        proc.wait()
        killed = _snapshot(out)
        time.sleep(5.0)
        assert [w for w in workers if _alive(w)] == []
        after = _snapshot(out)
        assert {k: v for k, v in after.items() if killed.get(k) != v} == {}, "written after the kill"
    finally:
        if proc.poll() is None:
            proc.kill()
        err.close()
    # the next run sweeps what the killed one left (its journal: temporaries and the memo folder)
    journal = (out / ".lfc-temps").read_text().splitlines() if (out / ".lfc-temps").exists() else []
    memo = [Path(e[4:]) for e in journal if e.startswith("dir:")]
    assert memo and all(m.exists() for m in memo)
    p = subprocess.run([sys.executable, "-m", "pipeline", "reproduce", "--cases", str(cases), "--out", str(out),
                        "--dry-run"], cwd=ROOT, env=_env(), capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, p.stderr
    assert all(m.exists() for m in memo)          # the dry run removes nothing ...
    stages.remove_stale_temps(out, skip=[out / "reference"])
    assert not any(m.exists() for m in memo)      # ... the sweep of a real run does
    assert not [p for p in out.rglob("*") if ".tmp-" in p.name]


def test_error_line_is_the_last_line_of_stderr_after_the_pool_ran(tmp_path):
    """Exit 3 from inside the stage graph: the resource tracker's 'leaked semaphore' warning used to
    follow the error line."""
    cases = tmp_path / "cases"
    cases.mkdir()
    for f in ("three_area.toml", "case2.toml", "published_case2.toml"):
        shutil.copy(CASES / f, cases / f)
    _edit(cases / "case2.toml", "\ngamma = 1.0", "\ngamma = 1.0e-3")
    p = subprocess.run([sys.executable, "-m", "pipeline", "reproduce", "--cases", str(cases), "--out",
                        str(tmp_path / "out")], cwd=ROOT, env=_env(LFC_WORKERS="2"), capture_output=True,
                       text=True, timeout=180)
    assert p.returncode == 3, p.stderr[-2000:]
    assert "synthesis" in _one_error_line(p.stderr)


def _sigint_at_default() -> None:
    """In the child before exec: SIGINT at its default disposition, as in a terminal's foreground job.
    A suite started as a background job (``make test &``, a CI runner without job control) has
    SIGINT ignored, the child inherits SIG_IGN, and Python then installs no KeyboardInterrupt
    handler: the reproduce runs on to its end, and this test timed out (the intermittent failure
    of issue 21's round, reproduced every time with ``pytest ... &``). An ignored SIGINT is kept
    ignored on purpose (POSIX's convention for background jobs); this test is about a Ctrl-C."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_interrupt_prints_the_error_line_last_exit_130(tmp_path):
    import signal

    cases = tmp_path / "cases"
    cases.mkdir()
    for f in ("three_area.toml", "case2.toml", "published_case2.toml"):
        shutil.copy(CASES / f, cases / f)
    # its own process group, interrupted as a terminal's Ctrl-C does: the workers get SIGINT too, and
    # the resource tracker's 'leaked semaphore' warning came after the error line
    log = tmp_path / "stderr.log"
    with open(log, "wb") as fh:
        proc = subprocess.Popen([sys.executable, "-m", "pipeline", "reproduce", "--cases", str(cases), "--out",
                                 str(tmp_path / "out")], cwd=ROOT, env=_env(LFC_WORKERS="2"),
                                stdout=subprocess.DEVNULL, stderr=fh, start_new_session=True,
                                preexec_fn=_sigint_at_default)
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline and proc.poll() is None and " running " not in log.read_text():
            time.sleep(0.2)                      # a stage's heartbeat: the stage graph runs on the pool
        os.killpg(proc.pid, signal.SIGINT)
        proc.wait(timeout=60)
    err = log.read_text()
    assert proc.returncode == 130, err[-2000:]
    assert _one_error_line(err) == "error: interrupted"


# --------------------------------------------------------------------------- simulation of an unstable design

def test_destabilising_published_gains_are_simulated_not_a_crash(tmp_path):
    """K_1 of Case 2 with the wrong sign and 10x: the response leaves the float range within 60 s."""
    import dataclasses

    from pipeline.simulation import archive
    from pipeline.paper.cases import load_case
    from pipeline.model.design import from_published
    from pipeline.model.plant import build_plant
    from pipeline.simulation.simulate import DIVERGED, simulate

    cases = tmp_path / "cases"
    shutil.copytree(CASES, cases)
    _edit(cases / "published_case2.toml", 'K = [["2.3518"', 'K = [["-23.518"')
    case = load_case(cases / "case2.toml")
    plant = build_plant(case.system)
    design = from_published(case.published, plant)
    tr = simulate(plant, design, case)
    assert np.all(np.isfinite(tr.x)) and np.all(np.isfinite(tr.u)) and np.abs(tr.x).max() <= DIVERGED
    assert len(tr.t) < round(case.horizon / case.dt) + 1          # cut where it diverged
    stable = simulate(plant, from_published(load_case(CASES / "case2.toml").published, plant), case)
    stable = dataclasses.replace(stable, design="integrated")
    # the archive takes a design that ends early beside one on the whole grid (archive.py refused
    # "different sample counts"), and the metrics read both
    path = archive.write_archive(tmp_path / "a.mcap", case, [tr, stable], None)
    frames = archive.read_topics(path)
    counts = {name.split("/")[1]: len(f) for name, f in frames.items()}
    assert counts == {"published": len(tr.t), "integrated": len(stable.t)}
    from pipeline.simulation.metrics import archive_metrics
    m = archive_metrics(case, path)
    # settling times of a diverging response are NaN (never settles), as documented; nothing overflows
    assert not np.isinf(m["value"].to_numpy(dtype=float)).any() and set(m["design"]) == {"published", "integrated"}


# --------------------------------------------------------------------------- compare and reference

@pytest.fixture(scope="module")
def refset(pipeline_run, tmp_path_factory):
    """The session's run written as a reference set (``write_reference``), to be copied and broken."""
    from pipeline.run import compare

    ref = tmp_path_factory.mktemp("refset") / "reference"
    ref.mkdir()
    shutil.copy(compare.ROOT_TOLERANCES, ref / "tolerances.toml")
    compare.write_reference(pipeline_run.out, ref, allow_dirty=True)
    return pipeline_run.out, ref


def _broken(refset, tmp_path, *remove):
    src, ref = refset
    dst = tmp_path / "reference"
    shutil.copytree(ref, dst)
    for rel in remove:
        p = dst / rel
        shutil.rmtree(p) if p.is_dir() else p.unlink()
    return src, dst


@pytest.mark.parametrize("remove", [("case1/gains.csv",), ("case1/figures/fig3_eigenvalues.png",),
                                    ("report.md", "claims.csv"), ("manifest.json",), ("case2",),
                                    ("case1/timeseries_digest.json",)])
def test_compare_fails_when_a_reference_file_is_missing(refset, tmp_path, remove):
    """compare passed with these reference files deleted (a missing digest: the archive never compared)."""
    from pipeline.run import compare

    src, ref = _broken(refset, tmp_path, *remove)
    rows = compare.compare_dirs(src, ref)
    assert rows, f"passes without {remove}"
    named = {m.file for m in rows}
    for rel in remove:
        if rel == "case2":
            assert any(f.startswith("case2/") for f in named)
        elif rel.endswith(compare.DIGEST):
            assert str(Path(rel).parent / compare.ARCHIVE) in named
        else:
            assert rel in named, (rel, named)


def test_identical_reference_passes_and_every_listed_file_is_compared(refset):
    from pipeline.run import compare

    src, ref = refset
    stats: dict = {}
    assert compare.compare_dirs(src, ref, stats) == []
    listed = compare.required_files(compare._manifest_artifacts(ref / "manifest.json"))
    for rel in listed:
        name = str(Path(rel).parent / compare.ARCHIVE) if rel.endswith(compare.DIGEST) else rel
        assert stats[name].compared > 0, name


def _png_case(refset):
    from PIL import Image


    _, ref = refset
    png = ref / "case1" / "figures" / "fig4_frequency_deviation.png"
    tol = tolerance.section(tolerance.load_tolerances(ref / "tolerances.toml"), png.name)
    return png, tol, np.asarray(Image.open(png).convert("RGBA")).copy()


def test_png_darkened_by_60_levels_or_with_a_150_px_line_is_caught(refset, tmp_path):

    png, tol, a = _png_case(refset)
    dark = a.copy()
    dark[..., :3] = np.clip(dark[..., :3].astype(int) - 60, 0, 255)
    line = a.copy()
    y = a.shape[0] // 2
    line[y, 200:350, :3] = [200, 0, 0]
    for name, img in (("dark", dark), ("line", line)):
        fake = tmp_path / f"{name}.png"
        fake.write_bytes(comparators.png_bytes_of(img))
        assert comparators.compare_png(fake, png, png.name, tol), name
    same = tmp_path / "same.png"
    same.write_bytes(comparators.png_bytes_of(a))                    # re-encoded, same pixels: passes
    assert comparators.compare_png(same, png, png.name, tol) == []
    shifted = np.roll(a, 1, axis=1)                              # every curve one pixel over: round-off size
    same.write_bytes(comparators.png_bytes_of(shifted))
    assert comparators.compare_png(same, png, png.name, tol) == []


def test_corrupt_reference_png_is_a_mismatch_not_exit_4(refset, tmp_path):
    from pipeline.run import compare

    src, ref = _broken(refset, tmp_path)
    p = ref / "case1" / "figures" / "fig4_frequency_deviation.png"
    p.write_bytes(p.read_bytes()[:200])
    rows = compare.compare_dirs(src, ref)
    assert [(m.file, m.where) for m in rows] == [("case1/figures/fig4_frequency_deviation.png", "reference file")]


@pytest.mark.parametrize("rel,text", [("case1/timeseries_digest.json", None), ("manifest.json", "{oops"),
                                      ("case1/gains.csv", "\x00\x01"), ("case1/certificate_integrated.json", "[1,")])
def test_unreadable_reference_file_is_a_mismatch_not_a_traceback(refset, tmp_path, rel, text):
    from pipeline.run import compare

    src, ref = _broken(refset, tmp_path)
    p = ref / rel
    p.write_text(text if text is not None else p.read_text()[: len(p.read_text()) // 2])
    rows = compare.compare_dirs(src, ref)
    assert rows and all("Traceback" not in m.fresh for m in rows)


@pytest.mark.parametrize("text,field", [("[default\n", "<toml>"), ('[default]\natol = "x"\n', "default.atol"),
                                        ("[archive]\nwindow = 0\n", "archive.window"),
                                        ("[png]\nmax_fraction = -1\n", "png.max_fraction"),
                                        ('[gains]\ndefault = { atol = "x", rtol = 1 }\n', "gains.default.atol")])
def test_bad_tolerance_file_is_exit_2_before_anything_runs(capsys, monkeypatch, tmp_path, text, field):
    ref = tmp_path / "reference"
    ref.mkdir()
    (ref / "tolerances.toml").write_text(text)
    monkeypatch.setattr(stages, "run_all", lambda *a, **k: pytest.fail("regenerated before checking the reference"))
    rc, _, err = _run(capsys, "compare", "--reference", ref, "--mismatches", tmp_path / "m.csv")
    assert rc == EXIT_INPUT and f"tolerances.toml: {field}" in _one_error_line(err)


def test_compare_with_a_nonexistent_reference_exits_before_regenerating(capsys, monkeypatch, tmp_path):
    monkeypatch.setattr(stages, "run_all", lambda *a, **k: pytest.fail("regenerated before checking the reference"))
    rc, _, err = _run(capsys, "compare", "--reference", tmp_path / "nonexistent", "--mismatches", tmp_path / "m.csv")
    assert rc == EXIT_INPUT and "--reference" in _one_error_line(err)


def test_compare_prints_a_summary_first_then_capped_detail_and_writes_the_full_list(capsys, monkeypatch, refset,
                                                                                    tmp_path):
    """Issue 20 item 4."""
    import pandas as pd

    from pipeline.run import compare

    src, ref = _broken(refset, tmp_path)
    g = pd.read_csv(ref / "case1" / "robustness_draws.csv")
    col = next(c for c in g.columns if pd.api.types.is_float_dtype(g[c]))
    g[col] = g[col] * 1.5 + 1.0                                   # hundreds of quantities out of tolerance
    g.to_csv(ref / "case1" / "robustness_draws.csv", index=False, float_format="%.17g")
    (ref / "case2" / "gains.csv").unlink()
    fresh = tmp_path / "fresh"
    shutil.copytree(src, fresh, symlinks=True)
    monkeypatch.setattr(stages, "run_all", lambda cases, out, **k: shutil.copytree(fresh, out) and 0)
    rc, out, _ = _run(capsys, "compare", "--reference", ref, "--mismatches", tmp_path / "m.csv")
    assert rc == 1
    lines = out.splitlines()
    assert lines[0] == "== summary" and lines[1].split()[:5] == ["file", "compared", "out", "of", "tolerance"]
    first = lines[2].split()
    assert first[0] == "case1/robustness_draws.csv" and int(first[2]) == len(g) and float(first[3]) > 0.1
    assert any(ln.startswith("case2/gains.csv ") for ln in lines[:60])
    detail = lines.index(next(ln for ln in lines if ln.startswith("== detail")))
    assert detail > 2 and sum(ln.startswith("case1/robustness_draws.csv ") for ln in lines[detail:]) \
        == compare.MAX_ROWS_PER_FILE
    full = pd.read_csv(tmp_path / "m.csv")
    assert len(full) == len(g) + 1 and lines[-1] == f"{len(full)} quantities out of tolerance"
    assert f"full list ({len(full)} rows): {tmp_path / 'm.csv'}" in out


def _ref_copy(tmp_path):
    ref = tmp_path / "reference"
    shutil.copytree(stages.REFERENCE, ref)
    return ref, _snapshot(ref)


@pytest.mark.parametrize("kind", ["empty", "nonexistent", "no-report-stage", "changed-file"])
def test_reference_refuses_a_source_that_is_not_a_complete_run(capsys, tmp_path, pipeline_run, kind):
    """reference --out <empty or nonexistent folder> deleted 89 of 90 reference files, exit 0."""
    import json

    ref, before = _ref_copy(tmp_path)
    src = tmp_path / "src"
    if kind == "empty":
        src.mkdir()
    elif kind in ("no-report-stage", "changed-file"):
        shutil.copytree(pipeline_run.out, src, symlinks=True)
        if kind == "no-report-stage":
            m = json.loads((src / "manifest.json").read_text())
            del m["stages"]["report"]
            (src / "manifest.json").write_text(json.dumps(m))
        else:
            (src / "case1" / "gains.csv").write_text("design,area\n")
    rc, _, err = _run(capsys, "reference", "--out", src, "--reference", ref)
    assert rc == EXIT_INPUT, err
    _one_error_line(err)
    assert _snapshot(ref) == before


@pytest.mark.parametrize("where", ["same", "inside-source", "source-inside"])
def test_reference_refuses_overlapping_folders(capsys, tmp_path, where):
    ref, before = _ref_copy(tmp_path)
    out = {"same": ref, "inside-source": ref.parent, "source-inside": ref / "case1"}[where]
    refarg = ref / "case1" if where == "inside-source" else ref
    if where == "inside-source":
        out = ref
    rc, _, err = _run(capsys, "reference", "--out", out, "--reference", refarg)
    assert rc == EXIT_INPUT and "overlaps" in _one_error_line(err)
    assert _snapshot(ref) == before


def test_reference_takes_the_source_lock_and_keeps_files_it_did_not_write(capsys, pipeline_run, tmp_path):
    import threading

    from pipeline.run import compare

    src = tmp_path / "src"
    shutil.copytree(pipeline_run.out, src, symlinks=True)
    ref = tmp_path / "reference"
    ref.mkdir()
    shutil.copy(compare.ROOT_TOLERANCES, ref / "tolerances.toml")
    (ref / "case1").mkdir()
    (ref / "case1" / "my_notes.md").write_text("mine")
    (ref / "README.txt").write_text("mine too")
    held, release = threading.Event(), threading.Event()

    def hold():
        with stages.run_lock(src, 0, lambda s: None):
            held.set()
            release.wait(30)

    th = threading.Thread(target=hold)
    th.start()
    held.wait(10)
    try:
        rc, _, err = _run(capsys, "reference", "--out", src, "--reference", ref)
        assert rc == EXIT_ENVIRONMENT and "holds the lock" in _one_error_line(err)
    finally:
        release.set()
        th.join()
    rc, _, err = _run(capsys, "reference", "--out", src, "--reference", ref, "--allow-dirty")
    assert rc == 0, err
    assert (ref / "case1" / "my_notes.md").read_text() == "mine" and (ref / "README.txt").read_text() == "mine too"
    assert (ref / "case1" / "gains.csv").exists() and (ref / "manifest.json").exists()


def test_summary_counts_files_whose_structure_changed():
    """A changed text line or table header returns early; the summary must still show the file as compared."""
    import math

    import pandas as pd

    from pipeline.run import compare

    stats: dict = {}
    with tolerance.Collect(stats) as col:
        col.file("a.md")
        rows = comparators.compare_text("x 1\nb\n", "x 1\nc\n", "a.md", {})
        col.file("t.csv")
        rows += comparators.compare_table(pd.DataFrame({"a": [1.0]}), pd.DataFrame({"b": [1.0]}), "t.csv", {})
    assert len(rows) == 2
    for f in ("a.md", "t.csv"):
        assert stats[f].compared >= 1 and math.isinf(stats[f].worst)
    text = compare.format_summary(rows, stats)
    assert text.splitlines()[1].split()[:4] == ["a.md", "1", "1", "inf"]
