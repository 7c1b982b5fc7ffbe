"""The project cites the paper by its compiled numbers (paper_cases/numbering.tsv).

Every "Eq. (n)", "LMI (n)", "Fig. n" written by the project must name a label
that exists in the compiled paper and, where the words beside it say what it
is (the composite loop, Theorem 2's LMI, Theorem 3's, a Case 1 eigenvalue
figure, ...), the right one. The rule is pinned on planted wrong numbers below,
so it can fail.
"""
from __future__ import annotations

from pathlib import Path

import pytest

from pipeline.paper import numbering as paper

ROOT = Path(__file__).resolve().parents[2]
#: ../shared/paper from the main checkout; ../../shared/paper from a worktree under /work/wt/<name>
SHARED = [ROOT.parent / "shared" / "paper" / "numbering.tsv", ROOT.parent.parent / "shared" / "paper" / "numbering.tsv"]


def _shared() -> Path:
    for p in SHARED:
        if p.exists():
            return p
    pytest.skip(f"the compiled paper's numbering.tsv is not here ({', '.join(map(str, SHARED))} absent); "
                "the copy in paper_cases/ is used unchecked")


def test_copy_equals_the_compiled_table():
    src = _shared()
    assert paper.NUMBERING.read_bytes() == src.read_bytes(), f"paper_cases/numbering.tsv differs from {src}"


def test_known_labels():
    # The facts everybody cites (PREAMBLE), read from the table, not assumed by the code under test
    assert paper.number("closed-sys2") == "14"
    assert paper.number("theorem1 eq1") == "15" and paper.number("theorem2 eq1") == "22"
    assert [paper.number(f"theorem3 eq{k}") for k in (1, 2, 3)] == ["27", "28", "29"]
    assert [paper.number(f"cond{k}") for k in (1, 2, 3, 4)] == ["6", "7", "8", "9"]
    assert paper.number("error dynamic1") == "10"
    figs = {(c, q): paper.fig_number(c, q) for c in ("case1", "case2") for q in ("eig", "df", "dPtie")}
    assert figs == {("case1", "eig"): 3, ("case1", "df"): 4, ("case1", "dPtie"): 5,
                    ("case2", "eig"): 6, ("case2", "df"): 7, ("case2", "dPtie"): 8}


@pytest.mark.parametrize("text", [
    "the composite closed-loop system of Eq. (14)", "Theorem 2's LMI (22)", "Theorem 3's LMIs (27)-(29)",
    "Eqs. (27), (28), and (29) of Theorem 3", "cond1-cond4, Eqs. (6)-(9)", "Theorem 1's BMI (15)",
    "Fig. 3 (Case 1 eigenvalues)", "Case 2 frequency deviation (Fig. 7)", "Fig. 8: tie-line, Case 2",
    "the result figures, Figs. 3-8", "the plant of Eq. (1)", "composite matrices of Eq. (2)",
    "the composite loop of Eq. (14) and Theorem 2's LMI (22)", "Solving the LMI (22) gives the gains",
    "the H-infinity norm of Eq. (14)", "the error dynamics, Eq. (10)", "cond4, Eq. (9)",
])
def test_right_references_pass(text):
    assert paper.check_references(text) == []


@pytest.mark.parametrize("text, expect", [
    ("the composite closed-loop system of Eq. (13)", "expected (14)"),       # the old number
    ("Theorem 2's LMI (15)", "expected (22)"),
    ("Theorem 3's LMIs (21)-(23)", "expected (27), (28), (29)"),
    ("Solving the LMI (15) gives the controller and observer gains", "expected (22)"),
    ("the BMI (22)", "expected (15)"),
    ("the same mode makes the LMI of Eq. (15) infeasible", "expected (22)"),
    ("||G_{z_c d}||_inf of Eq. (13) with the mode removed", "expected (14)"),
    ("Fig. 4 (Case 1 eigenvalues)", "expected Fig. 3"),
    ("Case 2 eigenvalues in strips, Fig. 7", "expected Fig. 6"),
    ("Fig. 2 (Case 1 frequency deviations)", "expected Fig. 4"),
    ("Figs. 2-7", "within Figs. 3-8"),
    ("Eq. (31)", "no equation (31)"),
    ("Fig. 9", "no Fig. 9"),
])
def test_planted_wrong_numbers_fail(text, expect):
    found = paper.check_references(text, "planted")
    assert len(found) == 1 and expect in found[0] and found[0].startswith("planted:1:"), found


def _project_texts() -> list[Path]:
    files = sorted((ROOT / "pipeline").rglob("*.py"))
    files += [ROOT / "README.md"] + sorted((ROOT / "paper_cases").glob("*.toml"))
    return [p for p in files if p.exists()]


def test_project_cites_compiled_numbers():
    found = [x for p in _project_texts() for x in paper.check_references(p.read_text(), str(p.relative_to(ROOT)))]
    assert not found, "references that contradict numbering.tsv:\n" + "\n".join(found)


def test_generated_report_cites_compiled_numbers():
    reports = [p for p in (ROOT / "artifacts" / "report.md", ROOT / "artifacts" / "reference" / "report.md")
               if p.exists()]
    if not reports:
        pytest.skip("no generated report.md (run `make reproduce`)")
    found = [x for p in reports for x in paper.check_references(p.read_text(), str(p.relative_to(ROOT)))]
    assert not found, "references that contradict numbering.tsv:\n" + "\n".join(found)
