"""The one schema of every CSV the pipeline writes: meaning, units and index base of each column.

``artifacts/DATA.md`` (the data dictionary) is generated from it by
:func:`data_dictionary`, and writers check their frames with
:func:`validate` before writing, so the dictionary cannot go stale: a column
that is not documented here is refused.

Conventions, the paper's: every index (area, row, col, step, and the ``i``
in names like ``area{i}_controller``) is 1-based; time in s; frequency in
Hz; power in pu (system base); eigenvalues in 1/s (real part) and rad/s
(imaginary part). Equation numbers are the compiled paper's
(:mod:`pipeline.paper`).

API:
    ``TABLES``                       file name -> :class:`Table`
    ``validate(table, frame)``       raises :class:`SchemaError` (one line: table, column, problem);
                                     ``table`` is a file name, ``table_of(path)`` gives it from a path
    ``problems(table, frame)``       the same checks, as a list of strings
    ``holds(comparison, v, limit)``  evaluates a ``verification.csv`` comparison
    ``data_dictionary()``            the text of ``DATA.md``
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np
import pandas as pd

AREA = "{i}"   # placeholder in a column name: a 1-based area number


class SchemaError(ValueError):
    """A frame does not match its table's schema; the message names table, column and problem."""


@dataclass(frozen=True)
class Column:
    name: str                 # may contain {i}: one column per area, 1-based
    meaning: str
    unit: str = "-"           # "-" dimensionless; "text" for labels
    kind: str = "float"       # float, int, bool, str
    index: bool = False       # a 1-based index
    required: bool = True
    values: tuple = ()        # allowed values of a categorical column (empty: any)

    def pattern(self) -> re.Pattern:
        return re.compile("^" + re.escape(self.name).replace(re.escape(AREA), r"([1-9][0-9]*)") + "$")


@dataclass(frozen=True)
class Table:
    name: str                 # file name
    folder: str               # where it is written, relative to artifacts/
    writer: str               # module that writes it
    meaning: str
    columns: tuple[Column, ...]
    key: tuple[str, ...] = ()
    provisional: bool = False  # columns guessed ahead of their writer: the owner must confirm them

    def column(self, name: str) -> Column | None:
        for c in self.columns:
            if c.pattern().match(name):
                return c
        return None


def _c(name, meaning, unit="-", kind="float", **kw) -> Column:
    return Column(name, meaning, unit, kind, **kw)


def _idx(name, meaning, **kw) -> Column:
    return Column(name, meaning, "-", "int", index=True, **kw)


DESIGN = _c("design", "which gains: `published` = the paper's printed gains (simulated here), `integrated` = our "
            "integrated design, `separated` = the separated baseline, others = named variants (e.g. "
            "`separated_matched`, `integrated_coupled`)", "text", "str")
AREA_COL = _idx("area", "control area i (1-based, as in the paper)")
COMPARISONS = ("value < limit", "value <= limit", "value > limit", "value >= limit", "|value| < limit",
               "|value| <= limit")

_GAIN_COLS = (DESIGN, AREA_COL,
              _c("matrix", "which matrix of area i: K (controller, Eq. (11)), L (observer gain L_i = [L_i1, L_i2]), "
                 "L1 (L_i1), Phi, G, H (observer, Eq. (3))", "text", "str",
                 values=("K", "L", "L1", "L2", "Phi", "G", "H", "N")),
              _idx("row", "row of the entry (1-based)"), _idx("col", "column of the entry (1-based)"),
              _c("value", "the entry (units of the matrix: K in pu per state unit)"))

TABLES: dict[str, Table] = {t.name: t for t in [
    Table("gains.csv", "<case>/", "simulate", "every design's gain matrices, one entry per row", _GAIN_COLS,
          key=("design", "area", "matrix", "row", "col")),
    Table("synthesis_gains.csv", "<case>/", "synthesis", "the synthesised designs' gains (same layout as gains.csv)",
          _GAIN_COLS, key=("design", "area", "matrix", "row", "col")),
    Table("gain_comparison.csv", "<case>/", "synthesis", "synthesised gains against the printed ones, entrywise", (
        DESIGN, AREA_COL, _GAIN_COLS[2], _GAIN_COLS[3], _GAIN_COLS[4],
        _c("published", "printed entry"), _c("reproduced", "our entry"),
        _c("abs_diff", "|reproduced - published|"),
        _c("rel_diff", "|reproduced - published| / |published| (fraction, 1 = 100 %)"),
        _c("norm_rel_diff", "||M_i - M_i,pub|| / ||M_i,pub|| of the whole matrix of the area (Frobenius; fraction)",
           required=False)),
        key=("design", "area", "matrix", "row", "col")),
    Table("consistency.csv", "<case>/", "audit", "cond1-cond4, Eqs. (6)-(9), for the printed gains", (
        AREA_COL, _c("condition", "cond1 .. cond4", "text", "str", values=("cond1", "cond2", "cond3", "cond4")),
        _c("equation", "the condition, with its compiled equation number", "text", "str"),
        _c("max_residual", "largest |entry| of the condition's left-hand side (units of the matrix)"),
        _c("printed_precision", "largest residual the printed digits can explain"),
        _c("passed", "max_residual <= printed_precision", kind="bool")), key=("area", "condition")),
    Table("eigenvalues.csv", "<case>/", "audit", "eigenvalues of every design's loops", (
        DESIGN,
        _c("scope", "`area{i}` = area i's own loop; `global` = the interconnected loop; `composite` = Eq. (14)",
           "text", "str"),
        _c("system", "`controller` = A_i - B_i K_i (or A - BK + Delta A globally), `observer` = Phi_i (or diag "
           "Phi_i), `closed_loop` = the composite state [x; e] of Eq. (14)", "text", "str",
           values=("controller", "observer", "closed_loop")),
        _c("real", "Re lambda", "1/s"), _c("imag", "Im lambda", "rad/s"),
        _c("strip_low", "left edge a of Theorem 3's strip a < Re < b (empty without a strip)", "1/s",
           required=False),
        _c("strip_high", "right edge b of the strip", "1/s", required=False),
        _c("inside", "a < Re lambda < b (empty without a strip)", kind="str", required=False),
        _c("mode", "`conserved_tie_sum` for the eigenvalue of sum_i dPtie_i, 0 for every gain (Eq. (1))",
           "text", "str", required=False)), key=("design", "scope", "system")),
    Table("verification.csv", "<case>/", "synthesis", "checks independent of the LMIs, one per row", (
        DESIGN, _c("check", "what is measured; names carry 1-based area numbers (`area2_observer_max_re`)",
                   "text", "str"),
        _c("value", "measured value (units of the check: 1/s for eigenvalue bounds, pu/pu for H-inf norms)"),
        _c("limit", "the bound it is compared with"),
        _c("comparison", "which way: passed = (value <op> limit)", "text", "str", values=COMPARISONS,
           required=False),
        _c("passed", "the comparison holds", kind="bool")), key=("design", "check")),
    Table("formulations.csv", "<case>/", "synthesis", "the formulation sweep: one row per LMI variant x (C_x, C_e) "
          "(wide layout; to become long: one row per formulation, metric and area)", (
        _c("variant", "LMI variant (see the report's appendix): as_printed, decoupled, "
           "interactions_as_uncertainty, ...", "text", "str"),
        _c("Cx", "performance output C_x of z_c: identity, frequency, zero", "text", "str"),
        _c("Ce", "performance output C_e of z_c", "text", "str"),
        _c("objective", "design objective (min_t = feasp's auxiliary problem)", "text", "str"),
        _c("certified", "solve optimal and every LMI recomputed negative definite", kind="bool"),
        _c("reason", "why not certified", "text", "str", required=False),
        _c("t_star", "feasp-like margin t* (< 0 certifies)", required=False),
        _c("t_status", "solver status of the min-t solve", "text", "str", required=False),
        _c("t_recomputed", "largest eigenvalue of the LMIs recomputed with numpy at the solution", required=False),
        _c("solve_time_s", "wall time of the row's solves", "s", required=False),
        _c("n_solves", "number of solves (pilot ladder)", kind="int", required=False),
        _c("pilot_hint", "variant whose solution scaled this one (pilot)", "text", "str", required=False),
        _c("in_case_file", "this row is the case file's formulation", kind="bool", required=False),
        _c("published_certified", "the printed gains satisfy this formulation (Z, Q free)", kind="bool",
           required=False),
        _c("published_t_star", "t* with the printed gains fixed", required=False),
        _c("published_t_status", "solver status", "text", "str", required=False),
        _c("published_t_recomputed", "recomputed margin", required=False),
        _c("published_n_solves", "number of solves", kind="int", required=False),
        _c("published_time_s", "wall time", "s", required=False),
        _c("hinf_identity", "||G_zcd||_inf of Eq. (14) with C_x = C_e = I", "pu/pu", required=False),
        _c("hinf_choice", "||G_zcd||_inf with the row's C_x, C_e", "pu/pu", required=False),
        _c("area{i}_controller", "area i's controller eigenvalues in the strip / stable", "text", "str",
           required=False, values=("pass", "fail")),
        _c("area{i}_observer", "area i's observer eigenvalues in the strip / stable", "text", "str",
           required=False, values=("pass", "fail")),
        _c("K_max_rel_area{i}", "largest entrywise |K - K_pub| / |K_pub| in area i (fraction)", required=False),
        _c("K_median_rel_area{i}", "median entrywise relative K difference (fraction)", required=False),
        _c("L1_max_rel_area{i}", "largest entrywise relative L_i1 difference (fraction)", required=False),
        _c("L1_median_rel_area{i}", "median entrywise relative L_i1 difference (fraction)", required=False),
        _c("L1_norm_rel_area{i}", "||L_i1 - L_i1,pub|| / ||L_i1,pub|| (fraction)", required=False)),
        key=("variant", "Cx", "Ce")),
    Table("metrics.csv", "<case>/", "metrics", "time-response metrics per design, area, signal and load step", (
        DESIGN, AREA_COL,
        _c("signal", "df (Hz), dPtie (pu), ACE (pu), u (pu)", "text", "str"),
        _c("unit", "unit of the signal (ITAE is this unit x s^2, ISE this unit^2 x s)", "text", "str"),
        _idx("step", "load step, in time order (1-based)"),
        _c("step_time", "time of the step", "s"), _c("window_end", "end of the step's window (next step or horizon)",
                                                      "s"),
        _c("step_areas", "areas stepped at step_time (1-based)", "text", "str"),
        _c("step_pu", "step sizes of those areas", "pu", "str"),
        _c("peak", "max |y| over the window", "signal unit"), _c("t_peak", "time of the peak after the step", "s"),
        _c("final_value", "target y_f of the settling band (0 for LFC signals)", "signal unit"),
        _c("band", "half-width of the 2 % settling band", "signal unit"),
        _c("settled", "the window ends inside the band", kind="bool"),
        _c("settling_time", "2 % settling time after the step (empty if not settled)", "s", required=False),
        _c("itae", "int (t - t_step) |y - y_f| dt over the window", "signal unit x s^2"),
        _c("ise", "int (y - y_f)^2 dt over the window", "signal unit^2 x s"),
        _c("zero_crossings", "sign changes of y - y_f above the noise floor", kind="int"),
        _c("end_value", "y at the end of the window", "signal unit"),
        _c("peak_u", "max |u_i| over the window", "pu", required=False),
        _c("peak_du", "max |du_i/dt| over the window", "pu/s", required=False),
        _c("int_u2", "int u_i^2 dt over the window", "pu^2 s", required=False)),
        key=("design", "area", "signal", "step")),
    Table("feasible_set.csv", "<case>/", "studies", "the printed gains' place in the certified LMI set (sampled)", (
        _c("quantity", "what is sampled: a gain entry K_i(r, c) or a closed-loop eigenvalue", "text", "str"),
        _idx("area", "area i (1-based)", required=False),
        _c("sampled_min", "smallest value over the sampled certified points"),
        _c("sampled_max", "largest value over the sampled certified points"),
        _c("printed", "the printed value"),
        _c("inside", "sampled_min <= printed <= sampled_max", kind="bool")), provisional=True),
    Table("sensitivity.csv", "<case>/", "studies", "'integrated beats separated' on a grid of gamma, eps1, eps2", (
        _c("gamma", "H-inf level of the cell"), _c("eps1", "eps_1 of the cell"), _c("eps2", "eps_2 of the cell"),
        _c("verdict", "which way the verdict goes in the cell", "text", "str")), provisional=True),
    Table("robustness.csv", "<case>/", "studies", "parametric Monte Carlo on Table 1, gains fixed", (
        DESIGN, _idx("draw", "draw number (1-based)", required=False),
        _c("stable", "global loop stable, less the conserved mode", kind="bool", required=False),
        _c("fraction_stable", "fraction of draws stable", required=False),
        _c("hinf", "H-inf norm of Eq. (14)", "pu/pu", required=False),
        _c("peak_df", "peak |df| under the paper's load steps", "Hz", required=False),
        _c("settling_time", "2 % settling time", "s", required=False)), provisional=True),
    Table("claims.csv", "", "claims", "the claims ledger: one row per claim, reading and design", (
        _c("id", "claim id (C01 ...)", "text", "str"),
        _c("scope", "`paper` (the paper's printed results), `ours` (our designs against the paper's method), "
           "`beyond` (studies the paper does not make); the headline counts only `paper`", "text", "str",
           required=False, values=("paper", "ours", "beyond")),
        _c("section", "paper section (compiled numbering)", "text", "str"),
        _c("claim", "the paper's sentence, quoted", "text", "str"),
        _c("reading", "how the sentence is read, stated before measuring", "text", "str", required=False),
        _c("implied_by_paper", "this reading is the one the paper's own equations imply", kind="bool",
           required=False),
        _c("design", "design the row judges", "text", "str", required=False),
        _c("check", "what is computed", "text", "str"),
        _c("measured", "the numbers", "text", "str"),
        _c("verdict", "reproduced / not reproduced / not checkable (with the reason) / ...", "text", "str")),
        key=("id", "reading", "design")),
]}


# --------------------------------------------------------------------------- checks

def holds(comparison: str, value: float, limit: float) -> bool:
    """``holds("value < limit", 1.99, 7.5) is True``."""
    ops = {"value < limit": lambda v, x: v < x, "value <= limit": lambda v, x: v <= x,
           "value > limit": lambda v, x: v > x, "value >= limit": lambda v, x: v >= x,
           "|value| < limit": lambda v, x: abs(v) < x, "|value| <= limit": lambda v, x: abs(v) <= x}
    if comparison not in ops:
        raise SchemaError(f"comparison {comparison!r}: not one of {', '.join(COMPARISONS)}")
    return bool(ops[comparison](value, limit))


def _as_bool(v):
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, str) and v in ("True", "False"):
        return v == "True"
    return None


def problems(table: str, frame: pd.DataFrame) -> list[str]:
    """Every mismatch between ``frame`` and the schema of ``table`` (a file name like ``gains.csv``)."""
    if table not in TABLES:
        return [f"{table}: no schema (document it in pipeline/schema.py)"]
    t = TABLES[table]
    out = []
    for name in frame.columns:
        col = t.column(str(name))
        if col is None:
            out.append(f"{table}: column {name!r}: not in the schema")
            continue
        s = frame[name]
        present = s[s.notna() & (s.astype(str) != "")]
        if col.kind in ("float", "int") or col.index:
            num = pd.to_numeric(present, errors="coerce")
            if num.isna().any():
                out.append(f"{table}: column {name!r}: non-numeric value {present[num.isna()].iloc[0]!r}")
                continue
            if (col.kind == "int" or col.index) and not np.all(np.mod(num.to_numpy(float), 1) == 0):
                out.append(f"{table}: column {name!r}: non-integer value")
            if col.index and len(num) and num.min() < 1:
                out.append(f"{table}: column {name!r}: index {num.min():g} < 1 (indices are 1-based)")
        elif col.kind == "bool":
            bad = [v for v in present if _as_bool(v) is None]
            if bad:
                out.append(f"{table}: column {name!r}: not a boolean: {bad[0]!r}")
        if col.values:
            bad = sorted({str(v) for v in present} - {str(v) for v in col.values})
            if bad:
                out.append(f"{table}: column {name!r}: value {bad[0]!r} not in {', '.join(map(str, col.values))}")
        m = col.pattern().match(str(name))
        if m and m.groups() and int(m.group(1)) < 1:
            out.append(f"{table}: column {name!r}: area number < 1")
    names = [str(c) for c in frame.columns]
    for col in t.columns:
        if col.required and not any(col.pattern().match(n) for n in names):
            out.append(f"{table}: column {col.name!r}: missing")
    if {"comparison", "value", "limit", "passed"} <= set(names):
        for k, r in frame.iterrows():
            v, lim, p = r["value"], r["limit"], _as_bool(r["passed"])
            if r["comparison"] in COMPARISONS and p is not None and all(
                    isinstance(x, (int, float)) and math.isfinite(x) for x in (v, lim)):
                if holds(r["comparison"], v, lim) != p:
                    out.append(f"{table}: row {k + 1} ({r.get('check', '')}): passed = {p} but "
                               f"{r['comparison']} is {not p} for value {v:g}, limit {lim:g}")
    return out


def table_of(path) -> str:
    """Schema key of a CSV path: its file name (``artifacts/case1/gains.csv`` -> ``gains.csv``)."""
    return str(path).replace("\\", "/").rsplit("/", 1)[-1]


def validate(table: str, frame: pd.DataFrame) -> pd.DataFrame:
    """``frame`` unchanged if it matches the schema of ``table``; else SchemaError naming the first problem."""
    p = problems(table, frame)
    if p:
        raise SchemaError(p[0] + (f" (and {len(p) - 1} more)" if len(p) > 1 else ""))
    return frame


# --------------------------------------------------------------------------- DATA.md

def _cell(s: str) -> str:
    return str(s).replace("|", "\\|")


def data_dictionary() -> str:
    """Markdown text of ``artifacts/DATA.md``: every table and column with meaning, unit and index base."""
    lines = ["# Data dictionary", "",
             "Generated from `pipeline/schema.py` (the schema every CSV writer validates against), so it "
             "matches the files. Conventions, the paper's: every index is **1-based** (areas, matrix rows and "
             "columns, load steps, and the `{i}` in column names); time in s, frequency in Hz, power in pu; "
             "eigenvalues: real part in 1/s, imaginary part in rad/s. Equation numbers are the compiled paper's.",
             "", "`<case>` is the case name (`case1`, `case2`). Empty cells mean 'not applicable'.", ""]
    for t in TABLES.values():
        where = f"artifacts/{t.folder.replace('<case>', '&lt;case&gt;')}{t.name}"
        lines += [f"## `{t.name}`", "", f"{t.meaning}. File: `{where}`; written by `pipeline/{t.writer}`."
                  + (f" Key: {', '.join(f'`{k}`' for k in t.key)}." if t.key else "")
                  + (" *Provisional: columns listed ahead of the writer.*" if t.provisional else ""), "",
                  "| column | meaning | unit | type | index base | required |", "|---|---|---|---|---|---|"]
        for c in t.columns:
            kind = c.kind + (f" ({', '.join(f'`{v}`' for v in c.values)})" if c.values else "")
            base = "1" if c.index or AREA in c.name else ""
            lines.append(f"| `{_cell(c.name)}` | {_cell(c.meaning)} | {_cell(c.unit)} | {_cell(kind)} | {base} | "
                         f"{'yes' if c.required else 'no'} |")
        lines.append("")
    return "\n".join(lines)
