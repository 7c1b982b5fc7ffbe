"""End to end: every stage into a fresh folder, then the caching and the failure paths."""
import json
import shutil
import subprocess
import sys

import pandas as pd
import pytest

from conftest import CASES, ROOT
from pipeline.claims import CLAIMS
from pipeline.protocol import problems
from pipeline.stages import run_all

CASE_ARTIFACTS = {"certificate_integrated.json", "certificate_separated.json", "synthesis_gains.csv",
                  "verification.csv", "gain_comparison.csv", "synthesis_findings.md", "formulations.csv",
                  "formulations_findings.md", "gains.csv", "consistency.csv", "eigenvalues.csv", "findings.md",
                  "timeseries.mcap", "metrics.csv", "readings.csv"}


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    root = tmp_path_factory.mktemp("e2e")
    cases = root / "cases"
    shutil.copytree(CASES, cases)
    out = root / "artifacts"
    log = []
    assert run_all(cases, out, log=log.append) == 0
    return cases, out, log


def test_every_artifact_is_written(run):
    _, out, log = run
    for case in ("case1", "case2"):
        names = {p.name for p in (out / case).iterdir() if p.is_file()}
        assert CASE_ARTIFACTS <= names, CASE_ARTIFACTS - names
        figs = {p.name for p in (out / case / "figures").iterdir()}
        assert len(figs) == 10   # Figs. 3-5 or 6-8, control effort, estimation error; PNG + SVG
    assert (out / "report.md").exists() and (out / "claims.csv").exists()
    stage_lines = [line for line in log[:-1] if "running" not in line]      # heartbeats of long stages
    assert len(stage_lines) == 2 * 7 + 1 and all(" ran " in line for line in stage_lines)


def test_manifest_lists_every_artifact_with_hash_and_stage(run):
    _, out, _ = run
    m = json.loads((out / "manifest.json").read_text())
    files = {str(p.relative_to(out)) for p in out.rglob("*") if p.is_file() and p.name != "manifest.json"}
    assert set(m["artifacts"]) == files
    rec = m["artifacts"]["case2/timeseries.mcap"]
    assert rec["stage"] == "case2/simulate" and len(rec["sha256"]) == 64 and rec["size"] > 0
    assert any(k.endswith("case2.toml") for k in rec["stage_inputs"])
    assert m["provenance"]["packages"]["clarabel"]


def test_claims_ledger_covers_every_claim(run):
    _, out, _ = run
    c = pd.read_csv(out / "claims.csv", keep_default_na=False)
    ids = set(c["id"])
    assert all(x.id in ids or {x.id + "a", x.id + "b"} <= ids for x in CLAIMS)
    assert problems(c) == []          # the protocol, on the real ledger: one reading, one check, every design
    report = (out / "report.md").read_text()
    assert "## Summary" in report and "Fig. 6" in report and "C03" in report


def test_rerun_skips_and_an_edit_reruns_only_its_dependents(run):
    cases, out, _ = run
    log = []
    run_all(cases, out, log=log.append)
    assert all("skipped" in line for line in log[:-1]), log
    p = cases / "case2.toml"
    p.write_text(p.read_text().replace("step = -0.02", "step = -0.03"))
    log = []
    run_all(cases, out, log=log.append)
    ran = {line.split()[0] for line in log if " ran " in line}
    # the load schedule feeds every case-2 stage's key (they all read the case file), not case 1's
    assert not any(s.startswith("case1/") for s in ran)
    assert {"case2/simulate", "case2/tabulate", "case2/figures", "report"} <= ran


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "pipeline", *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=600)


def test_infeasible_gamma_is_one_line_and_exit_2(tmp_path):
    cases = tmp_path / "cases"
    cases.mkdir()
    for f in ("three_area.toml", "case2.toml", "published_case2.toml"):
        shutil.copy(CASES / f, cases / f)
    p = cases / "case2.toml"
    p.write_text(p.read_text().replace("\ngamma = 1.0", "\ngamma = 1.0e-3"))
    r = _cli("reproduce", "--cases", str(cases), "--out", str(tmp_path / "out"))
    assert r.returncode == 2, r.stderr
    err = [line for line in r.stderr.splitlines() if line.startswith("error:")]
    assert len(err) == 1 and "case2.toml: synthesis" in err[0] and "Traceback" not in r.stderr
