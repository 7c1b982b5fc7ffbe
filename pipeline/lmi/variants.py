"""Named variants of the LMIs of Theorem 2 (Eq. (22)) and Theorem 3 (Eqs. (27)-(29)): which parts of Delta A they keep.

The case file selects one by name (``VARIANTS``); ``omega.lmis`` reads the two switches.

* ``as_printed``: exactly Theorem 2/3. Structurally infeasible: w = sum_i dPtie_i
  satisfies w^T (A + Delta A) = 0 and w^T B = 0 (``model.conserved_tie_mode``),
  so for every Z, M_1, w^T Omega_11 w = 2 w^T (A + Delta A) Z w - 2 w^T B M_1 w = 0
  and Omega < 0 is impossible; with b_1 < 0 the strip of Eq. (28) is too
  (w^T (Omega_11 - 2 b_1 Z) w = -2 b_1 w^T Z w > 0). ``obstruction.structural_obstruction``
  returns these numbers.
* ``interactions_as_uncertainty``: Omega_11 = He(diag(A_i Z_i - B_i M_1i)), i.e.
  Delta A Z removed from Omega_11 only; Omega_15 = Z Delta A^T (the eps1 bound of
  the e-equation's Psi Delta A x) is kept. This is the paper's own sentence
  "the area-interactions Delta A x are treated as system uncertainty" taken at
  its word for the x-equation. Cost: the x-equation of the certified system has
  no Delta A x, so the LMI no longer certifies Eq. (14) itself.
* ``decoupled``: Delta A removed from the LMI altogether (Omega_11^2 = 0 and the
  rows/columns 5 and 6 of the eps1 bound dropped). Omega is then block-diagonal
  per area after a permutation: N independent integrated designs.

No variant of the paper's LMI can certify Eq. (14) itself: its matrix has an eigenvalue at 0 for
every decentralised (or centralised) K (the conserved mode), and a strict Lyapunov inequality in the
full state is impossible for a matrix with an eigenvalue on the imaginary axis. Every feasible
variant here certifies a modified loop (``CERTIFIED_LOOPS``); the true loop is checked a posteriori
(``pipeline.verify.verification.verification``). The design that does certify Eq. (14) (on the invariant subspace
w^T x = 0, trajectories from rest stay there) is not a variant of this LMI but a certificate of its
own: ``pipeline.synthesis.dissipative`` (the LMIs) and ``pipeline.synthesis.sound`` (the design, formulation
``keeps_delta_a``), used for the integrated design of both cases.
"""
from __future__ import annotations

from dataclasses import dataclass

from ..infra.loops import TRUE_LOOPS


@dataclass(frozen=True)
class Variant:
    """Which parts of Delta A the LMI keeps (see the module docstring)."""

    name: str
    delta_a_in_omega11: bool      # Omega_11^2 = Delta A Z in Omega_11
    interaction_bound: bool       # rows/cols 5, 6: eps1 bound of Psi Delta A x
    doc: str


VARIANTS = {
    "as_printed": Variant("as_printed", True, True, "Theorem 2/3 exactly as printed"),
    "interactions_as_uncertainty": Variant(
        "interactions_as_uncertainty", False, True,
        "Omega_11 without Delta A Z; Delta A enters only through the eps1 bound (Omega_15)"),
    "decoupled": Variant("decoupled", False, False, "Delta A left out of the LMI entirely"),
}


def loop_class(certified_loop: str | None, holds: bool) -> str:
    """A design table's ``certified_loop`` cell: which loop the design's certificate is of.

    ``true_loop`` / ``true_loop_strips`` when a true-loop certificate holds; ``per_area`` for a separated
    design (each area alone, ``per_area_disturbance``); ``simplified_loop`` for a paper-LMI variant's
    (Eq. (14) without some Delta A term: ``no_state_interactions``, ``decoupled_areas``); ``none`` for no
    certificate that holds (the printed gains: audited, not certified; a failed synthesis).

    Parameters
    ----------
    certified_loop : str or None
        The certificate's own ``certified_loop`` (None: no certificate).
    holds : bool
        Whether that certificate holds (its re-check and, for strips, the region gate).

    Returns
    -------
    str
        One of ``infra.loops.LOOP_CLASSES``.
    """
    if not holds or certified_loop is None:
        return "none"
    if certified_loop in TRUE_LOOPS:
        return certified_loop
    if certified_loop == CERTIFIED_LOOPS["separated"][0]:
        return "per_area"
    return "simplified_loop"


#: The loop each certificate speaks about (``certified_loop`` of every certificate): the variant's name
#: for the simplified loops, ``true_loop`` only for Eq. (14) itself (pipeline.synthesis.sound; ``as_printed``
#: would certify it but is infeasible).
CERTIFIED_LOOPS = {
    "as_printed": ("true_loop", "Eq. (14) with Delta A in both equations (the LMI as printed: infeasible)"),
    "interactions_as_uncertainty": (
        "no_state_interactions",
        "x' = (A - BK) x + BK e + F d, e' = Phi e + Psi Delta A x: Eq. (14) without Delta A x in the state "
        "equation (each tie line as if the neighbours' frequencies were zero)"),
    "decoupled": ("decoupled_areas", "x' = (A - BK) x + BK e + F d, e' = Phi e: Eq. (14) without Delta A"),
    "separated": ("per_area_disturbance",
                  "each area alone, its controller and its observer separately, the neighbours' states an "
                  "exogenous disturbance weighted by gamma (pipeline.synthesis.separated (S1)-(S5)): no statement about "
                  "the interconnected loop"),
}
