"""Checks that apply to any design, whatever produced it: never trust an LMI.

The H-infinity norm d -> z_c of the composite loop, Eq. (14), computed by ``pipeline.verify.hinf`` on
the loop with the conserved tie-line mode removed exactly (and cross-checked against
python-control); the eigenvalues of every per-area and global matrix against the strips
(``audit.eigen_checks``; the conserved mode in its own row); and the measured structural
obstruction of Theorems 2/3 as printed (Eq. (22), (27)-(28)).
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from . import audit
from ..model import closedloop
from . import hinf
from . import regions
from ..infra import schema
from ..paper.cases import Case
from ..model.design import Design
from ..model.plant import Plant, conserved_tie_mode
from ..model.obstruction import structural_obstruction
from ..model.outputs import case_choices, choice_label, output_matrix

VERIFICATION_COLUMNS = ["design", "check", "value", "comparison", "limit", "passed"]
#: Relative agreement demanded of our H-inf bisection and python-control's (both bisect to ~1e-6).
HINF_CROSSCHECK_RTOL = 1e-4


def row(design: str, check: str, value: float, comparison: str, limit: float) -> tuple:
    """One verification row; ``passed`` is ``comparison`` evaluated (``schema.holds``), so the
    ``comparison`` column says which way the check goes and cannot disagree with ``passed``.

    Parameters
    ----------
    design : str
        The design's name (or "lmi_as_printed" for the obstruction rows).
    check : str
        The check's name.
    value : float
        The measured value (in the check's own unit: a norm, an eigenvalue's real part in 1/s, a
        relative difference, ...).
    comparison : str
        How value is compared with limit (e.g. "value < limit", "|value| <= limit"; ``schema.holds``).
    limit : float
        The limit, in the unit of ``value``.

    Returns
    -------
    tuple
        (design, check, value, comparison, limit, passed), the columns ``VERIFICATION_COLUMNS``.
    """
    value, limit = float(value), float(limit)
    return (design, check, value, comparison, limit, schema.holds(comparison, value, limit))


def hinf_of(plant: Plant, design: Design, Cx: np.ndarray, Ce: np.ndarray, crosscheck: bool = True) -> dict:
    """||G_{z_c d}||_inf of Eq. (14) with the conserved mode removed (and the evidence).

    Parameters
    ----------
    plant : Plant
        The plant.
    design : Design
        The gains.
    Cx, Ce : numpy.ndarray
        (r x n) output matrices of z_c.
    crosscheck : bool, optional
        Also compute python-control's norm (default True).

    Returns
    -------
    dict
        {"norm": float (inf if the reduced loop is unstable), "peak_rad_s": float or None (rad/s),
        "control": python-control's norm or None, "removed": removed eigenvalues (1/s),
        "stable": bool}.
    """
    Acl, Bcl, Ccl = closedloop.composite(plant, design, Cx, Ce)
    W = conserved_tie_mode(plant)
    red = hinf.remove_conserved(Acl, Bcl, Ccl, np.vstack([W, np.zeros_like(W)]))
    stable = bool(np.all(np.linalg.eigvals(red.A).real < 0))
    if not stable:
        return {"norm": float("inf"), "peak_rad_s": None, "control": float("inf"), "removed": red.removed_eigs,
                "stable": False}
    g, w = hinf.hinf_norm(red.A, red.B, red.C)
    return {"norm": g, "peak_rad_s": w, "control": hinf.control_norm(red.A, red.B, red.C) if crosscheck else None,
            "removed": red.removed_eigs, "stable": True}


def verification(plant: Plant, case: Case, designs: list[Design]) -> pd.DataFrame:
    """Rows design, check, value, comparison, limit, passed for every design (published included).

    Checks: H-inf norm with C_x = C_e = I and with the case file's choice
    (< gamma), our norm vs python-control (relative difference), the conserved
    mode (its eigenvalue, reported, not a failure), stability of the rest of
    Eq. (14), and for each per-area / global controller and observer the
    largest real part (< b, or < 0 without strips) and the smallest (> a),
    the global controller without its conserved eigenvalue, and per reading of Theorem 3's regions
    (``regions.READINGS``: per area, Eq. (13), the true loop) the smallest margin to its region, 1/s
    (> ``regions.GATE_MARGIN``).

    Parameters
    ----------
    plant : Plant
        The case's plant.
    case : Case
        The case (gamma, strips in 1/s, C_x and C_e choices).
    designs : list of Design
        The designs to check.

    Returns
    -------
    pandas.DataFrame
        Columns ``VERIFICATION_COLUMNS``; the ``obstruction_rows`` at the end.
    """
    Cx, Ce = case_choices(case.synthesis)
    N = plant.n_areas
    choices = [("identity", output_matrix("identity", N), output_matrix("identity", N))]
    if not all(isinstance(c, str) and c == "identity" for c in (Cx, Ce)):   # a matrix: not "identity"
        choices.append((f"{choice_label(Cx)}_{choice_label(Ce)}", output_matrix(Cx, N), output_matrix(Ce, N)))
    rows = []
    for d in designs:
        for label, Cx, Ce in choices:
            h = hinf_of(plant, d, Cx, Ce)
            rows.append(row(d.name, f"hinf_{label}", h["norm"], "value < limit", case.gamma))
            if h["stable"]:
                rel = abs(h["norm"] - h["control"]) / h["norm"] if h["norm"] > 0 else 0.0
                rows.append(row(d.name, f"hinf_{label}_vs_python_control", rel, "value <= limit",
                                HINF_CROSSCHECK_RTOL))
            if label == "identity":
                # exactly one mode must have been removed: otherwise the value is inf, so the row fails
                lam = float(np.max(np.abs(h["removed"]))) if len(h["removed"]) == 1 else float("inf")
                rows.append(row(d.name, "conserved_mode_eigenvalue", lam, "|value| <= limit", 1e-9))
        checks = audit.eigen_checks(plant, case, d)
        comp = checks[("composite", "closed_loop")]
        rest = comp.values[~comp.conserved]
        rows.append(row(d.name, "composite_stable_without_conserved_mode", rest.real.max(), "value < limit", 0.0))
        for (scope, system), res in checks.items():
            if scope == "composite":
                continue
            vals = res.values[~res.conserved]
            strip = audit.strip_for(case, system)
            name = f"{scope}_{system}"
            if res.conserved.any():
                name += "_without_conserved_mode"
            hi = float(vals.real.max())
            if strip is None:
                rows.append(row(d.name, f"{name}_max_re", hi, "value < limit", 0.0))
            else:
                lo = float(vals.real.min())
                rows.append(row(d.name, f"{name}_max_re", hi, "value < limit", strip.b))
                rows.append(row(d.name, f"{name}_min_re", lo, "value > limit", strip.a))
        rd = regions.readings(plant, case, d)
        for reading, m in rd.groupby("reading", sort=False)["margin"].min().items():
            rows.append(row(d.name, f"region_{reading}_margin", m, "value > limit", regions.GATE_MARGIN))
    rows += obstruction_rows(plant, case)
    return pd.DataFrame(rows, columns=VERIFICATION_COLUMNS)


#: |w^T Omega_11 w| relative to ||Omega_11|| ||w||^2 below this is zero up to round-off.
OBSTRUCTION_ZERO = 1e-12


def obstruction_rows(plant: Plant, case: Case) -> list[tuple]:
    """The structural reason Theorem 2/3 as printed cannot hold, as measured rows.

    ``lmi_as_printed`` is not a design: its rows record, at random Z_i > 0 and
    M_1i, the largest relative |w^T Omega_11 w| (passed = it is zero, i.e. the
    obstruction is confirmed, so Omega < 0 is impossible) and, for Theorem 3,
    the smallest w^T (Omega_11 - 2 b_1 Z) w (passed = it is > 0, so the right
    strip LMI (28) is impossible too).

    Parameters
    ----------
    plant : Plant
        The case's plant.
    case : Case
        The case (its control strip's b, 1/s, for Theorem 3).

    Returns
    -------
    list of tuple
        ``row`` tuples of design "lmi_as_printed".
    """
    strip = case.control_strip
    ob = structural_obstruction(plant, None if strip is None else [strip.b] * plant.n_areas)
    rows = [row("lmi_as_printed", "max_rel_wT_Omega11_w", ob["max_rel_wT_Omega11_w"], "value <= limit",
                OBSTRUCTION_ZERO)]
    if ob["min_wT_strip_right_w"] is not None:
        rows.append(row("lmi_as_printed", "min_wT_strip_right_w", ob["min_wT_strip_right_w"], "value > limit", 0.0))
    return rows


def strip_summary(plant: Plant, case: Case, design: Design) -> dict:
    """Per area 'pass'/'fail' of controller and observer eigenvalues vs strips (or stability).

    Parameters
    ----------
    plant : Plant
        The case's plant.
    case : Case
        The case (strips, 1/s).
    design : Design
        The gains.

    Returns
    -------
    dict of str to str
        {"area<i>_controller" / "area<i>_observer" (i from 1): "pass" or "fail"}.
    """
    out = {}
    checks = audit.eigen_checks(plant, case, design)
    for i in range(plant.n_areas):
        for system in ("controller", "observer"):
            res = checks[(f"area{i + 1}", system)]
            ok = res.all_inside() if res.inside is not None else bool(np.all(res.values.real < 0))
            out[f"area{i + 1}_{system}"] = "pass" if ok else "fail"
    return out
