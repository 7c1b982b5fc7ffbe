"""The stage runner: skip when inputs are unchanged, rerun what changed, survive a crash."""
import json

import pytest

from pipeline.artifacts import write_text
from pipeline.stages import Stage, code_deps, run_stages


def _manifest():
    return {"version": 1, "stages": {}}


def _ran_once(tmp_path, calls):
    """The two-stage pipeline on input "x", run once: (out, stages, manifest)."""
    (tmp_path / "in.txt").write_text("x")
    out, stages = _pipeline(tmp_path, calls)
    m = _manifest()
    run_stages(stages, out, m, False, log=lambda s: None)
    return out, stages, m


def _pipeline(tmp_path, calls, crash_in=None):
    src = tmp_path / "in.txt"
    out = tmp_path / "out"
    a, b = out / "a.txt", out / "b.txt"

    def stage_a():
        calls.append("a")
        return [write_text(a, src.read_text().upper())]

    def stage_b():
        calls.append("b")
        first = write_text(out / "b0.txt", "partial")
        if crash_in == "b":
            raise KeyboardInterrupt("killed")
        return [first, write_text(b, a.read_text() + "!")]

    return out, [Stage("a", "model", stage_a, [src]), Stage("b", "model", stage_b, [a])]


def test_second_run_skips_and_change_reruns_only_dependents(tmp_path):
    (tmp_path / "in.txt").write_text("x")
    calls, log = [], []
    out, stages = _pipeline(tmp_path, calls)
    m = _manifest()
    run_stages(stages, out, m, force=False, log=log.append)
    assert calls == ["a", "b"]
    run_stages(stages, out, m, force=False, log=log.append)
    assert calls == ["a", "b"] and all("skipped" in line for line in log[-2:])
    run_stages(stages, out, m, force=True, log=log.append)
    assert calls == ["a", "b", "a", "b"]
    # a changed input reruns a, and b because a.txt changed with it
    (tmp_path / "in.txt").write_text("y")
    run_stages(stages, out, m, force=False, log=log.append)
    assert calls[-2:] == ["a", "b"]
    manifest = json.loads((out / "manifest.json").read_text())
    assert set(manifest["artifacts"]) == {"a.txt", "b.txt", "b0.txt"}
    assert manifest["artifacts"]["b.txt"]["stage"] == "b"
    assert "in.txt" in " ".join(manifest["stages"]["a"]["inputs"])


def test_unchanged_upstream_output_does_not_rerun_downstream(tmp_path):
    calls = []
    out, stages, m = _ran_once(tmp_path, calls)
    (tmp_path / "in.txt").write_text("X")         # a.txt becomes "X" again: same bytes
    run_stages(stages, out, m, False, log=lambda s: None)
    assert calls == ["a", "b", "a"]


def test_crash_mid_stage_leaves_a_consistent_manifest_and_rerun_completes(tmp_path):
    (tmp_path / "in.txt").write_text("x")
    calls = []
    out, stages = _pipeline(tmp_path, calls, crash_in="b")
    m = _manifest()
    with pytest.raises(KeyboardInterrupt):
        run_stages(stages, out, m, False, log=lambda s: None)
    on_disk = json.loads((out / "manifest.json").read_text())
    assert set(on_disk["stages"]) == {"a"}          # b never recorded
    assert not list(out.glob(".*tmp"))               # no temp files left behind
    out, stages = _pipeline(tmp_path, calls)
    run_stages(stages, out, on_disk, False, log=lambda s: None)
    assert calls[-1] == "b" and calls.count("a") == 1
    assert (out / "b.txt").read_text() == "X!"


def test_tampered_output_is_regenerated(tmp_path):
    calls = []
    out, stages, m = _ran_once(tmp_path, calls)
    (out / "b.txt").write_text("edited by hand")
    run_stages(stages, out, m, False, log=lambda s: None)
    assert calls == ["a", "b", "b"]


def test_code_deps_follow_the_import_graph():
    names = {p.stem for p in code_deps("audit")}
    assert {"audit", "model", "cases", "eigen", "closedloop", "design", "observer", "artifacts"} <= names
    assert "stages" not in names


def test_code_deps_resolve_subpackage_imports(tmp_path):
    """A study stage in pipeline/studies/ (``StageSpec(..., "studies.x", ...)``) keys on what it imports."""
    from pipeline.stages import _imports_of

    src = tmp_path / "x.py"
    src.write_text("from ..cases import Case\nfrom .runner import map_tasks\nfrom pipeline.model import build_plant\n"
                   "from . import runner\nimport numpy\n")
    assert _imports_of("studies.x", str(src), 0) == {"cases", "studies", "studies.runner", "model"}
    assert [p.name for p in code_deps("studies.runner")] == ["runner.py"]


def test_adding_a_case_stage_is_one_spec_line(monkeypatch, tmp_path):
    from pipeline import stages
    from pipeline.cases import load_case
    from conftest import CASES

    spec = stages.StageSpec("robustness", "studies.runner", "map_tasks", stages.DESIGN_FIELDS, ("gains.csv",))
    monkeypatch.setattr(stages, "CASE_STAGES", stages.CASE_STAGES + (spec,))
    plan = stages.plan([load_case(CASES / "case1.toml")], tmp_path)
    st = next(s for s in plan if s.name == "case1/robustness")
    assert st.inputs == [tmp_path / "case1" / "gains.csv"] and "case1.synthesis" in st.params
    assert "case1/robustness" in plan[-1].after                   # the report follows every case stage
    key, hashes = stages._key(st, tmp_path, {"stages": {}})
    assert any(k.endswith("studies/runner.py") for k in hashes)
