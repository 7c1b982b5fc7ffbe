"""The reviewer's report ``artifacts/report.md`` (+ ``report.html``, ``DATA.md``) and the ledger ``claims.csv``.

Written for a control engineer with the paper open, in the compiled paper's
numbering (:mod:`pipeline.paper`): a plain-words Summary (the structural
obstruction first), the claims Ledger grouped by scope, a Body with one
section per paper section (3.1, 3.2, 3.3, 4.1, 4.2) and its figures inline,
and an Appendix (glossary, formulation variants, the full sweep and metric
tables, provenance and run times).

Lines that change from run to run (timings, provenance) sit between a line
``<!-- volatile -->`` and a line ``<!-- /volatile -->`` so the reference
comparison can ignore them; the HTML rendering keeps both comments.

Everything is read from artifact tables written by earlier stages; nothing
here computes a result. Tables that are absent (a study not yet run) are
skipped, never an error; unknown tables and figures are shown generically.
"""
from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pandas as pd

from ..paper import numbering as paper
from ..infra import schema
from ..infra.artifacts import provenance, write_csv, write_text
from ..paper.cases import Case
from ..ledger import claim_checks
from ..ledger.claims import NOT_CHECKABLE, NOT_REPRODUCED, REPRODUCED, ledger, load_tables
from ..ledger.protocol import MIXED, claim_verdicts, counts_by_id
from ..simulation.metrics import wide as metrics_wide

VOLATILE_OPEN, VOLATILE_CLOSE = "<!-- volatile -->", "<!-- /volatile -->"
#: Paper sections of the Body, with the compiled titles.
SECTIONS = [("3.1", "Observer and controller structure"),
            ("3.2", "Robust performance analysis and gains determination"),
            ("3.3", "Time response improvement by eigenvalue assignment"),
            ("4.1", "Case 1: Without eigenvalue assignment"),
            ("4.2", "Case 2: With eigenvalue assignment")]
CASE_SECTION = {"case1": "4.1", "case2": "4.2"}
SCOPES = [("paper", "Claims about the paper's printed results"),
          ("ours", "Checks of our designs against the paper's method"),
          ("beyond", "Studies the paper does not make")]
#: Tables known by name; any other CSV in a case folder is rendered generically in its case section.
KNOWN_TABLES = {"gains.csv", "synthesis_gains.csv", "gain_comparison.csv", "consistency.csv", "eigenvalues.csv",
                "verification.csv", "formulations.csv", "metrics.csv"}
#: Run-dependent columns never shown outside the volatile block.
TIME_COLUMNS = re.compile(r"(^|_)time_s$|solve_time|wall")
_TIMING = re.compile(r"\b\d+(?:\.\d+)?\s?s (?:for|wall|per)\b|\bwall time\b|\bseconds\b", re.I)
STATE_NAMES = {1: "df", 2: "dPm", 3: "dPv", 4: "dPtie", 5: "intACE"}


# --------------------------------------------------------------------------- small helpers

def _cell(v, floatfmt: str) -> str:
    if isinstance(v, (float, np.floating)):
        return "" if np.isnan(v) else floatfmt.format(v)
    if v is None or (isinstance(v, float) and np.isnan(v)):
        return ""
    return str(v).replace("|", "\\|").replace("\n", " ")


def md_table(df: pd.DataFrame | None, floatfmt: str = "{:.4g}") -> str:
    if df is None or df.empty:
        return "_(none)_\n"
    cols = list(df.columns)
    out = ["| " + " | ".join(str(c).replace("|", "\\|") for c in cols) + " |", "|" + "---|" * len(cols)]
    for row in df.itertuples(index=False):
        out.append("| " + " | ".join(_cell(v, floatfmt) for v in row) + " |")
    return "\n".join(out) + "\n"


def copy_of(name: str, lines: list[str]) -> list[str]:
    """``lines`` (a table rendered verbatim from the CSV ``name``) between markers: ``compare`` checks
    the CSV itself with its own tolerances and masks the copy (pipeline.compare.COPY)."""
    return ["", f"<!-- copy of {name} -->", "", *lines, "", "<!-- /copy -->", ""]


def volatile(lines: list[str]) -> list[str]:
    """``lines`` wrapped in the markers the reference comparison skips."""
    return ["", VOLATILE_OPEN, "", *lines, "", VOLATILE_CLOSE, ""]


def _read_fragment(path: Path, demote: int = 3) -> list[str]:
    """A markdown fragment with headings pushed down ``demote`` levels; lines quoting timings are volatile."""
    if not path.exists():
        return []
    out = []
    for line in path.read_text().splitlines():
        line = "#" * demote + line if line.startswith("#") else line
        out += volatile([line]) if _TIMING.search(line) else [line]
    return out


def _csv(path: Path) -> pd.DataFrame | None:
    try:
        return pd.read_csv(path) if path.exists() else None
    except (pd.errors.EmptyDataError, pd.errors.ParserError, UnicodeDecodeError):
        return None


def _case_title(name: str) -> str:
    return f"Case {name[4:]}" if name.startswith("case") and name[4:].isdigit() else name


def _sections_of(value) -> set[str]:
    return {s.strip() for s in str(value).split(",")}


_NUM = re.compile(r"[-+]?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?")


def _short(text: str, n: int = 90) -> str:
    """The first words of ``text`` up to ``n`` characters, every number counted as one character, then
    " ...": where a long cell is cut does not depend on how many digits its numbers print with
    (measured: "max peak ..." on one floating-point path, "max peak 0.00215 ..." on another, and the
    report's text no longer matched the reference's)."""
    text = str(text)
    width = len(_NUM.sub("0", text))
    if width <= n:
        return text
    out, used = [], 0
    for word in text.split(" "):
        w = len(_NUM.sub("0", word)) + (1 if out else 0)
        if used + w > n - 1:
            break
        out.append(word)
        used += w
    return " ".join(out) + " ..."


# --------------------------------------------------------------------------- the ledger

def headline(claims: pd.DataFrame) -> str:
    """The count of claims, one per claim id (the rows are counted apart, by :func:`_scope_counts`)."""
    if "scope" not in claims.columns:
        counts = claims["verdict"].value_counts()
        return (f"{len(claims)} ledger rows (the ledger has no scope column yet, so every row is counted): "
                + ", ".join(f"{int(n)} {v}" for v, n in counts.items()) + ".")
    n = counts_by_id(claims)
    parts = [f"{k} {v}" for v, k in n.items() if k]
    k = sum(n.values())
    return (f"{k} claim{'' if k == 1 else 's'} about the paper's printed results (scope `paper`), one verdict per "
            "claim id: the printed gains under the reading the paper implies: " + ", ".join(parts) + ".")


#: Widths (characters) of the ledger's shortened cells; the full texts are in claims.csv.
LEDGER_WIDTH = {"claim": 90, "reading": 80, "check": 70, "measured": 170}


def _reading_cell(reading, implied) -> str:
    text = _short(reading, LEDGER_WIDTH["reading"])
    mark = str(implied).strip().lower()
    return text + (" **(implied)**" if mark in ("yes", "true") else "")


def ledger_table(rows: pd.DataFrame) -> pd.DataFrame:
    """One line per ledger row: the quoted claim and the check once per claim id (later rows of the same id
    leave them blank, read them upwards), the reading (marked where the paper's equations imply it), the
    design, what was measured, shortened (the full text is in ``claims.csv``), and the verdict, never dropped."""
    out = []
    prev_id, prev_check = None, None
    for r in rows.to_dict("records"):
        cid = r.get("id", "")
        first = cid != prev_id
        check = str(r.get("check", "") or "")
        row = {"id": cid}
        if "claim" in r:
            row["the paper's sentence"] = f"\u201c{_short(r['claim'], LEDGER_WIDTH['claim'])}\u201d" if first else ""
        if "reading" in r:
            row["reading"] = _reading_cell(r["reading"], r.get("implied_by_paper", ""))
        if "design" in r:
            row["design"] = "" if pd.isna(r["design"]) else r["design"]
        if "check" in r:
            row["check"] = _short(check, LEDGER_WIDTH["check"]) if first or check != prev_check else "(same)"
        if "measured" in r:
            row["measured"] = _short(r["measured"], LEDGER_WIDTH["measured"])
        row["verdict"] = r.get("verdict", "")
        out.append(row)
        prev_id, prev_check = cid, check
    return pd.DataFrame(out)


def full_texts(claims: pd.DataFrame) -> dict[str, str]:
    """{shortened ledger cell, as the table shows it: the full text} for the HTML's tooltips."""
    out: dict[str, str] = {}
    for col, n in LEDGER_WIDTH.items():
        if col not in claims.columns:
            continue
        for v in dict.fromkeys(claims[col].dropna().astype(str)):
            short = _short(v, n)
            if short == v:
                continue
            shown = short.replace("\n", " ")
            full = v.replace("\n", " ")
            out[shown] = full
            if col == "claim":
                out[f"\u201c{shown}\u201d"] = full
            if col == "reading":
                out[f"{shown} **(implied)**"] = full
    return out


def ledger_section(claims: pd.DataFrame) -> list[str]:
    lines = ["## Ledger", "",
             "Every checkable sentence of Sections 3 and 4, one row per claim, reading and design. The reading "
             "is stated before measuring and applied to every design alike; where the paper admits two readings "
             "each has its row, and the one its own equations imply is marked **(implied)**. Long texts are shortened here "
             "(ending in ...); `claims.csv` holds them in full. A blank sentence or \u201c(same)\u201d check "
             "repeats the row above.", ""]
    if "scope" not in claims.columns:
        return lines + [headline(claims), "", md_table(ledger_table(claims)), ""]
    for scope, title in SCOPES:
        rows = claims[claims["scope"] == scope]
        if rows.empty:
            continue
        counts = ", ".join(f"{int(n)} {v}" for v, n in rows["verdict"].value_counts().items())
        lines += [f"### {title} (scope `{scope}`)", "",
                  f"{len(rows)} rows over {rows['id'].nunique()} claim ids; rows: {counts}.", "",
                  md_table(ledger_table(rows.drop(columns="scope"))), ""]
    other = claims[~claims["scope"].isin([s for s, _ in SCOPES])]
    if not other.empty:
        lines += ["### Other rows", "", md_table(ledger_table(other)), ""]
    return lines


def claims_in(claims: pd.DataFrame, section: str) -> str:
    """One line naming the ledger rows about ``section`` with their verdicts (ids link in the HTML)."""
    rows = claims[claims["section"].map(lambda s: section in _sections_of(s))]
    if rows.empty:
        return ""
    parts = []
    for cid, g in rows.groupby("id", sort=False):
        verdicts = list(dict.fromkeys(g["verdict"]))
        parts.append(f"{cid} ({', '.join(verdicts)})")
    return "Ledger rows about this section: " + "; ".join(parts) + "."


# --------------------------------------------------------------------------- summaries of tables

def _gains_side_by_side(gains: pd.DataFrame) -> pd.DataFrame:
    k = gains[gains["matrix"] == "K"]
    wide = k.pivot_table(index=["area", "col"], columns="design", values="value", sort=False).reset_index()
    wide.insert(1, "state", wide["col"].map(STATE_NAMES))
    return wide.drop(columns="col")


def _gain_norms(gains: pd.DataFrame) -> pd.DataFrame:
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


def _against_published(m: pd.DataFrame) -> pd.DataFrame:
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


def _effort(m: pd.DataFrame) -> pd.DataFrame | None:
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


def _generic(df: pd.DataFrame, max_rows: int = 40) -> pd.DataFrame:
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


def _verification(v: pd.DataFrame | None, checks: list[str]) -> pd.DataFrame | None:
    if v is None:
        return None
    rows = v[v["check"].isin(checks)]
    cols = [c for c in ("design", "check", "value", "comparison", "limit", "passed") if c in rows.columns]
    return rows[cols]


def _consistency_summary(df: pd.DataFrame) -> pd.DataFrame:
    """Per case and condition: largest residual over the areas, its rounding bound and how many areas pass."""
    rows = []
    for (case, cond), g in df.groupby(["case", "condition"], sort=False):
        k = g["max_residual"].idxmax()
        rows.append({"case": case, "condition": cond, "equation": g["equation"].iloc[0],
                     "largest residual": g.loc[k, "max_residual"], "area": g.loc[k, "area"],
                     "printed precision there": g.loc[k, "printed_precision"],
                     "areas passing": f"{int(g['passed'].astype(str).str.lower().eq('true').sum())}/{len(g)}"})
    return pd.DataFrame(rows)


def _certified_grid(f: pd.DataFrame) -> pd.DataFrame:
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


def _eig_compact(eig: pd.DataFrame) -> pd.DataFrame:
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
    return r[cols].rename(columns=ROBUSTNESS_COLUMNS) if "fraction_stable" in cols else _generic(r)


def _feasible_summary(f: pd.DataFrame) -> pd.DataFrame:
    """Per quantity and system: how many printed values lie inside the sampled range."""
    if not {"quantity", "inside"} <= set(f.columns):
        return _generic(f)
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
        return _generic(f)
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


# --------------------------------------------------------------------------- figures

def _fig_numbers(case: str) -> dict[str, int | None]:
    return {k: paper.fig_number(case, k) for k in ("eig", "df", "dPtie")}


def _ver_value(v: pd.DataFrame | None, design: str, check: str) -> float | None:
    if v is None:
        return None
    r = v[(v["design"] == design) & (v["check"] == check)]
    return float(r["value"].iloc[0]) if len(r) else None


def _legend_name(design: str) -> str:
    """The legend text, so the caption names the curve as drawn."""
    from ..infra.plotting import label
    return label(design)


#: Captions of the studies' figures (pipeline/studies/plots.py), by a word of their file name.
STUDY_CAPTIONS = [
    ("sensitivity", "Look where the ITAE ratio (integrated / separated) crosses 1, on the gamma line and at the "
                    "varied choices' markers: there the verdict 'integrated beats separated' can flip, and a verdict "
                    "that takes both values is fragile (`sensitivity.csv`)."),
    ("robust", "Compare the spread of each design's distribution under the perturbed plants, not only its median "
               "(fraction stable and norms in `robustness.csv`)."),
    ("feasible", "Look at how far the sample reaches: its range is kept finite by the conditioning bound and "
                 "feasp's radius, so a printed value outside it is not outside the set; whether the printed gains "
                 "are in the set is the LMI test of the ledger's C13 and C14 (`feasible_set.csv`)."),
    ("fronts", "Lower-left is better: compare the methods' curves at the same effort, not one rule design against "
               "another; the numbers of every point are in the table below (`fronts.csv`)."),
    ("effort", "Look at how much control each design spends for its performance (`metrics.csv`)."),
]


def caption(case: Case, kind: str, t: dict) -> str:
    """One sentence saying what to look at, with the numbers read from the tables."""
    v, m = t.get("verification"), t.get("metrics")
    if kind == "eigenvalues":
        parts = []
        for d in (list(dict.fromkeys(t["gains"]["design"])) if t.get("gains") is not None else []):
            x = _ver_value(v, d, "global_controller_without_conserved_mode_max_re")
            if x is not None:
                parts.append(f"{_legend_name(d)} {x:.3g}")
        strip = (f" against the control strip b = {case.control_strip.b:g}" if case.control_strip else "")
        return ("Compare the left column (each area alone, as the paper draws it) with the right: the interconnected "
                "control system A - BK + Delta A (top) and the composite loop of "
                f"{paper.eq('closed-sys2')}, controllers and observers together (bottom). The rightmost global control "
                "eigenvalue, conserved mode excluded, is "
                + ("; ".join(parts) if parts else "in eigenvalues.csv") + f" 1/s{strip}; the circled eigenvalue "
                "at 0 is the conserved tie-line sum, fixed for every gain.")
    if kind in ("frequency_deviation", "tie_line_deviation"):
        sig = "df" if kind == "frequency_deviation" else "dPtie"
        unit = "Hz" if sig == "df" else "pu"
        if m is not None and "signal" in m:
            pk = m[m["signal"] == sig].groupby("design", sort=False)["peak"].max()
            nums = "; ".join(f"{_legend_name(d)} {x:.3g} {unit}" for d, x in pk.items())
            return (f"Look at the peak after each load step and how fast it dies out (the panels on the right: "
                    f"the 20 s around each step): largest peak per design {nums}; the printed gains are simulated "
                    "here, the paper's own image is not in its source.")
        return "Look at the peak after each load step and how fast it dies out (right: the 20 s around each step)."
    if kind == "control_effort":
        return ("Look at how long u_i - d_i takes to return to 0 after each step: u_i settles at its area's load d_i, "
                "as integral action requires, so u_i itself is mostly the load every design must supply and "
                "u_i - d_i is the effort the designs differ in (the paper does not draw u_i).")
    if kind == "estimation_error":
        return ("Look at the scale of each design's error in the states its observer must estimate, dPm_i and "
                "dPv_i (df_i, dPtie_i and int ACE_i are measured): the load steps are decoupled from e (cond4, "
                f"{paper.eq('cond4')}), so what remains is driven by the area interactions through the error "
                f"dynamics, {paper.eq('error dynamic1')}.")
    r = t.get("robustness")
    if "robust" in kind and r is not None and {"design", "fraction_stable"} <= set(r.columns):
        fr = ", ".join(f"{SHORT_NAME.get(d, d)} {x:.3f}" for d, x in zip(r["design"], r["fraction_stable"]))
        return ("Compare the bars, the fraction of perturbed plants each design leaves stable (" + fr + "), then "
                "the spread of each box, not only its median; a tick label counts the draws that are unstable or "
                "never settle, which no box can show (`robustness.csv`).")
    ss = t.get("sensitivity_summary")
    if "sensitivity" in kind and ss is not None and "fragile" in ss and len(ss):
        x = ss.iloc[0]
        return ("Look where the ITAE ratio (integrated / separated) crosses 1, on the gamma line and at the varied "
                "choices' markers (drawn just right of their gamma): below it the integrated design has the lower "
                "ITAE, and 'integrated beats separated' needs that and a peak ratio of at most 1; here integrated "
                f"is better in {int(x['n_integrated'])} of {int(x['n_comparable'])} comparable cells, so the verdict "
                "is " + ("fragile" if str(x["fragile"]).lower() == "true" else "not fragile")
                + " (markers on the lower edge: a design not certified there; `sensitivity.csv`).")
    for word, text in STUDY_CAPTIONS:
        if word in kind:
            return text
    return f"Figure `{kind}` of a study stage: look at how the designs differ; its numbers are in the case's tables."


def figure_block(case: Case, out: Path, t: dict) -> list[str]:
    """Every PNG of the case, the paper's result figures first, each with a caption."""
    d = out / case.name / "figures"
    pngs = sorted(d.glob("*.png")) if d.exists() else []
    t = {**t, "sensitivity_summary": _csv(out / case.name / "sensitivity_summary.csv")}
    nums = _fig_numbers(case.name)
    order = {f"fig{nums['eig']}_eigenvalues": 0, f"fig{nums['df']}_frequency_deviation": 1,
             f"fig{nums['dPtie']}_tie_line_deviation": 2, f"{case.name}_control_effort": 3,
             f"{case.name}_estimation_error": 4}
    pngs.sort(key=lambda p: (order.get(p.stem, 9), p.stem))
    lines = []
    for p in pngs:
        m = re.match(r"fig(\d+)_(.+)", p.stem)
        kind = m.group(2) if m else p.stem.removeprefix(f"{case.name}_")
        if m:
            title = f"Fig. {m.group(1)} (redrawn here): {kind.replace('_', ' ')}, {_case_title(case.name)}"
        elif p.stem in order:
            title = f"Not in the paper: {kind.replace('_', ' ')}, {_case_title(case.name)}"
        else:
            title = f"Not in the paper: {kind.replace('_', ' ')} study, {_case_title(case.name)}"
        lines += [f"![{title}]({case.name}/figures/{p.name})", "", f"*{title}.* {caption(case, kind, t)}", ""]
    return lines


# --------------------------------------------------------------------------- sections

#: Design names short enough for a sentence of the Summary (the figures' legends are longer).
SHORT_NAME = {"published": "printed", "integrated": "integrated", "integrated_at_separated_gamma":
              "integrated at the baseline's gamma", "separated": "separated", "separated_matched":
              "separated at matched effort", "integrated_coupled": "integrated, interactions kept"}


def _design_totals(m: pd.DataFrame) -> dict[str, dict[str, float]]:
    """Per design, over areas and load steps: total ITAE and largest peak of df, largest peak |u|, total int u^2."""
    out: dict[str, dict[str, float]] = {}
    for d in dict.fromkeys(m["design"]):
        s = m[m["design"] == d]
        f, u = s[s["signal"] == "df"], s[s["signal"] == "u"]
        out[d] = {"itae": f["itae"].sum(), "peak": f["peak"].max(),
                  "u_peak": u["peak"].max() if len(u) else np.nan,
                  "u2": u["integral_u2"].sum() if len(u) and "integral_u2" in u else np.nan}
    return out


def _verdict_of(claims: pd.DataFrame, cid: str, design: str, reading: str = "equal gamma") -> str | None:
    if "reading" not in claims.columns or "design" not in claims.columns:
        return None
    r = claims[(claims["id"] == cid) & (claims["design"] == design)
               & claims["reading"].astype(str).str.startswith(reading)]
    return str(r["verdict"].iloc[0]) if len(r) else None


def _separated_gamma(t: dict, case: Case) -> float | None:
    """The gamma the separated baseline was designed at: the case's, or the smallest certifiable one."""
    cert = (t.get("certificates") or {}).get("separated")
    if not isinstance(cert, dict):
        return None
    search = cert.get("gamma_search")
    if isinstance(search, dict) and search.get("gamma_sep") is not None:
        return float(search["gamma_sep"])
    return float(case.gamma)


def _comparison_line(case: Case, claims: pd.DataFrame, t: dict) -> str | None:
    m = t.get("metrics")
    if m is None or "signal" not in m or "separated" not in set(m["design"]):
        return None
    tot = _design_totals(m)
    g_sep = _separated_gamma(t, case)
    gam = (f"paper's gamma {case.gamma:g}; the separated baseline is certified only from gamma = {g_sep:.3g}, "
           f"its certificate's, where the integrated design is solved again" if g_sep is not None
           and g_sep > case.gamma * (1 + 1e-9) else f"every design at gamma = {case.gamma:g}")
    order = [d for d in ("published", "integrated", "integrated_at_separated_gamma", "separated") if d in tot]

    def each(key: str, fmt: str) -> str:
        return " / ".join(fmt.format(tot[d][key]) for d in order)
    names = " / ".join(SHORT_NAME.get(d, d) for d in order)
    best = min(order, key=lambda d: tot[d]["itae"])
    cid = {"case1": "C10", "case2": "C11"}.get(case.name)
    verdicts = []
    for d in ("published", "integrated"):
        v = _verdict_of(claims, cid, d) if cid else None
        if v is not None:
            verdicts.append(f"{SHORT_NAME[d]} {v}")
    return (f"{_case_title(case.name)} ({gam}), {names}: total ITAE of df {each('itae', '{:.3g}')} Hz s^2, "
            f"largest peak |df| {each('peak', '{:.3g}')} Hz; effort: largest peak |u| "
            f"{each('u_peak', '{:.3g}')} pu, total int u^2 dt {each('u2', '{:.3g}')} pu^2 s. Lowest ITAE: "
            f"{SHORT_NAME.get(best, best)}" + (f"; {cid} (better than separated): {', '.join(verdicts)}"
                                                if verdicts else "") + ".")


def _robustness_line(case: Case, out: Path) -> str | None:
    r = _csv(out / case.name / "robustness.csv")
    if r is None or not {"design", "fraction_stable"} <= set(r.columns):
        return None
    n = int(r["n_draws"].iloc[0]) if "n_draws" in r else None
    parts = ", ".join(f"{SHORT_NAME.get(d, d)} {x:.3f}" for d, x in zip(r["design"], r["fraction_stable"]))
    return f"{_case_title(case.name)}" + (f" ({n} draws)" if n else "") + f": {parts}"


def _span(xs: list[float]) -> str:
    lo, hi = f"{min(xs):.3g}", f"{max(xs):.3g}"
    return lo if lo == hi else f"{lo}-{hi}"


def _printed_gains_line(case: Case, tables: dict) -> str | None:
    """Whether the printed gains pass the case's LMI, and how far our integrated design is from them,
    norm-wise (an entrywise percentage on a tiny printed entry says nothing, so none is shown here)."""
    lmi = claim_checks.case_lmi_of_printed(tables, case.name)
    g = tables[case.name].get("gain_comparison")
    parts = []
    if lmi is not None:
        said = {True: "pass", False: "fail", None: "are undecided in"}[lmi["passed"]]
        parts.append(f"the printed gains {said} the case's LMI ({lmi['where']}"
                     + (f", t* = {lmi['t_star']:.3g}" if lmi["t_star"] is not None else "") + ")")
    if g is not None and "design" in g and (g["design"].astype(str) == "integrated").any():
        g = g[g["design"].astype(str) == "integrated"]
        dist = {m: claim_checks.normwise(g[g["matrix"] == m]) for m in ("K", "L1") if (g["matrix"] == m).any()}
        if dist:
            name = {"K": "K_i", "L1": "L_i1"}
            parts.append("our integrated design is " + " and ".join(f"{name[m]} {_span(v)}" for m, v in dist.items())
                         + " away from them (||ours - printed||_F / ||printed||_F, per area)")
    return f"{_case_title(case.name)}: " + "; ".join(parts) if parts else None


def _sensitivity_line(case: Case, out: Path) -> str | None:
    s = _csv(out / case.name / "sensitivity_summary.csv")
    if s is None or s.empty or "fragile" not in s:
        return None
    r = s.iloc[0]
    fragile = str(r["fragile"]).lower() == "true"
    text = (f"{_case_title(case.name)}: integrated better in {int(r['n_integrated'])} of {int(r['n_comparable'])} "
            f"comparable cells (of {int(r['n_cells'])}), ")
    def txt(k):
        v = r.get(k, "")
        return "" if pd.isna(v) else str(v)

    by = f"; per axis {txt('beats_by_axis')}" if txt("beats_by_axis") else ""
    if fragile:
        return text + f"fragile (flips: {txt('flips') or 'none between neighbours'}{by})"
    return text + f"not fragile: {txt('verdict_if_not_fragile')}{by}"


def _scope_counts(claims: pd.DataFrame) -> str:
    if "scope" not in claims.columns:
        return ""
    parts = []
    for scope, _ in SCOPES:
        rows = claims[claims["scope"] == scope]
        if len(rows):
            counts = ", ".join(f"{int(n)} {v}" for v, n in rows["verdict"].value_counts().items())
            parts.append(f"`{scope}` {len(rows)} rows ({counts})")
    return "Ledger rows (every reading and design), by scope: " + "; ".join(parts) + "."


def _verdict_lines(claims: pd.DataFrame) -> list[str]:
    """What holds / what does not, one verdict per claim id, and the ids whose other rows differ."""
    if "scope" not in claims.columns:
        ok = claims[claims["verdict"] == REPRODUCED]
        bad = claims[claims["verdict"] == NOT_REPRODUCED]
        return [f"**What holds:** {', '.join(dict.fromkeys(ok['id'])) or 'none'}. **What does not:** "
                f"{', '.join(dict.fromkeys(bad['id'])) or 'none'}.", ""]
    cv = claim_verdicts(claims)

    def ids(v: str) -> str:
        return ", ".join(cv.loc[cv["verdict"] == v, "id"]) or "none"
    text = (f"**What holds** (scope `paper`, one verdict per claim id: the printed gains under the reading the "
            f"paper implies): {ids(REPRODUCED)}. **What does not:** {ids(NOT_REPRODUCED)}.")
    if (cv["verdict"] == NOT_CHECKABLE).any():
        text += f" **Not checkable:** {ids(NOT_CHECKABLE)}."
    if (cv["verdict"] == MIXED).any():
        text += f" **Mixed** (the paper implies none of its readings, and they disagree): {ids(MIXED)}."
    differ = cv[cv["differ"] != ""]
    if len(differ):
        text += (" **Other rows of the same id differ** (another reading or our design; Ledger): "
                 + "; ".join(f"{r.id} ({r.differ})" for r in differ.itertuples()) + ".")
    return [text, ""]


def _row(claims: pd.DataFrame, cid: str, design: str, reading: str) -> pd.Series | None:
    if not {"id", "design", "reading"} <= set(claims.columns):
        return None
    r = claims[(claims["id"].astype(str) == cid) & (claims["design"].astype(str) == design)
               & claims["reading"].astype(str).str.startswith(reading)]
    return r.iloc[0] if len(r) else None


def _case_of(cases: list[Case], theorem: int) -> Case | None:
    return next((c for c in cases if c.theorem == theorem), None)


def _ratio_span(text: str) -> str:
    """'ITAE ratio integrated/separated a to b' out of a front-dominance row's first measure."""
    import re

    m = re.search(r"ITAE ratio integrated/separated ([0-9.e+-]+) to ([0-9.e+-]+)", text.split(";")[0])
    return f"ITAE ratio {m.group(1)}-{m.group(2)} at equal peak |du/dt|" if m else text.split(";")[0][:120]


def _c12_number(text: str) -> str:
    """The printed gains' Case 2 / Case 1 ratios out of C12's measured text."""
    m = re.search(r"peak \|df_1\| x[0-9.e+-]+, 2 % settling [^;]*", text)
    return m.group(0) if m else text[:160]


def summary_table(claims: pd.DataFrame, tables: dict, cases: list[Case], out: Path | None) -> list[str]:
    """The paper in six verdicts, one number each, then the choices that decide them and the fronts figure."""
    c1, c2 = _case_of(cases, 2), _case_of(cases, 3)
    rows = []

    def add(question, verdict, number, where):
        rows.append({"question": question, "verdict": verdict, "the number": number, "where": where})

    ob = [(c, _ver_value(tables[c.name].get("verification"), "lmi_as_printed", "max_rel_wT_Omega11_w")) for c in cases]
    ob = [f"{_case_title(c.name)} {x:.1e}" for c, x in ob if x is not None]
    v3 = [(cid, r) for cid in ("C03", "C04") if (r := _row(claims, cid, "", "as printed")) is not None]
    if v3 or ob:
        add(f"Theorems 2 and 3 feasible as printed ({paper.eq('theorem2 eq1')}, Eqs. ({paper.number('theorem3 eq1')})"
            f"-({paper.number('theorem3 eq3')}))", "no" if all(str(r.verdict) != REPRODUCED for _, r in v3) else "yes",
            "w^T Omega_11 w = 0 for every Z, M_1 (relative " + ", ".join(ob) + "): the conserved tie-line sum",
            "C03, C04; Appendix B")
    r1 = _row(claims, "C01", "published", "printed digits")
    if r1 is not None:
        add(f"The printed gains consistent (cond1-cond4, Eqs. ({paper.number('cond1')})-({paper.number('cond4')}))",
            "yes" if str(r1.verdict) == REPRODUCED else "no", str(r1.measured)[:150], "C01; consistency.csv")
    parts, ok = [], []
    for c in (c1, c2):
        if c is None:
            continue
        v = tables[c.name].get("verification")
        ci = (tables[c.name].get("certificates") or {}).get("integrated") or {}
        hp = _ver_value(v, "published", "hinf_identity")
        if v is None or hp is None:
            continue
        hpc = next((_ver_value(v, "published", k) for k in v["check"].unique() if k.startswith("hinf_")
                    and k not in ("hinf_identity",) and "_vs_" not in k), None) if v is not None else None
        hi = next((_ver_value(v, "integrated", k) for k in v["check"].unique() if k.startswith("hinf_")
                   and "_vs_" not in k and (k != "hinf_identity" or c.synthesis.get("Cx", "identity") == "identity")),
                  None) if v is not None else None
        parts.append(f"{_case_title(c.name)} (gamma {c.gamma:g}): printed gains {hp:.3g} with C = I"
                     + (f", {hpc:.3g} with the case's outputs" if hpc is not None else "")
                     + (f"; ours certified on the true loop ({hi:.3g})" if ci.get("certified_loop") == "true_loop"
                        and claim_checks.is_yes(ci.get("certified")) and hi is not None else "; ours not certified"))
        ok.append(hp is not None and hp < c.gamma)
    if parts:
        add(f"gamma met on the true loop, {paper.eq('closed-sys2')}", "printed gains: " + (
            "yes" if all(ok) else "Case 1 yes, Case 2 only with frequency outputs" if ok and ok[0] else "no")
            + "; ours: certified", "; ".join(parts), "C05, C18; verification.csv")
    if c2 is not None and c2.control_strip is not None and tables[c2.name].get("eigenvalues") is not None:
        e = tables[c2.name].get("eigenvalues")
        glob = []
        for d in ("published", "integrated"):
            if e is None:
                break
            s = e[(e["design"] == d) & (e["scope"] == "global") & (e["system"] == "controller")]
            s = s[s["mode"].astype(str) != claim_checks.CONSERVED] if "mode" in s else s
            if len(s):
                glob.append(f"{SHORT_NAME.get(d, d)} slowest {s['real'].max():.4g}")
        rows8 = _row(claims, "C08", "published", "global")
        add(f"Theorem 3's strips on A - BK + Delta A and Phi_i ({paper.eq('theorem3 eq2')}, {paper.eq('theorem3 eq3')}; "
            "conserved mode excluded)", "printed gains: " + ("yes" if rows8 is not None and str(rows8.verdict)
                                                               == REPRODUCED else "no") + "; ours: certified",
            f"control strip Re < {c2.control_strip.b:g}: " + ", ".join(glob), "C08; eigenvalues.csv")
    fr = []
    for c, cid in ((c1, "C10"), (c2, "C11")):
        if c is None:
            continue
        r = _row(claims, cid, "integrated", "front dominance")
        q = _row(claims, cid, "integrated", "equal gamma")
        if r is not None:
            fr.append(f"{_case_title(c.name)}: fronts {r.verdict} ({_ratio_span(str(r.measured))}); at equal gamma "
                      f"{q.verdict if q is not None else 'n/a'}")
    fv = [f"{_case_title(c.name)} {r.verdict}" for c, cid in ((c1, "C10"), (c2, "C11")) if c is not None
          and (r := _row(claims, cid, "integrated", "front dominance")) is not None]
    if fr:
        add("Integrated better than separated, compared as methods (trade-off fronts)", "; ".join(fv),
            "; ".join(fr), "C10, C11, C20; fronts.csv")
    r12 = _row(claims, "C12", "published", "improved")
    if r12 is not None:
        add("With eigenvalue assignment (Case 2) better than without (Case 1)",
            "yes" if str(r12.verdict) == REPRODUCED else "no", _c12_number(str(r12.measured)), "C12; metrics.csv")
    if not rows:
        return []
    out_lines = ["**The paper in six verdicts** (the detail follows; every number from the tables named):", "",
                 md_table(pd.DataFrame(rows)), "",
                 "**The choices that decide verdicts** (each stated before measuring; the Ledger shows how a verdict "
                 "moves when the choice moves):", "",
                 "- *Formulation*: our integrated design keeps Delta A in both equations and is certified on the true "
                 f"loop, {paper.eq('closed-sys2')} (`keeps_delta_a`, Appendix B); the paper's own LMIs cannot hold, "
                 "and their feasible variants certify simplified loops only.",
                 "- *Design rule*: one rule picks each method's weakest certified controller at the case's gamma "
                 "(the paper's 'same performance indices', reading `equal gamma`); the methods are also compared "
                 "as families: trade-off fronts, equal decay rate, the smallest certifiable gamma.",
                 "- *Effort measure*: fronts are compared at equal peak |du/dt| (the governor's rate); at int (u - d)^2 "
                 "dt every front collapses to a point (a stronger controller brings u to d sooner), at max ||K_i|| "
                 "the verdicts are printed beside.",
                 "- *Outputs*: C_x, C_e are never given; Case 2's gamma = 1 is met on the true loop only with the "
                 "frequency outputs (C = I: 4.44 for the printed gains).", ""]
    if out is not None:
        for c in cases:
            if (Path(out) / c.name / "figures" / "fronts.png").exists():
                out_lines += [f"![Trade-off fronts, {_case_title(c.name)}]({c.name}/figures/fronts.png)", "",
                              f"*Trade-off fronts, {_case_title(c.name)}* (`fronts.csv`): total ITAE of Delta f against "
                              "peak |du/dt| and int (u - d)^2 dt, each method's min-gamma designs under caps (solid; "
                              "the integrated method also from each separated point), equal-decay designs (dotted), "
                              "the rule designs (hollow) and the printed gains (x). Lower-left is better.", ""]
    return out_lines


def summary(claims: pd.DataFrame, tables: dict, cases: list[Case], out: Path | None = None) -> list[str]:
    """Half a page: the obstruction with its proof, then the headline results, every number read from the tables."""
    resid = []
    for c in cases:
        x = _ver_value(tables[c.name].get("verification"), "lmi_as_printed", "max_rel_wT_Omega11_w")
        if x is not None:
            resid.append(f"{_case_title(c.name)} {x:.1e}")
    e14, e22 = paper.eq("closed-sys2"), paper.eq("theorem2 eq1")
    t3 = f"Eqs. ({paper.number('theorem3 eq1')})-({paper.number('theorem3 eq3')})"
    lines = ["## Summary", ""]
    lines += summary_table(claims, tables, cases, out)
    lines += [
        "**What the paper claims.** Decentralized unknown-input observers and state-feedback controllers for a "
        f"three-area system, from one LMI (Theorem 2, {e22}; Theorem 3, {t3}, adds eigenvalue strips) that "
        f"certifies the composite loop {e14} robustly stable with H-infinity level gamma, and better than designing "
        "observers and controllers separately (Section 4).", "",
        "**The obstruction, first.** The tie-line sum w = sum_i dPtie_i is conserved: w^T (A + Delta A) = 0 and "
        f"w^T B = 0 (Eq. (1)), so w^T Omega_11 w = 0 for every Z, M_1, and Omega < 0 of {e22} and {t3} cannot "
        "hold: Theorems 2 and 3 as printed are infeasible for this plant (measured |w^T Omega_11 w| / "
        "(||Omega_11|| ||w||^2) at random Z, M_1: " + (", ".join(resid) if resid else "see verification.csv")
        + "). Every design here uses a stated modification (Appendix B) and is checked directly on "
        f"{e14}, the one forced mode removed.", ""]
    comp = [x for c in cases if (x := _comparison_line(c, claims, tables[c.name])) is not None]
    if comp:
        c20 = [f"{SHORT_NAME[d]} {v}" for d in ("published", "integrated")
               if (v := _verdict_of(claims, "C20", d)) is not None]
        lines += ["**Integrated vs separated, equal gamma, effort beside** (`metrics.csv`). " + " ".join(comp)
                  + (f" C20 (superiority in both cases): {', '.join(c20)}." if c20 else ""), ""]
    gains = [x for c in cases if (x := _printed_gains_line(c, tables)) is not None]
    if gains:
        lines += ["**The printed gains** (C13, C14; `formulations.csv`, `gain_comparison.csv`). The LMI has a set "
                  "of solutions and the paper states no objective, so passing the LMI is the test; the distance "
                  "says how far apart two points of the set are. " + "; ".join(gains) + ".", ""]
    if out is not None:
        for title, fn, tail in (
                ("Robustness (scope `beyond`): fraction of perturbed plants left stable", _robustness_line,
                 "`robustness.csv`"),
                ("Sensitivity of 'integrated beats separated' over gamma and our design choices", _sensitivity_line,
                 "`sensitivity_summary.csv`")):
            got = [x for c in cases if (x := fn(c, Path(out))) is not None]
            if got:
                lines += [f"**{title}** ({tail}). " + "; ".join(got) + ".", ""]
    lines += _verdict_lines(claims)
    lines += [f"**Headline.** {headline(claims)} {_scope_counts(claims)}", ""]
    return lines


def section_3_1(claims, tables, cases) -> list[str]:
    lines = [claims_in(claims, "3.1"), "",
             f"cond1-cond4 (Eqs. ({paper.number('cond1')})-({paper.number('cond4')})) for the printed gains, "
             "entrywise within the rounding of the printed digits:", ""]
    frames = [tables[c.name]["consistency"].assign(case=c.name) for c in cases
              if tables[c.name].get("consistency") is not None]
    if frames:
        df = pd.concat(frames, ignore_index=True)
        lines += [md_table(_consistency_summary(df)), "", "Every area and condition: `consistency.csv`.", ""]
    return lines


def section_3_2(claims, tables, cases) -> list[str]:
    lines = [claims_in(claims, "3.2"), "",
             f"H-infinity norm of {paper.eq('closed-sys2')} per design (conserved mode removed exactly; it is "
             "uncontrollable from d), against the case's gamma (`verification.csv`):", ""]
    frames = []
    for c in cases:
        v = _verification(tables[c.name].get("verification"), ["hinf_identity", "hinf_frequency_frequency",
                                                                "gamma_sep", "gamma_used"])
        if v is not None:
            frames.append(v.assign(case=c.name))
    if frames:
        df = pd.concat(frames, ignore_index=True)
        lines += [md_table(df[["case", *[x for x in df.columns if x != "case"]]]), ""]
    lines += certificate_loops(tables, cases)
    lines += ["Which variants of the paper's own LMIs (Theorems 2/3 and their simplified variants) hold on their own "
              "loops at the case's gamma, with the feasp-like margin t* (t* < 0 needed; none of them is a certificate "
              "of the true loop, Eq. (14): `as_printed` would be but cannot hold, the others drop Delta A from the "
              "state equation or altogether; the full sweep is in Appendix C, the variants in Appendix B):", ""]
    for c in cases:
        f = tables[c.name].get("formulations")
        if f is None:
            continue
        if {"variant", "Cx", "Ce"} <= set(f.columns):
            case_file = ""
            if "in_case_file" in f:
                sel = f[f["in_case_file"].astype(str).str.lower() == "true"]
                if len(sel):
                    r = sel.iloc[0]
                    case_file = f" The case file uses `{r['variant']}` with C_x {r['Cx']}, C_e {r['Ce']}."
            lines += [f"{_case_title(c.name)}.{case_file}", "", md_table(_certified_grid(f)), ""]
            if "certified" in f and "t_star" in f:
                odd = f[(f["t_star"] < 0) & ~f["certified"].astype(str).str.lower().isin(["1", "true", "1.0"])]
                if len(odd):
                    lines += [f"{len(odd)} cell(s) with t* < 0 are not certified: the LMIs recomputed at the "
                              "solution, or the conditioning bound, failed (`reason` in `formulations.csv`).", ""]
        else:
            lines += [f"{_case_title(c.name)}:", "", md_table(_generic(f)), ""]
    return lines


def certificate_loops(tables: dict, cases: list[Case]) -> list[str]:
    """Per design: the loop its own certificate speaks about, and the true loop's own numbers beside it."""
    rows = []
    for c in cases:
        t = tables[c.name]
        v = t.get("verification")
        certs = t.get("certificates") or {}
        if v is None:
            continue
        for d in dict.fromkeys(v["design"]):
            if d == "lmi_as_printed":
                continue
            cert = certs.get(d) or {}
            tl = _ver_value(v, d, "true_loop_certified_gamma")
            h = _ver_value(v, d, "hinf_identity")
            hc = None
            for chk in v.loc[v["design"] == d, "check"]:
                if chk.startswith("hinf_") and chk != "hinf_identity" and "_vs_" not in chk:
                    hc = (chk, _ver_value(v, d, chk))
            e = t.get("eigenvalues")
            obs = (e[(e["design"].astype(str) == d) & (e["system"] == "observer")
                     & e["scope"].astype(str).str.startswith("area")]["real"] if e is not None else pd.Series([], dtype=float))
            rows.append({"case": c.name, "design": d,
                         "its certificate's loop": cert.get("certified_loop", "none (printed gains)"),
                         "holds": ("" if not cert else "yes" if claim_checks.is_yes(cert.get("certified")) else "no"),
                         "gamma (design)": (cert.get("parameters") or {}).get("gamma", float("nan")),
                         "true loop: gamma the certificate proves, gains fixed": tl if tl is not None else float("nan"),
                         "true loop: H-inf, C = I": h if h is not None else float("nan"),
                         "true loop: H-inf, case's C": hc[1] if hc else h if h is not None else float("nan"),
                         "slowest observer pole, max Re Phi_i (1/s)": float(obs.max()) if len(obs) else float("nan")})
    if not rows:
        return []
    return ["Which loop each design's certificate speaks about, and the true loop's own numbers beside it "
            "(`verification.csv`: the smallest gamma the true-loop certificate proves with the design's gains "
            "fixed, and the H-infinity norm of Eq. (14); only the integrated design's own certificate is of the "
            "true loop), and the slowest observer pole of every design (`eigenvalues.csv`: a slow observer "
            "tail dominates ITAE, whatever the controller does):", "", md_table(pd.DataFrame(rows)), ""]


def section_3_3(claims, tables, cases) -> list[str]:
    lines = [claims_in(claims, "3.3"), "",
             "Eigenvalues per design against the strips (Case 2) or stability (Case 1): per area, as the paper "
             f"draws them, and globally, on the interconnected loop of {paper.eq('closed-sys2')}:", ""]
    for c in cases:
        e = tables[c.name].get("eigenvalues")
        if e is not None:
            strips = (f" Control strip {c.control_strip.a:g} < Re < {c.control_strip.b:g}, observer strip "
                      f"{c.observer_strip.a:g} < Re < {c.observer_strip.b:g}." if c.control_strip else
                      " No strip.")
            lines += [f"{_case_title(c.name)}.{strips}", "", md_table(_eig_compact(e)), ""]
    lines += ["Per area and scope, with the leftmost eigenvalues: `eigenvalues.csv` (every eigenvalue).", ""]
    return lines


def case_section(case: Case, claims: pd.DataFrame, t: dict, out: Path, section: str | None) -> list[str]:
    d = out / case.name
    lines = [f"Theorem {case.theorem}, gamma = {case.gamma:g}, eps1 = {case.eps1:g}, eps2 = {case.eps2:g}"
             + (f", control strip ({case.control_strip.a:g}, {case.control_strip.b:g}), observer strip "
                f"({case.observer_strip.a:g}, {case.observer_strip.b:g})" if case.control_strip else "") + ".", ""]
    if section:
        lines += [claims_in(claims, section), ""]
    lines += figure_block(case, out, t)
    if t.get("gains") is not None:
        lines += ["### Gains", "", "Controller gains K_i, printed and ours (`gains.csv`):", "",
                  md_table(_gains_side_by_side(t["gains"])), "",
                  "Size of the gains, norm-wise (a large K buys speed with control effort):", "",
                  md_table(_gain_norms(t["gains"]), "{:.4g}"), ""]
    if t.get("gain_comparison") is not None:
        lines += ["Entry by entry, every design against the printed gains: `gain_comparison.csv` (an entrywise "
                  "percentage on a tiny printed entry says little; the normwise distances are in the synthesis "
                  "findings below).", ""]
    m = t.get("metrics")
    if m is not None and "signal" in m:
        lines += ["### Responses", "", "Ratios of df metrics (design / printed gains), over areas and load steps; "
                  "1 means the same response (every step in `metrics.csv`):", "",
                  md_table(_against_published(m), "{:.3g}"), ""]
        eff = _effort(m)
        if eff is not None:
            lines += ["Control effort per design (`metrics.csv`):", "", md_table(eff, "{:.3g}"), ""]
    for name, (title, fn) in STUDY_SUMMARIES.items():
        df = _csv(d / name)
        if df is not None and not df.empty:
            if name == "fronts.csv":
                # fronts.csv's own values, one row per design: a copy, compared as the CSV itself
                body = fn(df, _csv(d / "fronts_designs.csv"))
                lines += [f"### {title} (`{name}`)", ""] + copy_of(f"{case.name}/{name}", [md_table(body, "{:.3g}")])
                continue
            lines += [f"### {title} (`{name}`)", "", md_table(fn(df), "{:.3g}"), ""]
    refs = [f"`{n}` ({what})" for n, what in REFERENCED_ONLY.items() if (d / n).exists()]
    for p in sorted(d.glob("*.csv")):
        if p.name not in KNOWN_TABLES and p.name not in STUDY_SUMMARIES and p.name not in REFERENCED_ONLY:
            df = _csv(p)
            if df is not None:
                lines += [f"### `{p.name}`", "", md_table(_generic(df)), ""]
    if refs:
        lines += ["Also in the case folder: " + "; ".join(refs) + ".", ""]
    frag = []
    for name in ("findings.md", "synthesis_findings.md"):
        frag += _read_fragment(d / name, demote=2) + [""]
    lines += frag
    return lines


GLOSSARY = [
    ("printed gains (simulated here)", "the K_i, L_i, Phi_i, G_i, H_i printed in Section 4, simulated by this "
     "pipeline (design name `published`); the paper's figure images are not in its source."),
    ("our integrated design", "gains from the case file's LMI formulation (Appendix B), design name "
     "`integrated`; `integrated_coupled` keeps the area interactions where a variant allows it."),
    ("separated baseline", "Section 4's comparison: per area, an H-infinity controller and, separately, an "
     "observer, the interactions treated as disturbances (design name `separated`; `separated_matched` is the "
     "same re-designed at the integrated design's control effort)."),
    ("feasp-like t*", "the optimum of MATLAB feasp's auxiliary problem: minimise t subject to every LMI "
     "matrix <= t I. The LMIs are feasible iff t* < 0. feasp stops at the first t < 0; we solve to the "
     "optimum, so t* also measures how infeasible a formulation is."),
    ("certified", "certified on the true loop: Eq. (14) with Delta A in both equations, on the invariant "
     "subspace w^T x = 0, by the certificate of pipeline/dissipative.py, every LMI recomputed with numpy at the "
     "solution with its margin (whatever the solver's status word). A certificate of a simplified loop (a variant "
     "of the paper's LMIs, or the separated baseline's per-area problems) is called that, with the loop named "
     "(`certified_loop` in every certificate), never 'certified' alone."),
    ("true loop", "Eq. (14) itself: x' = (A - BK + Delta A) x + BK e + F d, e' = Phi e + Psi Delta A x, z_c = "
     "C_x x + C_e e, the conserved tie-line mode excluded (it is uncontrollable from d and trajectories from rest "
     "never leave w^T x = 0)."),
    ("trade-off front", "a family of one method's designs from weak to strong (pipeline/studies/fronts.py): "
     "min gamma under caps on the controllers' gain bounds; methods are compared at equal measured effort."),
    ("scaled coordinates", "the decision variables are substituted Z = s_z Zh, Q = s_q Qh and every LMI L is "
     "imposed as S L S < 0 with a fixed diagonal S that makes it O(1); congruence keeps the sign, so "
     "only the size of a margin such as t* depends on the scaling (both are recorded)."),
    ("pilot", "a first feasibility solve (for example of the `decoupled` variant) whose solution sets the "
     "scaling S of the harder solve that follows; the pilot hint is the variant it came from."),
    ("conserved mode", "the eigenvalue 0 of A - BK + Delta A that belongs to w = sum_i dPtie_i for every "
     "gain; it is never excited from zero initial state and is excluded, exactly, from every global check."),
    ("per-area / global reading", "eigenvalues of each area alone (A_i - B_i K_i, Phi_i) or of the "
     f"interconnected loop (A - BK + Delta A, {paper.eq('closed-sys2')}); the paper draws the first, its "
     "theorems speak of the second."),
    ("C_x, C_e", "the performance output z_c = C_x x + C_e e of the H-infinity bound: `identity` (the whole "
     "state and error), `frequency` (Delta f_i only) or `zero`."),
    ("scope", "`paper`: a claim about the paper's printed results (the headline counts only these), judged "
     "reproduced or not; `ours`: a check of our designs against the paper's method; `beyond`: a study the paper "
     "does not make. Rows of `ours` and `beyond` hold or fail: they replicate nothing the paper printed."),
    ("ITAE, settling time", "int (t - t_step) |y| dt over a step's window; 2 % settling time after the step "
     "(units in DATA.md)."),
    ("index base", "every index (area, state, row, column, step) is 1-based, as in the paper; state order per "
     "area: df, dPm, dPv, dPtie, intACE."),
]

VARIANT_TEXT = {
    "as_printed": f"Theorems 2 and 3 exactly as printed (Theorem 2: {paper.eq('theorem2 eq1')}; Theorem 3: "
                  f"Eqs. ({paper.number('theorem3 eq1')})-({paper.number('theorem3 eq3')})). Structurally "
                  "infeasible (the obstruction in the Summary).",
    "interactions_as_uncertainty": "Omega_11 without Delta A Z; the interactions enter only through the eps1 "
                                   "bound (Omega_15), the paper's 'area-interactions treated as system "
                                   "uncertainty' taken at its word. Certifies the loop without Delta A x in the "
                                   "x-equation; the true loop is checked afterwards.",
    "decoupled": "Delta A left out of the LMI entirely: N independent per-area integrated designs.",
}


def appendix(cases: list[Case], tables: dict, out: Path) -> list[str]:
    lines = ["## Appendix", "", "### A. Glossary", ""]
    lines += [f"- **{k}**: {v}" for k, v in GLOSSARY] + [""]
    lines += ["### B. Formulation variants", "",
              "The LMI variants of `pipeline/lmi.py`; the case file picks one, the sweep tries them all:", ""]
    seen = dict(VARIANT_TEXT)
    for c in cases:
        f = tables[c.name].get("formulations")
        if f is not None and "variant" in f:
            for v in dict.fromkeys(f["variant"].astype(str)):
                seen.setdefault(v, "see `pipeline/lmi.py`.")
    lines += [f"- `{k}`: {v}" for k, v in seen.items()] + [""]
    lines += ["### C. Formulation sweep (full)", "",
              "Every variant x (C_x, C_e), once (`formulations.csv`; run times are in Appendix E):", ""]
    for c in cases:
        f = tables[c.name].get("formulations")
        if f is not None:
            f = f[[x for x in f.columns if not TIME_COLUMNS.search(str(x))]]
            lines += [f"#### {_case_title(c.name)}", ""] + copy_of(f"{c.name}/formulations.csv", [md_table(f)]) + [""]
            lines += _read_fragment(out / c.name / "formulations_findings.md", demote=3) + [""]
    lines += ["### D. Per-step metrics", "",
              "Every design, area, load step, signal (df, dPtie, ACE, u) and metric, with its unit, is in each "
              "case's `metrics.csv` (long: one value per row; columns in `DATA.md`); the body shows their ratios "
              "and totals.", ""]
    lines += ["### E. Provenance and run times", ""]
    lines += volatile(_provenance_lines(cases, out))
    return lines


def _provenance_lines(cases: list[Case], out: Path) -> list[str]:
    prov = provenance()
    lines = [f"Python {prov['python']}; " + ", ".join(f"{k} {v}" for k, v in prov["packages"].items())
             + f"; git commit {prov['git_commit']} (dirty: {prov['git_dirty']}); {prov['os']}.", ""]
    try:
        stages = json.loads((out / "manifest.json").read_text()).get("stages", {})
    except (OSError, ValueError, AttributeError):
        stages = {}
    if isinstance(stages, dict) and stages:
        rows = [{"stage": k, "seconds (last run that wrote it)": v.get("seconds")} for k, v in stages.items()
                if isinstance(v, dict)]
        total = sum(float(r["seconds (last run that wrote it)"] or 0) for r in rows)
        lines += ["Stage run times (`manifest.json`):", "", md_table(pd.DataFrame(rows), "{:.2f}"),
                  "", f"Sum of the stage times: {total:.1f} s. Independent stages run side by side on the "
                  "process pool (`pipeline/stages.py`), so a cold run's wall time is shorter; `make bench` "
                  "measures both.", ""]
    lines += ["Case files: " + ", ".join(f"`{c.path.name}`" for c in cases) + "."]
    return lines


# --------------------------------------------------------------------------- the report

def build_report(cases: list[Case], out: Path, claims: pd.DataFrame, tables: dict | None = None) -> str:
    """report.md's text; ``tables``: ``claims.load_tables``' result when the caller has it (the
    ledger was computed from it), so the stage reads every artifact table once."""
    out = Path(out)
    names = [c.name for c in cases]
    tables = load_tables(out, names) if tables is None else tables
    for t in tables.values():
        # metrics.csv is long (one value per row, with its unit); the report's tables read it wide
        if t.get("metrics") is not None and "metric" in t["metrics"]:
            t["metrics"] = metrics_wide(t["metrics"])
    lines = ["# Replication report: Zhao & Lan, integrated decentralized observer and controller for LFC", "",
             "Generated by `make reproduce` from the artifact tables beside this file; every number was computed "
             "by this pipeline, and the paper's printed numbers appear only as the reference they are compared "
             "with. Equation and figure numbers are those of the compiled paper. Also: `report.html` (the same "
             "text, self-contained), `claims.csv` (the ledger), `DATA.md` (every CSV column).", ""]
    lines += summary(claims, tables, cases, out)
    lines += ledger_section(claims)
    body = {"3.1": section_3_1, "3.2": section_3_2, "3.3": section_3_3}
    by_section = {CASE_SECTION[c.name]: c for c in cases if c.name in CASE_SECTION}
    for num, title in SECTIONS:
        lines += [f"## {num} {title}", ""]
        if num in body:
            lines += body[num](claims, tables, cases)
        elif num in by_section:
            c = by_section[num]
            lines += case_section(c, claims, tables[c.name], out, num)
        else:
            lines += ["_(no case file for this section)_", ""]
    for c in cases:
        if c.name not in CASE_SECTION:
            lines += [f"## {c.name} (not a case of the paper)", ""]
            lines += case_section(c, claims, tables[c.name], out, None)
    lines += appendix(cases, tables, out)
    text = "\n".join(lines)
    return re.sub(r"\n{3,}", "\n\n", text).strip() + "\n"


def run(cases: list[Case], out: Path) -> list[Path]:
    """Stage: claims.csv, report.md, report.html and DATA.md from every case's artifacts."""
    from . import html as report_html

    out = Path(out)
    tables = load_tables(out, [c.name for c in cases])
    claims = ledger(tables)
    text = build_report(cases, out, claims, tables)
    return [write_csv(out / "claims.csv", claims), write_text(out / "report.md", text),
            write_text(out / "report.html", report_html.render(text, out, claim_ids=list(claims["id"]),
                                                               full_texts=full_texts(claims))),
            write_text(out / "DATA.md", schema.data_dictionary())]
