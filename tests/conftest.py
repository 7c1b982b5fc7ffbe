from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CASES = ROOT / "paper_cases"


@pytest.fixture(scope="session")
def case1():
    from pipeline.cases import load_case
    return load_case(CASES / "case1.toml")


@pytest.fixture(scope="session")
def case2():
    from pipeline.cases import load_case
    return load_case(CASES / "case2.toml")


@pytest.fixture(scope="session")
def plant(case1):
    from pipeline.model import build_plant
    return build_plant(case1.system)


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


@pytest.fixture(scope="session")
def pipeline_run(tmp_path_factory) -> PipelineRun:
    """Every stage of every paper case, once per session, in a temporary folder."""
    import shutil

    from pipeline.stages import run_all

    root = tmp_path_factory.mktemp("e2e")
    cases = root / "cases"
    shutil.copytree(CASES, cases)
    out = root / "artifacts"
    log: list[str] = []
    assert run_all(cases, out, log=log.append) == 0
    return PipelineRun(cases, out, log)
