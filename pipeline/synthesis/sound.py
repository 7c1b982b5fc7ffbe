"""The integrated design that keeps Delta A (variant ``keeps_delta_a``): case in, design and certificate out.

What it certifies: the true loop, Eq. (14) with Delta A in the state and the error equation, on the
invariant subspace w^T x = 0 of the conserved tie-line sum (``pipeline.synthesis.dissipative``): every
non-conserved eigenvalue in the open left half-plane, ||G_{z_c d}||_inf < gamma and, for a Theorem 3
case, the three readings of its strips (``pipeline.verify.regions``): every A_i - B_i K_i and the
control system matrix of Eq. (13) (A - BK + Delta A, conserved mode excluded) in the control strip,
every Phi_i in the observer strip, and every non-conserved eigenvalue of the true loop in the union of
the two strips; each an LMI of the synthesis (right halves) or a Lyapunov equation per point (left
halves), and then an eigenvalue gate with a margin (``regions.gate``, ``region_gate``): a design the
gate refuses is not certified, with the eigenvalue as its reason. All observers and controllers are designed
together, with the area interactions inside the one certificate (the paper's idea, Section 3), the
gains decentralised (K_i, L_i1 per area).

How (``pipeline.synthesis.ica``): per-area LQR start, the certificate's analysis at the start, phase 1 to a
certified point, then ``rule_steps`` steps of the design rule (the energy-to-peak bound of every
u_i plus ``observer_weight`` x ||L_i1||_F^2, with the observers' decay bound ``observer_decay``).

Choices, each recorded in the certificate:
* The start weights: the first rung of ``START_LADDER`` (LQR state weights diag(q, 1, 1, q, r q)
  for df, dPm, dPv, dPtie, int ACE and observer weights 10^m I) whose design has its eigenvalues in
  the case's strips (Theorem 3) or is stable (Theorem 2), and that the certificate's analysis
  certifies at some gamma with the first conditioning bound of ``ica.KAPPA_LADDER`` that admits one
  (why a low bound matters: ``ica.KAPPA_LADDER``): a stated rule, not a tuned number.
  Measured (Case 2): q = 1 leaves the inter-area mode of A - BK + Delta A at Re = -0.035 (strip:
  Re < -1), and phase 1 from there moved it by 0.002 in 40 steps; q = 1e4 puts it at -1.31.
* The observer criterion (Case 1, no strips): Re lambda(Phi_i) < -``observer_decay``. Without it the
  rule makes the observers as slow as the certificate allows (measured with the old rule: slowest
  observer pole -0.011, a time constant of 89 s against the 300 s simulation).
* eps1, eps2 of the case enter nothing: in the paper's proofs they weight two Young bounds (the
  Uncertainty bound, Eq. (18), and the BK bound, Eq. (25)).

  Here Psi Delta A x is bounded through the neighbour weight beta and the network storage c, both
  decision variables, and B K e needs no bound (it is kept exactly).
"""
from __future__ import annotations

import numpy as np

from . import dissipative
from . import ica
from .ica_analysis import gamma_interval
from ..model import network
from ..paper.cases import Case
from ..model.design import Design, from_K_L1
from ..verify import regions
from ..infra.errors import SynthesisError
from ..model.plant import Plant, conserved_tie_mode
from ..model.outputs import case_choices, output_matrix

NAME = "keeps_delta_a"
LOOP = "true_loop"
#: ``certified_loop`` of a design with strips: the H-infinity bound and every region reading of
#: ``verify.regions`` certified on the true loop.
LOOP_STRIPS = "true_loop_strips"
LOOP_DOC = ("Eq. (14) with Delta A in both equations, on the invariant subspace w^T x = 0 of the conserved "
            "tie-line sum (trajectories from rest stay there); with strips (true_loop_strips) also every region "
            "reading of pipeline.verify.regions (per area, Eq. (13), the true loop in the union of the strips)")
#: (q, r, m) rungs of the start ladder, in order: LQR weights diag(q, 1, 1, q, r q), observer weights 10^m I.
START_LADDER = tuple((10.0 ** k, r, m) for k in range(0, 6) for r in (1.0, 100.0) for m in (0, 2, 4))
#: Design-rule defaults (the case file's [synthesis] may set observer_decay, observer_weight, rule_steps).
OBSERVER_DECAY = 0.5
OBSERVER_WEIGHT = 1e-3
RULE_STEPS = 15
FEASIBILITY_STEPS = 10
DOC = ("inner convex approximation (pipeline.synthesis.ica) of the true-loop certificate (pipeline.synthesis.dissipative): "
       "phase 1 to a certified point from the per-area LQR start, then a fixed number of steps minimising "
       "sum_i [K_i, -K_i] P_i^-1 [K_i, -K_i]^T + w_L sum_i ||L_i1||_F^2 with Re lambda(Phi_i) < -alpha")


def rule_parameters(case: Case) -> dict:
    """The design rule's parameters: the case file's ``[synthesis]`` values, else the defaults.

    Parameters
    ----------
    case : Case
        The case (its ``synthesis`` table may set observer_decay, observer_weight, rule_steps).

    Returns
    -------
    dict
        {"observer_decay": alpha (1/s; default ``OBSERVER_DECAY``), "observer_weight": w_L
        (default ``OBSERVER_WEIGHT``), "rule_steps": int (default ``RULE_STEPS``),
        "feasibility_steps": ``FEASIBILITY_STEPS``}.
    """
    s = case.synthesis
    return {"observer_decay": float(s.get("observer_decay", OBSERVER_DECAY)),
            "observer_weight": float(s.get("observer_weight", OBSERVER_WEIGHT)),
            "rule_steps": int(s.get("rule_steps", RULE_STEPS)), "feasibility_steps": FEASIBILITY_STEPS}


def output_matrices(case: Case, N: int) -> tuple[np.ndarray, np.ndarray]:
    """C_x and C_e of a case (``outputs.output_matrix`` of its choices).

    Parameters
    ----------
    case : Case
        The case.
    N : int
        Number of areas.

    Returns
    -------
    Cx, Ce : numpy.ndarray
        (r x 5 N) each.
    """
    cx, ce = case_choices(case.synthesis)
    return output_matrix(cx, N), output_matrix(ce, N)


def problem(plant: Plant, case: Case, gamma: float | None, caps=None, observer_decay: float | None = None,
            observer_weight: float | None = None) -> ica.Problem:
    """The ``ica.Problem`` of a case: the areas with the case's C_x, C_e, the strips of a Theorem 3 case
    (the control strip global, on w-perp), the observers' decay bound.

    Parameters
    ----------
    plant : Plant
        The case's plant.
    case : Case
        The case (C_x, C_e choices, strips in 1/s, tie-line table).
    gamma : float or None
        The H-infinity bound; None: gamma^2 a decision variable.
    caps : tuple, optional
        Per-area upper bounds of rho_K,i.
    observer_decay : float, optional
        alpha (1/s), instead of the case's.
    observer_weight : float, optional
        w_L, instead of the case's.

    Returns
    -------
    ica.Problem

    Raises
    ------
    SynthesisError
        If C_x or C_e is not block diagonal.
    """
    rp = rule_parameters(case)
    alpha = rp["observer_decay"] if observer_decay is None else observer_decay
    N = plant.n_areas
    Cx, Ce = output_matrices(case, N)
    try:
        areas = dissipative.area_data(plant, Cx, Ce, case.system.T)
    except ValueError as err:
        raise SynthesisError(f"{case.path}: synthesis.Cx/Ce: {err}") from None
    if case.observer_strip is not None:
        observer = (case.observer_strip.a, min(case.observer_strip.b, -alpha))
    else:
        observer = (None, -alpha) if alpha > 0 else None
    control = (case.control_strip.a, case.control_strip.b) if case.control_strip is not None else None
    V = network.reduced_basis(conserved_tie_mode(plant)) if control is not None else None
    loop = None if control is None else loop_region(control, observer)
    return ica.Problem(areas=areas, gamma=gamma, observer=observer, control=control, plant=plant, V=V,
                       area_control=control, loop=loop,
                       observer_weight=rp["observer_weight"] if observer_weight is None else observer_weight,
                       caps=caps)


def loop_region(control: tuple, observer: tuple | None) -> tuple:
    """The true loop's region of a Theorem 3 case: the union of the control and observer strips,
    (min(a_1, a_2), max(b_1, b_2)) in 1/s (``dissipative``'s module docstring: why the union).

    Parameters
    ----------
    control : tuple
        (a_1, b_1) of the control strip (1/s).
    observer : tuple or None
        (a_2 or None, b_2) of the observer strip (1/s).

    Returns
    -------
    tuple
        (a, b), a None when either strip has no left edge.
    """
    if observer is None:
        return control
    a1, b1 = control
    a2, b2 = observer
    a = None if a1 is None or a2 is None else min(a1, a2)
    return (a, max(b1, b2))


def start(pb: ica.Problem) -> tuple[ica.Point, dict, dict]:
    """The first rung of ``START_LADDER`` whose LQR design meets the strips (or is stable) and whose
    analysis certifies a gamma: (linearisation point, analysis record, ladder record).

    Parameters
    ----------
    pb : ica.Problem
        The problem (its ``kappa`` is set to the conditioning bound that admitted the start).

    Returns
    -------
    point : ica.Point
        The linearisation point.
    analysis : dict
        ``ica.initial_point``'s analysis record (with "gamma").
    ladder : dict
        {"qx", "qo", "kappa", "ladder": every rung tried}.

    Raises
    ------
    SynthesisError
        If no rung qualifies.
    """
    from .dissipative import global_controller_reduced

    tried = []
    for q, r, m in START_LADDER:
        qx = [q, 1.0, 1.0, q, r * q]
        qo = [10.0 ** m] * dissipative.N_AREA
        K, L1 = ica.start_gains(pb.areas, qx, qo)
        obs = np.concatenate([np.linalg.eigvals(ad.Psi @ ad.A - L1[i] @ ad.C) for i, ad in enumerate(pb.areas)])
        ok = bool(np.all(obs.real < 0))
        if pb.observer is not None:
            a2, b2 = pb.observer
            ok = ok and bool(np.all(obs.real < b2)) and (a2 is None or bool(np.all(obs.real > a2)))
        if pb.control is not None:
            ev = np.linalg.eigvals(global_controller_reduced(pb.plant, K, pb.V)).real
            ok = ok and bool(np.all((ev > pb.control[0]) & (ev < pb.control[1])))
        if pb.loop is not None:     # the right edge only: phase 1 starts from a point outside the rest
            ev = np.linalg.eigvals(dissipative.true_loop_reduced(pb.plant, pb.areas, K, L1, pb.V)).real
            ok = ok and bool(np.all(ev < pb.loop[1]))
        rec = {"qx": qx, "qo": qo, "eigenvalues_inside": ok}
        tried.append(rec)
        if not ok:
            continue
        for kappa in ica.KAPPA_LADDER:
            pb.kappa = kappa
            pt, an = ica.initial_point(pb, K, L1)
            rec[f"analysis_gamma_kappa_{kappa:g}"] = an["gamma"]
            if an["gamma"] is not None:
                return pt, an, {"qx": qx, "qo": qo, "kappa": kappa, "ladder": tried}
    raise SynthesisError(f"{NAME}: no rung of the start ladder (LQR weights 1 .. 1e5) has its eigenvalues in the "
                         f"strips and a certified analysis: the certificate's phase 1 needs such a start")


def _checks_json(checks: dict) -> dict:
    return {k: {kk: float(vv) for kk, vv in v.items()} for k, v in checks.items()}


def design(plant: Plant, case: Case, gamma: float | None = None, name: str = "integrated", caps=None,
           objective: str = "rule", steps: int | None = None, start_point: tuple | None = None, map_fn=None,
           **overrides) -> tuple[Design | None, dict, tuple | None]:
    """The sound integrated design at ``gamma`` (default the case's; None with objective "min_gamma").

    ``start_point``: (ica.Point, kappa) of an earlier design of the same case to start from instead of
    the LQR ladder (a point certified at a smaller gamma is certified at a larger one, so phase 1 is
    then empty). ``map_fn``: how the per-area iterations run (``infra.parallel.map_tasks`` by default).
    Returns (design or None, certificate, (final ica point, kappa)). SynthesisError is not raised for an
    uncertified result: it is a result (``certified`` false, with the reason); the caller decides.

    Parameters
    ----------
    plant : Plant
        The case's plant.
    case : Case
        The case (gamma, strips in 1/s, C_x and C_e choices, rule parameters).
    gamma : float, optional
        The H-infinity bound of ||G_{z_c d}||_inf; default the case's (objective "rule").
    name : str, optional
        The design's name (default "integrated").
    caps : tuple, optional
        Per-area upper bounds of rho_K,i.
    objective : str, optional
        "rule" (default) or "min_gamma".
    steps : int, optional
        Rule steps instead of ``rule_parameters(case)["rule_steps"]``.
    start_point : tuple, optional
        (ica.Point, kappa) to start from.
    map_fn : callable, optional
        ``map_fn(fn, tasks)`` for the per-area iterations.
    **overrides
        ``observer_decay`` / ``observer_weight`` for ``problem``.

    Returns
    -------
    design : Design or None
        The design, None unless certified.
    certificate : dict
        The certificate record (parameters, multipliers c and beta, checks, point, attempts, ...).
    final : tuple
        (ica.Point, kappa) of the last iterate.
    """
    from ..infra import parallel as runner

    g = case.gamma if gamma is None and objective == "rule" else gamma
    pb = problem(plant, case, g, caps=caps, **overrides)
    rp = rule_parameters(case)
    n_rule = rp["rule_steps"] if steps is None else steps
    if start_point is None:
        pt0, an, st = start(pb)
    else:
        pt0, pb.kappa = start_point
        pt0 = ica.region_matrices(pb, pt0)
        st = {"from": "an earlier design of this case", "kappa": pb.kappa}
        an = {"gamma": None, "passes": []}
    res = ica.iterate(pb, pt0, rp["feasibility_steps"], n_rule, objective,
                      map_fn=map_fn or (lambda fn, tasks: runner.map_tasks(fn, tasks, desc=f"{name}: areas")))
    pt = res["point"]
    cert = {
        "design": name, "case": case.name, "theorem": case.theorem,
        "certified_loop": LOOP_STRIPS if pb.control is not None else LOOP, "certified_loop_doc": LOOP_DOC,
        "formulation": {"variant": NAME, "doc": dissipative.__doc__.split("\n\n")[0], "objective": objective,
                        "objective_doc": DOC,
                        "Cx": str(case.synthesis.get("Cx", "identity")), "Ce": str(case.synthesis.get("Ce", "identity"))},
        "parameters": {"gamma": res["gamma"], "case_gamma": case.gamma, "eps1": case.eps1, "eps2": case.eps2,
                       "eps_role": "recorded, enter no LMI of this certificate (pipeline.synthesis.sound docstring)",
                       "control_strip": pb.control, "observer_strip": pb.observer},
        "rule": dict(rp, rule_steps=n_rule, caps=None if caps is None else list(caps)),
        "multipliers": {"c": pt.c, "beta": pt.beta,
                        "c_doc": "network storage (c / 4 pi) y^T L_T^+ y", "beta_doc": "weight of v_i^2"},
        "neighbour_bound_gap": network.bound_gap(case.system.T),
        "start": dict(st, analysis_gamma=an.get("gamma"), analysis_passes=an.get("passes"),
                      kappa=pb.kappa),
        "solver": "CLARABEL", "solver_settings": ica.SETTINGS, "margin": ica.DELTA, "kappa": ica.KAPPA,
        "certified": bool(res["certified"]), "reason": res["reason"],
        "checks": _checks_json(res["checks"]),
        "rho_K": [ica.gain_bound(pt.K[i], pt.P[i]) for i in range(plant.n_areas)],
        "rule_value": ica.objective_value(pb, pt),
        "cond_P": [float(np.linalg.cond(p)) for p in pt.P],
        "attempts": res["steps"],
        "total_wall_time_s": float(sum(s["wall_time"] for s in res["steps"])),
        "point": point_record(pt, pb.kappa),
    }
    d = from_K_L1(name, pt.K, pt.L1, plant)
    gate = region_gate(plant, case, pb, d)
    cert["regions"] = gate
    if res["certified"] and not gate["passed"]:
        cert["certified"], cert["reason"] = False, gate["reason"]
    return (d if cert["certified"] else None), cert, (pt, pb.kappa)


def region_gate(plant: Plant, case: Case, pb: ica.Problem, design: Design) -> dict:
    """``regions.gate_record`` of a design against the regions its problem imposed (the case's strips,
    the observer strip's b tightened to -alpha): every reading of ``verify.regions`` (per area, Eq. (13),
    the true loop) when the problem has strips, else the true loop's stability.

    Parameters
    ----------
    plant : Plant
        The case's plant.
    case : Case
        The case.
    pb : ica.Problem
        The problem the design was synthesised in (``problem``).
    design : Design
        The gains.

    Returns
    -------
    dict
        ``regions.gate_record``.
    """
    from ..paper.cases import Strip

    if pb.control is None:
        return regions.gate_record(regions.readings(plant, case, design))
    ctrl = Strip(*pb.control)
    obs = Strip(pb.observer[0], pb.observer[1])
    return regions.gate_record(regions.readings(plant, case, design, ctrl, obs))


def point_record(pt: ica.Point, kappa: float) -> dict:
    """The certificate's matrices, so that anyone can re-check it (``dissipative.recheck_certificate``) and a later
    study can start from it (``point_from_record``): gains, per-area P_i (10 x 10, states (x_i, e_i)),
    observer O_i, the control strip's R (on w-perp, ``network.reduced_basis``), c, beta, kappa.

    Parameters
    ----------
    pt : ica.Point
        The iterate.
    kappa : float
        Its conditioning bound.

    Returns
    -------
    dict
        {"K", "L1", "P", "O", "U", "R", "S", "Y", "Yl", "X", "Xl", "c", "beta", "kappa"}, matrices as nested lists (None
        where absent).
    """
    def arr(xs):
        return None if xs is None else [np.asarray(x).tolist() for x in xs]

    def one(x):
        return None if x is None else np.asarray(x).tolist()

    return {"K": arr(pt.K), "L1": arr(pt.L1), "P": arr(pt.P), "O": arr(pt.O), "U": arr(pt.U),
            "R": one(pt.R), "S": one(pt.S), "Y": arr(pt.Y), "Yl": arr(pt.Yl), "X": one(pt.X), "Xl": one(pt.Xl),
            "c": pt.c, "beta": pt.beta, "kappa": kappa}


def point_from_record(rec: dict) -> tuple[ica.Point, float]:
    """The inverse of ``point_record``.

    Parameters
    ----------
    rec : dict
        A ``point_record`` (e.g. read back from a certificate).

    Returns
    -------
    point : ica.Point
        Matrices as numpy arrays.
    kappa : float
    """
    def arr(xs):
        return None if xs is None else [np.asarray(x, dtype=float) for x in xs]

    def one(x):
        return None if x is None else np.asarray(x, dtype=float)

    pt = ica.Point(K=arr(rec["K"]), L1=arr(rec["L1"]), P=arr(rec["P"]), c=float(rec["c"]), beta=float(rec["beta"]),
                   O=arr(rec.get("O")), U=arr(rec.get("U")), R=one(rec.get("R")), S=one(rec.get("S")),
                   Y=arr(rec.get("Y")), Yl=arr(rec.get("Yl")), X=one(rec.get("X")), Xl=one(rec.get("Xl")))
    return pt, float(rec["kappa"])


def record_case(case: Case, cert: dict) -> Case:
    """The case a certificate record was made in: ``case`` with the record's own strips (1/s) and, when they
    are names, its output choices (a study's cell or an equal-decay design differs from the case file in
    these). The plant and the tie-line table stay the case's.

    Parameters
    ----------
    case : Case
        The case file's case.
    cert : dict
        A certificate record (``design``'s: "parameters" with "control_strip", "observer_strip";
        "formulation" with "Cx", "Ce").

    Returns
    -------
    Case
    """
    import dataclasses

    from ..paper.cases import OUTPUT_CHOICES, Strip

    p, f = cert["parameters"], cert["formulation"]
    cs, os_ = p.get("control_strip"), p.get("observer_strip")
    syn = dict(case.synthesis)
    for k in ("Cx", "Ce"):
        if f.get(k) in OUTPUT_CHOICES:
            syn[k] = f[k]
    return dataclasses.replace(case, synthesis=syn, control_strip=None if cs is None else Strip(*cs),
                               observer_strip=None if os_ is None else Strip(*os_))


def recheck_record(plant: Plant, case: Case, cert: dict, digits: int | None = None) -> tuple[bool, str, dict]:
    """The re-check a reviewer runs from a certificate file: every LMI of ``dissipative.recheck_certificate``
    at the stored gamma with the stored matrices as they are (the left halves too: nothing recomputed),
    optionally rounded to ``digits`` significant digits first (what survives a print-out).

    Parameters
    ----------
    plant : Plant
        The case's plant.
    case : Case
        The case the certificate was made for (strips, C_x, C_e).
    cert : dict
        A certificate record read back from its JSON file (``design``'s).
    digits : int, optional
        Round every stored number to this many significant digits first.

    Returns
    -------
    passed : bool
    reason : str
    checks : dict
        ``recheck_certificate``'s records (margin per LMI, 1/s; cond of its Lyapunov matrix).
    """
    from .ica_certify import cert_of

    def rounded(x):
        if isinstance(x, list):
            return [rounded(v) for v in x]
        if isinstance(x, float) and digits is not None:
            return float(f"{x:.{digits - 1}e}")
        return x

    gamma = float(cert["parameters"]["gamma"])
    pb = problem(plant, record_case(case, cert), gamma,
                 **{k: cert["rule"][k] for k in ("observer_decay", "observer_weight")})
    pt, _ = point_from_record({k: rounded(v) for k, v in cert["point"].items()})
    checks = dissipative.recheck_certificate(pb.areas, cert_of(pt, gamma), plant, pb.V, pb.control, pb.observer,
                                             pb.area_control, pb.loop)
    ok, why = dissipative.certified(checks, pb.delta)
    return ok, why, checks


def true_loop_gamma(plant: Plant, case: Case, design: Design) -> dict:
    """The smallest gamma the certificate proves for a design's gains, fixed (``ica_analysis.gamma_interval``:
    one bracketing search over feasibility SDPs at fixed gamma, each point re-checked with numpy): a
    certificate of the true loop for any design, the printed gains and the separated baseline
    included. {"gamma" (the interval's certified upper end; None: not certified up to GAMMA_MAX),
    "gamma_lo", "c", "beta", "status", "probes"}.

    Parameters
    ----------
    plant : Plant
        The case's plant.
    case : Case
        The case (C_x, C_e choices, tie-line table).
    design : Design
        The gains (K_i, L_i1 per area).

    Returns
    -------
    dict
        {"gamma": float or None, "gamma_lo": the largest probed gamma below it without a certified
        point, "c", "beta", "status", "probes": how many SDPs the search solved}; only
        {"gamma": None, "status"} when the certificate does not apply (C_x or C_e not block diagonal).
    """
    N = plant.n_areas
    Cx, Ce = output_matrices(case, N)
    try:
        areas = dissipative.area_data(plant, Cx, Ce, case.system.T)
    except ValueError as err:
        return {"gamma": None, "status": f"not applicable: {err}"}
    an = gamma_interval(areas, [a["K"] for a in design.areas], [a["L1"] for a in design.areas])
    return {"gamma": an["gamma"], "gamma_lo": an["gamma_lo"], "c": an.get("c"), "beta": an.get("beta"),
            "status": an.get("status"), "probes": len(an["probes"])}
