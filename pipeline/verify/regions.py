"""Theorem 3's regions read three ways on a design's eigenvalues, and the gate that decides whether a
design's regions are certified.

Theorem 3 (Eqs. (27)-(29)) asks the controllers' eigenvalues into a_1 < Re < b_1 and the observers'
into a_2 < Re < b_2 (Case 2: -30 < Re < -1 and -40 < Re < -2). The paper does not say of which
matrices; three readings, each applied to every design alike:

* ``per_area``: every A_i - B_i K_i in the control strip and every Phi_i in the observer strip (the
  decentralised blocks, Delta A left out);
* ``eq13``: the control-system matrix of Eq. (13), A - BK + Delta A less its conserved tie-line mode, in
  the control strip, and Phi = diag(Phi_i) in the observer strip;
* ``true_loop``: the loop that runs, Eq. (14) with Delta A in the state and the error equation, less the
  conserved mode. Its eigenvalues no longer split into a controller and an observer set (Delta A
  enters the error equation as Psi Delta A x), so the reading adopted is the union of the two strips,
  min(a_1, a_2) < Re < max(b_1, b_2) (Case 2: -40 < Re < -1), for every non-conserved eigenvalue.
  Not implemented: the stricter reading that tracks each eigenvalue from its block as Delta A is
  scaled from 0 to 1.

Without strips (Theorem 2) the true-loop reading is stability: every non-conserved eigenvalue of
Eq. (14) in Re < 0.

The gate (``gate``) is an eigenvalue post-check with a margin, ``GATE_MARGIN`` inside every edge,
applied after the synthesis' Lyapunov certificate: a design's regions are certified only when all
three readings hold.
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from ..model import closedloop
from ..model.design import Design
from ..model.plant import Plant, conserved_tie_mode
from ..paper.cases import Case, Strip
from . import eigen

#: The readings, in the order the report lists them.
READINGS = ("per_area", "eq13", "true_loop")
#: How far inside every edge an eigenvalue must lie for the gate (1/s). Below the decay margin the
#: synthesis' Lyapunov certificates prove (delta / 2 = 5e-5 1/s, ``ica.DELTA``), so a design they
#: certify passes; some 1e5 times above the error of the eigenvalues of these matrices (size <= 2 n,
#: entries <= 2e3, measured eigenvector conditioning <= 1e4: error <= 1e-16 * 2e3 * 1e4 = 2e-9).
GATE_MARGIN = 1e-5
REGION_COLUMNS = ["design", "reading", "system", "strip_low", "strip_high", "min_re", "max_re", "margin",
                  "inside"]


def union_strip(control: Strip | None, observer: Strip | None) -> Strip | None:
    """The true loop's region: the union of the two strips (None unless both exist).

    Parameters
    ----------
    control, observer : Strip or None
        The strips (1/s).

    Returns
    -------
    Strip or None
        Strip(min(a_1, a_2), max(b_1, b_2)).
    """
    if control is None or observer is None:
        return None
    return Strip(min(control.a, observer.a), max(control.b, observer.b))


def _row(design: str, reading: str, system: str, values: np.ndarray, strip: Strip | None) -> dict:
    re = np.asarray(values).real
    lo, hi = float(re.min()), float(re.max())
    a, b = (strip.a, strip.b) if strip is not None else (-np.inf, 0.0)
    m = float(min(b - hi, lo - a))
    return {"design": design, "reading": reading, "system": system,
            "strip_low": a if np.isfinite(a) else np.nan, "strip_high": b, "min_re": lo, "max_re": hi,
            "margin": m, "inside": bool(m > GATE_MARGIN)}


def readings(plant: Plant, case: Case, design: Design, control: Strip | None = None,
             observer: Strip | None = None) -> pd.DataFrame:
    """Every reading of one design: one row per (reading, system), columns ``REGION_COLUMNS``.

    ``margin`` (1/s) is the distance of the nearest eigenvalue to the nearer edge, positive inside;
    ``inside`` is margin > ``GATE_MARGIN``. The conserved tie-line mode is left out of ``eq13`` and
    ``true_loop`` (``eigen.conserved_mask``: found numerically, never assumed).

    Parameters
    ----------
    plant : Plant
        The case's plant.
    case : Case
        The case (its strips, 1/s, unless ``control`` / ``observer`` are given).
    design : Design
        The gains.
    control, observer : Strip, optional
        Other strips than the case's (e.g. the fronts' equal-decay strips).

    Returns
    -------
    pandas.DataFrame
        Rows per_area/controller_<i>, per_area/observer_<i>, eq13/controller, eq13/observer,
        true_loop/closed_loop; without strips only true_loop (against Re < 0).
    """
    ctrl = case.control_strip if control is None else control
    obs = case.observer_strip if observer is None else observer
    W = conserved_tie_mode(plant)
    rows = []
    if ctrl is not None and obs is not None:
        for i in range(plant.n_areas):
            rows.append(_row(design.name, "per_area", f"controller_{i + 1}",
                             np.linalg.eigvals(closedloop.area_controller(plant, design, i)), ctrl))
            rows.append(_row(design.name, "per_area", f"observer_{i + 1}",
                             np.linalg.eigvals(closedloop.area_observer(design, i)), obs))
        g = eigen.check(closedloop.global_controller(plant, design), None, W)
        rows.append(_row(design.name, "eq13", "controller", g.values[~g.conserved], ctrl))
        rows.append(_row(design.name, "eq13", "observer", np.linalg.eigvals(closedloop.global_observer(design)), obs))
    Acl, _, _ = closedloop.composite(plant, design)
    c = eigen.check(Acl, None, np.vstack([W, np.zeros_like(W)]))
    rows.append(_row(design.name, "true_loop", "closed_loop", c.values[~c.conserved], union_strip(ctrl, obs)))
    return pd.DataFrame(rows, columns=REGION_COLUMNS)


def gate(frame: pd.DataFrame) -> tuple[bool, str]:
    """Whether every reading of ``readings`` holds, and the first one that does not.

    Parameters
    ----------
    frame : pandas.DataFrame
        ``readings`` of one design.

    Returns
    -------
    passed : bool
    reason : str
        "" when passed, else the reading, its system, the offending eigenvalue's real part and the edge.
    """
    for r in frame.itertuples():
        if not r.inside:
            edge, re = (r.strip_high, r.max_re) if r.strip_high - r.max_re <= r.min_re - r.strip_low \
                or not np.isfinite(r.strip_low) else (r.strip_low, r.min_re)
            return False, (f"region gate: {r.reading} {r.system} eigenvalue Re = {re:.6g} 1/s against the edge "
                           f"{edge:g} (margin {r.margin:.3g}, needed > {GATE_MARGIN:g})")
    return True, ""


def gate_record(frame: pd.DataFrame) -> dict:
    """The gate's outcome for a certificate file: {"passed", "reason", "margin_min" (1/s), "readings":
    {reading: smallest margin}}."""
    ok, why = gate(frame)
    return {"passed": ok, "reason": why, "margin_min": float(frame["margin"].min()),
            "margin_doc": "1/s, distance of the nearest eigenvalue to its region's nearer edge, positive inside",
            "readings": {k: float(v) for k, v in frame.groupby("reading", sort=False)["margin"].min().items()}}
