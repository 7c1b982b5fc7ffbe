"""The sweep stage: the formulation sweep and the feasible-set study of one case, in one stage.

``formulations.run`` writes formulations.csv and formulations_findings.md, ``feasible_set.run``
writes feasible_set.csv and feasible_set_findings.md. Both are stage functions of their own
and either can become its own stage; kept together because they solve the same case's LMIs
one after the other, and one stage keeps the stage graph (and the reference's stage list) as it is.
"""
from __future__ import annotations

from pathlib import Path

from ..paper.cases import Case
from . import feasible_set
from . import formulations


def run(case: Case, outdir: Path) -> list[Path]:
    """Stage: formulations.csv, formulations_findings.md, feasible_set.csv, feasible_set_findings.md."""
    return formulations.run(case, outdir) + feasible_set.run(case, outdir)
