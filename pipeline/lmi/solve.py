"""The solve driver for one LMI formulation of Theorem 2 (Eq. (22)) / Theorem 3 (Eqs. (27)-(29)): certified, or why not.

``synthesize`` (pilot ladder, rescale, the objective's solve, the feasp-like margin t*) and
``analyse_gains`` (do given K, L1 satisfy a formulation?) return an ``Outcome``. What they drive
lives in modules of its own:

* ``variants``: the named variants (which parts of Delta A the LMI keeps) and why ``as_printed``
  cannot hold; ``spec``: the problem's data as arrays; ``omega``: the LMIs themselves;
* ``scaling``: the coordinates every LMI is solved in; ``objectives``: what a solve minimises;
* ``conic``: the conic problem and Clarabel's solve; ``recheck``: the numpy re-check that is
  the certificate;
* ``obstruction``: the algebraic reason ``as_printed`` is infeasible, from the plant's arrays.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..model import obstruction
from .conic import DELTA, RADIUS, Built, Solution, build, solve
from ..model.plant import block_diagonal
from .objectives import as_objective
from .recheck import certified, gains, recheck, recheck_extra
from .scaling import SCALING_LADDER, Scaling, default_scaling
from .spec import Spec
from .variants import VARIANTS, Variant

# --------------------------------------------------------------------------- driver


@dataclass
class Outcome:
    """A formulation's verdict: the design point (if certified) and its feasp-like margin t*.

    ``scaling``: the coordinates of the design point's margin (its certificate's); ``solve_scaling``
    the coordinates its solve worked in. ``t_star`` is the margin of the min-t problem, recomputed
    with numpy at the point of its solve (the largest eigenvalue of the scaled LMIs at that point):
    accepted from the first solve whose recomputed margin agrees with the solver's own t to
    ``T_AGREE`` (the point is what the solver says it is), whatever the status word; ``t_status``
    is that solve's status and ``t_source`` its purpose (None when no solve was accepted). It is an
    upper bound of the min-t optimum within the radius, equal to it to the solve's duality gap
    (1e-9 for ``optimal``; Clarabel's reduced tolerances, 5e-5, for ``optimal_inaccurate``).
    ``t_recomputed``: the margin at the last point any min-t solve returned. ``structural`` is set
    when the pilots were skipped because the LMI is infeasible by algebra
    (``obstruction.structural_infeasibility``).

    Margins and t are dimensionless eigenvalues of the scaled LMIs (``scaling.Scaling``); times
    are wall-clock seconds.

    Parameters
    ----------
    variant : str
        The formulation's variant name (``variants.VARIANTS``).
    objective : str
        The design solve's objective name (``objectives.OBJECTIVES``, or "min_t" for an analysis).
    certified : bool
        Whether the design point passed the numpy re-check (``recheck.certified``).
    reason : str
        Why not certified ("" when certified).
    solution : Solution or None
        The design solve (certified or not); None without any point.
    checks : dict or None
        ``recheck.recheck`` at that point: {LMI name: {"lmax", "lmax_scaled", "norm_scaled", "float_floor"}}.
    scaling : Scaling
        Coordinates of the design point's margin.
    t_star : float or None
        Feasp-like margin t* (recomputed at the accepted min-t point), None when none was accepted
        or not requested.
    t_status : str
        Status word of the t* solve (or why there is none).
    t_scaling : Scaling
        Coordinates of the t* solve.
    attempts : list of dict
        Every solve: purpose, objective, status, iterations, solve and wall time (s), t, re-check.
    K, L1 : list of numpy.ndarray or None
        Gains recovered from the point (``recheck.gains``): K_i (m_i x n_i), L_i1 (n_i x p_i).
    cond_Z, cond_Q : list of float or None
        cond(Z_i), cond(Q_i) at the point.
    t_recomputed : float or None
        Margin recomputed at the last point any min-t solve returned.
    structural : dict or None
        ``obstruction.structural_infeasibility``'s {"w", "residual"} when the pilots were skipped.
    extra : dict or None
        The design solve's extra scalars (e.g. gamma2, rho_K).
    extra_checks : dict or None
        ``recheck.recheck_extra`` at the design point.
    solve_scaling : Scaling or None
        Coordinates the design solve worked in.
    t_source : str or None
        Purpose of the solve t* was accepted from.
    """

    variant: str
    objective: str
    certified: bool
    reason: str
    solution: Solution | None      # the design solve (certified or not)
    checks: dict | None            # recheck at its point
    scaling: Scaling
    t_star: float | None           # min t of the feasp-like problem, at ``t_scaling``
    t_status: str
    t_scaling: Scaling
    attempts: list = field(default_factory=list)   # every solve: (purpose, status, wall s, recheck)
    K: list | None = None
    L1: list | None = None
    cond_Z: list | None = None
    cond_Q: list | None = None
    t_recomputed: float | None = None
    structural: dict | None = None
    #: the design solve's extra scalars (e.g. gamma2, rho_K) and its extra LMIs recomputed (``recheck_extra``)
    extra: dict | None = None
    extra_checks: dict | None = None
    solve_scaling: Scaling | None = None
    t_source: str | None = None

    @property
    def total_time(self) -> float:
        """Wall time of every attempt, summed.

        Returns
        -------
        float
            Seconds (each attempt's build and solve).
        """
        return float(sum(a["wall_time"] for a in self.attempts))


def _attempt(purpose: str, built: Built, sol: Solution) -> dict:
    return {"purpose": purpose, "objective": built.objective, "status": sol.status, "iterations": sol.iterations,
            "solve_time": sol.solve_time, "wall_time": sol.wall_time + built.build_time, "t": sol.t,
            "merge": sol.merge}


def _structural(spec: Spec, variant: Variant) -> dict | None:
    """``obstruction.structural_infeasibility`` of the variant's Omega_11 = He(A Z - B M_1), or None.

    Made for the variants with Delta A Z in Omega_11 (``as_printed``), whose drift is A + Delta A;
    for the others it is not made (None).
    """
    if not variant.delta_a_in_omega11:
        return None
    return obstruction.structural_infeasibility(block_diagonal(spec.Ai) + spec.dA, block_diagonal(spec.Bi))


#: Retries of a min-t solve whose point is not accepted (``_t_star``): first the same problem with
#: Clarabel's equilibration off (``RETRY_SETTINGS``; same tolerances), then the next scaling
#: (each a different conditioning of the same problem). Measured on the published Case 2
#: gains with C_x = I, C_e = 0 (decoupled): ``optimal_inaccurate`` at 200 iterations by
#: default, ``optimal`` in 197 with equilibration off.
T_RETRIES = 2
RETRY_SETTINGS = {"equilibrate_enable": False}
#: A min-t point is accepted when the margin numpy recomputes at it agrees with the solver's t to
#: this, the resolution at which t* is compared with the margin (half of it, as ``certified``).
T_AGREE = DELTA / 2


def _max_scaled(checks: dict) -> float:
    return float(max(c["lmax_scaled"] for c in checks.values()))


def _retry_plan(scalings: list) -> list:
    """(scaling, settings, label) for the first solve and its ``T_RETRIES`` retries."""
    plan = [(scalings[0], {}, ""), (scalings[0], RETRY_SETTINGS, ", retry: equilibration off")]
    plan += [(sc, {}, ", retry: next scaling") for sc in scalings[1:]]
    return plan[:1 + T_RETRIES]


def _checked(spec, variant, sc, sol, fixed_gains, margin, rec: dict, g2=None):
    """The numpy re-check of a solve's point in the margin coordinates ``sc``: (checks, passed, reason),
    (None, False, reason) without a point. Both the status and the re-check go into ``rec``."""
    if sol.Z is None:
        rec.update(recheck_max=None, accepted=False)
        return None, False, f"no point (status {sol.status})"
    M1, M2 = _moments(sol, fixed_gains)
    ch = recheck(spec, variant, sc, sol.Z, sol.Q, M1, M2, g2=g2)
    ok, why = certified(ch, margin)
    rec.update(recheck_max=_max_scaled(ch), accepted=bool(ok))
    return ch, ok, why


def _t_star(spec, variant, scalings, margin, radius, fixed_gains, attempts):
    """Solve the feasp-like min-t problem, retrying (``_retry_plan``) until a solve's point re-checks
    with its own t (``T_AGREE``). Returns (t*, status, scaling, t_recomputed, source): t* the margin
    numpy recomputes at the accepted point (None if none was), ``source`` that solve's purpose;
    t_recomputed the recomputed margin at the last point returned (None without any)."""
    st = sc_used = None
    t_rec = None
    for sc, settings, label in _retry_plan(scalings):
        bt = build(spec, variant, "min_t", sc, margin, radius, fixed_gains)
        st = solve(bt, settings)
        purpose = "t* (feasp-like min t)" + label
        rec = _attempt(purpose, bt, st)
        attempts.append(rec)
        sc_used = sc
        if st.Z is None:
            continue
        t_rec = _max_scaled(recheck(spec, variant, sc, st.Z, st.Q, *_moments(st, fixed_gains)))
        agree = st.t is not None and abs(t_rec - st.t) <= T_AGREE
        rec.update(t_recomputed=t_rec, accepted=bool(agree))
        if agree:
            return t_rec, st.status, sc, t_rec, purpose
    return None, st.status, sc_used, t_rec, None


def design_scaling(Z, Q) -> Scaling:
    """The coordinates of a design solve and of its margin, from a pilot point: its diagonal
    rounded to powers of two (``Scaling.rounded``: the same coordinates on every floating-point path).

    Parameters
    ----------
    Z, Q : list of numpy.ndarray
        The pilot point's per-area Z_i, Q_i (n_i x n_i, positive definite).

    Returns
    -------
    Scaling
        z_k, q_k = sqrt(Z_kk), sqrt(Q_kk), each rounded to the nearest power of two.
    """
    return Scaling.from_point(Z, Q).rounded()


def synthesize(spec: Spec, variant: Variant | str, objective="feasibility", fixed_gains=None,
               margin: float = DELTA, radius: float = RADIUS, hints: tuple = (), t_star: bool = True) -> Outcome:
    """Solve one formulation reliably and say why if it cannot be certified.

    0. If the LMI is infeasible by algebra (``obstruction.structural_infeasibility``: ``as_printed``
       with a conserved mode), no pilot can succeed and none is run: the verdict is the
       structural reason plus t* (step 3). This skips only solves whose failure is proved.
    1. Pilot: the feasibility problem at the scalings ``hints`` (e.g. that of a
       certified solution of an easier variant) and then the uniform scales of
       ``SCALING_LADDER``, in order, until one returns a point that passes the numpy re-check
       (``certified``: every scaled LMI, Z_i and Q_i included, below -margin / 2), whatever its
       status (``optimal`` or ``optimal_inaccurate``; both are recorded with the re-check).
    2. Rescale from the pilot (``design_scaling``: its diagonal rounded to powers of two) and solve
       ``objective`` there, the margin in those coordinates; the point must pass ``certified``.
       If it does not, the pilot's point is used if *it* passes.
    3. t*: the feasp-like problem (``objective="min_t"``) at the final scaling
       (the first ladder step when no pilot succeeded), so every verdict,
       infeasible included, carries a number. When the design solve of step 2
       *is* that problem (objective ``min_t``, its point accepted), its optimum is
       t* and it is not solved a second time (the same deterministic problem gave
       the same numbers, measured). A t* solve whose point does not re-check with its own t
       (``_t_star``) is retried at the next scalings (``T_RETRIES``); t* is the margin recomputed
       at the accepted point, and its solve is named (``t_source``). Such a point is never a
       certificate: certificates come from step 1 or 2.
    ``objective`` is a name of ``OBJECTIVES`` or an ``Objective``; the pilots are always
    ``feasibility`` at spec.gamma. With ``gamma2`` (``min_gamma``) the design point is
    re-checked at its own gamma^2 (``Outcome.extra``). Deterministic: fixed ladder, fixed settings,
    and no branch on the status word.
    ``t_star=False``: step 3 is skipped when the design is certified (t* is then None, its status
    says so); for callers that use the design only (the sensitivity grid's cells, measured: 24 of
    its 66 solves), an uncertified verdict still carries its t*.

    Parameters
    ----------
    spec : Spec
        The problem's data (plant blocks, gamma, eps1, eps2, C_x, C_e, strips in 1/s).
    variant : Variant or str
        The formulation (a name of ``variants.VARIANTS`` or the Variant itself).
    objective : str or Objective, optional
        The design solve's objective (default "feasibility").
    fixed_gains : tuple, optional
        (K, L1) lists of per-area gains to hold fixed (M_1 = K Z, M_2 = Q L_1); None: free.
    margin : float, optional
        Strictness margin of the scaled LMIs (default ``conic.DELTA``, dimensionless).
    radius : float, optional
        Radius of the min-t problem on the scaled decision vector (default ``conic.RADIUS``).
    hints : tuple of Scaling, optional
        Pilot scalings tried before ``SCALING_LADDER``.
    t_star : bool, optional
        Compute t* also when the design is certified (default True).

    Returns
    -------
    Outcome
        The verdict, the design point and its gains (when there is one), t* and every attempt.
    """
    if isinstance(variant, str):
        variant = VARIANTS[variant]
    obj = as_objective(objective)
    objective = obj.name
    attempts = []
    pilot = pilot_sc = None
    ladder = [(f"pilot at hint {k + 1}", h) for k, h in enumerate(hints)]
    ladder += [(f"pilot s_z={sz:g} s_q={sq:g}", Scaling.uniform(sz, sq, spec.n)) for sz, sq in SCALING_LADDER]
    structural = _structural(spec, variant)
    best = None
    design_is_t = False
    n_pilots = 0
    if structural is None:
        for label, sc in ladder:
            b = build(spec, variant, "feasibility", sc, margin, radius, fixed_gains)
            sol = solve(b)
            rec = _attempt(label, b, sol)
            attempts.append(rec)
            _, ok, _ = _checked(spec, variant, sc, sol, fixed_gains, margin, rec)
            if ok:
                pilot, pilot_sc = sol, sc
                break
        n_pilots = len(attempts)
        if pilot is not None:
            sc = design_scaling(pilot.Z, pilot.Q)
            b = build(spec, variant, obj, sc, margin, radius, fixed_gains)
            sol = solve(b)
            rec = _attempt("design (rescaled from pilot)", b, sol)
            attempts.append(rec)
            for cand, csc, crec in ((sol, sc, rec), (pilot, pilot_sc, None)):
                if cand.Z is None:
                    continue
                g2 = cand.extra.get(obj.gamma2) if cand is sol and obj.gamma2 and cand.extra else None
                ch, ok, why = _checked(spec, variant, csc, cand, fixed_gains, margin, crec if crec is not None else {},
                                       g2=g2)
                if best is None or (ok and not best[3]):
                    best = (cand, csc, ch, ok, why)
                if ok:
                    break
            design_is_t = (best is not None and best[0] is sol and objective == "min_t" and best[3])
    t_sc = best[1] if best is not None else ladder[0][1]
    t_source = None
    if design_is_t:
        sol = best[0]
        t_star, t_status, t_rec = _max_scaled(best[2]), sol.status, _max_scaled(best[2])
        t_source = "design (rescaled from pilot)"
    elif not t_star and best is not None and best[3]:
        t_star, t_status, t_rec = None, "not computed (design certified; t* not requested)", None
    else:
        retry = [t_sc] + [s for _, s in ladder if s is not t_sc]
        t_star, t_status, t_sc, t_rec, t_source = _t_star(spec, variant, retry, margin, radius, fixed_gains, attempts)
    if best is None:
        if structural is not None:
            reason = (f"structurally infeasible: w^T [A + Delta A, B] = 0 (relative residual "
                      f"{structural['residual']:.1e}, w = conserved sum of tie-line deviations), so "
                      f"w^T Omega_11 w = 0 for every Z, M_1; no pilot run; feasp-like t* = {format_or_na(t_star)} ({t_status})")
        else:
            last = attempts[n_pilots - 1]
            reason = (f"no certified point: every pilot solve failed the re-check (last status {last['status']}, "
                      f"recomputed lambda_max {format_or_na(last.get('recheck_max'))}); "
                      f"feasp-like t* = {format_or_na(t_star)} ({t_status})")
        return Outcome(variant.name, objective, False, reason, None, None, t_sc, t_star, t_status, t_sc, attempts,
                       t_recomputed=t_rec, structural=structural, solve_scaling=t_sc, t_source=t_source)
    sol, sc, ch, ok, why = best
    out = Outcome(variant.name, objective, ok, "" if ok else why, sol, ch, sc, t_star, t_status, t_sc, attempts,
                  t_recomputed=t_rec, structural=structural, solve_scaling=sc, t_source=t_source)
    M1, M2 = _moments(sol, fixed_gains)
    out.K, out.L1, out.cond_Z, out.cond_Q = gains(sol.Z, sol.Q, M1, M2)
    if sol is not pilot and sol.extra is not None:
        out.extra = dict(sol.extra)
        out.extra_checks = recheck_extra(spec, obj, sc, sol.Z, sol.Q, M1, M2, sol.extra)
    return out


def analyse_gains(spec: Spec, variant: Variant | str, fixed_gains: tuple, scaling: Scaling | None = None,
                  margin: float = DELTA, radius: float = RADIUS, hints: tuple = ()) -> Outcome:
    """Do given gains (K, L1) satisfy a formulation? Decision variables Z, Q only.

    Cheap path first: the feasp-like min-t problem with M_1 = K Z, M_2 = Q L_1 at
    ``scaling`` (e.g. that of the formulation's own design, whose Z, Q are
    of the same magnitudes). A solve whose point does not re-check with its own t
    (``T_AGREE``) is retried (``_retry_plan``: equilibration off, then the first step of
    ``SCALING_LADDER``), whatever its status word says. An accepted point is certified iff the
    numpy re-check passes (``certified``), exactly the test any design point meets; a point that
    passes it certifies the gains even when its solve's t disagrees, and no later solve's t >= 0
    overrides it (the re-check is the certificate; t >= 0 is only the absence of one). Its verdict
    is final when it certifies, when t* >= 0 (no point with margin inside the radius, to the
    solve's gap: the same evidence every "not certified" design row carries), or when the LMI is
    structurally infeasible. Anything else (t* in (-margin, 0) with a point that fails
    the re-check, or no accepted solve at all) falls back to the full driver
    ``synthesize(..., "feasibility", fixed_gains)`` with its pilot ladder, so no verdict
    is weaker than that of the full driver; t* and its status then are the full
    driver's, and ``t_recomputed`` the margin at the last returned point.

    Parameters
    ----------
    spec : Spec
        The problem's data.
    variant : Variant or str
        The formulation.
    fixed_gains : tuple
        (K, L1): per-area K_i (m_i x n_i) and L_i1 (n_i x p_i) to test.
    scaling : Scaling, optional
        Coordinates of the first solve (default ``hints[0]``, else ``scaling.default_scaling``).
    margin : float, optional
        Strictness margin (default ``conic.DELTA``).
    radius : float, optional
        Radius of the min-t problem (default ``conic.RADIUS``).
    hints : tuple of Scaling, optional
        Further scalings, passed on to the full driver's pilots.

    Returns
    -------
    Outcome
        Objective "min_t": certified iff the gains satisfy the formulation with the margin.
    """
    if isinstance(variant, str):
        variant = VARIANTS[variant]
    structural = _structural(spec, variant)
    sc = scaling or (hints[0] if hints else default_scaling(spec))
    attempts = []
    ladder = [Scaling.uniform(sz, sq, spec.n) for sz, sq in SCALING_LADDER]
    st = None
    t_rec = None
    best = None          # the certified point of smallest recomputed margin, agreeing with its t or not

    def outcome(ok, reason, st, ch, sc, t_rec, purpose, M1, M2):
        out = Outcome(variant.name, "min_t", ok, reason, st, ch, sc, t_rec, st.status, sc, attempts,
                      t_recomputed=t_rec, structural=structural, solve_scaling=sc, t_source=purpose)
        out.K, out.L1, out.cond_Z, out.cond_Q = gains(st.Z, st.Q, M1, M2)
        return out

    for sc, settings, label in _retry_plan([sc] + ladder):
        bt = build(spec, variant, "min_t", sc, margin, radius, fixed_gains)
        st = solve(bt, settings)
        purpose = "analysis: feasp-like min t with the gains fixed" + label
        rec = _attempt(purpose, bt, st)
        attempts.append(rec)
        if st.Z is None:
            continue
        M1, M2 = _moments(st, fixed_gains)
        ch = recheck(spec, variant, sc, st.Z, st.Q, M1, M2)
        ok, why = certified(ch, margin)
        t_rec = _max_scaled(ch)
        agree = st.t is not None and abs(t_rec - st.t) <= T_AGREE
        rec.update(t_recomputed=t_rec, accepted=bool(agree), recheck_max=t_rec)
        if ok and (best is None or t_rec < best[5]):
            best = (True, "", st, ch, sc, t_rec, purpose, M1, M2)
        if not agree:
            continue
        if ok or t_rec >= 0 or structural is not None:
            if not ok and best is not None:
                # a later solve in other coordinates stopped higher (measured: Case 2's printed gains,
                # decoupled, C = 0, under OPENBLAS_CORETYPE=Sandybridge: t -0.483 re-checked to 3e-6,
                # just over T_AGREE, then t = +1.53 at the next scaling), but an earlier point passed
                # the numpy re-check: that point is a certificate, whatever its solve said
                return outcome(*best)
            reason = "" if ok else ("structurally infeasible (w^T Omega_11 w = 0)" if structural is not None
                                    else f"feasp-like t* = {format_or_na(t_rec)} >= 0" if t_rec >= 0 else why)
            return outcome(ok, reason, st, ch, sc, t_rec, purpose, M1, M2)
        break
    if best is not None:
        return outcome(*best)
    if structural is not None:
        return Outcome(variant.name, "min_t", False, "structurally infeasible (w^T Omega_11 w = 0)", None, None, sc,
                       None, st.status, sc, attempts, t_recomputed=t_rec, structural=structural, solve_scaling=sc)
    out = synthesize(spec, variant, "feasibility", fixed_gains, margin, radius, hints=(sc,) + tuple(hints))
    out.attempts = attempts + out.attempts
    if out.t_recomputed is None:
        out.t_recomputed = t_rec
    return out


def _moments(sol: Solution, fixed_gains):
    if fixed_gains is None:
        return sol.M1, sol.M2
    return _moments_from(sol.Z, sol.Q, sol.M1, sol.M2, fixed_gains)


def _moments_from(Z, Q, M1, M2, fixed_gains):
    if fixed_gains is None:
        return M1, M2
    K, L1 = fixed_gains
    return ([np.asarray(K[i]) @ Z[i] for i in range(len(Z))],
            [Q[i] @ np.asarray(L1[i]) for i in range(len(Q))])


def format_or_na(x):
    """``x`` as ``1.234e-05`` for a message, "n/a" when there is none.

    Parameters
    ----------
    x : float or None
        The number.

    Returns
    -------
    str
        ``f"{x:.3e}"`` or "n/a".
    """
    return "n/a" if x is None else f"{x:.3e}"


# --------------------------------------------------------------------------- separated baseline
# moved to pipeline.synthesis.separated
