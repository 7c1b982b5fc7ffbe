"""C_x, C_e of the controlled output z_c = C_x x + C_e e (Theorem 2's H-infinity bound) from a case-file choice.

The paper calls C_x and C_e "given constant matrices" and never gives them, so the case file
names one (``cases.OUTPUT_CHOICES``, the names the case loader accepts; it sits below model.py,
so the tuple lives there) or writes the matrix out. Beside the plant because the synthesis
(``spec.make_spec``) and the verification (``checks``) both read them, and neither should have to
reach into the other for them.
"""
from __future__ import annotations

import numpy as np

from ..model.plant import I_DF, N_STATES


def output_matrix(choice, n_areas: int) -> np.ndarray:
    """C_x or C_e (r x n) from a case-file choice.

    identity: z_c = x + e (n rows); frequency: n rows, ones only at the df_i
    entries (z_c = frequency deviations and their estimation errors); zero: an
    n x n zero matrix; an explicit array is returned as is.

    Parameters
    ----------
    choice : str or numpy.ndarray
        "identity", "frequency", "zero" (``cases.OUTPUT_CHOICES``) or an explicit (r x n) matrix.
    n_areas : int
        Number of areas N (n = 5 N).

    Returns
    -------
    numpy.ndarray
        (n x n) for a named choice, or the given (r x n) array as float.

    Raises
    ------
    ValueError
        For an unknown name.
    """
    n = N_STATES * n_areas
    if isinstance(choice, np.ndarray):
        return np.asarray(choice, dtype=float)
    if choice == "identity":
        return np.eye(n)
    if choice == "frequency":
        M = np.zeros((n, n))
        for i in range(n_areas):
            M[N_STATES * i + I_DF, N_STATES * i + I_DF] = 1.0
        return M
    if choice == "zero":
        return np.zeros((n, n))
    raise ValueError(f"unknown output choice {choice!r}")


def choice_label(choice) -> str:
    """A choice's label for records and file names.

    Parameters
    ----------
    choice : str or numpy.ndarray
        As for ``output_matrix``.

    Returns
    -------
    str
        The name itself, or "matrix" for an explicit array.
    """
    return "matrix" if isinstance(choice, np.ndarray) else str(choice)


def case_choices(synthesis: dict) -> tuple:
    """(C_x, C_e) choices of a case's ``[synthesis]`` table; a missing one is the identity (as the case loader assumes).

    Parameters
    ----------
    synthesis : dict
        The case's ``[synthesis]`` table (``Case.synthesis``).

    Returns
    -------
    tuple
        (Cx choice, Ce choice), each a name or an array as accepted by ``output_matrix``.
    """
    return synthesis.get("Cx", "identity"), synthesis.get("Ce", "identity")
