import contextlib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CASES = ROOT / "paper_cases"


@pytest.fixture
def cases(tmp_path):
    """A private copy of paper_cases/, for a test that edits a case file."""
    import shutil

    d = tmp_path / "cases"
    shutil.copytree(CASES, d)
    return d


def run_cli(capsys, *argv):
    """The CLI in this process: ``(exit status, stdout, stderr)`` of ``main(argv)`` (paths as strings)."""
    from pipeline import cli

    rc = cli.main([str(a) for a in argv])
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


@pytest.fixture(scope="session")
def case1():
    from pipeline.paper.cases import load_case
    return load_case(CASES / "case1.toml")


@pytest.fixture(scope="session")
def case2():
    from pipeline.paper.cases import load_case
    return load_case(CASES / "case2.toml")


@pytest.fixture(scope="session")
def plant(case1):
    from pipeline.model.plant import build_plant
    return build_plant(case1.system)


@pytest.fixture(scope="module")
def spec1(case1, plant):
    """Case 1's LMI data with frequency outputs (C_x = C_e = the df_i selector)."""
    from pipeline.lmi.spec import make_spec
    return make_spec(plant, case1.gamma, case1.eps1, case1.eps2, "frequency", "frequency")


class PipelineRun:
    """The one end-to-end run of a pytest session: ``cases`` (a copy of paper_cases/), ``out`` and the log.

    Tests that only read artifacts use ``out`` directly; a test that edits or
    reruns must work on ``copy(tmp_path)``, so every test sees the same run.
    """

    def __init__(self, cases: Path, out: Path, log: list[str]):
        self.cases, self.out, self.log = cases, out, log

    def copy(self, dest: Path) -> "PipelineRun":
        import shutil
        shutil.copytree(self.cases, dest / "cases")
        shutil.copytree(self.out, dest / "artifacts", symlinks=True)
        return PipelineRun(dest / "cases", dest / "artifacts", list(self.log))


#: The session's end-to-end run: started in a background process when collection finishes, so it
#: overlaps the unit tests (the tests that read it are moved to the end). Why: the run is ~60 s of
#: CPU on 2 cores and the unit tests ~55 s; one after the other they took 106-134 s (issue 9).
_E2E: dict = {}


def _uses_run(item) -> bool:
    return "pipeline_run" in getattr(item, "fixturenames", ())


def pytest_collection_modifyitems(session, config, items):
    first = [it for it in items if not _uses_run(it)]
    items[:] = first + [it for it in items if _uses_run(it)]


def pytest_collection_finish(session):
    _share_solves()
    if any(_uses_run(it) for it in session.items):
        _start_run()


#: One solve memo for the session: the tests and the end-to-end run read and write the same folder
#: (``clarabel_call.shared_memo``, ``LFC_SOLVE_MEMO_DIR``), so a conic problem either of them has solved is
#: not solved again by the other (Clarabel is deterministic: a hit is the point a solve would give,
#: tests/lmi/test_sdp.py). Why: measured, 130 of the test process's 204 Clarabel calls are problems the
#: end-to-end run also solves (issue 9: "reuse the designs the end-to-end fixture already computed").
#: A test that needs a solve of its own uses ``clarabel_call.shared_memo(None)`` and clears ``clarabel_call._MEMO``.
_SOLVES: dict = {}


def _share_solves() -> None:
    import tempfile

    from pipeline.lmi import clarabel_call

    if _SOLVES:
        return
    folder = tempfile.mkdtemp(prefix="lfc-test-solves-")
    stack = contextlib.ExitStack()
    stack.enter_context(clarabel_call.shared_memo(folder))
    _SOLVES.update(dir=folder, stack=stack)


def _start_run() -> None:
    import os
    import shutil
    import subprocess
    import sys
    import tempfile

    if _E2E:
        return
    root = Path(tempfile.mkdtemp(prefix="lfc-e2e-"))
    cases, out = root / "cases", root / "artifacts"
    shutil.copytree(CASES, cases)
    err = open(root / "stderr.log", "wb")
    from pipeline.lmi import clarabel_call

    env = os.environ | {"LFC_PROGRESS": "0"} | ({clarabel_call.MEMO_DIR_ENV: _SOLVES["dir"]} if _SOLVES else {})
    proc = subprocess.Popen([sys.executable, "-m", "pipeline", "reproduce", "--cases", str(cases), "--out", str(out)],
                            cwd=ROOT, stdout=subprocess.DEVNULL, stderr=err, env=env)
    _E2E.update(root=root, cases=cases, out=out, proc=proc, err=err)


def pytest_sessionfinish(session, exitstatus):
    import shutil

    proc = _E2E.get("proc")
    if proc is not None:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        _E2E["err"].close()
        shutil.rmtree(_E2E["root"], ignore_errors=True)
    if _SOLVES:
        _SOLVES["stack"].close()
        shutil.rmtree(_SOLVES["dir"], ignore_errors=True)


@pytest.fixture(scope="session")
def pipeline_run() -> PipelineRun:
    """Every stage of every paper case, once per session, in a temporary folder: ``python -m
    pipeline reproduce`` as a user runs it (started by ``pytest_collection_finish``); ``log`` is
    its stderr, line by line."""
    _start_run()
    rc = _E2E["proc"].wait()
    log = (_E2E["root"] / "stderr.log").read_text().splitlines()
    assert rc == 0, "\n".join(log[-30:])
    return PipelineRun(_E2E["cases"], _E2E["out"], log)


def one_error_line(err: str) -> str:
    """stderr of a refusal in the house style: exactly one non-blank line, ``error: ...``, and no
    traceback (no warning or progress line before it). Returns that line."""
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: ") and "Traceback" not in err, err
    return lines[0]
