"""Distances between a design's gains and the printed ones: entrywise and normwise per area."""
from __future__ import annotations

import numpy as np
import pandas as pd

from ..model.design import Design

COMPARISON_COLUMNS = ["design", "area", "matrix", "row", "col", "published", "reproduced", "abs_diff", "rel_diff"]


def gain_comparison(published: Design, designs: list[Design], matrices=("K", "L1", "Phi", "L")) -> pd.DataFrame:
    """Entry by entry: published, reproduced, |difference|, |difference| / |published| (NaN where published is 0)."""
    rows = []
    for d in designs:
        for i, (pa, ra) in enumerate(zip(published.areas, d.areas)):
            for m in matrices:
                P, R = pa[m], ra[m]
                for (r, c), p in np.ndenumerate(P):
                    a = abs(float(R[r, c]) - float(p))
                    rows.append((d.name, i + 1, m, r + 1, c + 1, float(p), float(R[r, c]), a,
                                 a / abs(p) if p != 0 else float("nan")))
    return pd.DataFrame(rows, columns=COMPARISON_COLUMNS)


def relative_errors(published: Design, K: list, L1: list) -> dict:
    """Max and median entrywise relative error of K_i and L_i1 vs published, per area.

    L1 entries whose published value is below 1e-3 in magnitude are left out of
    the entrywise statistics (the printed L has 4 decimals, so they carry at
    most one significant digit); the normwise error ||dL1||_F / ||L1||_F keeps them.
    """
    out = {}
    for i, pa in enumerate(published.areas):
        rk = np.abs(K[i] - pa["K"]) / np.abs(pa["K"])
        P = pa["L1"]
        mask = np.abs(P) >= 1e-3
        rl = np.abs(L1[i] - P)[mask] / np.abs(P[mask])
        out[f"K_max_rel_area{i + 1}"] = float(rk.max())
        out[f"K_median_rel_area{i + 1}"] = float(np.median(rk))
        out[f"L1_max_rel_area{i + 1}"] = float(rl.max())
        out[f"L1_median_rel_area{i + 1}"] = float(np.median(rl))
        out[f"L1_norm_rel_area{i + 1}"] = float(np.linalg.norm(L1[i] - P) / np.linalg.norm(P))
    return out




def normwise(published: Design, designs: list[Design], matrices=("K", "L1")) -> pd.DataFrame:
    """||M_i - M_pub,i||_F / ||M_pub,i||_F per design, area and matrix, as gain_comparison rows
    with row = col = 0 (the whole matrix): an entrywise 1e8 % on a printed 0.0002 says little."""
    rows = []
    for d in designs:
        for i, (pa, ra) in enumerate(zip(published.areas, d.areas)):
            for m in matrices:
                P, R = pa[m], ra[m]
                a = float(np.linalg.norm(R - P))
                rows.append((d.name, i + 1, m, 0, 0, float(np.linalg.norm(P)), float(np.linalg.norm(R)), a,
                             a / float(np.linalg.norm(P))))
    return pd.DataFrame(rows, columns=COMPARISON_COLUMNS)
