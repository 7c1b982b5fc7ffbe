"""Numbers that the claims' second readings need and no other stage computes:
``artifacts/<case>/readings.csv``.

Long table ``design, quantity, value, limit, unit, note``, per design of
``gains.csv`` (the printed gains and every synthesised design alike):

* ``hinf_identity``, ``hinf_frequency_frequency``: ||G_{z_c d}||_inf of the
  composite loop of Eq. (14) with C_x = C_e = I (z_c = x + e) and with the
  frequency selector (z_c = the df_i and their estimation errors), the
  conserved tie-line mode removed exactly (``hinf.remove_conserved``);
  ``limit`` = the case's gamma. verification.csv holds the case file's C
  choice; this table holds both for every case, so the C = I and the
  frequency-output readings of claim C05 are applied to every design of
  every case (units of z_c per unit of d: Hz or pu per pu);
* the interconnection sweep, for claim C18's "robustly asymptotically stable
  against the area interactions": every tie-line coefficient T_ij of Table 1
  scaled by s (Delta A and the tie-line sums in A_i alike, so the flows stay
  balanced and the tie-line sum stays conserved for every s > 0), the gains
  fixed, on the implemented loop (plant (1) + the observers (3) as designed +
  u = -K xhat; it equals Eq. (14) at s = 1):

  - ``max_re_interactions_0_to_1``: largest real part (1/s) over the grid
    s = ``S_GRID`` in (0, 1], the conserved mode excluded;
  - ``stable_interactions_0_to_1``: 1 when it is < 0 at every grid point;
  - ``interaction_margin``: the first s > 0 at which the loop loses
    stability, located on the grid up to ``S_MAX`` and refined by bisection
    to ``S_TOL``; ``S_MAX`` with note "stable on the whole grid" otherwise.

The sweep is a sampled check (``S_GRID``'s 100 points), not a proof on the
whole interval; the note says so.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pandas as pd

from . import verification as checks
from ..model import closedloop
from . import eigen
from ..paper.cases import Case, System
from ..model.design import Design, from_frame
from ..model.plant import Plant, build_plant, conserved_tie_mode
from ..model.outputs import output_matrix

READINGS_NAME = "readings.csv"
COLUMNS = ["design", "quantity", "value", "limit", "unit", "note"]
S_GRID = np.linspace(0.01, 1.0, 100)
S_MAX, S_STEP, S_TOL = 5.0, 0.05, 1e-4


def frequency_selector(n_areas: int) -> np.ndarray:
    """n x n selector of the df_i entries (the case files' C = "frequency", ``output_matrix``)."""
    return output_matrix("frequency", n_areas)


def hinf_composite(plant: Plant, design: Design, Cx: np.ndarray, Ce: np.ndarray) -> float:
    """||G_{z_c d}||_inf of Eq. (14), conserved mode removed; inf when the rest is not Hurwitz
    (``checks.hinf_of``, without its python-control cross-check)."""
    return float(checks.hinf_of(plant, design, Cx, Ce, crosscheck=False)["norm"])


def scaled_system(system: System, s: float) -> System:
    """Table 1 with every tie-line coefficient T_ij multiplied by s."""
    return dataclasses.replace(system, T=np.asarray(system.T, dtype=float) * s)


def implemented_max_re(plant: Plant, design: Design) -> float:
    """Largest real part of the implemented loop's eigenvalues, the conserved tie-line mode excluded."""
    A, _, _ = closedloop.implemented(plant, design)
    W = conserved_tie_mode(plant)
    vals, flag = eigen.conserved_mask(A, np.vstack([W, np.zeros_like(W)]))
    return float(vals[~flag].real.max())


def interaction_sweep(system: System, design: Design) -> dict[str, float]:
    """The interconnection sweep of the module docstring for one design."""
    def re(s):
        return implemented_max_re(build_plant(scaled_system(system, s)), design)

    worst = max(re(s) for s in S_GRID)
    margin, note = S_MAX, f"stable on the whole grid up to s = {S_MAX:g}"
    lo = 0.0
    for s in np.arange(S_STEP, S_MAX + S_STEP / 2, S_STEP):
        if re(s) >= 0:
            hi = s
            while hi - lo > S_TOL:
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if re(mid) < 0 else (lo, mid)
            margin, note = hi, f"first grid point unstable s = {s:.2f}, bisected to {S_TOL:g}"
            break
        lo = s
    return {"max_re_interactions_0_to_1": worst, "stable_interactions_0_to_1": float(worst < 0),
            "interaction_margin": margin, "_note": note}


def design_readings(case: Case, plant: Plant, design: Design) -> list[tuple]:
    n = plant.A.shape[0]
    I, Fsel = np.eye(n), frequency_selector(plant.n_areas)
    rows = [(design.name, "hinf_identity", hinf_composite(plant, design, I, I), case.gamma, "z_c per d", "C_x = C_e = I"),
            (design.name, "hinf_frequency_frequency", hinf_composite(plant, design, Fsel, Fsel), case.gamma,
             "z_c per d", "C_x = C_e = frequency selector")]
    sw = interaction_sweep(case.system, design)
    grid = f"{len(S_GRID)} points s in [{S_GRID[0]:g}, {S_GRID[-1]:g}] (sampled, not a proof)"
    rows += [(design.name, "max_re_interactions_0_to_1", sw["max_re_interactions_0_to_1"], 0.0, "1/s", grid),
             (design.name, "stable_interactions_0_to_1", sw["stable_interactions_0_to_1"], 1.0, "1", grid),
             (design.name, "interaction_margin", sw["interaction_margin"], 1.0, "1", sw["_note"])]
    return rows


def readings_frame(case: Case, gains: pd.DataFrame) -> pd.DataFrame:
    plant = build_plant(case.system)
    rows = []
    for name in dict.fromkeys(gains["design"]):
        rows += design_readings(case, plant, from_frame(gains, name))
    return pd.DataFrame(rows, columns=COLUMNS)


def run(case: Case, outdir: Path) -> list[Path]:
    """Stage: ``outdir/gains.csv`` -> ``outdir/readings.csv``."""
    from ..infra.artifacts import write_csv

    outdir = Path(outdir)
    return [write_csv(outdir / READINGS_NAME, readings_frame(case, pd.read_csv(outdir / "gains.csv")))]
