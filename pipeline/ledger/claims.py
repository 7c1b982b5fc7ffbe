"""The claims ledger: every checkable statement of Sections 3 to 5 (and the
abstract), each under its stated reading(s), checked on every design alike.

The protocol (columns, scopes, readings, the rules) is in
:mod:`pipeline.ledger.protocol`; the checks, pure functions of the artifact tables,
are in :mod:`pipeline.ledger.tables` and the ``checks_*`` modules beside it,
by topic; this module lists the claims and builds the ledger.
``ledger(load_tables(out, names))`` is the whole interface.

Which case is which is read from the tables, never from a case name: the
paper's Case 1 is the case synthesised with Theorem 2, Case 2 the one with
Theorem 3 (``certificate_*.json`` records the theorem; without a certificate,
a case whose eigenvalue table carries strips is a Theorem 3 case, which the
case loader makes equivalent). With more than one case per theorem each gets
its rows, the id suffixed with ``[case name]``.

Which reading the paper implies (``implied_by_paper``), and why:

* strips, per area or global (C08): Theorem 3 keeps Delta A Z in Omega_11,
  and (28) is written with Omega_11, so the strip LMI constrains
  A - BK + Delta A, the interconnected control system: the global reading is
  the paper's. Only the conserved tie-line mode (an eigenvalue at 0 for every
  gain, Eq. (1)) is forced outside, so the global reading is taken less that
  one mode. The observer strip (29) is on Omega_22, block diagonal, so per
  area and global agree there;
* damping, per area or interconnected (C07): the paper designs with Delta A in
  Omega_11 and simulates the interconnected loop; its "control systems" are
  A - BK + Delta A (Eq. (13)). The interconnected reading is the paper's;
* outputs of the H-infinity claim (C05): z_c in R^n with C_x, C_e "given
  constant matrices" (Eq. (14)), so C_x, C_e are n x n; the frequency-only
  outputs (our Case 2 design's choice) contradict z_c in R^n. The paper never
  gives C_x, C_e; of our two readings, C = I is the one its equations admit;
* printed gains entrywise, norm-wise or in the feasible set (C13, C14): the
  paper obtains its gains by solving an LMI, which has a set of solutions,
  and states no objective that would single one out; what its sentence
  implies is that the printed gains are a solution, i.e. that they pass the
  case's LMI. The bounded sample of that set is reported beside it, never
  judged (its range ends where cond <= kappa and feasp's radius end it);
* performance at equal gamma or at matched effort (C10, C11, C20): Section 4
  says "the two design strategies are solved by H-infinity optimization
  using the same performance indices", i.e. equal gamma, epsilons and
  outputs. Matched effort is our reading, added because a design can buy
  speed with control effort (metrics.csv's u columns).
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import pandas as pd

from . import checks_algebra as algebra
from . import checks_beyond as beyond
from . import checks_closed_loop as loop
from . import checks_gains as gains
from . import checks_performance as perf
from . import tables as tb
from .protocol import COLUMNS, NOT_CHECKABLE, Reading, worded

#: CSV tables of a case folder that the checks read (a missing one is None).
TABLES = ("gains", "consistency", "eigenvalues", "verification", "formulations", "metrics", "gain_comparison", "fronts",
          "robustness", "sensitivity", "feasible_set", "readings", "synthesis_designs", "fronts_designs",
          "sensitivity_designs")


def _read_csv(p: Path):
    try:
        return pd.read_csv(p) if p.exists() else None
    except (OSError, ValueError, pd.errors.ParserError):   # an unreadable table is a missing one
        return None


def load_tables(out: Path, cases: list[str]) -> dict:
    """{case: {table: DataFrame or None, "certificates": {design: dict}}} from ``out/<case>/``."""
    t = {}
    for c in cases:
        d = Path(out) / c
        t[c] = {name: _read_csv(d / f"{name}.csv") for name in TABLES}
        f = t[c].get("formulations")
        if f is not None and "metric" in f:
            # formulations.csv is tidy (one row per formulation, metric and area); every reader wants it wide
            from ..studies.formulations import wide
            t[c]["formulations"] = wide(f)
        certs = {}
        for p in sorted(d.glob("certificate_*.json")):
            try:
                certs[p.stem.removeprefix("certificate_")] = json.loads(p.read_text(encoding="utf-8"))
            except (OSError, ValueError):
                continue
        t[c]["certificates"] = certs
    return t


# --------------------------------------------------------------------------- claim definitions

@dataclass(frozen=True)
class Claim:
    id: str
    section: str
    quote: str
    readings: tuple[Reading, ...]
    #: (tables, case or None, reading) -> designs to check ("" for a row about no design)
    designs: Callable[[dict, str | None, Reading], list[str]]
    #: (tables, case or None, reading, design) -> (measured, verdict)
    measure: Callable[[dict, str | None, Reading, str], tuple[str, str]]
    #: "by design": the printed gains' rows and design-less rows are scope paper, our designs' rows scope
    #: ours (one claim, one reading, every design); "paper" / "ours" / "beyond": every row
    scope: str = "by design"
    #: theorems of the cases the claim is about: each matching case gets rows (id suffixed a, b in that
    #: order when two theorems are listed); () = about no single case (the check reads every case)
    theorems: tuple[int, ...] = ()


def _scope(claim: Claim, design: str) -> str:
    if claim.scope != "by design":
        return claim.scope
    return "paper" if design in ("", tb.PUBLISHED) else "ours"


def _id(claim: Claim, theorem: int | None, case: str | None, n_same: int) -> str:
    cid = claim.id
    if len(claim.theorems) > 1:
        cid += "ab"[claim.theorems.index(theorem)]
    if case is not None and n_same > 1:
        cid += f"[{case}]"
    return cid


R = Reading
ALL = tb.all_designs
INTEGRATED_STRATEGY = tb.integrated_strategy
PUB = tb.only(tb.PUBLISHED)
NONE = tb.only("")

_EQUAL_GAMMA = R("equal gamma", "against the design named 'separated', the baseline solved with the same eps, "
                 "C_x, C_e and design rule at the case's gamma, or at the smallest certifiable gamma where the "
                 "case's cannot be certified (both gammas are printed; Section 4: 'the same performance indices')",
                 "", "yes")
_MATCHED = R("matched effort", "against the design named 'separated_matched', the baseline re-designed to the "
             "integrated design's control effort; needed where peak |u| or peak |du/dt| differ by more than 2x (within "
             "2x the equal-gamma baseline already is at matched effort, and its comparison is this reading's)",
             "", "no")


_FRONT = R("front dominance", "the methods compared, not one design rule's pick: the integrated method's trade-off "
           "front (min gamma under caps on the controllers' gain bounds, pipeline/studies/fronts.py) lies below the "
           "separated method's front in total ITAE of df at equal peak |du/dt|, over the effort range both span "
           "(for the printed gains: their point against the separated front); the verdicts at int (u - d)^2 dt and "
           "max ||K_i|| are printed beside", perf.FRONT_CHECK, "no")
_DECAY = R("equal decay", "both methods with the same strips Re < -alpha on every controller and observer "
           "eigenvalue, alpha in 0.1, 0.3, 1 1/s, each at its smallest certifiable gamma", perf.DECAY_CHECK, "no")
_EFFORT = R("equal effort on the fronts", "the integrated rule design against the separated front at the rule "
            "design's own peak |du/dt| (the reverse beside, where in range)", perf.FRONT_CHECK, "no")
_GAMMA_MIN = R("smallest gamma", "the paper's own index: the method that certifies a smaller gamma (integrated on "
               "the true loop, separated per area: each method's own certificate)", perf.GAMMA_MIN_CHECK, "no")
#: The method readings: rows for the integrated method (and the printed gains where a point can be placed).
METHOD_READINGS = (_FRONT, _DECAY, _EFFORT, _GAMMA_MIN)


def _perf(rd: Reading, check: str) -> Reading:
    return Reading(rd.label, rd.definition, check, rd.implied)


CLAIMS: list[Claim] = [
    Claim("C01", "3.1", "once the matrices L1 and H are obtained, then all the other matrices Phi, G, and L2 can be "
          "calculated from (6)-(9)",
          (R("printed digits", "cond1-cond4, Eqs. (6)-(9), hold for the printed K_i, N_i, G_i, H_i, L_i entrywise "
             "within the rounding of the printed digits", "consistency.csv of every case: residual of each "
             "condition against the rounding bound of the printed entries it involves (L_i1 recovered from N_i)",
             "yes"),), PUB, algebra.consistency),
    Claim("C02", "3.1", "there always exists a matrix H such that (9) is satisfied, which leads to the total "
          "decoupling of the load disturbance d",
          (R("exact", "Psi_i F_i = 0 for the printed H_i, and H_i = F_i[(C_iF_i)^T C_iF_i]^-1 (C_iF_i)^T",
             "consistency.csv: the cond4 residual of every area of every case is exactly 0", "yes"),),
          PUB, algebra.decoupling),
    Claim("C03", "4.1", "Solving the LMI (22) gives the controller and observer gains",
          (R("as printed", "Theorem 2's LMI (22) as printed, at the case's gamma, eps1, eps2, has a solution "
             "Omega < 0", "formulations.csv, variant as_printed: best feasp-like margin t* over the C_x/C_e "
             "choices (t* < 0 needed) and the certificate; the structural evidence w^T Omega_11 w = 0 from "
             "verification.csv", "yes"),), NONE, algebra.feasible_as_printed, theorems=(2,)),
    Claim("C04", "4.2", "Solving the LMIs (27), (28), and (29) together gives the controller and observer gains",
          (R("as printed", "Theorem 3's LMIs (27)-(29) as printed, at the case's gamma, eps1, eps2 and strips, "
             "have a solution", "formulations.csv, variant as_printed: best feasp-like margin t* and certificate; "
             "verification.csv: w^T Omega_11 w and w^T (Omega_11 - 2 b_1 Z) w", "yes"),),
          NONE, algebra.feasible_as_printed, theorems=(3,)),
    Claim("C05", "3.2, 4", "the composite closed-loop system (14) is stable with H-infinity performance "
          "||G_zcd||_inf < gamma",
          (R("C = I", "z_c = x + e (C_x = C_e = I, n x n): Eq. (14) has z_c in R^n",
             "H-infinity norm d -> z_c of Eq. (14), the conserved mode removed exactly (verification.csv row "
             "hinf_identity, else readings.csv), against the case's gamma; implied: z_c in R^n makes C_x, C_e "
             "n x n", "yes"),
           R("frequency outputs", "z_c = (df_i, e_df_i), i = 1..N: C_x = C_e = the frequency selector",
             "H-infinity norm d -> z_c of Eq. (14), the conserved mode removed exactly (verification.csv row "
             "hinf_frequency_frequency, else readings.csv), against the case's gamma; not implied: N rows "
             "contradict z_c in R^n", "no")),
          ALL, loop.hinf, theorems=(2, 3)),
    Claim("C07", "4.1, Fig. 3", "compared with those of the separated design strategy, the eigenvalues of the "
          "control systems and observers of the integrated strategy are almost on the real axis",
          (R("per area", "A_i - B_i K_i and Phi_i of every area",
             f"eigenvalues.csv: smallest damping ratio zeta = -Re/|lambda|; passes when the design's is >= "
             f"{loop.ZETA_ALMOST_REAL:.3f} (|Im| <= |Re|, our threshold: the paper gives none) and no smaller than "
             "the separated baseline's; not implied: the paper designs and simulates the interconnected loop",
             "no"),
           R("interconnected", "A - BK + Delta A and the composite matrix of Eq. (14) (the loop the paper "
             "simulates), the conserved tie-line mode excluded",
             f"eigenvalues.csv (global controller, composite): smallest damping ratio; passes when the "
             f"design's is >= {loop.ZETA_ALMOST_REAL:.3f} and no smaller than the separated baseline's; implied: "
             "Delta A is in Omega_11 and the paper simulates this loop", "yes")),
          INTEGRATED_STRATEGY, loop.almost_real, theorems=(2,)),
    Claim("C08", "4.2, Fig. 6", "the eigenvalues of the control system and observers are all assigned to the "
          "prescribed regions",
          (R("per area", "A_i - B_i K_i in the control strip and Phi_i in the observer strip, every area",
             "eigenvalues.csv: every per-area eigenvalue strictly inside its strip; not implied: (28) is written "
             "with Omega_11, which holds Delta A Z", "no"),
           R("global, less the conserved mode", "every eigenvalue of A - BK + Delta A except the conserved "
             "tie-line mode in the control strip, every eigenvalue of diag(Phi_i) in the observer strip",
             "eigenvalues.csv (global controller, global observer): all inside but the mode flagged "
             "conserved_tie_sum (which the plant of Eq. (1) forces at 0 for every gain); implied: Theorem 3 keeps Delta A Z in "
             "Omega_11 of (28)", "yes")),
          ALL, loop.strips, theorems=(3,)),
    Claim("C10", "4.1, Figs. 4-5", "the Delta f_i and Delta P_tie_i are damped to zero with less time, less and "
          "smaller oscillations by the integrated design strategy",
          (_perf(_EQUAL_GAMMA, perf.C10_CHECK), _perf(_MATCHED, perf.C10_CHECK)) + METHOD_READINGS,
          INTEGRATED_STRATEGY, perf.damped_faster, theorems=(2,)),
    Claim("C11", "4.2, Figs. 7-8", "the integrated strategy has better LFC performance than the separated one",
          (_perf(_EQUAL_GAMMA, perf.C11_CHECK), _perf(_MATCHED, perf.C11_CHECK)) + METHOD_READINGS,
          INTEGRATED_STRATEGY, perf.better_itae, theorems=(3,)),
    Claim("C12", "4.2, 3.3, 5", "compared with Case 1, the results show that with eigenvalue assignment, the "
          "performances of both the strategies are greatly improved (also 3.3: 'to improve the transient "
          "performance'; 5: 'improved the transient performance')",
          (R("improved", "after the first load step, identical in both cases, peak |df_1| and 2 % settling of "
             "df_1 are both smaller in Case 2 (Theorem 3) than in Case 1 (Theorem 2)", perf.C12_CHECK, ""),
           R("greatly improved", "the same, both Case 2 / Case 1 ratios <= 1/2 (our threshold for 'greatly')",
             perf.C12_CHECK, "")),
          tb.in_both_cases, perf.case2_vs_case1),
    Claim("C13", "4.1", "K_1 = [139.4504 ...] ... L_3 = [...] (the printed Case 1 gains)", gains.GAIN_READINGS,
          gains.gain_designs, gains.gains_match, scope="paper", theorems=(2,)),
    Claim("C14", "4.2", "K_1 = 10^3 x [2.3518 ...] ... (the printed Case 2 gains)", gains.GAIN_READINGS,
          gains.gain_designs, gains.gains_match, scope="paper", theorems=(3,)),
    Claim("C15", "1, 5", "they have global optimized performance because of the integrated design strategy",
          (R("undefined", "no optimality criterion is defined beyond the H-infinity bound", "none possible", ""),),
          NONE, tb.not_checkable("'global optimized performance' is not defined; only the H-infinity bound "
                                 "(C05) is checkable")),
    Claim("C16", "4", "Figures 3-8",
          (R("images", "our curves against the published figures", "none possible", ""),), NONE,
          tb.not_checkable("the figure images are not in the source (\\includegraphics{ } is empty); only the "
                           "text's claims about them (C07, C08, C10, C11, C12, C19) can be checked")),
    Claim("C17", "3.3, Theorem 3", "the composite closed-loop system (14) is ... 2) the eigenvalues of its system "
          "matrix are assigned to the regions D_j,i",
          (R("composite, less the conserved mode", "every eigenvalue of the Eq. (14) matrix except the conserved "
             "mode inside the union of the strips (min a, max b)",
             "eigenvalues.csv (composite closed_loop, union strip); not implied: the proof sets BKe = 0 and "
             "Psi Delta A x = 0, so it covers only the blocks (C08's global reading)", "no"),),
          ALL, loop.composite_strip, theorems=(3,)),
    Claim("C18", "3.3", "Theorems 1 and 2 based on H-infinity optimization can ensure that the composite "
          "closed-loop system (14) is robustly asymptotically stable (Theorem 3: 'to ensure the composite "
          "closed-loop system (14) is 1) robustly asymptotically stable')",
          (R("global, less the conserved mode", "every eigenvalue of the Eq. (14) matrix with Table 1's "
             "interactions Delta A, except the conserved tie-line mode, has Re < 0",
             "eigenvalues.csv (composite closed_loop): largest real part without the conserved mode < 0; "
             "implied: the theorems' Delta A is the nominal one", "yes"),
           R("interactions as uncertainty", "the loop with the gains fixed stays asymptotically stable when every "
             "tie-line coefficient T_ij is scaled by s, for every s in (0, 1] (interactions up to Table 1's)",
             "readings.csv: largest real part of the implemented loop (equal to Eq. (14) at s = 1), conserved mode "
             "excluded, on 100 points s in [0.01, 1], and the first s where stability is lost (the interaction "
             "margin, up to 5); the theorems' 'robustly' is against the interactions treated as uncertainty", "")),
          ALL, loop.robustly_stable, theorems=(2, 3)),
    Claim("C19", "4.2, Fig. 6", "the eigenvalues of the integrated design strategy are not in better places than "
          "that of the separated one",
          (R("per area, slowest mode", "the slowest per-area eigenvalue (largest Re of A_i - B_iK_i and Phi_i) "
             "of the design is not to the left of the separated baseline's",
             "eigenvalues.csv: max Re over the per-area matrices, design vs separated; passes when the "
             "design's >= the baseline's", "no"),
           R("global, slowest mode", "the slowest eigenvalue of A - BK + Delta A (conserved mode excluded) and "
             "diag(Phi_i) of the design is not to the left of the separated baseline's",
             "eigenvalues.csv (global controller and observer, conserved mode excluded): max Re, design vs "
             "separated; passes when the design's >= the baseline's", "yes")),
          INTEGRATED_STRATEGY, loop.not_better_placed, theorems=(3,)),
    Claim("C20", "Abstract, 5", "A three-area power system has been simulated and validated the superiority of "
          "the proposed integrated design over the conventional decentralized designs under the same simulation "
          "conditions",
          (_perf(_EQUAL_GAMMA, perf.C20_CHECK), _perf(_MATCHED, perf.C20_CHECK)) + METHOD_READINGS,
          perf.superiority_designs, perf.superiority),
    Claim("C21", "4, 4.2", "the two design strategies are solved by H-infinity optimization using the same "
          "performance indices ... use the same vertical strip regions",
          (R("same indices", "the baseline's certificate records the same gamma, eps1, eps2, C_x, C_e, objective "
             "and strips as the integrated design's", "certificate_<design>.json against "
             "certificate_integrated.json, field by field (a field only one of them records is reported, not "
             "compared)", ""),),
          tb.baselines, gains.same_indices, scope="ours", theorems=(2, 3)),
    Claim("C22", "3.2, 3.3", "Solving the LMI (22) / the LMIs (27)-(29) gives the controller and observer gains "
          "(with Delta A Z in Omega_11: the area interactions kept, the point of the integrated design)",
          (R("kept, C = I", "an integrated design that keeps Delta A in both equations of Eq. (14) (variant "
             "keeps_delta_a, the conserved tie-line mode handled exactly) is certified on the true loop at the "
             "case's gamma with C_x = C_e = I",
             "certificate_<design>.json of the integrated designs: certified_loop = true_loop, certified, gamma, "
             "C_x, C_e; beside it (not judged), formulations.csv's variants of the paper's own LMI, which drop "
             "Delta A from the state equation (interactions_as_uncertainty) or altogether (decoupled)", ""),
           R("kept, the case's outputs", "the same with the case file's C_x, C_e",
             "certificate_<design>.json of the integrated designs, as above, with the case file's outputs", "")),
          NONE, algebra.kept_interactions, scope="ours", theorems=(2, 3)),
    Claim("B01", "beyond", "(the title's 'robust') the gains tolerate Table 1 other than printed: M, D, T_ch, T_g "
          "+-30 %, R +-20 %, T_ij +-50 %, uniform draws",
          (R("parametric Monte Carlo", "at least 99 % of the draws leave Eq. (14) stable (global loop, less the "
             "conserved mode)", "robustness.csv: fraction_stable per design, with the H-infinity norm, peak "
             "|df| and settling beside it", ""),),
          beyond.robustness_designs, beyond.robustness, scope="beyond", theorems=(2, 3)),
    Claim("B02", "beyond", "the integrated-vs-separated verdict does not hinge on the design point: gamma from "
          "0.5 to 8 x the paper's, and the choices we made (the integrated rule's observer decay and weight, "
          "C_x and C_e, the formulation, the rule's step count)",
          (R("grid", "the integrated design beats the separated baseline in every comparable cell of the gamma "
             "line and of the varied choices (cells where a design is not certified are counted apart)",
             "sensitivity.csv: verdict per cell; a verdict that takes both values is fragile, and the first "
             "cell where it differs is named", ""),),
          NONE, beyond.sensitivity, scope="beyond", theorems=(2, 3)),
]


def _cases_for(tables: dict, claim: Claim) -> list[tuple[int | None, str | None, int]]:
    if not claim.theorems:
        return [(None, None, 1)]
    th = tb.theorems(tables)
    out = []
    for n in claim.theorems:
        names = [c for c in tables if th.get(c) == n]
        if not names:
            out.append((n, None, 1))
        out += [(n, c, len(names)) for c in names]
    return out


def ledger(tables: dict) -> pd.DataFrame:
    """claims.csv: one row per (claim, case, reading, design)."""
    rows = []
    for claim in CLAIMS:
        for theorem, case, n_same in _cases_for(tables, claim):
            cid = _id(claim, theorem, case, n_same)
            for rd in claim.readings:
                if claim.theorems and case is None:
                    designs = [""]
                else:
                    designs = claim.designs(tables, case, rd) or [""]
                for d in designs:
                    if claim.theorems and case is None:
                        measured, verdict = (f"no case synthesised with Theorem {theorem} among "
                                             f"{sorted(tables)}", NOT_CHECKABLE)
                    else:
                        measured, verdict = claim.measure(tables, case, rd, d)  # a crash is a bug, not a verdict
                    scope = _scope(claim, d)
                    rows.append((cid, scope, claim.section, claim.quote, rd.text, rd.implied, d,
                                 rd.check, measured, worded(verdict, scope)))
    return pd.DataFrame(rows, columns=COLUMNS)
