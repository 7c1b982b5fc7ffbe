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
