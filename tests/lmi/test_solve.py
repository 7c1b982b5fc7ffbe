"""The solve driver (pipeline.lmi.solve): as printed not certified, certified variants, re-checks that can fail."""
import numpy as np
import pytest

from pipeline.lmi import solve as lmi
from pipeline.paper.cases import load_case
from pipeline.lmi.conic import DELTA
from pipeline.model.design import from_published
from pipeline.infra.errors import InputError
from pipeline.lmi.recheck import certified, recheck
from pipeline.lmi.spec import make_spec
from pipeline.lmi.variants import VARIANTS


def test_as_printed_is_not_certified_and_its_margin_is_not_negative(spec1):
    out = lmi.synthesize(spec1, "as_printed", "min_t")
    assert not out.certified
    assert out.reason
    # t* >= 0 structurally; the solver meets it to ~1e-9, far inside the 1e-6 margin
    assert out.t_status == "optimal" and out.t_star > -DELTA


def test_variant_is_certified_and_recheck_reproduces_it(spec1):
    out = lmi.synthesize(spec1, "interactions_as_uncertainty", "min_t")
    assert out.certified, out.reason
    assert out.t_star < -DELTA
    sol = out.solution
    checks = recheck(spec1, VARIANTS[out.variant], out.scaling, sol.Z, sol.Q, sol.M1, sol.M2)
    assert certified(checks, DELTA)[0]
    assert all(np.linalg.eigvalsh(z).min() > 0 for z in sol.Z + sol.Q)
    for K, z, m in zip(out.K, sol.Z, sol.M1):
        assert np.allclose(K @ z, m, rtol=1e-9, atol=1e-12)
    assert out.total_time < 5.0
    # a tampered point must fail the same re-check (the check can fail)
    bad = recheck(spec1, VARIANTS[out.variant], out.scaling, [-z for z in sol.Z], sol.Q, sol.M1, sol.M2)
    ok, why = certified(bad, DELTA)
    assert not ok and why


def _relabelled(real, tamper=False):
    """A solve whose status word says optimal_inaccurate (its point kept; ``tamper``: Z negated, so
    that the point fails every re-check)."""
    import dataclasses

    def solve(built, settings=None):
        sol = real(built, settings)
        if sol.Z is None:
            return sol
        Z = [-z for z in sol.Z] if tamper else sol.Z
        return dataclasses.replace(sol, status="optimal_inaccurate", Z=Z)
    return solve


def test_an_inaccurate_status_with_a_point_that_rechecks_is_accepted_and_recorded(spec1, monkeypatch):
    """Issue 18 item 4: the status word is advice, the numpy re-check the certificate. Every solve
    relabelled optimal_inaccurate: the pilot, the design and t* are still accepted, because their
    points re-check; each attempt records both the status and the re-check."""
    from pipeline.lmi.conic import solve
    monkeypatch.setattr(lmi, "solve", _relabelled(solve))
    out = lmi.synthesize(spec1, "decoupled", "feasibility")
    assert out.certified, out.reason
    assert all(a["status"] == "optimal_inaccurate" for a in out.attempts)
    assert out.attempts[0]["accepted"] and out.attempts[0]["recheck_max"] <= -DELTA / 2
    assert out.t_status == "optimal_inaccurate" and out.t_star is not None and out.t_source.startswith("t*")


def test_an_inaccurate_point_that_fails_the_recheck_is_never_certified(spec1, monkeypatch):
    """The same relabelled solves, their points tampered with (Z negated): nothing is certified, t* is
    empty (no point re-checks with its own t), the status and the recomputed margin are recorded."""
    from pipeline.lmi.conic import solve
    monkeypatch.setattr(lmi, "solve", _relabelled(solve, tamper=True))
    out = lmi.synthesize(spec1, "decoupled", "min_t")
    assert not out.certified and out.K is None
    assert out.t_star is None and out.t_source is None and out.t_status == "optimal_inaccurate"
    assert out.t_recomputed is not None and np.isfinite(out.t_recomputed)
    assert not any(a.get("accepted") for a in out.attempts)
    assert sum(a["purpose"].startswith("t*") for a in out.attempts) == 1 + lmi.T_RETRIES


def test_t_star_is_the_margin_recomputed_at_a_named_solve(spec1):
    """t* is reported from a re-checked point: the largest scaled eigenvalue numpy recomputes at the
    point of the solve ``t_source`` names, which agrees with the solver's own t to T_AGREE."""
    out = lmi.synthesize(spec1, "interactions_as_uncertainty", "feasibility")
    src = [a for a in out.attempts if a["purpose"] == out.t_source]
    assert len(src) == 1 and src[0]["accepted"]
    assert src[0]["t_recomputed"] == out.t_star and abs(src[0]["t"] - out.t_star) <= lmi.T_AGREE


def test_published_case1_gains_satisfy_the_variant_not_the_printed_lmi(case1, plant):
    """With K, L1 fixed to the printed Case 1 gains, the interactions-as-uncertainty LMI
    (C_x = C_e = I) has a certified (Z, Q); as printed it cannot (structural)."""
    d = from_published(case1.published, plant)
    gains = ([a["K"] for a in d.areas], [a["L1"] for a in d.areas])
    spec = make_spec(plant, case1.gamma, case1.eps1, case1.eps2)
    ok = lmi.synthesize(spec, "interactions_as_uncertainty", "feasibility", fixed_gains=gains)
    assert ok.certified, ok.reason
    bad = lmi.synthesize(spec, "as_printed", "feasibility", fixed_gains=gains)
    assert not bad.certified and bad.t_star > -DELTA


def _case_with(tmp_path, extra: str):
    src = (load_case.__globals__["Path"](__file__).resolve().parents[2] / "paper_cases")
    for f in ("three_area.toml", "published_case1.toml"):
        (tmp_path / f).write_text((src / f).read_text())
    text = (src / "case1.toml").read_text()
    text = text.replace('objective = "min_gain"\n', extra)
    p = tmp_path / "case1.toml"
    p.write_text(text)
    return p


def test_case_file_rejects_unknown_objective(tmp_path):
    p = _case_with(tmp_path, 'objective = "fastest"\n')
    with pytest.raises(InputError, match="synthesis.objective"):
        load_case(p)


def test_case_file_rejects_cx_ce_row_mismatch(tmp_path):
    rows = "[" + ", ".join(["[" + ", ".join(["0.0"] * 15) + "]"] * 2) + "]"
    p = _case_with(tmp_path, 'objective = "min_gain"\n').read_text()
    p2 = tmp_path / "case1.toml"
    p2.write_text(p.replace('Cx = "identity"', f"Cx = {rows}"))
    # every C choice is n x n since issue 21 (the separated baseline assumes it), so rows cannot differ
    with pytest.raises(InputError, match="must be 15x15"):
        load_case(p2)


def test_analyse_gains_keeps_a_certificate_a_later_solve_disagrees_with(monkeypatch):
    """The printed Case 2 gains, decoupled, C = 0, under OPENBLAS_CORETYPE=Sandybridge: the second solve's
    point re-checked at t = -0.483 (3e-6 from its own t, over T_AGREE), the third, in other coordinates,
    stopped at t = +1.53 and agreed, and the gains were reported not certified. The re-check is the
    certificate: the earlier point is kept. Scripted solves, so the path does not matter."""
    from types import SimpleNamespace

    from pipeline.lmi import solve as lmi

    script = iter([(-0.2956, -0.2956 + 2e-5), (-0.48300, -0.48300 + 3e-6), (1.534, 1.534)])
    monkeypatch.setattr(lmi, "_structural", lambda spec, v: None)
    monkeypatch.setattr(lmi, "build", lambda *a, **k: None)

    def fake_solve(bt, settings):
        t, t_rec = next(script)
        return SimpleNamespace(Z=[np.eye(1)], Q=[np.eye(1)], t=t, status="optimal_inaccurate", t_rec=t_rec)

    last = {}

    def fake_solve_tracking(bt, settings):
        last["st"] = fake_solve(bt, settings)
        return last["st"]

    monkeypatch.setattr(lmi, "solve", fake_solve_tracking)
    monkeypatch.setattr(lmi, "_attempt", lambda purpose, bt, st: {"purpose": purpose, "status": st.status})
    monkeypatch.setattr(lmi, "_moments", lambda st, fixed: (None, None))
    monkeypatch.setattr(lmi, "recheck", lambda *a, **k: {"lmi": {"margin": last["st"].t_rec}})
    monkeypatch.setattr(lmi, "_max_scaled", lambda ch: ch["lmi"]["margin"])
    monkeypatch.setattr(lmi, "certified", lambda ch, margin: (ch["lmi"]["margin"] <= -margin, "lmi"))
    monkeypatch.setattr(lmi, "gains", lambda Z, Q, M1, M2: ([1.0], [1.0], [1.0], [1.0]))
    out = lmi.analyse_gains(SimpleNamespace(n=3), lmi.VARIANTS["decoupled"], ([None], [None]), scaling="given")
    assert out.certified and out.t_star == pytest.approx(-0.48300 + 3e-6) and len(out.attempts) == 3

    # and without an earlier certificate, an agreeing t >= 0 still means not certified
    script = iter([(0.3, 0.3 + 2e-5), (1.534, 1.534)])
    out = lmi.analyse_gains(SimpleNamespace(n=3), lmi.VARIANTS["decoupled"], ([None], [None]), scaling="given")
    assert not out.certified and out.t_star == pytest.approx(1.534)
