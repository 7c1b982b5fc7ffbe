"""The claim checks, split by topic: this module only keeps reachable the four names
:mod:`pipeline.report` reads as ``claim_checks.<name>``. Each lives in one place, and new code imports it
from there:

* :mod:`.tables`: reading a case's tables, the designs a claim is checked on, the shared helpers
  (``is_yes``, ``truthy``, ``CONSERVED``);
* :mod:`.checks_algebra`: Section 3.1's printed algebra and the LMIs as printed (C01-C04, C22);
* :mod:`.checks_closed_loop`: the H-infinity norm and the eigenvalues of Eq. (14) (C05, C07, C08, C17-C19);
* :mod:`.checks_performance`: performance with effort, the fronts, Case 2 vs Case 1 (C10-C12, C20);
* :mod:`.checks_gains`: the printed gains and the same indices (C13, C14, C21; ``case_lmi_of_printed``,
  ``normwise``);
* :mod:`.checks_beyond`: robustness and sensitivity (B01, B02).
"""
from __future__ import annotations

from .checks_gains import case_lmi_of_printed, normwise
from .tables import CONSERVED, is_yes

__all__ = ["CONSERVED", "case_lmi_of_printed", "is_yes", "normwise"]
