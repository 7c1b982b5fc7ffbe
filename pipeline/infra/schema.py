"""The one schema of every CSV the pipeline writes: meaning, units and index base of each column.

``artifacts/DATA.md`` (the data dictionary) is generated from it by
:func:`pipeline.report.data_dictionary.data_dictionary`, and ``artifacts.write_csv`` validates every frame
against it before writing (:func:`validate`), so the dictionary cannot go
stale: a table or a column that is not documented here is refused, and so is
a long table's metric / quantity name that is not documented.

Conventions, the paper's: every index (area, row, col, step, draw, and the
``{i}``, ``{j}`` in column names like ``M_{i}``, ``T_{i}{j}``) is 1-based; 0
is allowed only where a column states its special meaning (``area`` 0 = not
per area; ``row`` = ``col`` = 0 = the whole matrix). Time in s; frequency in
Hz; power in pu (system base); eigenvalues in 1/s (real part) and rad/s
(imaginary part). Equation numbers are the compiled paper's
(:mod:`pipeline.paper.numbering`): composite loop Eq. (14), Theorem 2's LMI (22),
Theorem 3's (27)-(29), cond1-cond4 (6)-(9), controller u_i = -K_i xhat_i (11).

No import of other pipeline modules (``artifacts`` imports this one).

API:
    ``TABLES``                       file name -> :class:`Table`
    ``validate(table, frame)``       raises :class:`SchemaError` (one line: table, column, problem);
                                     ``table`` is a file name, ``table_of(path)`` gives it from a path
    ``problems(table, frame)``       the same checks, as a list of strings
    ``holds(comparison, v, limit)``  evaluates a ``comparison`` cell (verification.csv, robustness_promise.csv)
    ``report.data_dictionary``       the text of ``DATA.md`` (written from ``TABLES``)
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np
import pandas as pd

from .loops import LOOP_CLASSES

AREA = "{i}"   # placeholder in a column name: a 1-based area number
#: Placeholders of column names and what they match.
PLACEHOLDERS = {"{i}": r"(?P<i>[0-9]+)", "{j}": r"(?P<j>[0-9]+)", "{design}": r"(?P<design>[a-z][a-z0-9_]*)"}


class SchemaError(ValueError):
    """A frame does not match its table's schema; the message names table, column and problem."""


@dataclass(frozen=True)
class Column:
    name: str                 # may contain {i}, {j} (1-based area numbers) or {design}
    meaning: str
    unit: str = "-"           # "-" dimensionless; "text" for labels
    kind: str = "float"       # float, int, bool, str
    index: bool = False       # a 1-based index
    required: bool = True
    values: tuple = ()        # allowed values of a categorical column (empty: any)
    zero: str = ""            # an index column: what 0 means ("" = 0 is not allowed)

    def pattern(self) -> re.Pattern:
        p = re.escape(self.name)
        for k, v in PLACEHOLDERS.items():
            p = p.replace(re.escape(k), v)
        return re.compile("^" + p + "$")


@dataclass(frozen=True)
class Entry:
    """One documented value of a long table's name column (a metric of metrics.csv, ...)."""
    name: str
    meaning: str
    unit: str = "-"           # may contain {u}: the unit of the row's signal (metrics.csv)
    per_area: bool | None = None   # True: area >= 1; False: area 0 (not per area); None: either


@dataclass(frozen=True)
class Table:
    name: str                 # file name
    folder: str               # where it is written, relative to artifacts/
    writer: str               # module that writes it
    meaning: str
    columns: tuple[Column, ...]
    key: tuple[str, ...] = ()
    entry_column: str = ""    # the column whose values ``entries`` documents
    entries: tuple[Entry, ...] = ()

    def column(self, name: str) -> Column | None:
        for c in self.columns:
            if c.pattern().match(name):
                return c
        return None

    def entry(self, name: str) -> Entry | None:
        return next((e for e in self.entries if e.name == name), None)


def _number_column(name, meaning, unit="-", kind="float", **kw) -> Column:
    """A numeric column (float unless ``kind`` says int) with its unit."""
    return Column(name, meaning, unit, kind, **kw)


def _text_column(name, meaning, **kw) -> Column:
    """A text column."""
    return Column(name, meaning, "text", "str", **kw)


def _flag_column(name, meaning, **kw) -> Column:
    """A True/False column."""
    return Column(name, meaning, "-", "bool", **kw)


def _index_column(name, meaning, **kw) -> Column:
    """An integer column that indexes the rows (area, step, cell, ...)."""
    return Column(name, meaning, "-", "int", index=True, **kw)


#: Design names (the ``design`` column and ``{design}`` in column names), listed once in DATA.md.
DESIGN_NAMES = (
    ("published", "the paper's printed gains, simulated here (not the paper's own figures)"),
    ("integrated", "our integrated design (the case file's formulation, Theorem 2/3 as we read them)"),
    ("separated", "the separated baseline (controller and observer designed apart, same indices)"),
    ("integrated_at_separated_gamma", "the integrated design at the baseline's gamma (only when that differs "
     "from the case's)"),
    ("separated_matched", "the baseline re-designed with its controller gain bounds capped at the integrated "
     "design's rho_K,i (matched effort; only when their ||K_i|| differ a lot)"),
    ("lmi_as_printed", "verification.csv only; not a design: the measured obstruction of Theorems 2/3 as printed"))
DESIGN = _text_column("design", "which gains (see Designs above)")
AREA_COL = _index_column("area", "control area i (1-based, as in the paper)")
CASE = _text_column("case", "case name (`case1` = Section 4.1, `case2` = Section 4.2)")
#: Comparison operators of a ``comparison`` cell; a cell may add a note in parentheses after it.
COMPARISONS = ("value < limit", "value <= limit", "value > limit", "value >= limit", "|value| < limit",
               "|value| <= limit")
_OPS = {"value < limit": lambda v, x: v < x, "value <= limit": lambda v, x: v <= x,
        "value > limit": lambda v, x: v > x, "value >= limit": lambda v, x: v >= x,
        "|value| < limit": lambda v, x: abs(v) < x, "|value| <= limit": lambda v, x: abs(v) <= x}
COMPARISON = _text_column("comparison", "which way the check goes: `passed` = (value <op> limit), one of "
                + ", ".join(f"`{c}`" for c in COMPARISONS) + ", optionally followed by a note in parentheses")
SIGNAL_UNITS = {"df": "Hz", "dPtie": "pu", "ACE": "pu", "u": "pu", "d": "pu"}
MATRICES = ("K", "L", "L1", "Phi", "G", "H")

_MATRIX = _text_column("matrix", "which matrix of area i: `K` = K_i (controller u_i = -K_i xhat_i, Eq. (11), 1 x 5), "
             "`L` = L_i = [L_i1, L_i2] (observer gain, Eq. (3)), `L1` = L_i1, `Phi` = Phi_i, `G` = G_i, "
             "`H` = H_i (the observer of Eq. (3))", values=MATRICES)
_ROW = _index_column("row", "row of the entry (1-based)")
_COL = _index_column("col", "column of the entry (1-based)")
_GAIN_COLS = (DESIGN, AREA_COL, _MATRIX, _ROW, _COL,
              _number_column("value", "the entry (units of the matrix: K_i maps the states' units (Hz, pu) to pu)"))
_STATES = ("the area's state vector is [df_i (Hz), dPg_i (pu), dPv_i (pu), dPtie_i (pu), int ACE_i (pu s)]")


def _metric_entries():
    return (
        Entry("peak", "max |y| over the window (df, dPtie, ACE, u)", "{u}"),
        Entry("t_peak", "time of the peak after the step", "s"),
        Entry("band", "half-width of the 2 % settling band: 2 % of the printed gains' peak of that area, signal "
              "and step (without them, the largest peak over the designs), the SAME for every design", "{u}"),
        Entry("settling_time", "time after the step of the last exit from the band; empty when the window ends "
              "outside it", "s"),
        Entry("settled", "1 when the window ends inside the band, else 0", "1"),
        Entry("itae", "int (t - t_step) |y| dt over the window (trapezoid rule)", "{u} s^2"),
        Entry("ise", "int y^2 dt over the window", "{u}^2 s"),
        Entry("zero_crossings", "sign changes of y above a noise floor of 1e-3 of the reference peak", "count"),
        Entry("end_value", "y at the window's last sample", "{u}"),
        Entry("peak_rate", "max |du/dt| over the window, forward differences (a lower bound on the true peak rate "
              "at the archive's dt)", "{u}/s"),
        Entry("integral_u2", "int u^2 dt over the window", "{u}^2 s"),
        Entry("increment", "signal `d`: the step of this area's load at this event (0 when the event does not "
              "touch the area)", "{u}"))


def _formulation_entries():
    return (
        Entry("objective", "design objective (text; `min_gain` = the design rule of `pipeline.lmi.rule`)", "text", False),
        Entry("certified", "1 when the solve ended optimal and every LMI recomputed with numpy is negative "
              "definite, else 0", "1", False),
        Entry("reason", "why not certified (text)", "text", False),
        Entry("t_star", "feasp-like margin t* of the min-t solve (< 0 certifies; empty unless optimal)", "-", False),
        Entry("t_status", "solver status of the min-t solve (text)", "text", False),
        Entry("t_recomputed", "largest eigenvalue of the LMIs recomputed with numpy at the min-t point", "-", False),
        Entry("n_solves", "number of solves (the pilot ladder)", "count", False),
        Entry("pilot_hint", "variant whose solution scaled this one (text; `decoupled` or empty)", "text", False),
        Entry("published_certified", "1 when the printed gains satisfy this formulation (Z, Q free)", "1", False),
        Entry("published_t_star", "t* with the printed gains fixed", "-", False),
        Entry("published_t_status", "solver status of that solve (text)", "text", False),
        Entry("published_t_recomputed", "recomputed margin with the printed gains fixed", "-", False),
        Entry("published_n_solves", "number of solves with the printed gains fixed", "count", False),
        Entry("hinf_identity", "||G_zcd||_inf of Eq. (14) with C_x = C_e = I, conserved mode removed", "pu/pu",
              False),
        Entry("hinf_choice", "||G_zcd||_inf of Eq. (14) with the row's C_x, C_e", "pu/pu", False),
        Entry("controller", "area i's controller eigenvalues A_i - B_i K_i in the strip (or stable without one): "
              "text `pass` / `fail`", "text", True),
        Entry("observer", "area i's observer eigenvalues Phi_i in the strip (or stable): text `pass` / `fail`",
              "text", True),
        Entry("K_max_rel", "largest entrywise |K_i - K_i,pub| / |K_i,pub| (fraction, 1 = 100 %)", "-", True),
        Entry("K_median_rel", "median entrywise relative K_i difference (fraction)", "-", True),
        Entry("L1_max_rel", "largest entrywise relative L_i1 difference, printed entries >= 1e-3 (fraction)", "-",
              True),
        Entry("L1_median_rel", "median entrywise relative L_i1 difference, printed entries >= 1e-3 (fraction)", "-",
              True),
        Entry("L1_norm_rel", "||L_i1 - L_i1,pub||_F / ||L_i1,pub||_F (fraction)", "-", True))


def _feasible_entries():
    return (
        Entry("K", "entry `index` of K_i (1 x 5, so `index` = its column; " + _STATES + ")", "pu per state unit",
              True),
        Entry("K_norm", "||K_i||_F (`index` 0: the whole matrix)", "pu per state unit", True),
        Entry("eig_real", "Re of the `index`-th eigenvalue of `system` of area i, ranked by real part then "
              "|imag|", "1/s", True),
        Entry("eig_abs_imag", "|Im| of that eigenvalue", "rad/s", True),
        Entry("printed_in_set", "do the printed K, L1 satisfy the set's LMIs and cond bound with Z, Q free: "
              "`printed` 1 = yes, 0 = no (solve optimal/infeasible), empty = undecided; `system` holds the solve "
              "status; area 0, index 0", "1", False))


def _readings_entries():
    return (
        Entry("hinf_identity", "||G_zcd||_inf of Eq. (14) with C_x = C_e = I, conserved mode removed; limit = "
              "gamma", "z_c per d"),
        Entry("hinf_frequency_frequency", "the same with C_x = C_e = the frequency selector (z_c = the df_i and "
              "their estimation errors)", "z_c per d"),
        Entry("max_re_interactions_0_to_1", "largest real part of the implemented loop with every T_ij scaled by "
              "s, over 100 grid points s in (0, 1], conserved mode excluded; limit 0", "1/s"),
        Entry("stable_interactions_0_to_1", "1 when that is < 0 at every grid point; limit 1", "1"),
        Entry("interaction_margin", "first s > 0 at which the loop loses stability (grid to 5, bisected to 1e-4; "
              "5 when stable on the whole grid); limit 1", "1"))


_SENS_METRICS = (("itae", "sum over areas and load steps of int (t - t_j) |df_i| dt over the step windows",
                  "Hz s^2"),
                 ("peak_df", "max over areas and steps of |df_i|", "Hz"),
                 ("peak_u", "max over areas and time of |u_i|", "pu"),
                 ("u2", "sum_i int u_i^2 dt over the horizon", "pu^2 s"),
                 ("u2_dev", "sum_i int (u_i - d_i)^2 dt (transient effort)", "pu^2 s"),
                 ("K_norm", "max_i ||K_i||_2", "pu per state unit"),
                 ("slowest_observer_pole", "max over areas of Re eig(Phi_i) (the slowest observer pole)", "1/s"),
                 ("max_re", "max Re of the implemented global loop less the conserved mode", "1/s"))

#: The sensitivity study's axes (pipeline/studies/sensitivity_designs.py AXES) and what each varies.
_SENS_AXES = ("gamma", "observer_decay", "observer_weight", "outputs", "formulation", "rule_steps")
_SENS_AXIS_DOC = ("what the cell varies: `gamma` (the gamma line, the case file's choices), `observer_decay`, "
                  "`observer_weight` (the integrated design rule's [synthesis] keys, x0.5/x2 and x0.1/x10), "
                  "`outputs` (C_x, C_e flipped identity <-> frequency, both designs), `formulation` (the case "
                  "file's simplified variant as the integrated design), `rule_steps` (the case file's rule_steps "
                  "instead of the study's 3)")


def _sens_cell_columns():
    """The columns that say what a cell of the sensitivity study is (both of its CSVs)."""
    return (_text_column("axis", _SENS_AXIS_DOC, values=_SENS_AXES),
            _text_column("value", "the varied choice's value at the cell (the gamma on the gamma line; a number or a name)"),
            _number_column("factor", "value / the case file's value (numeric choices; rule_steps: over the study's 3; empty for "
               "outputs and formulation)", required=False),
            _number_column("gamma", "H-inf level of the cell (both designs)", "pu/pu"),
            _number_column("gamma_factor", "gamma / the case file's gamma"),
            _number_column("eps1", "eps_1 of the case file (recorded: enters neither design)"),
            _number_column("eps2", "eps_2 of the case file (recorded: enters neither design)"),
            _text_column("Cx", "C_x choice at the cell (`identity`, `frequency`, ...)"),
            _text_column("Ce", "C_e choice at the cell"))


def _sens_rule_columns():
    return (_number_column("observer_decay", "integrated keeps_delta_a rule: observers' decay bound alpha (Re eig(Phi_i) < "
               "-alpha; empty for the other designs)", "1/s", required=False),
            _number_column("observer_weight", "integrated keeps_delta_a rule: weight of sum_i ||L_i1||_F^2 (empty for the other "
               "designs)", required=False),
            _number_column("steps", "integrated keeps_delta_a rule steps from the main design's point (empty for the other "
               "designs)", kind="int", required=False),
            _number_column("feasibility_steps", "phase-1 steps the keeps_delta_a design took from that point (0: it was "
               "certified at the cell as it was)", kind="int", required=False),
            _number_column("K_change", "max over areas of ||K_i - K_i0||_F / ||K_i0||_F, K_i0 the main design's (synthesis_gains.csv "
               "`integrated`; empty for the separated baseline and uncertified designs)", required=False),
            _number_column("L1_change", "the same for L_i1", required=False))

_QUANT = (("p05", "5 %"), ("p50", "median"), ("p95", "95 %"))


def _robustness_columns():
    cols = [CASE, DESIGN, _number_column("n_draws", "Monte Carlo draws", kind="int"),
            _number_column("seed", "SeedSequence seed of the draws", kind="int"),
            _number_column("fraction_stable", "fraction of draws whose global loop (less the conserved mode) is stable"),
            _number_column("n_unstable", "number of unstable draws", kind="int"),
            _number_column("max_re_p95", "95 % quantile of max Re over the draws (unstable counts)", "1/s"),
            _number_column("max_re_max", "largest max Re over the draws", "1/s"),
            _number_column("hinf_nominal", "||G_zcd||_inf on the nominal plant (case's C_x, C_e)", "pu/pu"),
            _number_column("n_hinf", "draws with an H-inf norm (the first n_hinf)", kind="int")]
    cols += [_number_column(f"hinf_{k}", f"{q} quantile of the H-inf norm over those draws (inf = unstable)", "pu/pu")
             for k, q in _QUANT]
    cols += [_number_column("peak_df_nominal", "max_i max_t |df_i| after the first load step, nominal plant", "Hz")]
    cols += [_number_column(f"peak_df_{k}", f"{q} quantile of peak |df| over the draws", "Hz") for k, q in _QUANT]
    cols += [_number_column("settling_nominal", "max_i 2 % settling time of df_i after the first step, nominal (empty: not "
                "settled)", "s"),
             _number_column("fraction_settled", "fraction of draws settled inside the window")]
    cols += [_number_column(f"settling_{k}", f"{q} quantile of the settling time (inf = not settled)", "s") for k, q in _QUANT]
    cols += [_number_column("n_exact_fallback", "draws recomputed with the exact block exponential", kind="int"),
             _number_column("margin_s", "deterministic margin: largest s with every direction stable on [0, s] (factors 1 + s "
                "r v)"),
             _flag_column("margin_capped", "every direction stable up to the cap S_CAP = 1.9"),
             _index_column("margin_direction", "the direction that set the margin (1-based)",
                  zero="none: every direction stable up to the cap"),
             _number_column("vertex_fraction_stable", "fraction of the directions' vertices (s = 1) that are stable"),
             _number_column("n_directions", "number of sign-vector directions", kind="int"),
             _text_column("Cx", "C_x of z_c used for the H-inf norms"), _text_column("Ce", "C_e of z_c"),
             _number_column("step_time", "time of the first load step (the one simulated)", "s"),
             _number_column("window_s", "length of the simulated window after the step", "s"),
             _text_column("band_rule", "how the settling band is set")]
    return tuple(cols)


def _draws_columns():
    cols = [_index_column("draw", "draw number (1-based; draw k uses SeedSequence(seed, spawn_key=(k - 1,)))")]
    for p, what in (("M", "inertia M_i"), ("D", "damping D_i"), ("T_ch", "turbine time constant T_ch,i"),
                    ("T_g", "governor time constant T_g,i"), ("R", "droop R_i")):
        cols.append(_number_column(f"{p}_{{i}}", f"factor multiplying area i's {what} of Table 1 (i 1-based)"))
    cols.append(_number_column("T_{i}{j}", "factor multiplying the tie-line coefficient T_ij = T_ji of Table 1 (i < j, 1-based)"))
    cols += [_flag_column("{design}_stable", "the design's global loop, less the conserved mode, is stable at this draw"),
             _number_column("{design}_max_re", "its max Re (less the conserved mode)", "1/s"),
             _number_column("{design}_hinf", "its ||G_zcd||_inf (inf = unstable; empty after the first n_hinf draws)", "pu/pu",
                required=False),
             _number_column("{design}_peak_df", "max_i max_t |df_i| after the first load step (inf = unstable)", "Hz"),
             _number_column("{design}_settling", "max_i 2 % settling time of df_i (empty = not settled)", "s")]
    return tuple(cols)


def _sensitivity_columns():
    cols = [CASE, _index_column("cell", "the cell's integrated synthesis (sensitivity_designs.csv `cell`)"),
            *_sens_cell_columns(),
            _text_column("integrated_formulation", "the integrated design's formulation at the cell (`keeps_delta_a`, or the "
               "simplified variant on the `formulation` axis)"),
            *_sens_rule_columns(),
            _index_column("separated_cell", "the cell of the separated design it is compared with (the same gamma, C_x, C_e)"),
            _flag_column("{design}_certified", "the design (`integrated` or `separated`) exists at the cell: it passed "
                         "its method's own certificate (sensitivity_designs.csv `designed`; `certified_loop` there "
                         "says of which loop)")]
    cols += [_number_column(f"{{design}}_{k}", f"{m} (empty when not certified)", u, required=False) for k, m, u in _SENS_METRICS]
    cols += [_number_column(f"{k}_ratio", f"integrated / separated {k} (empty when not comparable)")
             for k in ("itae", "peak", "u2", "u2_dev")]
    cols += [_text_column("verdict", "the rule (sensitivity_summary.csv `rule`) at the cell",
                values=("integrated", "separated", "mixed", "not_comparable")),
             _flag_column("integrated_beats_separated", "verdict is `integrated` (empty when not comparable)"),
             _text_column("reason", "why not comparable", values=("both_uncertified", "integrated_uncertified",
                                                         "separated_uncertified")),
             _text_column("{design}_note", "why that design is not certified at the cell")]
    return tuple(cols)


def _front_entries():
    return (
        Entry("designed", "1 when the point has a design: its method's own certificate passed (integrated: the "
              "true loop, Eq. (14), with the region gate; separated: every area problem on its own loop), or the "
              "printed gains", "1"),
        Entry("certified", "1 when the point's design is certified on the true loop (fronts_designs.csv "
              "`certified_loop` true_loop or true_loop_strips): never a separated design or the printed gains", "1"),
        Entry("gamma", "the point's gamma: integrated, the smallest its true-loop certificate reached; separated, "
              "the largest of its area problems' smallest gammas; the rule designs, their design gamma", "pu/pu"),
        Entry("itae_df", "total ITAE of Delta f_i (sum over areas and load steps, each window from its step)", "Hz s^2"),
        Entry("itae_dptie", "total ITAE of Delta P_tie,i", "pu s^2"),
        Entry("itae_ace", "total ITAE of ACE_i", "pu s^2"),
        Entry("peak_df", "largest |Delta f_i| over areas and windows", "Hz"),
        Entry("peak_dptie", "largest |Delta P_tie,i|", "pu"),
        Entry("peak_ace", "largest |ACE_i|", "pu"),
        Entry("settling_df", "largest 2 % settling time of Delta f_i (band: 2 % of the window's own peak); inf "
              "when a window ends outside its band", "s"),
        Entry("peak_du_dt", "largest |du_i/dt| (forward differences on the case grid)", "pu/s"),
        Entry("peak_u_minus_d", "largest |u_i - d_i|: the transient input beyond the load it must balance", "pu"),
        Entry("int_u_minus_d_sq", "sum over areas of int (u_i - d_i)^2 dt over the horizon: the transient effort",
              "pu^2 s"),
        Entry("total_variation_u", "sum over areas of sum_k |u_i(t_k+1) - u_i(t_k)|", "pu"),
        Entry("max_norm_K", "largest ||K_i||_2 (Eq. (11))", "pu/state"),
        Entry("hinf_identity", "true-loop ||G_zcd||_inf of Eq. (14), C_x = C_e = I, conserved mode removed", "pu/pu"),
        Entry("hinf_frequency", "the same with z_c = (df_i, e_df,i)", "pu/pu"),
        Entry("slowest_observer_pole", "largest real part over the Phi_i", "1/s"),
        Entry("slowest_composite_pole", "largest real part of Eq. (14)'s matrix, conserved mode excluded", "1/s"),
    )


def _sensitivity_summary_columns():
    return (CASE, _text_column("rule", "the one rule applied to every cell, stated before measuring"),
            _number_column("n_cells", "cells of the study (gamma line and varied choices)", kind="int"),
            _number_column("n_comparable", "cells with both designs certified", kind="int"),
            _number_column("n_integrated", "cells with verdict `integrated`", kind="int"),
            _number_column("n_separated", "cells with verdict `separated`", kind="int"),
            _number_column("n_mixed", "cells with verdict `mixed`", kind="int"),
            _number_column("n_not_comparable", "cells with verdict `not_comparable`", kind="int"),
            _text_column("gamma_factors", "the gamma line's factors on the paper's gamma (`; `-separated)"),
            _number_column("paper_cell_gamma", "the paper's gamma", "pu/pu"), _number_column("paper_cell_eps1", "the paper's eps1"),
            _number_column("paper_cell_eps2", "the paper's eps2"), _text_column("paper_cell_verdict", "verdict at the paper's gamma (line)"),
            _text_column("paper_cell_reason", "why not comparable there (empty if comparable)"),
            _number_column("compare_gamma", "the comparison gamma: the paper's when both designs are certified there, else the "
               "smallest gamma of the line above it where they are (empty: none)", "pu/pu", required=False),
            _text_column("compare_gamma_reason", "why that gamma"),
            _text_column("varied_gammas", "the gammas of the varied-choice cells (`; `-separated)"),
            _text_column("axes_varied", "the axes other than gamma that have cells (`; `-separated)"),
            _text_column("axes_not_varied", "each choice not varied in this case, with why (`axis: why; ...`)"),
            _number_column("integrated_steps", "rule steps of the keeps_delta_a cells (empty: the case's design is a variant)",
               kind="int", required=False),
            _text_column("integrated_start", "where each integrated keeps_delta_a cell starts"),
            _text_column("beats_by_axis", "per axis, comparable cells where integrated beats separated over comparable cells "
               "(`axis: k/n (m not comparable)`, `; `-separated)"),
            _flag_column("fragile", "integrated_beats_separated takes both values over the comparable cells of any axis"),
            _text_column("fragile_axes", "the axes along which a flip is listed (`; `-separated)"),
            _text_column("verdict_if_not_fragile", "the verdict when it is not fragile (empty otherwise)"),
            _number_column("n_flips", "flips listed", kind="int"),
            _text_column("flips", "where integrated_beats_separated changes: neighbouring comparable gammas of the line, and "
               "each varied cell against the line's cell at its gamma (`; `-separated)"),
            _text_column("three_way_flips", "the same neighbours whose three-way verdict differs"))


TABLES: dict[str, Table] = {t.name: t for t in [
    Table("gains.csv", "<case>/", "audit", "every design's gain matrices, one entry per row", _GAIN_COLS,
          key=("design", "area", "matrix", "row", "col")),
    Table("synthesis_gains.csv", "<case>/", "synthesis", "the synthesised designs' gains (same layout as gains.csv)",
          _GAIN_COLS, key=("design", "area", "matrix", "row", "col")),
    Table("synthesis_designs.csv", "<case>/", "synthesis", "per design of synthesis_gains.csv and the printed gains: "
          "which loop its certificate is of and its margins to Theorem 3's regions (pipeline/verify/regions.py)", (
              DESIGN,
              _text_column("certified_loop", "as in fronts_designs.csv; the printed gains `none` (audited, not certified)",
                           values=LOOP_CLASSES),
              _flag_column("certified", "certified on the true loop: `certified_loop` is true_loop or true_loop_strips"),
              _number_column("gamma", "its certificate's gamma (empty for the printed gains)", "pu/pu", required=False),
              *(_number_column(f"region_{r}", f"smallest margin of the `{r}` reading of the regions (distance of the "
                               "nearest eigenvalue to the nearer edge, positive inside; empty where the reading does "
                               "not apply)", "1/s", required=False) for r in ("per_area", "eq13", "true_loop")),
              _text_column("certificate", "its certificate file (empty for the printed gains)", required=False)),
          key=("design",)),
    Table("gain_comparison.csv", "<case>/", "synthesis", "synthesised gains against the printed ones: entrywise "
          "rows, and one normwise row per design, area and matrix (K, L1) with row = col = 0", (
              DESIGN, AREA_COL, _MATRIX,
              _index_column("row", "row of the entry (1-based)", zero="the whole matrix (normwise row; then col = 0 too)"),
              _index_column("col", "column of the entry (1-based)", zero="the whole matrix (normwise row; then row = 0 too)"),
              _number_column("published", "printed entry (normwise row: ||M_i,pub||_F)"),
              _number_column("reproduced", "our entry (normwise row: ||M_i||_F)"),
              _number_column("abs_diff", "|reproduced - published| (normwise row: ||M_i - M_i,pub||_F)"),
              _number_column("rel_diff", "abs_diff / |published| (fraction, 1 = 100 %; empty when the printed entry is 0)")),
          key=("design", "area", "matrix", "row", "col")),
    Table("consistency.csv", "<case>/", "audit", "cond1-cond4, Eqs. (6)-(9), for the printed gains", (
        AREA_COL, _text_column("condition", "cond1 .. cond4", values=("cond1", "cond2", "cond3", "cond4")),
        _text_column("equation", "the condition, with its compiled equation number"),
        _number_column("max_residual", "largest |entry| of the condition's left-hand side (units of the matrix)"),
        _number_column("printed_precision", "largest residual the printed digits can explain"),
        _flag_column("passed", "max_residual <= printed_precision")), key=("area", "condition")),
    Table("eigenvalues.csv", "<case>/", "audit", "eigenvalues of every design's loops, one per row", (
        DESIGN,
        _text_column("scope", "`area{i}` = area i's own loop (i 1-based); `global` = the interconnected loop; `composite` "
           "= Eq. (14)"),
        _text_column("system", "`controller` = A_i - B_i K_i (globally A + Delta A - B K), `observer` = Phi_i (globally "
           "diag Phi_i), `closed_loop` = the composite state [x; e] of Eq. (14)",
           values=("controller", "observer", "closed_loop")),
        _number_column("real", "Re lambda", "1/s"), _number_column("imag", "Im lambda", "rad/s"),
        _number_column("strip_low", "left edge a of Theorem 3's strip a < Re < b (empty without a strip)", "1/s"),
        _number_column("strip_high", "right edge b of the strip (empty without a strip)", "1/s"),
        _flag_column("inside", "a < Re lambda < b (empty without a strip)"),
        _text_column("mode", "`conserved_tie_sum` for the eigenvalue 0 of sum_i dPtie_i, conserved for every gain "
           "(Eq. (1)); empty otherwise", values=("conserved_tie_sum",)))),
    Table("verification.csv", "<case>/", "checks", "checks independent of the LMIs, one per row", (
        DESIGN, _text_column("check", "what is measured: `hinf_<Cx>_<Ce>` (||G_zcd||_inf of Eq. (14) vs gamma), "
                   "`..._vs_python_control` (relative difference of our norm and python-control's), "
                   "`conserved_mode_eigenvalue`, `composite_stable_without_conserved_mode`, "
                   "`<scope>_<system>[_without_conserved_mode]_max_re` / `_min_re` (vs the strip's b / a, or 0), "
                   "`region_<reading>_margin` (the smallest margin of a reading of Theorem 3's regions, "
                   "pipeline/verify/regions.py: per_area, eq13, true_loop; 1/s, vs the gate's margin), "
                   "`gamma_sep` (the baseline's gamma vs the case's), and for `lmi_as_printed` the obstruction "
                   "`max_rel_wT_Omega11_w`, `min_wT_strip_right_w`; scopes carry 1-based area numbers "
                   "(`area2_observer_max_re`)"),
        _number_column("value", "measured value (units of the check: 1/s for eigenvalue bounds, pu/pu for H-inf norms, "
           "fraction for relative differences)"),
        COMPARISON,
        _number_column("limit", "the bound it is compared with (same unit as value)"),
        _flag_column("passed", "the comparison holds")), key=("design", "check")),
    Table("formulations.csv", "<case>/", "studies/formulations", "the formulation sweep, tidy: one row per "
          "formulation (variant, C_x, C_e), metric and area; numbers and booleans (as 1/0) in `value`, statuses "
          "and reasons in `text`", (
              _text_column("variant", "LMI variant (report appendix B): `as_printed`, `decoupled`, "
                 "`interactions_as_uncertainty`"),
              _text_column("Cx", "performance output C_x of z_c = C_x x + C_e e: `identity`, `frequency` (the df_i), `zero`",
                 values=("identity", "frequency", "zero")),
              _text_column("Ce", "performance output C_e of z_c", values=("identity", "frequency", "zero")),
              _flag_column("in_case_file", "this formulation is the case file's (the integrated design)"),
              _text_column("metric", "what the row holds (table below)"),
              _index_column("area", "area i of a per-area metric (1-based)", zero="not per area"),
              _number_column("value", "the metric's number (booleans as 1/0; empty for a text metric or when not computed)",
                 "see metric"),
              _text_column("text", "the metric's text (empty for a numeric metric)")),
          key=("variant", "Cx", "Ce", "metric", "area"), entry_column="metric", entries=_formulation_entries()),
    Table("metrics.csv", "<case>/", "metrics", "time-response and control-effort metrics, tidy: one value per "
          "row, per design, area, signal, load step and metric; the window runs from the step to the next one "
          "(or to the horizon), y_f = 0", (
              DESIGN, AREA_COL,
              _text_column("signal", "`df` (Hz), `dPtie` (pu), `ACE` (pu), `u` (pu, u_i = -K_i xhat_i, Eq. (11)), `d` (pu, "
                 "the load)", values=tuple(SIGNAL_UNITS)),
              _index_column("step", "load step, in time order (1-based)"),
              _number_column("step_time", "time of the step", "s"),
              _number_column("window_end", "end of the step's window (next step or horizon)", "s"),
              _text_column("metric", "which metric (table below)"),
              _number_column("value", "the metric's value, in `unit`", "see unit"),
              _text_column("unit", "unit of value (the table below, with {u} = the signal's unit)")),
          key=("design", "area", "signal", "step", "metric"), entry_column="metric", entries=_metric_entries()),
    Table("readings.csv", "<case>/", "readings", "numbers the claims' second readings need, per design of "
          "gains.csv and quantity", (
              DESIGN, _text_column("quantity", "which number (table below)"), _number_column("value", "the number, in `unit`", "see unit"),
              _number_column("limit", "the bound the claim compares it with", "see unit"),
              _text_column("unit", "unit of value and limit (the table below)"), _text_column("note", "how it was computed")),
          key=("design", "quantity"), entry_column="quantity", entries=_readings_entries()),
    Table("feasible_set.csv", "<case>/", "studies/feasible_set", "the printed gains' place in the certified LMI "
          "set, sampled by 30 objectives: one row per quantity, area and index", (
              _text_column("quantity", "what is sampled (table below)"),
              _text_column("system", "`controller` (A_i - B_i K_i) or `observer` (Phi_i) for eigenvalues; empty for K; the "
                 "solve status for `printed_in_set`"),
              _index_column("area", "area i (1-based)", zero="not per area (`printed_in_set`)"),
              _index_column("index", "position: entry of K_i, or the rank of the eigenvalue (1-based)",
                   zero="the whole matrix (`K_norm`) or no position (`printed_in_set`)"),
              _number_column("printed", "the printed gains' value", "see quantity"),
              _number_column("sampled_min", "smallest value over the certified sample points", "see quantity"),
              _number_column("sampled_median", "median over the certified sample points", "see quantity"),
              _number_column("sampled_max", "largest value over the certified sample points", "see quantity"),
              _flag_column("inside", "sampled_min <= printed <= sampled_max (printed_in_set: the printed gains are in the set)"),
              _number_column("n_samples", "certified sample points", kind="int")),
          key=("quantity", "system", "area", "index"), entry_column="quantity", entries=_feasible_entries()),
    Table("sensitivity.csv", "<case>/", "studies/sensitivity", "'integrated beats separated' on the gamma line "
          "(0.5 to 8 x the paper's gamma) and on the varied design choices; one row per integrated design with the "
          "separated design it is compared with; `{design}` is `integrated` or `separated`", _sensitivity_columns(),
          key=("axis", "value", "gamma")),
    Table("sensitivity_designs.csv", "<case>/", "studies/sensitivity_designs", "the sensitivity study's syntheses: "
          "one row per cell and design, with whether it is certified (a varied cell of the integrated rule or "
          "formulation has no separated row: it is compared with the line's at its gamma)", (
              _index_column("cell", "synthesis point of the study (1-based): the gamma line's cells first, in gamma order, "
                   "then the varied choices"),
              _text_column("design", "`integrated` (our integrated design) or `separated` (the separated baseline)",
                 values=("integrated", "separated")),
              *_sens_cell_columns(),
              _text_column("formulation", "what was designed: `keeps_delta_a` (pipeline/synthesis/sound.py), a simplified variant of "
                 "the paper's LMIs (pipeline/synthesis/integrated.py), or `separated`"),
              *_sens_rule_columns(),
              _flag_column("designed", "the design passed its method's own certificate at the cell (keeps_delta_a: "
                 "the true loop with the region gate; a paper-LMI variant: its simplified loop; separated: per area)"),
              _text_column("certified_loop", "which loop that certificate is of (as in fronts_designs.csv)",
                 values=LOOP_CLASSES),
              _flag_column("certified", "certified on the true loop: `certified_loop` is true_loop or true_loop_strips"),
              _text_column("reason", "why there is no design (empty when designed)", required=False)),
          key=("cell", "design")),
    Table("sensitivity_gains.csv", "<case>/", "studies/sensitivity_designs", "the certified designs of the "
          "sensitivity study's cells (gains.csv layout, with the cell)",
          (_index_column("cell", "synthesis point of the grid (1-based; sensitivity_designs.csv)"), *_GAIN_COLS),
          key=("cell", "design", "area", "matrix", "row", "col")),
    Table("fronts_designs.csv", "<case>/", "studies/fronts_designs", "every design of the trade-off fronts, one "
          "row per design (the synthesis half of the fronts; fronts.csv holds the measured quantities)", (
              _text_column("method", "`integrated` (keeps_delta_a), `separated`, or `published` (the printed gains, point 0)",
                 values=("integrated", "separated", "published")),
              _text_column("family", "as in fronts.csv", values=("gamma_cap", "seeded", "decay", "rule")),
              _index_column("point", "point of the family (1-based, knob increasing)", zero="the rule design (family `rule`)"),
              _number_column("knob", "as in fronts.csv; empty for family `rule`"),
              _flag_column("designed", "the design exists: it passed its method's own certificate (true loop and "
                 "region gate for `integrated`, per area for `separated`), or it is the printed gains"),
              _text_column("certified_loop", "which loop the design's certificate is of (pipeline/lmi/variants.py "
                 "loop_class): `true_loop_strips` (Eq. (14): H-inf bound and every region reading of "
                 "pipeline/verify/regions.py), `true_loop` (Eq. (14): H-inf bound, stability), `per_area` (the "
                 "separated baseline: each area alone), `none` (the printed gains: audited, not certified; or no design)",
                 values=LOOP_CLASSES),
              _flag_column("certified", "certified on the true loop: `certified_loop` is true_loop or true_loop_strips"),
              _number_column("loop_margin", "the true-loop region reading against the case's strips (union of the two "
                 "strips; without strips Re < 0): distance of the nearest non-conserved eigenvalue of Eq. (14) to the "
                 "nearer edge, positive inside (pipeline/verify/regions.py); every design alike; empty without a design",
                 "1/s", required=False),
              _number_column("gamma", "the design's certified H-inf level (empty when not certified, and for the printed gains)",
                 "pu/pu", required=False),
              _text_column("reason", "why there is no design (empty when designed)", required=False),
              _text_column("design", "the name of its rows in fronts_gains.csv: `<method>_<family>_<point>`")),
          key=("method", "family", "point")),
    Table("fronts_gains.csv", "<case>/", "studies/fronts_designs", "the certified designs of the fronts "
          "(gains.csv layout; `design` as in fronts_designs.csv)", _GAIN_COLS,
          key=("design", "area", "matrix", "row", "col")),
    Table("fronts.csv", "<case>/", "studies/fronts", "trade-off fronts of the two methods, tidy: one row per "
          "method, point and metric (pipeline/studies/fronts.py: min gamma under a cap on each area's controller "
          "gain bound, caps = cap_factor x the method's rule design's)", (
              _text_column("method", "`integrated` (keeps_delta_a), `separated`, or `published` (the printed gains, point 0)",
                 values=("integrated", "separated", "published")),
              _text_column("family", "`gamma_cap`: min gamma under caps on rho_K,i; `seeded`: the integrated method from "
                 "separated front point k, min gamma with its gain bounds capped at the seed's; `decay`: min gamma "
                 "with every controller and observer eigenvalue left of -alpha; `rule`: the method's rule design at "
                 "the case gamma (and the printed gains)", values=("gamma_cap", "seeded", "decay", "rule")),
              _index_column("point", "point of the family (1-based, knob increasing)", zero="the rule design (family `rule`)"),
              _number_column("knob", "gamma_cap and seeded: the cap on rho_K,i over the rule design's rho_K,i (seeded: the "
                 "seed's); decay: alpha (1/s); empty for family `rule`"),
              _text_column("metric", "what the row holds (table below)"),
              _number_column("value", "the metric's number", "see metric")),
          key=("method", "family", "point", "metric"), entry_column="metric", entries=_front_entries()),
    Table("sensitivity_summary.csv", "<case>/", "studies/sensitivity", "the sensitivity study in one row",
          _sensitivity_summary_columns(), key=("case",)),
    Table("robustness.csv", "<case>/", "studies/robustness", "parametric Monte Carlo on Table 1 (gains fixed) "
          "and the deterministic margin, one row per design", _robustness_columns(), key=("case", "design")),
    Table("robustness_draws.csv", "<case>/", "studies/robustness", "the Monte Carlo per draw: the perturbation "
          "factors and every design's results (`{design}` = a design name of gains.csv)", _draws_columns(),
          key=("draw",)),
    Table("robustness_promise.csv", "<case>/", "studies/robustness", "the paper's promise (Section 3.3: Eq. (14) "
          "robustly asymptotically stable) checked on the global loop, one row per design and check", (
              DESIGN, _text_column("scope", "`paper` (on Eq. (14)) or `beyond`", values=("paper", "beyond")),
              _text_column("check", "what is measured (`composite_eq14_max_re`, `deltaA_scale_...`, `tie_scale_...`, ...)"),
              _text_column("reading", "how the promise is read, stated before measuring"),
              _number_column("value", "measured value (1/s for max Re, a scale factor s for the scale checks)"),
              COMPARISON, _number_column("limit", "the bound (same unit as value)"), _flag_column("passed", "the comparison holds"),
              _text_column("note", "grid and bisection used")), key=("design", "check")),
    Table("claims.csv", "", "report", "the claims ledger: one row per claim, reading and design", (
        _text_column("id", "claim id (C01 ..., B01 ... for claims beyond the paper; a, b = readings)"),
        _text_column("scope", "`paper` (the paper's printed results), `ours` (our designs against the paper's method), "
           "`beyond` (studies the paper does not make); the headline counts only `paper`",
           values=("paper", "ours", "beyond")),
        _text_column("section", "paper section(s) and figures (compiled numbering)"),
        _text_column("claim", "the paper's sentence, quoted"),
        _text_column("reading", "how the sentence is read, stated before measuring"),
        _text_column("implied_by_paper", "`yes` when this reading is the one the paper's own equations imply, `no` when it "
           "is ours; empty when there is one reading", values=("yes", "no")),
        _text_column("design", "design the row judges (empty: not about one design)"),
        _text_column("check", "what is computed, and from which artifact"),
        _text_column("measured", "the numbers"),
        _text_column("verdict", "scope `paper`: `reproduced`, `not reproduced` or `not checkable`; scopes `ours` and "
           "`beyond` (checks of our designs and studies, no replication of the paper): `holds`, `fails` or "
           "`not checkable`", values=("reproduced", "not reproduced", "holds", "fails", "not checkable"))),
        key=("id", "reading", "design")),
]}


# --------------------------------------------------------------------------- checks

def operator_of(comparison: str) -> str | None:
    """The operator of a comparison cell (``"value > limit (stable beyond ...)"`` -> ``"value > limit"``)."""
    c = str(comparison)
    op = c.split(" (", 1)[0]
    if op not in _OPS or (op != c and not c.endswith(")")):
        return None
    return op


def holds(comparison: str, value: float, limit: float) -> bool:
    """``holds("value < limit", 1.99, 7.5) is True``; a note in parentheses after the operator is allowed."""
    op = operator_of(comparison)
    if op is None:
        raise SchemaError(f"comparison {comparison!r}: not one of {', '.join(COMPARISONS)} (optionally with a "
                          "note in parentheses)")
    return bool(_OPS[op](value, limit))


def _as_bool(v):
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, str) and v in ("True", "False"):
        return v == "True"
    return None


def _empty(v) -> bool:
    return v is None or v is pd.NA or (isinstance(v, float) and math.isnan(v)) or (isinstance(v, str) and v == "")


def _column_problems(table: str, col: Column, name: str, s: pd.Series) -> list[str]:
    out = []
    present = s[[not _empty(v) for v in s]]
    if col.kind in ("float", "int") or col.index:
        num = pd.to_numeric(present, errors="coerce")
        if num.isna().any():
            return [f"{table}: column {name!r}: non-numeric value {present[num.isna()].iloc[0]!r}"]
        vals = num.to_numpy(float)
        finite = vals[np.isfinite(vals)]
        if (col.kind == "int" or col.index) and not np.all(np.mod(finite, 1) == 0):
            out.append(f"{table}: column {name!r}: non-integer value")
        if col.index and len(vals):
            low = 0 if col.zero else 1
            if vals.min() < low:
                out.append(f"{table}: column {name!r}: index {vals.min():g} < 1 (indices are 1-based"
                           + (f"; 0 = {col.zero}" if col.zero else "") + ")")
    elif col.kind == "bool":
        bad = [v for v in present if _as_bool(v) is None]
        if bad:
            out.append(f"{table}: column {name!r}: not a boolean: {bad[0]!r}")
    if col.values:
        bad = sorted({str(v) for v in present} - {str(v) for v in col.values})
        if bad:
            out.append(f"{table}: column {name!r}: value {bad[0]!r} not in {', '.join(map(str, col.values))}")
    if name == "comparison":
        bad = [v for v in present if operator_of(v) is None]
        if bad:
            out.append(f"{table}: column {name!r}: value {bad[0]!r} not in {', '.join(COMPARISONS)}")
    m = col.pattern().match(name)
    for g in ("i", "j"):
        if m and g in m.groupdict() and int(m.group(g)) < 1:
            out.append(f"{table}: column {name!r}: area number {m.group(g)} < 1 (areas are 1-based)")
    return out


def _row_problems(t: Table, frame: pd.DataFrame) -> list[str]:
    """Checks across the columns of a row: comparison vs passed, documented entries, units, area 0."""
    out = []
    names = set(map(str, frame.columns))
    table = t.name
    if {"comparison", "value", "limit", "passed"} <= names:
        for k, r in enumerate(frame[["comparison", "value", "limit", "passed"]].itertuples(index=False)):
            comp, v, lim, p = r.comparison, r.value, r.limit, _as_bool(r.passed)
            if operator_of(comp) is None or p is None:
                continue
            try:
                v, lim = float(v), float(lim)
            except (TypeError, ValueError):
                continue
            if math.isnan(v) or math.isnan(lim):
                continue
            if holds(comp, v, lim) != p:
                check = frame["check"].iloc[k] if "check" in names else ""
                out.append(f"{table}: row {k + 1} ({check}): passed = {p} but {comp} is {not p} for value {v:g}, "
                           f"limit {lim:g}")
    if {"row", "col"} <= names and any(c.zero for c in t.columns if c.name in ("row", "col")):
        r0 = pd.to_numeric(frame["row"], errors="coerce") == 0
        c0 = pd.to_numeric(frame["col"], errors="coerce") == 0
        bad = np.flatnonzero((r0 != c0).to_numpy())
        if len(bad):
            out.append(f"{table}: row {bad[0] + 1}: row = 0 only with col = 0 (the whole matrix)")
    if t.key and set(t.key) <= names:
        dup = np.flatnonzero(frame.duplicated(list(t.key), keep="first").to_numpy())
        if len(dup):
            k = dup[0]
            out.append(f"{table}: row {k + 1}: key ({', '.join(t.key)}) = "
                       f"({', '.join(str(frame[c].iloc[k]) for c in t.key)}) repeats an earlier row")
    if t.entry_column and t.entry_column in names:
        ec = t.entry_column
        sig = frame["signal"].astype(str) if "signal" in names else None
        area = pd.to_numeric(frame["area"], errors="coerce") if "area" in names else None
        both = {"value", "text"} <= names
        for k, name in enumerate(frame[ec].astype(str)):
            e = t.entry(name)
            if e is None:
                out.append(f"{table}: column {ec!r}: value {name!r} not documented (add an Entry in pipeline/infra/schema.py)")
                break
            if "unit" in names and e.unit not in ("text", "see quantity"):
                want = e.unit.replace("{u}", SIGNAL_UNITS.get(sig.iloc[k], "?")) if sig is not None else e.unit
                got = frame["unit"].iloc[k]
                if str(got) != want:
                    out.append(f"{table}: row {k + 1} ({name}): unit {got!r}, the schema says {want!r}")
                    break
            if area is not None and e.per_area is not None and not math.isnan(area.iloc[k]):
                if e.per_area != (area.iloc[k] >= 1):
                    out.append(f"{table}: row {k + 1} ({name}): area {area.iloc[k]:g}, but the metric is "
                               + ("per area (area >= 1)" if e.per_area else "not per area (area 0)"))
                    break
            if both:
                v, txt = frame["value"].iloc[k], frame["text"].iloc[k]
                if e.unit == "text" and not _empty(v) or e.unit != "text" and not _empty(txt):
                    out.append(f"{table}: row {k + 1} ({name}): a {'text' if e.unit == 'text' else 'numeric'} "
                               f"metric with value {v!r}, text {txt!r}")
                    break
    return out


def problems(table: str, frame: pd.DataFrame) -> list[str]:
    """Every mismatch between ``frame`` and the schema of ``table`` (a file name like ``gains.csv``)."""
    if table not in TABLES:
        return [f"{table}: no schema (document it in pipeline/infra/schema.py)"]
    t = TABLES[table]
    out = []
    for name in frame.columns:
        col = t.column(str(name))
        if col is None:
            out.append(f"{table}: column {name!r}: not in the schema (document it in pipeline/infra/schema.py)")
            continue
        out += _column_problems(table, col, str(name), frame[name])
    names = [str(c) for c in frame.columns]
    for col in t.columns:
        if col.required and not any(col.pattern().match(n) for n in names):
            out.append(f"{table}: column {col.name!r}: missing")
    return out + _row_problems(t, frame)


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
