"""The published gains in paper_cases/ against the numbers in the paper's LaTeX.

The paper is not part of the project; where it is not beside the checkout
(../shared/paper) the test skips and says so.
"""
import tomllib

import pytest

import paper_tex
from conftest import CASES

pytestmark = pytest.mark.skipif(not paper_tex.PAPER.exists(),
                                reason=f"paper source not beside the checkout ({paper_tex.PAPER})")


@pytest.fixture(scope="module")
def printed():
    return paper_tex.load()


@pytest.mark.parametrize("case", ["case1", "case2"])
def test_every_printed_entry_is_transcribed_exactly(printed, case):
    data = tomllib.loads((CASES / f"published_{case}.toml").read_text())
    paper = printed[case]
    assert len(paper) == 15, "expected K, N, G, H, L for three areas"
    checked = 0
    for (m, area), block in paper.items():
        table = data[f"area{area}"]
        assert table[m] == block["rows"], f"{case} {m}_{area}"
        assert table.get(f"{m}_scale", 1.0) == block["scale"], f"{case} {m}_{area} scale"
        checked += sum(len(r) for r in block["rows"])
    # 3 areas x (5 + 25 + 5 + 15 + 15) entries
    assert checked == 3 * 65


def test_case2_K_carries_the_printed_factor(printed):
    assert all(printed["case2"][("K", a)]["scale"] == 1000.0 for a in (1, 2, 3))
    assert all(printed["case1"][("K", a)]["scale"] == 1.0 for a in (1, 2, 3))


def test_parser_reads_a_known_entry(printed):
    # Guards the parser itself: one entry read by eye from Section 4.1 (N_1, row 4).
    assert printed["case1"][("N", 1)]["rows"][3] == ["1.2881", "0", "0", "-39.890", "-0.5026"]
    assert printed["case2"][("L", 3)]["rows"][4] == ["1.0000", "0.5063", "34.3654"]
