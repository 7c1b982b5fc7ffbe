"""The stage runner: skip when inputs are unchanged, rerun what changed, survive a crash."""
import json

import pytest

from pipeline.infra.artifacts import write_text
from pipeline.run.codedeps import code_deps
from pipeline.run.stages import Stage, run_stages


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
    names = {p.stem for p in code_deps("verify.audit")}
    assert {"audit", "plant", "cases", "eigen", "closedloop", "design", "observer", "artifacts"} <= names
    assert "stages" not in names


def test_code_deps_resolve_subpackage_imports(tmp_path):
    """A study stage in pipeline/studies/ (``StageSpec(..., "studies.x", ...)``) keys on what it imports."""
    from pipeline.run.codedeps import _imports_of

    src = tmp_path / "x.py"
    src.write_text("from ..paper.cases import Case\nfrom ..infra.parallel import map_tasks\nfrom pipeline.model import plant\n"
                   "from . import robustness\nimport numpy\n")
    assert _imports_of("studies.x", str(src), 0) == {"paper.cases", "infra.parallel", "model", "model.plant",
                                                      "studies", "studies.robustness"}
    assert [p.name for p in code_deps("infra.parallel")] == ["parallel.py"]


def test_adding_a_case_stage_is_one_spec_line(monkeypatch, tmp_path):
    from pipeline.run import stages
    from pipeline.paper.cases import load_case
    from conftest import CASES

    spec = stages.StageSpec("robustness", "infra.parallel", "map_tasks", stages.DESIGN_FIELDS, ("gains.csv",))
    monkeypatch.setattr(stages, "CASE_STAGES", stages.CASE_STAGES + (spec,))
    plan = stages.plan([load_case(CASES / "case1.toml")], tmp_path)
    st = next(s for s in plan if s.name == "case1/robustness")
    assert st.inputs == [tmp_path / "case1" / "gains.csv"] and "case1.synthesis" in st.params
    assert "case1/robustness" in plan[-1].after                   # the report follows every case stage
    key, hashes = stages._key(st, tmp_path, {"stages": {}})
    assert any(k.endswith("infra/parallel.py") for k in hashes)


def _graph(tmp_path, fail_b=False):
    """a and b independent, c reads both: the edges come from ``deps``, not plan order."""
    out = tmp_path / "out"

    def stage_a():
        return [write_text(out / "a.txt", (tmp_path / "in.txt").read_text())]

    def stage_b():
        if fail_b:
            from pipeline.infra.errors import InputError
            raise InputError("case9.toml", "system.T", "not symmetric")
        return [write_text(out / "b.txt", "b")]

    def stage_c():
        return [write_text(out / "c.txt", (out / "a.txt").read_text() + (out / "b.txt").read_text())]

    return out, [Stage("a", "model", stage_a, [tmp_path / "in.txt"], deps=(), writes=(out / "a.txt",)),
                 Stage("b", "model", stage_b, [], deps=(), writes=(out / "b.txt",)),
                 Stage("c", "model", stage_c, [out / "a.txt", out / "b.txt"], deps=("a", "b"))]


def test_stage_graph_on_the_pool_runs_each_stage_after_its_producers(tmp_path, monkeypatch):
    """The stage graph (``_run_graph``): every stage runs in a pool worker, a stage after the
    stages it depends on, the manifest records each; a rerun skips in this process; an upstream
    change reruns its dependents only."""
    from pipeline.run import stages

    monkeypatch.setattr(stages, "_use_graph", lambda *a: True)
    (tmp_path / "in.txt").write_text("x")
    out, plan = _graph(tmp_path)
    m, log = _manifest(), []
    assert sorted(run_stages(plan, out, m, False, log=log.append)) == ["a", "b", "c"]
    assert (out / "c.txt").read_text() == "xb"
    on_disk = json.loads((out / "manifest.json").read_text())
    assert set(on_disk["stages"]) == {"a", "b", "c"} and "provenance" in on_disk
    assert run_stages(plan, out, m, False, log=log.append) == []
    (tmp_path / "in.txt").write_text("y")
    assert run_stages(plan, out, m, False, log=log.append) == ["a", "c"]
    assert (out / "c.txt").read_text() == "yb"


def test_stage_graph_error_in_a_worker_reaches_the_caller_as_itself(tmp_path, monkeypatch):
    """An InputError raised in a pool worker arrives as an InputError (one line for the CLI, exit 2):
    it survives pickling; the stages that completed are recorded, the failed one and its dependents not."""
    from pipeline.run import stages
    from pipeline.infra.errors import InputError

    monkeypatch.setattr(stages, "_use_graph", lambda *a: True)
    (tmp_path / "in.txt").write_text("x")
    out, plan = _graph(tmp_path, fail_b=True)
    with pytest.raises(InputError) as err:
        run_stages(plan, out, _manifest(), False, log=lambda s: None)
    assert err.value.field == "system.T" and str(err.value) == "case9.toml: system.T: not symmetric"
    recorded = set(json.loads((out / "manifest.json").read_text())["stages"]) if (out / "manifest.json").exists() else set()
    assert "b" not in recorded and "c" not in recorded


def test_case_stage_edges_match_what_the_stages_write():
    """Every need of a case stage has a producer (``StageSpec.writes``), and in the committed
    reference manifest that producer wrote the file: the graph's edges are the data flow."""
    from pipeline.run import stages

    deps = stages._producers(stages.CASE_STAGES)
    ref = json.loads((stages.REFERENCE / "manifest.json").read_text())["stages"]
    by_name = {s.name: s for s in stages.CASE_STAGES}
    for spec in stages.CASE_STAGES:
        for need in spec.needs:
            producer = next(p for p in deps[spec.name] if need in by_name[p].writes)
            assert f"case1/{need}" in ref[f"case1/{producer}"]["outputs"]
        for w in spec.writes:
            assert f"case1/{w}" in ref[f"case1/{spec.name}"]["outputs"]
    bad = stages.CASE_STAGES + (stages.StageSpec("x", "model", "f", (), ("nowhere.csv",)),)
    with pytest.raises(ValueError, match="nowhere.csv"):
        stages._producers(bad)


def test_a_stage_that_read_a_stale_upstream_file_is_a_bug():
    from pipeline.run.stages import check_inputs_current

    h1, h2 = "1" * 64, "2" * 64
    m = {"stages": {"a": {"key": "k", "inputs": {}, "outputs": {"a.txt": {"sha256": h1, "size": 1}}},
                    "b": {"key": "k", "inputs": {"out:a.txt": h2}, "outputs": {}}}}
    check_inputs_current(m, ["a"])                   # b is not in this run's plan
    with pytest.raises(RuntimeError, match="stage order bug"):
        check_inputs_current(m, ["a", "b"])


def test_path_lengths_put_the_longest_chain_first():
    from pipeline.run.stages import _path_lengths

    plan = [Stage("a", "model", None, [], deps=()), Stage("b", "model", None, [], deps=()),
            Stage("c", "model", None, [], deps=("a",))]
    m = {"stages": {"a": {"seconds": 1.0}, "b": {"seconds": 2.5}, "c": {"seconds": 2.0}}}
    assert _path_lengths(plan, plan, m) == {"a": 3.0, "b": 2.5, "c": 2.0}


def test_a_failed_stage_graph_does_not_wait_for_the_other_running_stage(tmp_path, monkeypatch):
    """When one stage fails, the stage still running beside it is killed (runner.abandon_pool), so
    the error reaches the user at once instead of after that stage; it leaves no record."""
    import time

    from pipeline.run import stages
    from pipeline.infra.errors import SynthesisError
    from pipeline.infra import parallel as runner

    monkeypatch.setattr(stages, "_use_graph", lambda *a: True)
    out = tmp_path / "out"

    def slow():
        time.sleep(60)
        return [write_text(out / "slow.txt", "done")]

    def fail():
        time.sleep(0.5)
        raise SynthesisError("case9.toml: synthesis: not certified (simulated)")

    plan = [Stage("slow", "model", slow, [], deps=()), Stage("fail", "model", fail, [], deps=())]
    pool = runner.local_pool()
    for f in [pool.submit(time.sleep, 0.3) for _ in range(runner.n_workers())]:
        f.result()
    procs = list(pool._processes.values())           # the workers the graph will run on
    with pytest.raises(SynthesisError):
        run_stages(plan, out, _manifest(), False, log=lambda s: None)
    assert runner._state["pool"] is None and procs and not any(p.is_alive() for p in procs)
    assert not (out / "slow.txt").exists()
    recorded = json.loads((out / "manifest.json").read_text())["stages"] if (out / "manifest.json").exists() else {}
    assert "slow" not in recorded and "fail" not in recorded


def test_stage_graph_solve_memo_folder_is_the_run_s_own_or_the_one_named(tmp_path, monkeypatch):
    """Pool workers share one solve memo folder (``clarabel_call.shared_memo``): a temporary one of the run,
    removed at its end, or the folder ``LFC_SOLVE_MEMO_DIR`` names, which the run keeps (its owner,
    e.g. the test session, shares it with other processes)."""
    from pathlib import Path

    from pipeline.lmi import clarabel_call
    from pipeline.run import stages

    monkeypatch.setattr(stages, "_use_graph", lambda *a: True)
    out = tmp_path / "out"

    def stage_a():
        return [write_text(out / "a.txt", str(clarabel_call._SHARED["dir"]))]

    plan = [Stage("a", "model", stage_a, [], deps=(), writes=(out / "a.txt",))]
    monkeypatch.delenv(clarabel_call.MEMO_DIR_ENV, raising=False)
    run_stages(plan, out, _manifest(), True, log=lambda s: None)
    own = Path((out / "a.txt").read_text())
    assert own.name.startswith("lfc-solves-") and not own.exists()
    named = tmp_path / "memo"
    named.mkdir()
    monkeypatch.setenv(clarabel_call.MEMO_DIR_ENV, str(named))
    run_stages(plan, out, _manifest(), True, log=lambda s: None)
    assert (out / "a.txt").read_text() == str(named) and named.is_dir()
