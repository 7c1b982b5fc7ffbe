"""Summaries of the artifact tables for the report's body: gains, eigenvalues, responses and effort,
verification and consistency, the formulation grid, and each study table's summary (the CSVs hold
every row); a long unknown table is summarised generically."""
from __future__ import annotations

import numpy as np
import pandas as pd

from ..paper import numbering as paper

STATE_NAMES = {1: "df", 2: "dPm", 3: "dPv", 4: "dPtie", 5: "intACE"}


def gains_side_by_side(gains: pd.DataFrame) -> pd.DataFrame:
    k = gains[gains["matrix"] == "K"]
    wide = k.pivot_table(index=["area", "col"], columns="design", values="value", sort=False).reset_index()
    wide.insert(1, "state", wide["col"].map(STATE_NAMES))
    return wide.drop(columns="col")


def gain_norms(gains: pd.DataFrame) -> pd.DataFrame:
    """||K_i|| and ||L_i1|| (Frobenius) per design and area, and their ratio to the printed gains'."""
    g = gains[gains["matrix"].isin(["K", "L1"] if "L1" in set(gains["matrix"]) else ["K", "L"])]
    n = g.groupby(["design", "area", "matrix"], sort=False)["value"].apply(lambda v: float(np.sqrt((v ** 2).sum())))
    wide = n.unstack("matrix").reset_index()
    wide.columns = [f"||{c}_i||" if c in ("K", "L", "L1") else c for c in wide.columns]
    kcol = "||K_i||"
    if "published" in set(wide["design"]) and kcol in wide:
        pub = wide[wide["design"] == "published"].set_index("area")[kcol]
        wide["||K_i|| / printed"] = wide[kcol] / wide["area"].map(pub)
    return wide


def _eig_summary(eig: pd.DataFrame) -> pd.DataFrame:
    rows = []
    for (d, scope, system), g in eig.groupby(["design", "scope", "system"], sort=False):
        inside = g["inside"].where(g["inside"].notna(), "").astype(str)   # empty without a strip
        cons = g["mode"].astype(str) == "conserved_tie_sum"
        free = g[~cons]
        n_in = int((inside[~cons] == "True").sum())
        rows.append({"design": d, "scope": scope, "system": system,
                     "rightmost Re (1/s, conserved mode excluded)": free["real"].max(),
                     "leftmost Re (1/s)": g["real"].min(), "max |Im| (rad/s)": g["imag"].abs().max(),
                     "inside strip": "" if (inside == "").all() else f"{n_in}/{len(free)}",
                     "conserved mode": int(cons.sum())})
    df = pd.DataFrame(rows)
    return df.drop(columns="inside strip") if len(df) and (df["inside strip"] == "").all() else df


def against_published(m: pd.DataFrame) -> pd.DataFrame:
    """Each design's df metrics over the printed gains' response, per area and step."""
    s = m[m["signal"] == "df"].set_index(["area", "step"])
    pub = s[s["design"] == "published"]
    rows = []
    for d in [x for x in dict.fromkeys(s["design"]) if x != "published"]:
        o = s[s["design"] == d]
        pk = (o["peak"] / pub["peak"]).dropna()
        st = (o["settling_time"] / pub["settling_time"]).dropna()
        rows.append({"design": d, "peak |df| ratio, median": pk.median(), "min": pk.min(), "max": pk.max(),
                     "settling ratio, median": st.median() if len(st) else np.nan,
                     "steps settled: design": f"{int(o['settled'].sum())}/{len(o)}",
                     "steps settled: printed": f"{int(pub['settled'].sum())}/{len(pub)}"})
    return pd.DataFrame(rows)


def effort_summary(m: pd.DataFrame) -> pd.DataFrame | None:
    """Effort per design (signal u of metrics.csv): largest peak |u|, largest peak |du/dt| and the sum of
    the integral of u^2 over areas and steps."""
    if "signal" in m and "integral_u2" in m and (m["signal"] == "u").any():
        u = m[m["signal"] == "u"]
        return u.groupby("design", sort=False).agg(**{"max |u| (pu)": ("peak", "max"),
                                                      "max |du/dt| (pu/s)": ("peak_rate", "max"),
                                                      "sum of int u^2 dt (pu^2 s)": ("integral_u2", "sum")}
                                                   ).reset_index()
    cols = [c for c in ("peak_u", "peak_du", "int_u2") if c in m.columns]
    if not cols:
        u = m[m["signal"] == "u"] if "signal" in m else m.iloc[0:0]
        if u.empty:
            return None
        return u.groupby("design", sort=False).agg(**{"max |u| (pu)": ("peak", "max"),
                                                      "ITAE of u": ("itae", "sum")}).reset_index()
    agg = {c: (c, "max") for c in cols if c != "int_u2"}
    if "int_u2" in cols:
        agg["int_u2"] = ("int_u2", "sum")
    return m.drop_duplicates(["design", "area", "step"]).groupby("design", sort=False).agg(**agg).reset_index()


def generic_summary(df: pd.DataFrame, max_rows: int = 40) -> pd.DataFrame:
    """A tidy table as is; a long one summarised by its text columns (median, min, max of each number)."""
    if len(df) <= max_rows:
        return df
    keys = [c for c in df.columns if (pd.api.types.is_string_dtype(df[c]) or pd.api.types.is_bool_dtype(df[c]))
            and df[c].nunique() <= 20][:3]
    nums = [c for c in df.select_dtypes("number").columns if c not in keys and c != "draw"]
    if not keys or not nums:
        return df.head(max_rows).assign(**{"(first rows)": f"{max_rows} of {len(df)}"})
    g = df.groupby(keys, sort=False)[nums]
    # one concat, not repeated inserts: a wide study table would fragment the frame (pandas PerformanceWarning)
    out = pd.concat([g.size().rename("rows"), g.median().add_suffix(" median"), g.min().add_suffix(" min"),
                     g.max().add_suffix(" max")], axis=1)
    return out.reset_index()


def verification_rows(v: pd.DataFrame | None, checks: list[str]) -> pd.DataFrame | None:
    if v is None:
        return None
    rows = v[v["check"].isin(checks)]
    cols = [c for c in ("design", "check", "value", "comparison", "limit", "passed") if c in rows.columns]
    return rows[cols]


def verification_value(v: pd.DataFrame | None, design: str, check: str) -> float | None:
    if v is None:
        return None
    r = v[(v["design"] == design) & (v["check"] == check)]
    return float(r["value"].iloc[0]) if len(r) else None


def consistency_summary(df: pd.DataFrame) -> pd.DataFrame:
    """Per case and condition: largest residual over the areas, its rounding bound and how many areas pass."""
    rows = []
    for (case, cond), g in df.groupby(["case", "condition"], sort=False):
        k = g["max_residual"].idxmax()
        rows.append({"case": case, "condition": cond, "equation": g["equation"].iloc[0],
                     "largest residual": g.loc[k, "max_residual"], "area": g.loc[k, "area"],
                     "printed precision there": g.loc[k, "printed_precision"],
                     "areas passing": f"{int(g['passed'].astype(str).str.lower().eq('true').sum())}/{len(g)}"})
    return pd.DataFrame(rows)


def certified_grid(f: pd.DataFrame) -> pd.DataFrame:
    """One row per variant, one column per (C_x, C_e): 'yes'/'no' and the feasp-like margin t*."""
    def cell(g: pd.DataFrame) -> str:
        r = g.iloc[0]
        ok = str(r.get("certified", "")).lower() in ("1", "true", "1.0")
        t = r.get("t_star", np.nan)
        return ("yes" if ok else "no") + ("" if pd.isna(t) else f" (t* {float(t):.3g})")
    cols = {}
    for (cx, ce), g in f.groupby(["Cx", "Ce"], sort=False):
        cols[f"Cx {cx}, Ce {ce}"] = g.groupby("variant", sort=False).apply(cell, include_groups=False)
    out = pd.DataFrame(cols)
    out.index.name = "variant"
    return out.reset_index()


def eig_compact(eig: pd.DataFrame) -> pd.DataFrame:
    """Per design and system: rightmost Re per area (the slowest area) and of the interconnected loop."""
    s = _eig_summary(eig)
    rcol = "rightmost Re (1/s, conserved mode excluded)"
    rows = []
    for (d, system), g in s.groupby(["design", "system"], sort=False):
        areas = g[g["scope"].astype(str).str.startswith("area")]
        glob = g[~g["scope"].astype(str).str.startswith("area")]
        row = {"design": d, "system": "composite, Eq. (%s)" % paper.number("closed-sys2")
               if system == "closed_loop" else system,
               "per area: rightmost Re (1/s)": areas[rcol].max() if len(areas) else np.nan,
               "global: rightmost Re (1/s)": glob[rcol].max() if len(glob) else np.nan,
               "global: max |Im| (rad/s)": glob["max |Im| (rad/s)"].max() if len(glob) else np.nan}
        if "inside strip" in g:
            row["inside strip, per area / global"] = (
                f"{_sum_frac(areas['inside strip'])} / {_sum_frac(glob['inside strip'])}")
        rows.append(row)
    return pd.DataFrame(rows)


def _sum_frac(values) -> str:
    num = den = 0
    for v in values:
        if isinstance(v, str) and "/" in v:
            a, b = v.split("/")
            num, den = num + int(a), den + int(b)
    return f"{num}/{den}" if den else ""


#: Columns of robustness.csv shown in the body (the rest: the CSV and DATA.md).
ROBUSTNESS_COLUMNS = {"design": "design", "fraction_stable": "fraction stable", "margin_s": "margin s",
                      "hinf_p50": "H-inf median", "hinf_p95": "H-inf p95", "peak_df_p50": "peak |df| median (Hz)",
                      "fraction_settled": "fraction settled", "settling_p50": "settling median (s)"}


def _robustness_summary(r: pd.DataFrame) -> pd.DataFrame:
    cols = [c for c in ROBUSTNESS_COLUMNS if c in r.columns]
    return r[cols].rename(columns=ROBUSTNESS_COLUMNS) if "fraction_stable" in cols else generic_summary(r)


def _feasible_summary(f: pd.DataFrame) -> pd.DataFrame:
    """Per quantity and system: how many printed values lie inside the sampled range."""
    if not {"quantity", "inside"} <= set(f.columns):
        return generic_summary(f)
    g = f.assign(system=f["system"].fillna("") if "system" in f else "",
                 _in=f["inside"].astype(str).str.lower() == "true")
    out = g.groupby(["quantity", "system"], sort=False).agg(
        inside=("_in", "sum"), entries=("_in", "size"),
        printed_min=("printed", "min"), printed_max=("printed", "max"),
        sampled_min=("sampled_min", "min"), sampled_max=("sampled_max", "max")).reset_index()
    out["printed inside"] = out["inside"].astype(int).astype(str) + "/" + out["entries"].astype(str)
    return out[["quantity", "system", "printed inside", "printed_min", "printed_max", "sampled_min", "sampled_max"]]


def _sensitivity_table(s: pd.DataFrame) -> pd.DataFrame:
    cols = [c for c in ("n_cells", "n_comparable", "n_integrated", "n_separated", "n_mixed", "n_not_comparable",
                        "paper_cell_verdict", "compare_gamma", "beats_by_axis", "fragile", "fragile_axes",
                        "verdict_if_not_fragile", "flips") if c in s.columns]
    return s[cols]


def _promise_summary(p: pd.DataFrame) -> pd.DataFrame:
    """robustness_promise.csv: per design and scope, checks passed of checks run, and the first failing."""
    rows = []
    for (d, scope), g in p.groupby(["design", "scope"], sort=False):
        ok = g["passed"].astype(str).str.lower() == "true"
        fail = g.loc[~ok, "check"].astype(str)
        rows.append({"design": d, "scope": scope, "passed": f"{int(ok.sum())}/{len(g)}",
                     "failing checks": ", ".join(fail.head(3)) + (" ..." if len(fail) > 3 else "")})
    return pd.DataFrame(rows)


#: fronts.csv metrics shown per front design in the body, with their column titles (units as in the schema).
FRONT_COLUMNS = {"gamma": "gamma", "hinf_identity": "true-loop H-inf (C = I)", "hinf_frequency": "true-loop H-inf (freq.)",
                 "itae_df": "ITAE df", "peak_df": "peak |df| (Hz)", "peak_du_dt": "peak |du/dt| (pu/s)",
                 "int_u_minus_d_sq": "int (u - d)^2", "max_norm_K": "max ||K_i||",
                 "slowest_observer_pole": "slowest observer pole (1/s)",
                 "slowest_composite_pole": "slowest composite pole (1/s)"}


def _fronts_summary(f: pd.DataFrame, designs: pd.DataFrame | None = None) -> pd.DataFrame:
    """fronts.csv (tidy: one metric per row) as one row per front design, the columns of ``FRONT_COLUMNS``;
    a design the synthesis did not certify has no metrics, and ``designs`` (fronts_designs.csv) gives
    the reason, shortened to its first clause."""
    if not {"method", "family", "point", "metric", "value"} <= set(f.columns):
        return generic_summary(f)
    keys = ["method", "family", "point", "knob"]
    f = f.assign(knob=f["knob"].astype(object).where(f["knob"].notna(), ""))
    w = f.groupby(keys + ["metric"], sort=False)["value"].first().unstack("metric").reset_index()
    w = f[keys].drop_duplicates().merge(w, on=keys, how="left")   # the file's order (unstack sorts)
    w = w[[c for c in keys + list(FRONT_COLUMNS) if c in w.columns]].rename(columns=FRONT_COLUMNS)
    if designs is not None and {"method", "family", "point", "reason"} <= set(designs.columns):
        why = designs.assign(reason=designs["reason"].fillna("").astype(str).str.split(": recomputed").str[0])
        w = w.merge(why[["method", "family", "point", "reason"]], on=["method", "family", "point"], how="left")
        w["reason"] = w["reason"].fillna("")
        w = w.rename(columns={"reason": "not certified because"})
    return w.rename(columns={"knob": "knob (cap c or alpha)"})


#: Study tables of a case folder, each with its summary for the body (the CSV holds every row).
STUDY_SUMMARIES = {
    "robustness.csv": ("Parametric robustness (scope `beyond`), per design", _robustness_summary),
    "robustness_promise.csv": ("The theorems' promise, checked on the global loop", _promise_summary),
    "feasible_set.csv": ("The printed gains in the sampled certified set", _feasible_summary),
    "sensitivity_summary.csv": ("Sensitivity of the main verdict", _sensitivity_table),
    "fronts.csv": ("Trade-off fronts, one row per design (scope `beyond`)", _fronts_summary),
}


#: Tables only referenced by name from the body (their content is summarised elsewhere or is per draw).
REFERENCED_ONLY = {"robustness_draws.csv": "one row per Monte Carlo draw",
                   "sensitivity.csv": "one row per cell of the gamma line and of the varied choices, drawn in the figure above",
                   "readings.csv": "the second readings' quantities (ledger rows cite them)",
                   "sensitivity_designs.csv": "each cell's syntheses and whether they are certified",
                   "sensitivity_gains.csv": "the certified designs of the cells (gains.csv layout)",
                   "fronts_designs.csv": "each front design's synthesis: certified, gamma, the reason when not",
                   "fronts_gains.csv": "the front designs' gains (gains.csv layout)"}
