"""End to end: every stage into a fresh folder (the session's one run), then the caching and the failure paths."""
import json
import shutil

import pandas as pd

from conftest import CASES
from pipeline import cli
from pipeline.infra.loops import TRUE_LOOPS
from pipeline.ledger.claims import CLAIMS
from pipeline.ledger.protocol import VERDICTS, problems
from pipeline.run.stages import CASE_STAGES, run_all

CASE_ARTIFACTS = {"certificate_integrated.json", "certificate_separated.json", "synthesis_gains.csv", "synthesis_designs.csv",
                  "verification.csv", "gain_comparison.csv", "synthesis_findings.md", "formulations.csv",
                  "formulations_findings.md", "gains.csv", "consistency.csv", "eigenvalues.csv", "findings.md",
                  "timeseries.mcap", "metrics.csv", "readings.csv", "robustness.csv", "sensitivity.csv",
                  "sensitivity_designs.csv", "sensitivity_gains.csv",
                  "feasible_set.csv"}


def _ran(log):
    return {line.split()[0] for line in log if " ran " in line}


def test_every_artifact_is_written(pipeline_run):
    out, log = pipeline_run.out, pipeline_run.log
    for case in ("case1", "case2"):
        names = {p.name for p in (out / case).iterdir() if p.is_file()}
        assert CASE_ARTIFACTS <= names, CASE_ARTIFACTS - names
        figs = {p.name for p in (out / case / "figures").iterdir()}
        assert len(figs) >= 6
    assert (out / "report.md").exists() and (out / "claims.csv").exists()
    stage_lines = [line for line in log[:-1] if "running" not in line]      # heartbeats of long stages
    assert len(stage_lines) == 2 * len(CASE_STAGES) + 1 and all(" ran " in line for line in stage_lines)


def test_manifest_lists_every_artifact_with_hash_and_stage(pipeline_run):
    out = pipeline_run.out
    m = json.loads((out / "manifest.json").read_text())
    files = {str(p.relative_to(out)) for p in out.rglob("*")
             if p.is_file() and p.name != "manifest.json" and not p.name.startswith(".")}
    assert set(m["artifacts"]) == files
    rec = m["artifacts"]["case2/timeseries.mcap"]
    assert rec["stage"] == "case2/simulate" and len(rec["sha256"]) == 64 and rec["size"] > 0
    assert "field:case2.disturbance" in rec["stage_inputs"]
    assert "field:case2.disturbance" not in m["artifacts"]["case2/synthesis_gains.csv"]["stage_inputs"]
    assert m["provenance"]["packages"]["clarabel"]


def test_claims_ledger_covers_every_claim(pipeline_run):
    out = pipeline_run.out
    c = pd.read_csv(out / "claims.csv", keep_default_na=False)
    ids = set(c["id"])
    assert all(x.id in ids or {x.id + "a", x.id + "b"} <= ids for x in CLAIMS)
    assert problems(c) == []          # the protocol, on the real ledger: one reading, one check, every design
    assert set(c["verdict"]) <= set(VERDICTS)
    report = (out / "report.md").read_text()
    assert "## Summary" in report and "Fig. 6" in report and "C03" in report


def _would_run(run):
    log = []
    run_all(run.cases, run.out, log=log.append, dry_run=True)
    return {line.split()[0] for line in log if "would run" in line}


def test_rerun_skips_and_a_load_step_edit_reruns_only_the_response_stages(pipeline_run, tmp_path):
    """Issue 9 item 3: a stage's key holds only the case-file fields it reads."""
    run = pipeline_run.copy(tmp_path)
    log = []
    run_all(run.cases, run.out, log=log.append)
    assert all("skipped" in line for line in log[:-1]), log
    p = run.cases / "case2.toml"
    original = p.read_text()
    # a comment is not a field: no design stage would rerun; simulate would, because the archive
    # attaches the case file verbatim (and its readers follow the archive's bytes)
    p.write_text("# an edited comment\n" + original)
    assert _would_run(run) == {"case2/simulate", "case2/tabulate", "case2/figures", "report"}
    # a synthesis field reruns the whole case and the report, nothing of case 1
    p.write_text(original.replace("\neps2 = 1.0e-3", "\neps2 = 2.0e-3"))
    assert _would_run(run) == {f"case2/{s.name}" for s in CASE_STAGES} | {"report"}
    p.write_text(original.replace("step = -0.02", "step = -0.03"))
    assert "step = -0.03" in p.read_text()
    log = []
    run_all(run.cases, run.out, log=log.append)
    # the response stages: the archive and what is read from it, the sensitivity study and the fronts
    # judged over the whole schedule; not their syntheses (case2/sensitivity_designs and
    # case2/fronts_designs read no step) and not the robustness study, which reads the first step's
    # window only (stages.DERIVED) and this is the last
    assert _ran(log) == {"case2/simulate", "case2/tabulate", "case2/figures", "case2/sensitivity", "case2/fronts",
                         "report"}, log
    assert _would_run(run) == set()
    # an edit of the first step's size, or of the next event's time (the end of its window), reruns it
    for old, new in (("step = 0.1\n", "step = 0.11\n"), ("time = 15.0", "time = 16.0")):
        text = p.read_text()
        assert old in text, old
        p.write_text(text.replace(old, new, 1))
        assert "case2/robustness" in _would_run(run), (old, new)
        p.write_text(text)


def test_changed_artifact_reruns_its_stage_from_the_manifest_sha256(pipeline_run, tmp_path):
    """Issue 11 item 7: the manifest's per-artifact sha256 is checked at the start of every run."""
    run = pipeline_run.copy(tmp_path)
    f = run.out / "case1" / "consistency.csv"
    f.write_text(f.read_text().replace("True", "False", 1))
    log = []
    run_all(run.cases, run.out, log=log.append)
    assert any("case1/audit" in line and "stale" in line and "sha256" in line for line in log), log
    assert "case1/audit" in _ran(log) and not any(s.startswith("case1/s") for s in _ran(log))
    assert f.read_text() == (pipeline_run.out / "case1" / "consistency.csv").read_text()


def test_infeasible_gamma_is_one_line_and_exit_3(tmp_path, capsys):
    cases = tmp_path / "cases"
    cases.mkdir()
    for f in ("three_area.toml", "case2.toml", "published_case2.toml"):
        shutil.copy(CASES / f, cases / f)
    p = cases / "case2.toml"
    p.write_text(p.read_text().replace("\ngamma = 1.0", "\ngamma = 1.0e-3"))
    rc = cli.main(["reproduce", "--cases", str(cases), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert rc == 3, err
    lines = [line for line in err.splitlines() if line.startswith("error:")]
    assert len(lines) == 1 and "case2.toml: synthesis" in lines[0] and "Traceback" not in err


def test_every_design_certified_for_eq14_meets_gamma_on_the_true_loop(pipeline_run):
    """Issue 18 item 1 at N = 3, both cases: every design whose certificate says certified_loop =
    true_loop and certified, rebuilt from synthesis_gains.csv, has on the true loop Eq. (14) (Delta A
    in both equations, conserved mode removed) an H-inf norm below its certificate's gamma, every
    other eigenvalue in the open left half-plane and, for a Theorem 3 case, the controller of
    Eq. (13) (A - BK + Delta A, conserved mode removed) in the control strip and every Phi_i in the
    observer strip. (N = 10, 20, chain and ring: tests/synthesis/test_sound.py.)"""
    import numpy as np
    import pandas as pd

    from pipeline.verify import verification as checks
    from pipeline.synthesis import sound
    from pipeline.paper.cases import load_case
    from pipeline.model.closedloop import composite
    from pipeline.model.design import from_frame
    from pipeline.synthesis.dissipative import global_controller_reduced
    from pipeline.verify.eigen import conserved_mask
    from pipeline.model.plant import build_plant, conserved_tie_mode
    from pipeline.model.network import reduced_basis

    seen = 0
    for name in ("case1", "case2"):
        case = load_case(pipeline_run.cases / f"{name}.toml")
        plant = build_plant(case.system)
        gains = pd.read_csv(pipeline_run.out / name / "synthesis_gains.csv")
        Cx, Ce = sound.output_matrices(case, plant.n_areas)
        W = conserved_tie_mode(plant)
        for path in sorted((pipeline_run.out / name).glob("certificate_*.json")):
            cert = json.loads(path.read_text())
            if not (cert.get("certified_loop") in TRUE_LOOPS and cert.get("certified")):
                continue
            seen += 1
            d = from_frame(gains, cert["design"])
            g = cert["parameters"]["gamma"]
            h = checks.hinf_of(plant, d, Cx, Ce, crosscheck=False)
            assert h["stable"] and h["norm"] < g, (path.name, h["norm"], g)
            eig, flag = conserved_mask(composite(plant, d)[0], np.vstack([W, np.zeros_like(W)]))
            assert flag.sum() == 1 and eig[~flag].real.max() < 0, path.name
            if case.theorem == 3:
                K = [a["K"] for a in d.areas]
                ev = np.linalg.eigvals(global_controller_reduced(plant, K, reduced_basis(W))).real
                a, b = case.control_strip.a, case.control_strip.b
                assert np.all((ev > a) & (ev < b)), (path.name, ev.min(), ev.max())
                for area in d.areas:
                    ph = np.linalg.eigvals(area["Phi"]).real
                    assert np.all((ph > case.observer_strip.a) & (ph < case.observer_strip.b)), path.name
    # Case 1: integrated and integrated_at_separated_gamma; Case 2: integrated
    assert seen >= 3


def test_case2_integrated_design_does_not_depend_on_the_linear_solver(pipeline_run, monkeypatch):
    """Issue 20 item 2, the in-process half of the cross-path check (the other half: .ci/run compares
    a fresh run under OPENBLAS_CORETYPE=Sandybridge with the reference written on the default path).
    Case 2's integrated design re-made with Clarabel's other direct solver (qdldl): the same steps,
    the same acceptance decision at every step (status words may differ: they are advice, recorded,
    and no branch reads them), every gain within the tolerance make compare applies to synthesis_gains.csv, of the session
    run's synthesis_gains.csv."""
    import numpy as np
    import pandas as pd

    from pipeline.run import compare

    from pipeline.run import tolerance
    from pipeline.lmi import clarabel_call
    from pipeline.synthesis import sound
    from pipeline.paper.cases import load_case
    from pipeline.model.design import from_frame
    from pipeline.model.plant import build_plant

    ref = json.loads((pipeline_run.out / "case2" / "certificate_integrated.json").read_text())
    monkeypatch.setenv(clarabel_call.DIRECT_SOLVE_ENV, "qdldl")
    case = load_case(pipeline_run.cases / "case2.toml")
    plant = build_plant(case.system)
    with clarabel_call.shared_memo(None):
        d, cert, _ = sound.design(plant, case, map_fn=lambda f, ts: list(map(f, ts)))
    assert cert["certified"], cert["reason"]
    assert [a["purpose"] for a in cert["attempts"]] == [a["purpose"] for a in ref["attempts"]]
    assert [bool(a.get("accepted")) for a in cert["attempts"]] == [bool(a.get("accepted")) for a in ref["attempts"]]
    # the tolerance make compare applies to this very file
    # (per matrix when the section gives each its own, from bench/results/spread.csv)
    tol = tolerance.section(tolerance.load_tolerances(compare.ROOT_TOLERANCES), "synthesis_gains.csv")
    r = from_frame(pd.read_csv(pipeline_run.out / "case2" / "synthesis_gains.csv"), "integrated")
    for a, b in zip(d.areas, r.areas):
        for m in ("K", "L1"):
            t = tol.get("rows", {}).get(m, tol["default"])
            assert np.all(np.abs(a[m] - b[m]) <= t["atol"] + t["rtol"] * np.abs(b[m])), (m, np.abs(a[m] - b[m]).max())


def test_integrated_certificates_recheck_from_their_own_json(pipeline_run):
    """A reviewer re-checks the integrated design's certificate from certificate_integrated.json alone:
    its matrices (``point``), rebuilt into the true-loop LMIs of pipeline.synthesis.dissipative, pass the numpy
    re-check at the certificate's gamma and margin, and the gains are synthesis_gains.csv's; every
    attempt records its status, time and whether the re-check accepted it."""
    import numpy as np
    import pandas as pd

    from pipeline.synthesis import dissipative
    from pipeline.synthesis import ica
    from pipeline.synthesis import sound
    from pipeline.paper.cases import load_case
    from pipeline.model.design import from_frame
    from pipeline.model.plant import build_plant

    for name in ("case1", "case2"):
        cert = json.loads((pipeline_run.out / name / "certificate_integrated.json").read_text())
        assert cert["certified_loop"] in TRUE_LOOPS and cert["certified"]
        case = load_case(pipeline_run.cases / f"{name}.toml")
        plant = build_plant(case.system)
        pt, kappa = sound.point_from_record(cert["point"])
        pb = sound.problem(plant, case, cert["parameters"]["gamma"])
        pb.kappa = kappa
        ok, why, checks = ica.check(pb, pt, cert["parameters"]["gamma"])
        assert ok, why
        assert all(c["margin"] <= -ica.DELTA / 2 for c in checks.values())
        d = from_frame(pd.read_csv(pipeline_run.out / name / "synthesis_gains.csv"), "integrated")
        for i, a in enumerate(d.areas):
            np.testing.assert_allclose(a["K"], pt.K[i], rtol=1e-12)
            np.testing.assert_allclose(a["L1"], pt.L1[i], rtol=1e-12)
        att = cert["attempts"]
        assert att and all(a["status"] and a["wall_time"] > 0 for a in att)
        assert any(a.get("accepted") for a in att)
        assert dissipative.certified(checks, ica.DELTA)[0]


def test_every_design_called_certified_meets_the_true_loop_regions(pipeline_run):
    """For every design any table of the run calls certified (main, fronts, sensitivity), the eigenvalues
    of the true loop Eq. (14), less the conserved mode, recomputed here from its stored gains, lie in the
    reading of the regions the package adopts (``verify.regions``: the union of the strips; without strips
    Re < 0); and ``certified`` is true only for a true-loop ``certified_loop``."""
    import numpy as np

    from pipeline.model.closedloop import composite
    from pipeline.model.design import from_frame
    from pipeline.model.plant import build_plant, conserved_tie_mode
    from pipeline.paper.cases import load_case
    from pipeline.studies.fronts_designs import decay_case
    from pipeline.verify.eigen import conserved_mask
    from pipeline.verify.regions import union_strip

    seen = 0
    for name in ("case1", "case2"):
        folder = pipeline_run.out / name
        case = load_case(pipeline_run.cases / f"{name}.toml")
        plant = build_plant(case.system)
        W = conserved_tie_mode(plant)
        strip = union_strip(case.control_strip, case.observer_strip)
        lo, hi = (strip.a, strip.b) if strip is not None else (-np.inf, 0.0)
        tables = [("synthesis_designs.csv", "synthesis_gains.csv", None),
                  ("fronts_designs.csv", "fronts_gains.csv", None),
                  ("sensitivity_designs.csv", "sensitivity_gains.csv", "cell")]
        for table, gains_name, key in tables:
            rows = pd.read_csv(folder / table)
            gains = pd.read_csv(folder / gains_name)
            assert set(rows["certified"][rows["certified"].astype(bool)].index) <= set(
                rows.index[rows["certified_loop"].isin(TRUE_LOOPS)]), table
            for r in rows[rows["certified"].astype(bool)].itertuples():
                g = gains if key is None else gains[gains[key] == getattr(r, key)]
                d = from_frame(g, r.design)
                eig, flag = conserved_mask(composite(plant, d)[0], np.vstack([W, np.zeros_like(W)]))
                re = eig[~flag].real
                a, b = lo, hi
                if table == "fronts_designs.csv" and r.family == "decay":     # designed against its own strips
                    dc = decay_case(case, r.knob)
                    u = union_strip(dc.control_strip, dc.observer_strip)
                    a, b = u.a, u.b
                assert re.max() < b and re.min() > a, (name, table, r.design, re.max(), re.min())
                seen += 1
    assert seen > 10


def test_every_stored_true_loop_certificate_holds_from_disk_rounded_to_8_digits(pipeline_run):
    """Every certificate file of the run that says certified on a true loop re-checks from the file
    alone, every matrix as stored (nothing recomputed), and still with every number rounded to 8
    significant digits: a certificate that only the solver's in-memory floats satisfy is not auditable.
    Its record carries each LMI's margin (1/s) and the condition number of its Lyapunov matrix."""
    from pipeline.model.plant import build_plant
    from pipeline.paper.cases import load_case
    from pipeline.synthesis import sound

    seen = 0
    for name in ("case1", "case2"):
        case = load_case(pipeline_run.cases / f"{name}.toml")
        plant = build_plant(case.system)
        for path in sorted((pipeline_run.out / name).glob("certificate_*.json")):
            cert = json.loads(path.read_text())
            if not (cert.get("certified_loop") in TRUE_LOOPS and cert.get("certified")):
                continue
            for digits in (None, 8):
                ok, why, checks = sound.recheck_record(plant, case, cert, digits)
                assert ok, (path.name, digits, why)
            assert all("margin" in c for c in cert["checks"].values())
            assert all(c.get("cond_P", c.get("cond", 1.0)) < 1e12 for c in cert["checks"].values())
            seen += 1
    assert seen >= 3
