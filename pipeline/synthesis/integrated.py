"""The integrated design (Theorem 2, Eq. (22); Theorem 3, Eq. (27)-(29)) by the design rule.

One LMI problem for all areas with block-diagonal Z, Q, M_1, M_2 in the formulation the case
file names (``[synthesis] formulation, Cx, Ce``; ``pipeline.lmi.variants`` gives the variants and why
``as_printed`` is infeasible), and the design point fixed by ``pipeline.lmi.rule`` (minimum gain
bound at a fixed margin, cond(Z_i), cond(Q_i) <= kappa). Procedure (``rule_design``):

1. ``lmi.synthesize(spec, variant, "feasibility")``: pilot ladder, rescale, a certified
   feasibility point and the feasp-like margin t* (the verdict's evidence, also when not
   certified). For a variant other than ``decoupled``, the decoupled variant's scaling is the
   first pilot scaling (``hints``; measured, it gives Z, Q of the right size state by state).
2. With the margin in that point's coordinates (its diagonal rounded to powers of two,
   ``lmi.design_scaling``) and its gain bounds as units (``rule.weights_at``, powers of two), the
   rule's problem (``rule.solve_rule``, an ``objectives.Objective`` on the solver's direct backend),
   solved ``rule.POLISH_MAX`` + 1 times, each pass in the coordinates of the previous pass's point
   (``rule.polish``) with the margin where it was; a point is accepted only when every LMI, (R1)-(R3)
   re-check with numpy (``rule.recheck_point``), whatever the status word (both are recorded).

Where the case gamma admits no design, ``smallest_gamma`` finds the smallest certifiable gamma in
one solve (gamma^2 a decision variable, the same constraints), checked on both sides.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..lmi import solve as lmi
from ..lmi import rule
from ..paper.cases import Case
from ..lmi.conic import CLARABEL_SETTINGS, DELTA, build, solve
from ..model.design import Design, from_K_L1
from ..infra.errors import SynthesisError
from ..model.plant import Plant
from ..model.obstruction import structural_obstruction
from ..model.outputs import case_choices, choice_label
from ..lmi.recheck import gains, recheck
from ..lmi.scaling import Scaling, default_scaling
from ..lmi.spec import Spec, make_spec
from ..lmi.variants import CERTIFIED_LOOPS, VARIANTS

#: Relative step above the smallest certifiable gamma at which a design is made (and below which
#: the test checks that none exists).
GAMMA_TOL = 0.01
#: Significant digits of a design gamma found by search (``gamma_above``).
GAMMA_DIGITS = 4


def gamma_above(gamma_min: float, tol: float = GAMMA_TOL, digits: int = GAMMA_DIGITS) -> float:
    """(1 + tol) x gamma_min rounded up to ``digits`` significant digits.

    Why rounded: gamma_min is a solver's optimum and carries its floating-point path (the separated
    baseline's gamma_sep differed by 5e-10 between two machines, issue 20), and every gain of a design
    made at it moves with it; rounded up, it is the same number wherever the optimum differs by less
    than its distance to the next 4-digit boundary, and never below (1 + tol) x gamma_min.

    Parameters
    ----------
    gamma_min : float
        The smallest certifiable gamma.
    tol : float, optional
        Relative step above it (default ``GAMMA_TOL``).
    digits : int, optional
        Significant digits (default ``GAMMA_DIGITS``).

    Returns
    -------
    float
        The design gamma, >= (1 + tol) gamma_min.
    """
    import math
    x = (1.0 + tol) * float(gamma_min)
    e = math.floor(math.log10(x)) - (digits - 1)
    k = math.ceil(round(x / 10.0 ** e, 6))
    return float(f"{k}e{e}")


#: The simplified variant a keeps_delta_a case's studies of the paper's LMIs use when the case file
#: names none: the variant the old designs were certified with (Theorem 2: interactions_as_uncertainty,
#: Theorem 3: decoupled; with the strips no other variant is certified at any gamma tried).
SIMPLIFIED = {2: "interactions_as_uncertainty", 3: "decoupled"}


def formulation(case: Case) -> dict:
    """The case file's synthesis choices, with the defaults written out: ``design`` the integrated
    design's formulation (``keeps_delta_a`` or a variant of the paper's LMIs), ``variant`` the variant of
    the paper's LMIs that the LMI studies use (the design's own, or ``simplified`` for keeps_delta_a).

    Parameters
    ----------
    case : Case
        The case (its ``synthesis`` table and theorem).

    Returns
    -------
    dict
        {"variant": str, "design": str, "Cx": choice, "Ce": choice, "objective": str}.
    """
    s = case.synthesis
    Cx, Ce = case_choices(s)
    design = s.get("formulation", "as_printed")
    variant = s.get("simplified", SIMPLIFIED.get(case.theorem, "as_printed")) if design == "keeps_delta_a" else design
    return {"variant": variant, "design": design, "Cx": Cx, "Ce": Ce, "objective": s.get("objective", rule.NAME)}


def case_spec(plant: Plant, case: Case, Cx=None, Ce=None, gamma: float | None = None) -> Spec:
    """The LMI problem's data of a case (``spec.make_spec``).

    Parameters
    ----------
    plant : Plant
        The case's plant.
    case : Case
        The case (gamma, eps1, eps2, strips in 1/s, C_x and C_e choices).
    Cx, Ce : str or numpy.ndarray, optional
        Output choices instead of the case's.
    gamma : float, optional
        gamma instead of the case's.

    Returns
    -------
    Spec
    """
    f = formulation(case)
    return make_spec(plant, case.gamma if gamma is None else gamma, case.eps1, case.eps2,
                         f["Cx"] if Cx is None else Cx, f["Ce"] if Ce is None else Ce,
                         case.control_strip, case.observer_strip)


@dataclass
class RuleOutcome:
    """A formulation's verdict and, when certified, its design point by the rule.

    Parameters
    ----------
    variant : str
        The formulation's variant.
    certified : bool
        Whether the rule's point passed ``rule.recheck_point``.
    reason : str
        Why not ("" when certified).
    pilot : lmi.Outcome
        The feasibility solve (step 1) with its t*.
    point : rule.Point, optional
        The design point (or the first point returned).
    checks : dict, optional
        ``recheck.recheck``'s records at the point.
    bounds : list, optional
        ``rule.bound_check``'s records per area and part.
    weights : dict, optional
        The rule's units {"K": [...], "L": [...]}.
    K, L1 : list of numpy.ndarray, optional
        Gains K_i (1 x 5), L_i1 (5 x 3).
    cond_Z, cond_Q : list of float, optional
        cond(Z_i), cond(Q_i).
    attempts : list of dict
        Every solve.
    rule_scaling, margin_scaling : Scaling, optional
        As below.
    """

    variant: str
    certified: bool
    reason: str
    pilot: lmi.Outcome
    point: rule.Point | None = None
    checks: dict | None = None
    bounds: list | None = None
    weights: dict | None = None
    K: list | None = None
    L1: list | None = None
    cond_Z: list | None = None
    cond_Q: list | None = None
    attempts: list = field(default_factory=list)
    #: the coordinates of the design point's solve (the pilot's, or a pass's: rule.POLISH_MAX)
    rule_scaling: Scaling | None = None
    #: the coordinates of the rule's margin (fixed for every pass: the pilot's ``scaling``)
    margin_scaling: Scaling | None = None

    @property
    def t_star(self):
        """The pilot's feasp-like t* (float or None, dimensionless)."""
        return self.pilot.t_star

    @property
    def t_status(self):
        """The status word of the pilot's t* solve (str)."""
        return self.pilot.t_status

    @property
    def scaling(self):
        """The coordinates of the design's margin (its certificate's): the pilot's, for every pass."""
        return self.margin_scaling if self.margin_scaling is not None else self.pilot.scaling


def rule_design(spec: Spec, variant: str, hints: tuple = (), kappa: float = rule.KAPPA,
                radius: float | None = None, t_star: bool = True) -> RuleOutcome:
    """Steps 1-2 of the module docstring. ``radius``: for the R-independence test only; ``t_star``:
    as ``lmi.synthesize``'s.

    Parameters
    ----------
    spec : Spec
        The problem's data.
    variant : str
        The formulation.
    hints : tuple of Scaling, optional
        Pilot scalings tried first.
    kappa : float, optional
        Conditioning bound of (R3) (default ``rule.KAPPA``).
    radius : float, optional
        Tests only.
    t_star : bool, optional
        As ``lmi.synthesize``'s.

    Returns
    -------
    RuleOutcome
    """
    pilot = lmi.synthesize(spec, variant, "feasibility", hints=hints, t_star=t_star)
    out = RuleOutcome(variant, False, pilot.reason, pilot, attempts=list(pilot.attempts))
    if not pilot.certified:
        out.reason = pilot.reason or "no certified feasibility point"
        return out
    sol = pilot.solution
    w = rule.weights_at(sol.Z, sol.Q, sol.M1, sol.M2)
    ms = pilot.scaling
    out.weights, out.margin_scaling = w, ms

    def run(purpose, sc):
        """One rule solve in coordinates ``sc``, the margin and the proximal term in ``ms``; recorded
        with its status and its re-check: ((point, sc, re-check), objective) if accepted, else None."""
        p, b = rule.solve_rule(spec, variant, sc, w, kappa=kappa, radius=radius, margin_scaling=ms)
        v = rule.objective_value(p.rho_K, p.rho_L, w) if p.Z is not None else None
        r = rule.recheck_point(spec, variant, ms, p, kappa) if p.Z is not None else None
        out.attempts.append({"purpose": purpose, "objective": rule.NAME, "status": p.status,
                             "iterations": p.iterations, "solve_time": p.solve_time,
                             "wall_time": p.wall_time + b.build_time, "t": None, "value": v,
                             "accepted": bool(r and r[0]), "reason": (r[1] if r else "no point"), "merge": b.merge})
        out.point = out.point or p
        return ((p, sc, r), v) if r is not None and r[0] else None

    first = run(f"design: rule {rule.NAME}", ms)
    if first is None:
        last = out.attempts[-1]
        out.reason = (f"rule {rule.NAME}: solver status {last['status']}, re-check: {last['reason']} "
                      f"(feasibility point certified, t* = {lmi.format_or_na(pilot.t_star)})")
        return out

    def resolve(cur):
        sc2 = Scaling.from_point(cur[0].Z, cur[0].Q)       # Zh, Qh unit-diagonal at the previous point
        return run(f"design: rule {rule.NAME} (polish)", sc2)

    (pt, sc, (ok, why, ch, bounds)), _, _ = rule.polish(first[0], first[1], resolve)
    out.point, out.rule_scaling = pt, sc
    out.certified, out.reason, out.checks, out.bounds = ok, why, ch, bounds
    out.K, out.L1, out.cond_Z, out.cond_Q = gains(pt.Z, pt.Q, pt.M1, pt.M2)
    return out


def decoupled_hint(spec: Spec, variant: str, decoupled: lmi.Outcome | None = None, t_star: bool = True):
    """(hints, decoupled pilot outcome): the decoupled variant's scaling as the first pilot scaling.

    Parameters
    ----------
    spec : Spec
        The problem's data.
    variant : str
        The formulation being designed ("decoupled": no hint).
    decoupled : lmi.Outcome, optional
        The decoupled variant's outcome, when already solved.
    t_star : bool, optional
        As ``lmi.synthesize``'s.

    Returns
    -------
    hints : tuple of Scaling
        (the decoupled scaling,) when it is certified, else ().
    decoupled : lmi.Outcome or None
        None for variant "decoupled".
    """
    if variant == "decoupled":
        return (), None
    if decoupled is None:
        decoupled = lmi.synthesize(spec, "decoupled", "feasibility", t_star=t_star)
    return ((decoupled.scaling,) if decoupled.certified else ()), decoupled


def _checks_json(checks: dict | None) -> dict | None:
    if checks is None:
        return None
    return {k: {kk: float(vv) for kk, vv in v.items()} for k, v in checks.items()}


def certificate(name: str, case: Case, spec: Spec, out: RuleOutcome, Cx, Ce, obstruction: dict | None,
                extra: dict | None = None) -> dict:
    """The certificate of an integrated design: the same fields as the separated one's.

    Parameters
    ----------
    name : str
        The design's name.
    case : Case
        The case.
    spec : Spec
        The problem solved.
    out : RuleOutcome
        The verdict and its point.
    Cx, Ce : str or numpy.ndarray
        The output choices (recorded by label).
    obstruction : dict or None
        ``obstruction.structural_obstruction`` for a variant with Delta A Z in Omega_11.
    extra : dict, optional
        Further fields.

    Returns
    -------
    dict
        The certificate record.
    """
    pt = out.point
    loop, loop_doc = CERTIFIED_LOOPS[out.variant]
    cert = {
        "design": name, "case": case.name, "theorem": case.theorem,
        "certified_loop": loop, "certified_loop_doc": loop_doc,
        "formulation": {"variant": out.variant, "doc": VARIANTS[out.variant].doc,
                        "Cx": choice_label(Cx), "Ce": choice_label(Ce), "objective": rule.NAME,
                        "objective_doc": rule.DOC},
        "parameters": {"gamma": spec.gamma, "case_gamma": case.gamma, "eps1": spec.eps1, "eps2": spec.eps2,
                       "control_strips": spec.control_strips, "observer_strips": spec.observer_strips},
        "rule": {"name": rule.NAME, "kappa": rule.KAPPA, "solve_margin": rule.SOLVE_MARGIN,
                 "weights": out.weights, "rho_K": pt.rho_K if pt else None, "rho_L": pt.rho_L if pt else None,
                 "bounds_recomputed": out.bounds, "radius": None},
        "solver": "CLARABEL", "solver_version": out.pilot.solution.solver_version if out.pilot.solution else None,
        "solver_settings": CLARABEL_SETTINGS, "margin": DELTA,
        "status": pt.status if pt else None, "iterations": pt.iterations if pt else None,
        "solve_time_s": pt.solve_time if pt else None,
        "total_wall_time_s": float(sum(a["wall_time"] for a in out.attempts)),
        "t_star": out.t_star, "t_status": out.t_status, "t_recomputed": out.pilot.t_recomputed,
        "t_source": out.pilot.t_source,
        "t_coordinates": "scaled (S L S << t I, S in 'scaling'); feasp-like margin of the pilot, radius lmi.RADIUS",
        "certified": out.certified, "reason": out.reason,
        "lmi_lambda_max": _checks_json(out.checks),
        "min_eig_Z": [float(np.linalg.eigvalsh(z).min()) for z in pt.Z] if pt and pt.Z else None,
        "min_eig_Q": [float(np.linalg.eigvalsh(q).min()) for q in pt.Q] if pt and pt.Q else None,
        "cond_Z": out.cond_Z, "cond_Q": out.cond_Q, "scaling": out.scaling.as_dict(),
        "scaling_doc": "margin coordinates (S L S << -margin I; the pilot point's diagonal rounded to powers of two), "
                       "fixed for every pass of the rule; 'solve_scaling': the coordinates of the accepted pass's solve",
        "solve_scaling": out.rule_scaling.as_dict() if out.rule_scaling is not None else None,
        "attempts": out.attempts, "structural_obstruction": obstruction,
    }
    if extra:
        cert.update(extra)
    return cert


def integrated(plant: Plant, case: Case, gamma: float | None = None, variant: str | None = None,
               name: str = "integrated", hints: tuple | None = None, t_star: bool = True) -> tuple[Design, dict]:
    """The integrated design of the case file's formulation (or ``variant``) at ``gamma``
    (default the case's); SynthesisError unless certified. ``hints``: pilot scalings to try
    first (default: the decoupled variant's, solved here); they change the conditioning of the
    solves only, never the problem.

    Parameters
    ----------
    plant : Plant
        The case's plant.
    case : Case
        The case.
    gamma : float, optional
        gamma instead of the case's.
    variant : str, optional
        Variant instead of ``formulation(case)["variant"]``.
    name : str, optional
        The design's name (default "integrated").
    hints : tuple of Scaling, optional
        Pilot scalings.
    t_star : bool, optional
        As ``lmi.synthesize``'s.

    Returns
    -------
    design : Design
        K_i, L_i1 and the observer matrices that follow (``design.from_K_L1``).
    certificate : dict

    Raises
    ------
    SynthesisError
        If the objective is not the rule, or the design is not certified.
    """
    f = formulation(case)
    if f["objective"] != rule.NAME:
        raise SynthesisError(f"{case.path}: synthesis.objective: designs are made by the rule {rule.NAME!r} only "
                             f"(pipeline/lmi/rule.py: {f['objective']!r} leaves the design point to a solver bound)")
    v = variant or f["variant"]
    spec = case_spec(plant, case, gamma=gamma)
    if hints is None:
        hints, dec = decoupled_hint(spec, v, t_star=t_star)
    else:
        dec = None
    out = rule_design(spec, v, hints, t_star=t_star)
    b1 = None if spec.control_strips is None else [b for _, b in spec.control_strips]
    obstruction = structural_obstruction(plant, b1) if VARIANTS[v].delta_a_in_omega11 else None
    cert = certificate(name, case, spec, out, f["Cx"], f["Ce"], obstruction,
                       {"pilot_hint": None if dec is None else
                        {"source": "scaling of the decoupled variant's feasibility point at the same spec",
                         "decoupled_certified": dec.certified, "decoupled_t_star": dec.t_star,
                         "used": dec.certified, "attempts": dec.attempts}})
    if not out.certified:
        raise SynthesisError(f"{case.path}: synthesis: {name} design ({v}, C_x={choice_label(f['Cx'])}, "
                             f"C_e={choice_label(f['Ce'])}, gamma={spec.gamma:g}) not certified: {out.reason}; "
                             f"feasp-like t* = {lmi.format_or_na(out.t_star)}")
    return from_K_L1(name, out.K, out.L1, plant), cert


def smallest_gamma(spec: Spec, variant: str, scaling: Scaling, kappa: float = rule.KAPPA) -> dict:
    """min gamma s.t. the formulation's LMIs at the rule's margin and (R3) (one solve).

    Omega is affine in gamma^2 (Omega_33 = -gamma^2 I), so this is one SDP; its value is the
    smallest gamma at which the rule's problem is feasible at ``scaling`` (the feasible set
    does not depend on the scaling; only the solver's conditioning does). Returns
    {"gamma_min", "status", "iterations"}; gamma_min None unless the point re-checks at that
    gamma (``rule.solve_gamma``: whatever the status word).

    Parameters
    ----------
    spec : Spec
        The problem's data.
    variant : str
        The formulation.
    scaling : Scaling
        The solve's coordinates.
    kappa : float, optional
        Conditioning bound of (R3).

    Returns
    -------
    dict
        ``rule.solve_gamma``'s record: {"gamma_min", "status", "recheck", "reason", "iterations",
        "wall_time_s"}.
    """
    return rule.solve_gamma(spec, variant, scaling, kappa)


#: gammas (multiples of the case gamma) at which the coupled variant's feasp-like t* is recorded.
COUPLED_GAMMAS = (1.0, 10.0, 1000.0)


def coupled_at_smallest_gamma(plant: Plant, case: Case, variant: str = "interactions_as_uncertainty",
                              name: str = "integrated_coupled") -> tuple[Design | None, dict]:
    """Case 2 with the interactions kept (issue 8 item 9): ``variant`` with the strips.

    The feasp-like t* at the decoupled variant's scaling, one solve per gamma in COUPLED_GAMMAS x
    the case gamma, and the smallest certifiable gamma (``smallest_gamma``, one solve). A design
    (named ``name``) is made at (1 + GAMMA_TOL) x that gamma, rounded up (``gamma_above``), when one exists. Measured (Case 2,
    frequency outputs, strips): t* = 2.0e-3, 6.3e-3, 6.4e-3 > 0 at gamma = 1, 10, 1000, also with
    eps1 = 1e-2 (2.6e-2, 8.6e-2, 8.6e-2) and eps1 = 1 (4.3e-3, 1.8e-2, 1.8e-2): no gamma certifies
    it, so raising gamma cannot keep the interactions. Returns (design or None, record).

    Parameters
    ----------
    plant : Plant
        The case's plant.
    case : Case
        The case (a Theorem 3 case).
    variant : str, optional
        The coupled variant (default "interactions_as_uncertainty").
    name : str, optional
        The design's name.

    Returns
    -------
    design : Design or None
    record : dict
        t* per gamma, the smallest gamma, the design gamma and certificate (or the reason).
    """
    spec0 = case_spec(plant, case)
    hints, dec = decoupled_hint(spec0, variant)
    sc = hints[0] if hints else default_scaling(spec0)
    rec = {"design": name, "variant": variant, "case_gamma": case.gamma, "t_star": {}}
    for k in COUPLED_GAMMAS:
        spec = case_spec(plant, case, gamma=k * case.gamma)
        sol = solve(build(spec, variant, "min_t", sc))
        t_rec = None
        if sol.Z is not None:       # t* from the re-checked point, as lmi._t_star
            t_rec = max(c["lmax_scaled"] for c in recheck(spec, VARIANTS[variant], sc, sol.Z, sol.Q,
                                                         sol.M1, sol.M2).values())
        agree = t_rec is not None and sol.t is not None and abs(t_rec - sol.t) <= lmi.T_AGREE
        rec["t_star"][f"{k * case.gamma:g}"] = {"t_star": t_rec if agree else None, "status": sol.status,
                                                "t_solver": sol.t, "t_recomputed": t_rec}
    g = smallest_gamma(spec0, variant, sc)
    rec["smallest_gamma"] = g
    if g["gamma_min"] is None:
        rec["certified"] = False
        tried = ", ".join(f"gamma {k}: t* {v['t_star']:.3g}" for k, v in rec["t_star"].items()
                          if v["t_star"] is not None)
        rec["reason"] = (f"{variant} with the strips: feasp-like t* ({tried}); "
                         f"min-gamma solve status {g['status']}: no certifiable gamma")
        return None, rec
    gd = max(case.gamma, gamma_above(g["gamma_min"]))
    rec["gamma_design"] = gd
    try:
        d, cert = integrated(plant, case, gamma=gd, variant=variant, name=name)
    except SynthesisError as err:
        rec["certified"], rec["reason"] = False, str(err)
        return None, rec
    rec["certified"], rec["certificate"] = True, cert
    return d, rec
