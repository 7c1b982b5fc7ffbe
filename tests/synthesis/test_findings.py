"""pipeline.synthesis.findings: the synthesis findings' polish table, read from the certificates of the session's run."""
import json

from pipeline.infra.loops import TRUE_LOOPS
from pipeline.synthesis import findings
from pipeline.lmi import rule


def _certs(out, case):
    return {p.stem.removeprefix("certificate_"): json.loads(p.read_text())
            for p in sorted((out / case).glob("certificate_*.json"))}


def test_polish_table_shows_the_first_solve_and_the_accepted_point(pipeline_run):
    """Case 1's separated observers: the first "Solved" is far above the rule's minimum and the polish
    brings it down by more than 10x (the defect of rule.POLISH_MAX's docstring); no row is worse
    after the polish, and every design made by the rule (pipeline.lmi.rule) has a row; the integrated design
    of keeps_delta_a is made by pipeline.synthesis.ica, which has no polish, and has none."""
    for case in ("case1", "case2"):
        certs = _certs(pipeline_run.out, case)
        rows = findings.polish_rows(certs)
        by_rule = {n for n, c in certs.items() if c.get("certified_loop") not in TRUE_LOOPS and "parameters" in c}
        assert {r["design"] for r in rows} == by_rule and "separated" in by_rule
        for r in rows:
            assert r["polished"] <= r["first"] * (1 + 1e-9), r
            assert 1 <= r["resolves"] <= 2 * rule.POLISH_MAX
        text = "\n".join(findings.polish_lines(certs))
        assert "| separated | observer area 3 |" in text
    rows = findings.polish_rows(_certs(pipeline_run.out, "case1"))
    obs = [r for r in rows if r["design"] == "separated" and r["problem"].startswith("observer")]
    assert len(obs) == 3 and all(r["first"] / r["polished"] > 10 for r in obs)


def test_the_printed_gains_text_does_not_depend_on_the_status_word():
    """Measured: one path's solve said optimal_inaccurate and the text added ", recomputed margin x" (equal
    to t*), another's said optimal and did not: the text now shows the last point's margin only where it
    is a different number."""
    from pipeline.synthesis import findings

    assert not findings._differs(-0.4868, -0.4868) and not findings._differs(None, -0.48)
    assert findings._differs(-0.29, -0.4868) and not findings._differs(float("nan"), 1.0)
