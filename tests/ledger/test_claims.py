"""The ledger: the protocol holds, cases are found by theorem, and every verdict can go either way."""
import copy

import pandas as pd
import pytest

from claimtables import eigenvalues, metrics, tables
from pipeline.ledger import claims
from pipeline.ledger import protocol
from pipeline.ledger.protocol import FAILS, HOLDS, NOT_CHECKABLE, NOT_REPRODUCED, REPRODUCED, counts, problems


def verdict(L, cid, design, reading):
    r = L[(L["id"] == cid) & (L["design"] == design) & L["reading"].str.startswith(reading)]
    assert len(r) == 1, (cid, design, reading, r)
    return r["verdict"].item(), r["measured"].item()


@pytest.fixture
def t():
    return tables()


def test_ledger_obeys_the_protocol_with_any_case_names(t):
    L = claims.ledger(t)
    assert problems(L) == []
    assert list(L.columns) == protocol.COLUMNS
    base = {i.split("[")[0].rstrip("ab") if i[-1] in "ab" and i[:-1] in {c.id for c in claims.CLAIMS} else i
            for i in L["id"]}
    assert base == {c.id for c in claims.CLAIMS}
    # one claim, one reading, every design: the printed gains' rows are paper, ours are ours
    c05 = L[L["id"] == "C05b"]
    assert set(c05["design"]) == {"published", "integrated", "separated"}
    assert set(c05[c05["design"] == "published"]["scope"]) == {"paper"}
    assert set(c05[c05["design"] != "published"]["scope"]) == {"ours"}
    assert set(L[L["id"].str.startswith("B")]["scope"]) == {"beyond"}


def test_protocol_fails_when_a_reading_is_checked_differently_for_one_design(t):
    L = claims.ledger(t)
    bad = L.copy()
    k = bad.index[(bad["id"] == "C08") & (bad["design"] == "separated")][0]
    bad.loc[k, "check"] = bad.loc[k, "check"] + " (looser for the baseline)"
    assert any("check differs between designs" in p for p in problems(bad))
    dup = pd.concat([L, L.iloc[[0]]], ignore_index=True)
    assert any("duplicate key" in p for p in problems(dup))
    nc = L.copy()
    nc.loc[0, ["verdict", "measured"]] = [NOT_CHECKABLE, ""]
    assert any("without a reason" in p for p in problems(nc))


def test_headline_counts_only_scope_paper(t):
    L = claims.ledger(t)
    paper = counts(L)
    assert sum(paper.values()) == int((L["scope"] == "paper").sum())
    assert sum(counts(L, None).values()) == len(L) > sum(paper.values())
    assert sum(counts(L, "ours").values()) == int((L["scope"] == "ours").sum()) > 0


def test_cases_are_found_by_theorem_even_without_certificates(t):
    for c in t.values():
        c["certificates"] = {}
    L = claims.ledger(t)
    assert "alpha" in verdict(L, "C05a", "published", "C = I")[1]      # Theorem 2 <- no strips
    assert "beta" in verdict(L, "C05b", "published", "C = I")[1]       # Theorem 3 <- strips


def test_two_cases_with_one_theorem_each_get_their_rows(t):
    t["gamma"] = copy.deepcopy(t["alpha"])
    L = claims.ledger(t)
    assert {"C05a[alpha]", "C05a[gamma]"} <= set(L["id"]) and problems(L) == []


def test_a_missing_theorem_is_not_checkable_not_an_error(t):
    del t["beta"]
    L = claims.ledger(t)
    assert verdict(L, "C08", "", "per area")[0] == NOT_CHECKABLE
    assert verdict(L, "C12", "", "improved")[0] == NOT_CHECKABLE
    assert problems(L) == []


def test_empty_tables_give_not_checkable_everywhere():
    t = {"x": {name: None for name in claims.TABLES} | {"certificates": {}}}
    L = claims.ledger(t)
    assert set(L["verdict"]) == {NOT_CHECKABLE} and problems(L) == []


# --------------------------------------------------------------------------- each verdict goes either way

def test_hinf_follows_the_norm_under_each_reading(t):
    L = claims.ledger(t)
    assert verdict(L, "C05b", "published", "C = I")[0] == NOT_REPRODUCED           # 4.4 > 1
    assert verdict(L, "C05b", "published", "frequency")[0] == REPRODUCED          # 0.44 < 1
    assert verdict(L, "C05b", "integrated", "C = I")[0] == HOLDS             # 0.5 < 1


def test_strips_global_reading_excludes_only_the_conserved_mode(t):
    L = claims.ledger(t)
    assert verdict(L, "C08", "published", "global")[0] == REPRODUCED   # the mode at 0 is outside, and excluded
    t["beta"]["eigenvalues"] = eigenvalues(True, slow={"published": -0.9, "integrated": -1.5, "separated": -2.0})
    L = claims.ledger(t)
    v, m = verdict(L, "C08", "published", "global")
    assert v == NOT_REPRODUCED and "-0.900" in m
    assert verdict(L, "C08", "published", "per area")[0] == REPRODUCED   # the per-area reading does not see it
    assert verdict(L, "C17", "published", "composite")[0] == NOT_REPRODUCED


def test_almost_real_against_the_baseline(t):
    L = claims.ledger(t)
    assert verdict(L, "C07", "published", "interconnected")[0] == REPRODUCED
    t["alpha"]["eigenvalues"] = eigenvalues(False, imag={"published": 2.0, "integrated": 0.1, "separated": 1.0})
    L = claims.ledger(t)
    assert verdict(L, "C07", "published", "interconnected")[0] == NOT_REPRODUCED   # zeta 0.6 < 0.707
    assert verdict(L, "C07", "integrated", "interconnected")[0] == HOLDS


def test_not_better_placed(t):
    L = claims.ledger(t)
    assert verdict(L, "C19", "published", "global")[0] == REPRODUCED     # -1.5 is right of the baseline's -2
    t["beta"]["eigenvalues"] = eigenvalues(True, slow={"published": -2.5, "integrated": -1.5, "separated": -2.0})
    assert verdict(claims.ledger(t), "C19", "published", "global")[0] == NOT_REPRODUCED


def test_robust_stability_of_the_global_loop(t):
    L = claims.ledger(t)
    assert verdict(L, "C18a", "separated", "global")[0] == HOLDS
    assert verdict(L, "C18a", "separated", "interactions")[0] == NOT_CHECKABLE    # no readings.csv
    t["alpha"]["eigenvalues"] = eigenvalues(False, slow={"published": -1.5, "integrated": -1.5, "separated": 0.1})
    assert verdict(claims.ledger(t), "C18a", "separated", "global")[0] == FAILS
    t["alpha"]["readings"] = pd.DataFrame([
        dict(design="separated", quantity="stable_interactions_0_to_1", value=1.0, unit="1"),
        dict(design="separated", quantity="interaction_margin", value=1.7, unit="1"),
        dict(design="published", quantity="stable_interactions_0_to_1", value=0.0, unit="1")])
    L = claims.ledger(t)
    assert verdict(L, "C18a", "separated", "interactions")[0] == HOLDS
    assert verdict(L, "C18a", "published", "interactions")[0] == NOT_REPRODUCED


def test_performance_with_effort_and_matched_effort(t):
    L = claims.ledger(t)
    v, m = verdict(L, "C10", "integrated", "equal gamma")
    assert v == HOLDS and "peak |u| 0.1 vs 0.15" in m and "gamma: integrated 7.5, separated 7.5" in m
    # 1.5x: the equal-gamma baseline already is at matched effort, so its comparison is this row's verdict
    v, m = verdict(L, "C10", "integrated", "matched effort")
    assert v == verdict(L, "C10", "integrated", "equal gamma")[0] == HOLDS and "within 2x" in m
    slow = metrics(scale={"published": 0.5, "integrated": 1.5, "separated": 1.0})     # efforts still 1.5x apart
    L = claims.ledger({**t, "alpha": {**t["alpha"], "metrics": slow}})
    assert verdict(L, "C10", "integrated", "matched effort")[0] == FAILS
    t["alpha"]["metrics"] = metrics(scale={"published": 0.5, "integrated": 1.5, "separated": 1.0},
                                    effort={"published": 1.0, "integrated": 1.0, "separated": 5.0})
    L = claims.ledger(t)
    assert verdict(L, "C10", "integrated", "equal gamma")[0] == FAILS
    assert "more than 2x" in verdict(L, "C10", "integrated", "matched effort")[1]
    # a matched baseline, when synthesis provides one, is compared like the other
    m = t["alpha"]["metrics"]
    matched = m[m["design"] == "published"].assign(design="separated_matched")
    matched.loc[matched["metric"].isin(["peak", "settling_time", "itae", "zero_crossings"]) & (matched["signal"] != "u"), "value"] *= 4
    t["alpha"]["metrics"] = pd.concat([m, matched], ignore_index=True)
    assert verdict(claims.ledger(t), "C10", "integrated", "matched effort")[0] == HOLDS


def test_better_lfc_performance(t):
    L = claims.ledger(t)
    assert verdict(L, "C11", "integrated", "equal gamma")[0] == HOLDS
    t["beta"]["metrics"] = metrics(scale={"published": 0.2, "integrated": 0.5, "separated": 0.4})
    L = claims.ledger(t)
    assert verdict(L, "C11", "integrated", "equal gamma")[0] == FAILS
    assert verdict(L, "C20", "integrated", "equal gamma")[0] == FAILS
    assert verdict(L, "C20", "published", "equal gamma")[0] == REPRODUCED


def test_case2_over_case1_checks_its_assumption(t):
    L = claims.ledger(t)
    assert verdict(L, "C12", "published", "improved")[0] == REPRODUCED            # ratios 0.4
    assert verdict(L, "C12", "published", "greatly")[0] == REPRODUCED
    t["beta"]["metrics"] = metrics(scale={"published": 0.3, "integrated": 0.2, "separated": 0.4})
    L = claims.ledger(t)
    assert verdict(L, "C12", "published", "improved")[0] == REPRODUCED            # 0.6 < 1
    assert verdict(L, "C12", "published", "greatly")[0] == NOT_REPRODUCED         # 0.6 > 1/2
    t["beta"]["metrics"] = metrics(scale={"published": 0.6, "integrated": 0.2, "separated": 0.4})
    assert verdict(claims.ledger(t), "C12", "published", "improved")[0] == NOT_REPRODUCED
    # a different first step: the comparison's premise fails
    t["beta"]["metrics"] = metrics(steps=(-1.0, 0.15))
    v, m = verdict(claims.ledger(t), "C12", "published", "improved")
    assert v == NOT_CHECKABLE and "assumption fails" in m
    # a zero first step in both cases: not checkable, and no ZeroDivisionError
    t["alpha"]["metrics"] = metrics(steps=(0.0, 0.15), scale={"published": 0.0, "integrated": 0.0, "separated": 0.0})
    t["beta"]["metrics"] = metrics(steps=(0.0, 0.15), scale={"published": 0.0, "integrated": 0.0, "separated": 0.0})
    L = claims.ledger(t)
    assert verdict(L, "C12", "published", "improved")[0] == NOT_CHECKABLE and problems(L) == []


def test_printed_gains_entrywise_normwise_and_feasible_set(t):
    L = claims.ledger(t)
    assert verdict(L, "C13", "integrated", "entrywise")[0] == REPRODUCED          # 5 %
    assert verdict(L, "C14", "integrated", "normwise")[0] == NOT_REPRODUCED       # 50 %
    assert verdict(L, "C13", "published", "feasible set")[0] == NOT_CHECKABLE


def _case_file_row(formulations: pd.DataFrame, certified, status="optimal", t_star=-0.87) -> pd.DataFrame:
    """formulations.csv with the decoupled row as the case file's, and its test of the printed gains."""
    f = formulations.assign(in_case_file=formulations["variant"].eq("decoupled"))
    f["published_certified"] = [certified if v else 0.0 for v in f["in_case_file"]]
    f["published_t_status"], f["published_t_star"] = status, t_star
    return f


def test_feasible_set_follows_the_lmi_test_of_the_printed_gains_not_the_bounded_sample(t):
    """A printed design that passes the case's LMI is inside the feasible set, whatever range a sample
    kept finite by kappa and the radius spans (Case 2: 0/18 inside the sample, yet t* = -0.871)."""
    sample = pd.DataFrame({"quantity": ["K"] * 3 + ["K_norm"] * 3, "system": "", "area": [1, 2, 3] * 2,
                           "printed": [2351.8, 4455.7, 5029.5, 3522.0, 6591.0, 7438.0],
                           "sampled_min": [26.0] * 6, "sampled_max": [475.0, 600.0, 700.0, 651.6, 883.3, 1121.0],
                           "inside": [False] * 6, "n_samples": [22] * 6})
    t["beta"]["feasible_set"] = sample
    t["beta"]["certificates"]["integrated"]["rule"] = {"kappa": 1e5}
    t["beta"]["formulations"] = _case_file_row(t["beta"]["formulations"], 1.0)
    v, m = verdict(claims.ledger(t), "C14", "published", "feasible set")
    assert v == REPRODUCED and "pass the case's LMI" in m and "t* = -0.87" in m
    # the row says what bounds the sample, and how far it reached
    assert "kappa = 1e+05" in m and "radius" in m and "sampled ||K_i|| <= 651.6, 883.3, 1121 vs printed 3522" in m
    # the reverse: a sample that contains every printed entry does not make a failed LMI test pass
    t["beta"]["feasible_set"] = sample.assign(inside=True)
    t["beta"]["formulations"] = _case_file_row(t["beta"]["formulations"], 0.0, t_star=0.1)
    v, m = verdict(claims.ledger(t), "C14", "published", "feasible set")
    assert v == NOT_REPRODUCED and "fail the case's LMI" in m
    # an undecided solve of the case's LMI falls back on the study's own test, else stays undecided
    t["beta"]["formulations"] = _case_file_row(t["beta"]["formulations"], 0.0, status="solver_error")
    assert verdict(claims.ledger(t), "C14", "published", "feasible set")[0] == NOT_CHECKABLE
    pin = pd.DataFrame([{"quantity": "printed_in_set", "system": "optimal", "area": 0, "printed": 1.0,
                         "inside": True, "n_samples": 1}])
    t["beta"]["feasible_set"] = pd.concat([sample, pin], ignore_index=True)
    v, m = verdict(claims.ledger(t), "C14", "published", "feasible set")
    assert v == REPRODUCED and "study's own test" in m and "certified" in m


def test_same_indices(t):
    L = claims.ledger(t)
    assert verdict(L, "C21a", "separated", "same indices")[0] == HOLDS
    t["alpha"]["certificates"]["separated"]["parameters"]["gamma"] = 7.92
    assert verdict(claims.ledger(t), "C21a", "separated", "same indices")[0] == FAILS


def test_beyond_rows_read_the_study_tables(t):
    t["alpha"]["robustness"] = pd.DataFrame({"design": ["published", "integrated", "separated"],
                                             "fraction_stable": [1.0, 0.995, 0.6], "hinf": [2.0, 2.1, 1.9]})
    t["alpha"]["sensitivity"] = pd.DataFrame({"gamma": [6.0, 7.5, 9.0], "eps1": [0.01] * 3, "eps2": [0.01] * 3,
                                              "verdict": [REPRODUCED, REPRODUCED, NOT_REPRODUCED]})
    t["beta"]["sensitivity"] = pd.DataFrame({"gamma": [1.0, 2.0], "eps1": [1e-4] * 2, "eps2": [1e-3] * 2,
                                             "verdict": [REPRODUCED, REPRODUCED]})
    L = claims.ledger(t)
    assert verdict(L, "B01a", "integrated", "parametric")[0] == HOLDS
    assert verdict(L, "B01a", "separated", "parametric")[0] == FAILS
    v, m = verdict(L, "B02a", "", "grid")
    assert v == FAILS and "fragile" in m and "gamma = 9" in m
    assert verdict(L, "B02b", "", "grid")[0] == HOLDS
    # a cell where a design is not certified is no loss: counted apart; a varied choice is named by its axis
    t["beta"]["sensitivity"] = pd.DataFrame({
        "axis": ["gamma", "gamma", "outputs"], "value": ["1", "2", "identity"], "gamma": [1.0, 2.0, 1.0],
        "verdict": ["integrated", "not_comparable", "integrated"],
        "integrated_beats_separated": [True, pd.NA, True]})
    v, m = verdict(claims.ledger(t), "B02b", "", "grid")
    assert v == HOLDS and "2/2 comparable cells (1 not comparable)" in m
    t["beta"]["sensitivity"].loc[2, ["verdict", "integrated_beats_separated"]] = ["separated", False]
    v, m = verdict(claims.ledger(t), "B02b", "", "grid")
    assert v == FAILS and "differs at outputs = identity, gamma = 1" in m
    t["alpha"]["robustness"] = pd.DataFrame({"design": ["published"], "odd": [1]})
    assert verdict(claims.ledger(t), "B01a", "published", "parametric")[0] == NOT_CHECKABLE


def test_consistency_claim_follows_the_table(t):
    assert verdict(claims.ledger(t), "C01", "published", "printed")[0] == REPRODUCED
    from claimtables import consistency
    t["beta"]["consistency"] = consistency(False)
    assert verdict(claims.ledger(t), "C01", "published", "printed")[0] == NOT_REPRODUCED


def test_load_tables_reads_certificates_and_tolerates_missing_files(tmp_path):
    import json
    d = tmp_path / "anything"
    d.mkdir()
    (d / "certificate_integrated.json").write_text(json.dumps({"theorem": 3}))
    (d / "certificate_broken.json").write_text("{not json")
    (d / "metrics.csv").write_text("")        # an empty file is a missing table, not a crash
    t = claims.load_tables(tmp_path, ["anything"])
    assert t["anything"]["certificates"] == {"integrated": {"theorem": 3}}
    assert t["anything"]["metrics"] is None and t["anything"]["gains"] is None
    assert problems(claims.ledger(t)) == []


def test_every_claim_quotes_the_paper_and_states_its_readings():
    ids = [c.id for c in claims.CLAIMS]
    assert len(ids) == len(set(ids))
    for c in claims.CLAIMS:
        assert c.quote and c.section and c.readings
        labels = [r.label for r in c.readings]
        assert len(labels) == len(set(labels)), c.id
        assert all(r.definition and r.check and r.implied in ("yes", "no", "") for r in c.readings), c.id


def _true_loop(cert: dict, certified: bool = True, **formulation) -> dict:
    return {**cert, "certified_loop": "true_loop", "certified": certified,
            "formulation": {**cert["formulation"], **formulation},
            "parameters": {**cert["parameters"], "case_gamma": cert["parameters"]["gamma"]}}


def test_interactions_kept_means_a_design_certified_on_the_true_loop(t):
    """C22 holds only for an integrated design whose certificate speaks about the true loop (Delta A
    in both equations) and says certified; the paper-LMI variants of formulations.csv, certified for
    their own simplified loops, never make it hold (issue 18: none keeps Delta A x in the state
    equation)."""
    t["alpha"]["formulations"] = t["alpha"]["formulations"].assign(certified=True)
    L = claims.ledger(t)
    v, m = verdict(L, "C22a", "", "kept, C = I")
    assert v == NOT_CHECKABLE and "3/3 certified for their own simplified loops" in m
    c = t["alpha"]["certificates"]
    c["integrated"] = _true_loop(c["integrated"])
    L = claims.ledger(t)
    assert verdict(L, "C22a", "", "kept, C = I")[0] == HOLDS
    assert verdict(L, "C22a", "", "kept, the case's")[0] == HOLDS
    c["integrated"] = _true_loop(c["integrated"], certified=False)
    assert verdict(claims.ledger(t), "C22a", "", "kept, C = I")[0] == FAILS
    c["integrated"] = _true_loop(c["integrated"], Cx="frequency", Ce="frequency")
    L = claims.ledger(t)
    assert verdict(L, "C22a", "", "kept, C = I")[0] == NOT_CHECKABLE        # no C = I design was made
    assert verdict(L, "C22a", "", "kept, the case's")[0] == HOLDS
    # a true-loop certificate at a gamma above the case's does not count
    c["integrated"]["parameters"]["gamma"] = 9.0
    assert verdict(claims.ledger(t), "C22a", "", "kept, the case's")[0] == FAILS


def test_same_indices_reads_global_and_per_area_strips_alike(t):
    """C21: a global strip (the sound design's one pair) and a per-area list of the same pair are the
    same index; a different pair, or a decay bound only one design imposes, is a difference."""
    c = t["alpha"]["certificates"]
    c["integrated"]["parameters"]["control_strip"] = [-4.0, -1.0]
    c["separated"]["parameters"]["control_strips"] = [[-4.0, -1.0]] * 3
    c["separated"]["parameters"].update(eps1=0.01, eps2=0.01, gamma=7.5)
    v, m = verdict(claims.ledger(t), "C21a", "separated", "same indices")
    assert v == HOLDS and "control strip" in m, m
    c["separated"]["parameters"]["control_strips"] = [[-4.0, -1.0], [-4.0, -1.5], [-4.0, -1.0]]
    v, m = verdict(claims.ledger(t), "C21a", "separated", "same indices")
    assert v == FAILS and "control strip" in m


def test_study_tables_in_the_shapes_the_data_dictionary_announces(t):
    # per-draw robustness rows (stable, no fraction column) and feasible-set rows named like K_1(1,3)
    t["alpha"]["robustness"] = pd.DataFrame({"design": ["published"] * 4 + ["separated"] * 4,
                                             "draw": [1, 2, 3, 4] * 2, "stable": [True] * 4 + [True, False] * 2,
                                             "settling_time": [30.0] * 8})
    t["alpha"]["feasible_set"] = pd.DataFrame({"quantity": ["K_1(1,1)", "K_1(1,2)", "eig_1"], "area": [1, 1, 1],
                                               "sampled_min": [0, 0, -2], "sampled_max": [1, 1, -1],
                                               "printed": [0.5, 0.5, -3], "inside": [True, True, False]})
    L = claims.ledger(t)
    v, m = verdict(L, "B01a", "published", "parametric")
    assert v == HOLDS and "4 draws" in m
    assert verdict(L, "B01a", "separated", "parametric")[0] == FAILS     # 0.5
    v, m = verdict(L, "C13", "published", "feasible set")
    assert "2/2 printed K" in m                                  # the eigenvalue row is apart
    assert v == NOT_CHECKABLE and "no LMI test" in m            # a sample alone decides nothing


def test_wide_metrics_are_pivoted_once_per_table_and_follow_a_new_table(t):
    """checks_performance._metrics caches the pivot by the long table's identity: the same table gives the
    same frame (equal to metrics.wide), an edited copy gives its own pivot, and the ledger leaves the
    long table as it was."""
    from pipeline.ledger import checks_performance
    from pipeline.simulation.metrics import wide

    case = next(iter(t))
    before = t[case]["metrics"].copy()
    a, b = checks_performance._metrics(t, case), checks_performance._metrics(t, case)
    assert a is b and a.equals(wide(t[case]["metrics"]))
    claims.ledger(t)
    assert t[case]["metrics"].equals(before)
    t2 = copy.deepcopy(t)
    t2[case]["metrics"].loc[t2[case]["metrics"].index[0], "value"] += 1.0
    c = checks_performance._metrics(t2, case)
    assert c is not a and not c.equals(a) and c.equals(wide(t2[case]["metrics"]))


@pytest.mark.parametrize("encode", [bool, int, float, str, lambda b: f"{float(b)}"],
                         ids=["bool", "0/1 int", "1.0/0.0 float", "True/False string", "'1.0' string"])
def test_certified_flags_read_alike_in_every_encoding(t, encode):
    """formulations.csv is tidy, and pivoted wide its certified flags are 1.0/0.0 floats: C22 and C03 must
    read them as the booleans they are (a string comparison with "True" made C22a false whatever the
    table said)."""
    f = t["alpha"]["formulations"]
    t["alpha"]["formulations"] = f.assign(certified=[encode(b) for b in (False, True, True, True)])
    L = claims.ledger(t)
    v, m = verdict(L, "C22a", "", "kept, C = I")
    assert "3/3 certified for their own simplified loops" in m
    t["alpha"]["formulations"] = f.assign(certified=[encode(b) for b in (True, False, False, False)])
    L = claims.ledger(t)
    assert "0/3 certified" in verdict(L, "C22a", "", "kept, C = I")[1]
    v, m = verdict(L, "C03", "", "as printed")
    assert v == REPRODUCED and "certified: True" in m


def _settling(m: pd.DataFrame, design: str, seconds: float) -> pd.DataFrame:
    """The long metrics table with ``design``'s df settling time set (NaN = not settled in its window)."""
    m = m.copy()
    sel = (m["design"] == design) & (m["signal"] == "df") & (m["metric"] == "settling_time")
    m.loc[sel, "value"] = seconds
    return m


def test_case2_over_case1_an_unsettled_response_bounds_the_ratio_on_one_side_only(t):
    """Not settled within a window means slower than the window's length, nothing more: 'inf s -> inf s'
    is not a ratio of 1 (not improved) but not comparable, and a settled Case 1 against an unsettled
    Case 2 decides only when Case 2's window outlasts Case 1's settling time (windows here are 5 s)."""
    nan = float("nan")
    t["alpha"]["metrics"] = _settling(t["alpha"]["metrics"], "integrated", nan)
    t["beta"]["metrics"] = _settling(t["beta"]["metrics"], "integrated", nan)
    v, m = verdict(claims.ledger(t), "C12", "integrated", "improved")        # peak x0.4 passes
    assert v == NOT_CHECKABLE and "not settled in either case" in m
    t["alpha"]["metrics"] = _settling(t["alpha"]["metrics"], "integrated", 20.0)
    v, m = verdict(claims.ledger(t), "C12", "integrated", "improved")
    assert v == NOT_CHECKABLE and "not decided" in m                          # > 5 s says nothing against 20 s
    t["alpha"]["metrics"] = _settling(t["alpha"]["metrics"], "integrated", 4.0)
    assert verdict(claims.ledger(t), "C12", "integrated", "improved")[0] == FAILS   # > 5 s > 4 s
    t["alpha"]["metrics"] = _settling(t["alpha"]["metrics"], "integrated", nan)
    t["beta"]["metrics"] = _settling(t["beta"]["metrics"], "integrated", 1.0)
    assert verdict(claims.ledger(t), "C12", "integrated", "improved")[0] == HOLDS       # 1 s vs > 5 s
    assert verdict(claims.ledger(t), "C12", "integrated", "greatly")[0] == HOLDS        # x < 0.2
    # a failing peak ratio decides alone, whatever the settling
    t["beta"]["metrics"] = _settling(metrics(scale={"published": 0.2, "integrated": 0.6, "separated": 0.4}),
                                     "integrated", nan)
    v, m = verdict(claims.ledger(t), "C12", "integrated", "greatly")
    assert v == FAILS and "peak ratio fails" in m


def test_gain_differences_are_plain_numbers_never_huge_percentages(t):
    """A printed entry of 0.0001 turns a modest difference into 84,558 %: the ledger says how many
    times the printed entry's size the difference is, and prints no percentage at all."""
    from claimtables import gain_comparison
    t["alpha"]["gain_comparison"] = gain_comparison(836.8)
    L = claims.ledger(t)
    for reading in ("entrywise", "normwise"):
        v, m = verdict(L, "C13", "integrated", reading)
        assert v == NOT_REPRODUCED and "%" not in m and "837" in m, m
    assert "837 times the printed entry" in verdict(L, "C13", "integrated", "entrywise")[1]
    assert "0.5" in verdict(L, "C14", "integrated", "normwise")[1]              # small ones stay plain: 0.5


def test_our_designs_and_studies_hold_or_fail_only_the_printed_results_are_reproduced(t):
    """Scope ours and beyond are not replications of the paper: their verdicts read holds / fails."""
    from pipeline.infra import schema
    from pipeline.ledger.protocol import VERDICTS, VERDICTS_BY_SCOPE
    t["alpha"]["robustness"] = pd.DataFrame({"design": ["published", "integrated"], "fraction_stable": [1.0, 0.5]})
    L = claims.ledger(t)
    for scope, words in VERDICTS_BY_SCOPE.items():
        assert set(L[L["scope"] == scope]["verdict"]) <= set(words), scope
    assert verdict(L, "C05b", "published", "frequency")[0] == REPRODUCED        # paper: the printed gains
    assert verdict(L, "C05b", "integrated", "C = I")[0] == HOLDS                  # ours: 0.5 < 1
    assert verdict(L, "C05b", "separated", "C = I")[0] == HOLDS
    assert verdict(L, "B01a", "published", "parametric")[0] == HOLDS              # beyond, even for printed gains
    assert verdict(L, "B01a", "integrated", "parametric")[0] == FAILS
    assert {"holds", "fails"} <= set(L["verdict"]) and problems(L) == []
    # C20's text names C10's and C11's outcome in words that fit both of its scopes
    assert "reproduced" not in verdict(L, "C20", "integrated", "equal gamma")[1]
    for cols in ("check", "reading"):
        assert not L[cols].str.contains("reproduced when").any(), cols
    # the protocol refuses a paper word on a row of ours, and the data dictionary lists every word
    bad = L.copy()
    k = bad.index[(bad["id"] == "C05b") & (bad["design"] == "integrated")][0]
    bad.loc[k, "verdict"] = REPRODUCED
    assert any("not a word of scope ours" in p for p in problems(bad))
    col = next(c for c in schema.TABLES["claims.csv"].columns if c.name == "verdict")
    assert set(col.values) == set(VERDICTS)


def _row(cid, reading, implied, design, v, scope="paper"):
    return dict(id=cid, scope=scope, section="4", claim="q", reading=f"{reading}: its definition",
                implied_by_paper=implied, design=design, check="c", measured="m", verdict=v)


def test_one_verdict_per_claim_id_under_the_implied_reading_for_the_printed_gains():
    """37 rows over 20 ids are 20 claims: each id's verdict is that of the printed gains under the reading
    the paper implies (else the undecided readings, else the rest); rows are counted apart."""
    from pipeline.ledger.protocol import MIXED, claim_verdicts, counts_by_id
    L = pd.DataFrame([
        _row("C05", "C = I", "yes", "published", NOT_REPRODUCED),
        _row("C05", "frequency outputs", "no", "published", REPRODUCED),
        _row("C05", "C = I", "yes", "integrated", HOLDS, scope="ours"),
        _row("C13", "entrywise", "no", "integrated", NOT_REPRODUCED),           # scope paper, not the printed gains
        _row("C13", "feasible set", "yes", "published", REPRODUCED),
        _row("C12", "improved", "", "published", REPRODUCED),
        _row("C12", "greatly improved", "", "published", NOT_REPRODUCED),       # no reading implied, and they differ
        _row("C17", "composite", "no", "published", NOT_REPRODUCED),            # the only reading, though not implied
        _row("C10", "equal gamma", "yes", "published", REPRODUCED),
        _row("C10", "matched effort", "no", "published", NOT_CHECKABLE),        # undecided disagrees with nothing
        _row("C15", "undefined", "", "", NOT_CHECKABLE),
        _row("C22", "kept", "", "", FAILS, scope="ours")])
    v = claim_verdicts(L).set_index("id")
    assert list(v.index) == ["C05", "C13", "C12", "C17", "C10", "C15"]       # scope paper only, ledger order
    assert v.loc["C05", "verdict"] == NOT_REPRODUCED and v.loc["C05", "differ"] == "frequency outputs: reproduced"
    assert v.loc["C13", "verdict"] == REPRODUCED and v.loc["C13", "differ"] == "entrywise (integrated): not reproduced"
    assert v.loc["C12", "verdict"] == MIXED and v.loc["C17", "verdict"] == NOT_REPRODUCED
    assert v.loc["C10", "verdict"] == REPRODUCED and v.loc["C10", "differ"] == ""
    assert v.loc["C05", "rows"] == 2 and v.loc["C13", "rows"] == 2
    assert counts_by_id(L) == {REPRODUCED: 2, NOT_REPRODUCED: 2, NOT_CHECKABLE: 1, MIXED: 1}
    assert sum(counts_by_id(L).values()) == 6 < sum(counts(L).values()) == 10
    assert counts_by_id(L, "ours") == {HOLDS: 1, FAILS: 1, NOT_CHECKABLE: 0, MIXED: 0}


def test_every_id_of_the_real_shaped_ledger_gets_one_verdict(t):
    from pipeline.ledger.protocol import VERDICTS_BY_SCOPE, claim_verdicts
    L = claims.ledger(t)
    v = claim_verdicts(L)
    assert list(v["id"]) == list(dict.fromkeys(L[L["scope"] == "paper"]["id"]))
    assert set(v["verdict"]) <= set(VERDICTS_BY_SCOPE["paper"]) | {"mixed"}
    assert v["rows"].sum() == int((L["scope"] == "paper").sum())
